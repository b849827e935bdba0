//! `tabular` activation: a categorical distribution over the K options for each of the n states.
//!
//! Fit (Eq. 15, closed form): with the weights rescaled to their mass (see
//! [`SampleWeights`]), n_s(o) = Σ_{t: s_t = s} w_t target_t(o) and
//! π(o|s) = (n_s(o) + c) / (n_s + K c), c = `pseudo_count` (default 0.01 samples). A state with no
//! weight keeps its row. Parameters (for damping): the n × K probabilities, row by row.

use nalgebra::DMatrix;
use optinf_framework::component::{Activation, ComponentContext, FitReport, SampleWeights};
use optinf_framework::error::{Error, Result};
use rand::Rng;

use crate::kind_settings::CheckAs;
use crate::table::StateTable;
use crate::util::{discrete_input, ln};

const PLACE: &str = "tabular activation";

crate::table::table_settings!(
    /// The settings of a `tabular` activation on a `Discrete(n)` state:
    /// `{"type": "tabular", "features": node, ...}`.
    TabularActivationSettings,
    Activation,
    "tabular",
    "n rows (one per state) of K probabilities (one per option) summing to 1, as a fitted model saves them."
);

/// A per-state categorical activation policy.
#[derive(Debug, Clone, PartialEq)]
pub struct TabularActivation {
    table: StateTable,
}

impl TabularActivation {
    /// Uniform over `options` in each of `states` states.
    pub fn uniform(states: usize, options: usize, pseudo_count: f64) -> Self {
        TabularActivation {
            table: StateTable::uniform(states, options, pseudo_count),
        }
    }

    /// The probability table, one row per state.
    pub fn probs(&self) -> &[Vec<f64>] {
        self.table.probs()
    }

    fn from_settings_as(
        settings: TabularActivationSettings,
        ctx: &ComponentContext,
        kind: &str,
    ) -> Result<Self> {
        settings.check_as(&ctx.place, kind)?;
        let n = discrete_input(ctx, "tabular activation")?;
        let table = StateTable::from_settings(
            settings.pseudo_count,
            settings.probs,
            ctx,
            kind,
            "states × options",
            n,
            ctx.options,
        )?;
        Ok(TabularActivation { table })
    }
}

crate::kind_settings::factories!(
    TabularActivation,
    TabularActivationSettings,
    ComponentContext,
    Activation
);

parametric_from_field!(TabularActivation, "tabular", table, PLACE);

impl Activation for TabularActivation {
    fn options(&self) -> usize {
        self.table.outcomes()
    }

    fn input_dim(&self) -> usize {
        1
    }

    fn log_probs(&self, phi: &DMatrix<f64>) -> Result<DMatrix<f64>> {
        self.table.check_states(PLACE, phi)?;
        let k = self.options();
        let rows = phi.nrows();
        let ln = self.table.ln_lookup(rows);
        let states = phi.as_slice();
        Ok(DMatrix::from_fn(rows, k, |t, o| {
            ln.get(states[t] as usize, o)
        }))
    }

    /// One exponential per state and option of the logarithms [`Activation::log_probs`] looks
    /// up (the same bits), gathered per row; for a batch of fewer rows than states, `None`.
    fn exp_log_probs(&self, phi: &DMatrix<f64>) -> Result<Option<Vec<f64>>> {
        self.table.check_states(PLACE, phi)?;
        let k = self.options();
        let rows = phi.nrows();
        if rows < self.table.probs().len() {
            return Ok(None);
        }
        let table: Vec<f64> = self
            .table
            .probs()
            .iter()
            .flatten()
            .map(|p| ln(*p).exp())
            .collect();
        let mut out = Vec::with_capacity(rows * k);
        for &s in phi.as_slice() {
            let s = s as usize;
            out.extend_from_slice(&table[s * k..(s + 1) * k]);
        }
        Ok(Some(out))
    }

    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        targets: &DMatrix<f64>,
        weights: SampleWeights<'_>,
    ) -> Result<FitReport> {
        let idx = self.table.states_of(PLACE, phi)?;
        weights.check(PLACE, idx.len())?;
        let k = self.options();
        if targets.nrows() != idx.len() || targets.ncols() != k {
            return Err(Error::input(
                PLACE,
                format!(
                    "targets are {}×{}, expected {}×{k}",
                    targets.nrows(),
                    targets.ncols(),
                    idx.len()
                ),
            ));
        }
        if targets.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(Error::input(PLACE, "targets must be finite probabilities"));
        }
        let w = weights.normalized();
        let w = w.as_slice();
        let counts = idx
            .iter()
            .enumerate()
            .flat_map(|(t, &s)| (0..k).map(move |o| (s, o, w[t] * targets[(t, o)])));
        Ok(self.table.fit_counts(counts))
    }

    /// Multiplies every probability by exp(scale · ε), ε ~ N(0, 1), and renormalises each row.
    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        self.table.perturb(rng, scale);
        Ok(())
    }
}
