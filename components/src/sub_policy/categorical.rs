//! `categorical` sub-policy: a state-independent distribution over a `Discrete(m)` action space
//! (the paper's discrete sub-policies, Sect. 5.2.1). It reads any feature node and ignores it.
//!
//! Fit (Eq. 16, closed form): with the weights rescaled to their mass, n(a) = Σ_{t: a_t = a} w_t and
//! π(a) = (n(a) + c) / (Σ n + m c), c = `pseudo_count` (default 0.01 samples). Parameters: the m
//! probabilities. Although it ignores the features, it checks the rows it is given (width,
//! finiteness, at least one row) like every other sub-policy.

use nalgebra::{DMatrix, DVector};
use optinf_framework::component::{
    ComponentContext, FitReport, Parametric, SampleWeights, SubPolicy,
};
use optinf_framework::data::{Action, Actions};
use optinf_framework::error::{Error, Result, SpecError};
use optinf_framework::rng::sample_index;
use optinf_framework::space::Space;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use crate::kind_settings::{CheckAs, check_pseudo_count};
use crate::table::default_pseudo_count;
use crate::util::{check_input, check_row, check_table, ln, set_table};

const PLACE: &str = "categorical sub-policy";

/// A state-independent categorical sub-policy.
#[derive(Debug, Clone, PartialEq)]
pub struct CategoricalSubPolicy {
    probs: Vec<Vec<f64>>,
    input_dim: usize,
    pseudo_count: f64,
}

/// The settings of a `categorical` sub-policy over a `Discrete(m)` action space:
/// `{"type": "categorical", "features": node, ...}` (the features are read and ignored).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CategoricalSettings {
    /// The pseudo-count c added to every weighted action count of the closed-form fit, in
    /// samples: a finite number ≥ 0. Default 0.01.
    #[serde(default = "default_pseudo_count")]
    #[schemars(range(min = 0.0))]
    pub pseudo_count: f64,
    /// The saved action probabilities: m numbers ≥ 0 (one per action) summing to 1, as a fitted
    /// model saves them. Optional: unfitted, the distribution is uniform.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub probs: Option<Vec<f64>>,
}

impl Default for CategoricalSettings {
    fn default() -> Self {
        CategoricalSettings {
            pseudo_count: default_pseudo_count(),
            probs: None,
        }
    }
}

impl CheckAs for CategoricalSettings {
    fn check_as(&self, place: &str, kind: &str) -> Result<(), SpecError> {
        check_pseudo_count(place, kind, self.pseudo_count)
    }
}

crate::kind_settings::kind_settings!(CategoricalSettings, SubPolicy, "categorical");

impl CategoricalSubPolicy {
    /// Uniform over `actions`, reading rows of width `input_dim`.
    pub fn uniform(actions: usize, input_dim: usize, pseudo_count: f64) -> Self {
        CategoricalSubPolicy {
            probs: vec![vec![1.0 / actions as f64; actions]],
            input_dim,
            pseudo_count,
        }
    }

    /// The action probabilities.
    pub fn probs(&self) -> &[f64] {
        &self.probs[0]
    }

    fn from_settings_as(
        settings: CategoricalSettings,
        ctx: &ComponentContext,
        kind: &str,
    ) -> Result<Self> {
        settings.check_as(&ctx.place, kind)?;
        let m = match ctx.action_space {
            Space::Discrete { n } => n,
            ref other => {
                return Err(SpecError::SpaceMismatch {
                    place: ctx.place.clone(),
                    message: format!(
                        "a categorical sub-policy needs a Discrete action space, but the actions are {}; use linear_gaussian for continuous actions",
                        other.describe()
                    ),
                }
                .into());
            }
        };
        crate::util::check_size(&ctx.place, kind, "actions", 1, m)?;
        let mut c = CategoricalSubPolicy::uniform(m, ctx.input_space.dim(), settings.pseudo_count);
        if let Some(p) = settings.probs {
            let table = vec![p];
            check_table(&ctx.place, kind, &table, 1, m)?;
            c.probs = table;
        }
        Ok(c)
    }

