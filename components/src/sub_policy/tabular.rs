//! `tabular` sub-policy: a categorical distribution over a `Discrete(m)` action space for each of
//! the n states of a `Discrete(n)` input — the flat tabular policy of the paper's discrete
//! experiments (Sect. 5.2.1, "a tabular feature encoding for the flat policy"), with a closed-form
//! M-step.
//!
//! Fit (Eq. 16, closed form): with the weights rescaled to their mass, n_s(a) = Σ_{t: s_t = s,
//! a_t = a} w_t and π(a|s) = (n_s(a) + c) / (n_s + m c), c = `pseudo_count` (default 0.01
//! samples). A state with no weight keeps its row. Parameters: the n × m probabilities, row by row.

use nalgebra::{DMatrix, DVector};
use optinf_framework::component::{ComponentContext, FitReport, SampleWeights, SubPolicy};
use optinf_framework::data::{Action, Actions};
use optinf_framework::error::{Error, Result, SpecError};
use optinf_framework::rng::sample_index;
use optinf_framework::space::Space;
use rand::Rng;

use crate::kind_settings::CheckAs;
use crate::table::StateTable;
use crate::util::discrete_input;

const PLACE: &str = "tabular sub-policy";

crate::table::table_settings!(
    /// The settings of a `tabular` sub-policy on a `Discrete(n)` state and a `Discrete(m)`
    /// action space: `{"type": "tabular", "features": node, ...}`.
    TabularSubPolicySettings,
    SubPolicy,
    "tabular",
    "n rows (one per state) of m probabilities (one per action) summing to 1, as a fitted model saves them."
);

/// A per-state categorical sub-policy.
#[derive(Debug, Clone, PartialEq)]
pub struct TabularSubPolicy {
    table: StateTable,
}

impl TabularSubPolicy {
    /// Uniform over `actions` in each of `states` states.
    pub fn uniform(states: usize, actions: usize, pseudo_count: f64) -> Self {
        TabularSubPolicy {
            table: StateTable::uniform(states, actions, pseudo_count),
        }
    }

    /// The probability table, one row per state.
    pub fn probs(&self) -> &[Vec<f64>] {
        self.table.probs()
    }

    fn from_settings_as(
        settings: TabularSubPolicySettings,
        ctx: &ComponentContext,
        kind: &str,
    ) -> Result<Self> {
        settings.check_as(&ctx.place, kind)?;
        let n = discrete_input(ctx, "tabular sub-policy")?;
        let m = match ctx.action_space {
            Space::Discrete { n } => n,
            ref other => {
                return Err(SpecError::SpaceMismatch {
                    place: ctx.place.clone(),
                    message: format!(
                        "a tabular sub-policy needs a Discrete action space, but the actions are {}; use linear_gaussian for continuous actions",
                        other.describe()
                    ),
                }
                .into());
            }
        };
        let table = StateTable::from_settings(
            settings.pseudo_count,
            settings.probs,
            ctx,
            kind,
            "states × actions",
            n,
            m,
        )?;
        Ok(TabularSubPolicy { table })
    }

    fn discrete<'a>(&self, actions: &'a Actions, rows: usize) -> Result<&'a [usize]> {
        let m = self.table.outcomes();
        match actions {
            Actions::Discrete(v) if v.len() == rows => {
                if let Some(t) = v.iter().position(|a| *a >= m) {
                    return Err(Error::input(
                        PLACE,
                        format!("action {} at row {t} is outside Discrete({m})", v[t]),
                    ));
                }
                Ok(v)
            }
            Actions::Discrete(v) => Err(Error::input(
                PLACE,
                format!("{} actions for {rows} feature rows", v.len()),
            )),
            Actions::Continuous(_) => Err(Error::input(
                PLACE,
                "expects discrete actions, got continuous ones",
            )),
        }
    }

    fn row(&self, phi_row: &[f64]) -> Result<&[f64]> {
        let m = DMatrix::from_row_slice(1, phi_row.len(), phi_row);
        let s = self.table.states_of(PLACE, &m)?[0];
        Ok(&self.table.probs()[s])
    }
}

crate::kind_settings::factories!(
    TabularSubPolicy,
    TabularSubPolicySettings,
    ComponentContext,
    SubPolicy
);

parametric_from_field!(TabularSubPolicy, "tabular", table, PLACE);

impl SubPolicy for TabularSubPolicy {
    fn input_dim(&self) -> usize {
        1
    }

    fn log_prob(&self, phi: &DMatrix<f64>, actions: &Actions) -> Result<DVector<f64>> {
        let idx = self.table.states_of(PLACE, phi)?;
        let a = self.discrete(actions, idx.len())?;
        let ln = self.table.ln_lookup(idx.len());
        Ok(DVector::from_iterator(
            idx.len(),
            idx.iter().zip(a).map(|(s, a)| ln.get(*s, *a)),
        ))
    }

    fn sample(&self, phi_row: &[f64], rng: &mut dyn Rng) -> Result<Action> {
        Ok(Action::Discrete(sample_index(self.row(phi_row)?, rng)))
    }

    fn mean_action(&self, phi_row: &[f64]) -> Result<Action> {
        let p = self.row(phi_row)?;
        Ok(Action::Discrete(
            (0..p.len()).fold(0, |b, i| if p[i] > p[b] { i } else { b }),
        ))
    }

    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        actions: &Actions,
        weights: SampleWeights<'_>,
    ) -> Result<FitReport> {
        let idx = self.table.states_of(PLACE, phi)?;
        let a = self.discrete(actions, idx.len())?;
        weights.check(PLACE, idx.len())?;
        let w = weights.normalized();
        let counts = idx
            .iter()
            .zip(a)
            .zip(&w)
            .map(|((s, act), w)| (*s, *act, *w));
        Ok(self.table.fit_counts(counts))
    }

    /// Multiplies every probability by exp(scale · ε), ε ~ N(0, 1), and renormalises each row.
    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        self.table.perturb(rng, scale);
        Ok(())
    }
}
