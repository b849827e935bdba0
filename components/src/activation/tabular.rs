//! `tabular` activation: a categorical distribution over the K options for each of the n states.
//!
//! Fit (Eq. 15, closed form): with the weights rescaled to their mass (see
//! [`SampleWeights`]), n_s(o) = Σ_{t: s_t = s} w_t target_t(o) and
//! π(o|s) = (n_s(o) + c) / (n_s + K c), c = `pseudo_count` (default 0.01 samples). A state with no
//! weight keeps its row. Parameters (for damping): the n × K probabilities, row by row.

use nalgebra::DMatrix;
use optinf_framework::component::{
    Activation, ComponentContext, FitReport, Parametric, SampleWeights,
};
use optinf_framework::error::{Error, Result};
use optinf_framework::registry::Params;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::Deserialize;
use serde_json::{Value, json};

use crate::util::{
    check_pseudo_count, check_size, check_table, discrete_input, ln, set_table, state_indices,
};

const PLACE: &str = "tabular activation";

/// A per-state categorical activation policy.
#[derive(Debug, Clone, PartialEq)]
pub struct TabularActivation {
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

impl TabularActivation {
    /// Uniform over `options` in each of `states` states.
    pub fn uniform(states: usize, options: usize, pseudo_count: f64) -> Self {
        TabularActivation {
            probs: vec![vec![1.0 / options as f64; options]; states],
            pseudo_count,
        }
    }

    /// The probability table, one row per state.
    pub fn probs(&self) -> &[Vec<f64>] {
        &self.probs
    }

    /// The registry factory.
    pub fn build(params: &Params<'_>, ctx: &ComponentContext) -> Result<Box<dyn Activation>> {
        let s: Settings = params.parse()?;
        let n = discrete_input(ctx, "tabular activation")?;
        check_size(
            &ctx.place,
            params.kind(),
            "states × options",
            n,
            ctx.options,
        )?;
        check_pseudo_count(&ctx.place, params.kind(), s.pseudo_count)?;
        let mut a = TabularActivation::uniform(n, ctx.options, s.pseudo_count);
        if let Some(p) = s.probs {
            check_table(&ctx.place, params.kind(), &p, n, ctx.options)?;
            a.probs = p;
        }
        Ok(Box::new(a))
    }
}

impl Parametric for TabularActivation {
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

impl Activation for TabularActivation {
    fn options(&self) -> usize {
        self.probs.first().map_or(0, Vec::len)
    }

    fn input_dim(&self) -> usize {
        1
    }

    fn log_probs(&self, phi: &DMatrix<f64>) -> Result<DMatrix<f64>> {
        let idx = state_indices(PLACE, phi, self.probs.len())?;
        let k = self.options();
        Ok(DMatrix::from_fn(idx.len(), k, |t, o| {
            ln(self.probs[idx[t]][o])
        }))
    }

    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        targets: &DMatrix<f64>,
        weights: SampleWeights<'_>,
    ) -> Result<FitReport> {
        let idx = state_indices(PLACE, phi, self.probs.len())?;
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
        let mut counts = vec![vec![0.0; k]; self.probs.len()];
        for (t, &s) in idx.iter().enumerate() {
            for o in 0..k {
                counts[s][o] += w[t] * targets[(t, o)];
            }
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
                *p = (v + c) / (total + k as f64 * c);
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