    fn discrete<'a>(&self, actions: &'a Actions) -> Result<&'a [usize]> {
        match actions {
            Actions::Discrete(v) => {
                let m = self.probs[0].len();
                if let Some(t) = v.iter().position(|a| *a >= m) {
                    return Err(Error::input(
                        PLACE,
                        format!("action {} at row {t} is outside Discrete({m})", v[t]),
                    ));
                }
                Ok(v)
            }
            Actions::Continuous(_) => Err(Error::input(
                PLACE,
                "expects discrete actions, got continuous ones",
            )),
        }
    }
}

crate::kind_settings::factories!(
    CategoricalSubPolicy,
    CategoricalSettings,
    ComponentContext,
    SubPolicy
);

impl Parametric for CategoricalSubPolicy {
    fn kind(&self) -> &str {
        "categorical"
    }

    fn to_spec(&self) -> Value {
        json!({"pseudo_count": self.pseudo_count, "probs": self.probs[0]})
    }

    fn parameters(&self) -> Vec<f64> {
        self.probs[0].clone()
    }

    fn set_parameters(&mut self, parameters: &[f64]) -> Result<()> {
        set_table(PLACE, &mut self.probs, parameters)
    }

    /// m − 1: the probabilities sum to one.
    fn free_parameters(&self) -> usize {
        self.probs[0].len().saturating_sub(1)
    }
}

impl SubPolicy for CategoricalSubPolicy {
    fn input_dim(&self) -> usize {
        self.input_dim
    }

    fn log_prob(&self, phi: &DMatrix<f64>, actions: &Actions) -> Result<DVector<f64>> {
        check_input(PLACE, phi, self.input_dim)?;
        let a = self.discrete(actions)?;
        if phi.nrows() != a.len() {
            return Err(Error::input(
                PLACE,
                format!("{} feature rows for {} actions", phi.nrows(), a.len()),
            ));
        }
        if a.is_empty() {
            return Err(Error::input(PLACE, "empty batch: give at least one row"));
        }
        // m logarithms, looked up per row (the same bits as one logarithm per row).
        let logs: Vec<f64> = self.probs[0].iter().map(|p| ln(*p)).collect();
        Ok(DVector::from_iterator(a.len(), a.iter().map(|a| logs[*a])))
    }

    fn sample(&self, phi_row: &[f64], rng: &mut dyn Rng) -> Result<Action> {
        check_row(PLACE, phi_row, self.input_dim)?;
        Ok(Action::Discrete(sample_index(&self.probs[0], rng)))
    }

    fn mean_action(&self, phi_row: &[f64]) -> Result<Action> {
        check_row(PLACE, phi_row, self.input_dim)?;
        let p = &self.probs[0];
        let best = (0..p.len()).fold(0, |b, i| if p[i] > p[b] { i } else { b });
        Ok(Action::Discrete(best))
    }

    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        actions: &Actions,
        weights: SampleWeights<'_>,
    ) -> Result<FitReport> {
        check_input(PLACE, phi, self.input_dim)?;
        let a = self.discrete(actions)?;
        weights.check(PLACE, a.len())?;
        if phi.nrows() != a.len() {
            return Err(Error::input(
                PLACE,
                format!("{} feature rows for {} actions", phi.nrows(), a.len()),
            ));
        }
        let w = weights.normalized();
        let m = self.probs[0].len();
        let mut n = vec![0.0; m];
        for (t, &act) in a.iter().enumerate() {
            n[act] += w[t];
        }
        let total: f64 = n.iter().sum();
        if total <= 0.0 {
            return Ok(FitReport::kept());
        }
        let c = self.pseudo_count;
        for (p, v) in self.probs[0].iter_mut().zip(&n) {
            *p = (v + c) / (total + m as f64 * c);
        }
        Ok(FitReport::closed_form())
    }

    /// Multiplies every probability by exp(scale · ε), ε ~ N(0, 1), and renormalises.
    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        let p = &mut self.probs[0];
        for v in p.iter_mut() {
            let e: f64 = StandardNormal.sample(rng);
            *v *= (scale * e).exp();
        }
        let s: f64 = p.iter().sum();
        p.iter_mut().for_each(|v| *v /= s);
        Ok(())
    }
}
