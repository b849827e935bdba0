//! `tabular` sub-policy: a categorical distribution over a `Discrete(m)` action space for each of
//! the n states of a `Discrete(n)` input — the flat tabular policy of the paper's discrete
//! experiments (Sect. 5.2.1, "a tabular feature encoding for the flat policy"), with a closed-form
//! M-step.
//!
//! Fit (Eq. 16, closed form): with the weights rescaled to their mass, n_s(a) = Σ_{t: s_t = s,
//! a_t = a} w_t and π(a|s) = (n_s(a) + c) / (n_s + m c), c = `pseudo_count` (default 0.01
//! samples). A state with no weight keeps its row. Parameters: the n × m probabilities, row by row.

use nalgebra::{DMatrix, DVector};
use optinf_framework::component::{
    ComponentContext, FitReport, Parametric, SampleWeights, SubPolicy,
};
use optinf_framework::data::{Action, Actions};
use optinf_framework::error::{Error, Result, SpecError};
use optinf_framework::policy::sample_index;
use optinf_framework::registry::Params;
use optinf_framework::space::Space;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::Deserialize;
use serde_json::{Value, json};

use crate::util::{
    check_pseudo_count, check_size, check_table, discrete_input, ln, set_table, state_indices,
};

const PLACE: &str = "tabular sub-policy";

/// A per-state categorical sub-policy.
#[derive(Debug, Clone, PartialEq)]
pub struct TabularSubPolicy {
    probs: Vec<Vec<f64>>,
    pseudo_count: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Settings {
    #[serde(default = "default_pseudo_count")]
    pseudo_count: f64,
    #[serde(default)]
    probs: Option<Vec<Vec<f64>>>,
}

fn default_pseudo_count() -> f64 {
    0.01
}

impl TabularSubPolicy {
    /// Uniform over `actions` in each of `states` states.
    pub fn uniform(states: usize, actions: usize, pseudo_count: f64) -> Self {
        TabularSubPolicy {
            probs: vec![vec![1.0 / actions as f64; actions]; states],
            pseudo_count,
        }
    }

    /// The probability table, one row per state.
    pub fn probs(&self) -> &[Vec<f64>] {
        &self.probs
    }

    /// The registry factory.
    pub fn build(params: &Params<'_>, ctx: &ComponentContext) -> Result<Box<dyn SubPolicy>> {
        let s: Settings = params.parse()?;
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
        check_size(&ctx.place, params.kind(), "states × actions", n, m)?;
        check_pseudo_count(&ctx.place, params.kind(), s.pseudo_count)?;
        let mut p = TabularSubPolicy::uniform(n, m, s.pseudo_count);
        if let Some(table) = s.probs {
            check_table(&ctx.place, params.kind(), &table, n, m)?;
            p.probs = table;
        }
        Ok(Box::new(p))
    }

    fn discrete<'a>(&self, actions: &'a Actions, rows: usize) -> Result<&'a [usize]> {
        let m = self.probs.first().map_or(0, Vec::len);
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
        let s = state_indices(PLACE, &m, self.probs.len())?[0];
        Ok(&self.probs[s])
    }
}

impl Parametric for TabularSubPolicy {
    fn kind(&self) -> &str {
        "tabular"
    }

    fn to_spec(&self) -> Value {
        json!({"pseudo_count": self.pseudo_count, "probs": self.probs})
    }

    fn parameters(&self) -> Vec<f64> {
        self.probs.iter().flatten().copied().collect()
    }

    fn set_parameters(&mut self, parameters: &[f64]) -> Result<()> {
        set_table(PLACE, &mut self.probs, parameters)
    }
}

impl SubPolicy for TabularSubPolicy {
    fn input_dim(&self) -> usize {
        1
    }

    fn log_prob(&self, phi: &DMatrix<f64>, actions: &Actions) -> Result<DVector<f64>> {
        let idx = state_indices(PLACE, phi, self.probs.len())?;
        let a = self.discrete(actions, idx.len())?;
        Ok(DVector::from_iterator(
            idx.len(),
            idx.iter().zip(a).map(|(s, a)| ln(self.probs[*s][*a])),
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
        let idx = state_indices(PLACE, phi, self.probs.len())?;
        let a = self.discrete(actions, idx.len())?;
        weights.check(PLACE, idx.len())?;
        let w = weights.normalized();
        let m = self.probs.first().map_or(0, Vec::len);
        let mut counts = vec![vec![0.0; m]; self.probs.len()];
        for ((s, act), w) in idx.iter().zip(a).zip(&w) {
            counts[*s][*act] += w;
        }
        let c = self.pseudo_count;
        let mut all_kept = true;
        for (row, n) in self.probs.iter_mut().zip(&counts) {
            let total: f64 = n.iter().sum();
            if total <= 0.0 {
                continue;
            }
            all_kept = false;
            for (p, v) in row.iter_mut().zip(n) {
                *p = (v + c) / (total + m as f64 * c);
            }
        }
        Ok(if all_kept {
            FitReport::kept()
        } else {
            FitReport::closed_form()
        })
    }

    /// Multiplies every probability by exp(scale · ε), ε ~ N(0, 1), and renormalises each row.
    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        for row in &mut self.probs {
            for p in row.iter_mut() {
                let e: f64 = StandardNormal.sample(rng);
                *p *= (scale * e).exp();
            }
            let s: f64 = row.iter().sum();
            row.iter_mut().for_each(|p| *p /= s);
        }
        Ok(())
    }
}
