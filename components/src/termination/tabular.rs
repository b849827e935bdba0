//! `tabular` termination: a Bernoulli termination probability for each of the n states.
//!
//! Fit (Eq. 14, closed form): with the weights rescaled to their mass, n1_s = Σ_{t: s_t = s} w_t y_t,
//! n0_s = Σ w_t (1 − y_t) and β_s = (n1_s + c) / (n1_s + n0_s + 2c), c = `pseudo_count` (default
//! 0.01 samples). A state with no weight keeps its probability. `init_prob` (default 0.5) is the
//! initial value of every state (the termination prior of Fig. 7a). Parameters: the n
//! probabilities. `perturb(scale)` adds scale · N(0, 1) to the log-odds of every state (a state
//! at exactly 0 or 1 stays there).

use nalgebra::{DMatrix, DVector};
use optinf_framework::component::{
    ComponentContext, FitReport, Parametric, SampleWeights, Termination,
};
use optinf_framework::error::{Error, Result, SpecError};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use crate::kind_settings::{CheckAs, check_probability, check_pseudo_count, invalid};
use crate::table::default_pseudo_count;
use crate::util::{check_size, check_state_indices, discrete_input, state_indices};

const PLACE: &str = "tabular termination";

/// A per-state Bernoulli termination policy.
#[derive(Debug, Clone, PartialEq)]
pub struct TabularTermination {
    probs: Vec<f64>,
    pseudo_count: f64,
}

/// The settings of a `tabular` termination on a `Discrete(n)` state:
/// `{"type": "tabular", "features": node, ...}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TabularTerminationSettings {
    /// The termination probability of every state before the first fit: a probability in
    /// [0, 1]. Default 0.5.
    #[serde(default = "default_init_prob")]
    #[schemars(range(min = 0.0, max = 1.0))]
    pub init_prob: f64,
    /// The pseudo-count c added to the weighted counts of terminating and of continuing in the
    /// closed-form fit, in samples: a finite number ≥ 0. Default 0.01.
    #[serde(default = "default_pseudo_count")]
    #[schemars(range(min = 0.0))]
    pub pseudo_count: f64,
    /// The saved termination probabilities: n probabilities in [0, 1], one per state, as a
    /// fitted model saves them (they override `init_prob`). Optional.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub probs: Option<Vec<f64>>,
}

fn default_init_prob() -> f64 {
    0.5
}

impl Default for TabularTerminationSettings {
    fn default() -> Self {
        TabularTerminationSettings::init_prob(default_init_prob())
    }
}

impl TabularTerminationSettings {
    /// The default settings with the initial termination probability `init_prob`.
    pub fn init_prob(init_prob: f64) -> Self {
        TabularTerminationSettings {
            init_prob,
            pseudo_count: default_pseudo_count(),
            probs: None,
        }
    }
}

impl CheckAs for TabularTerminationSettings {
    fn check_as(&self, place: &str, kind: &str) -> Result<(), SpecError> {
        check_pseudo_count(place, kind, self.pseudo_count)?;
        check_probability(place, kind, "init_prob", self.init_prob)
    }
}

crate::kind_settings::kind_settings!(TabularTerminationSettings, Termination, "tabular");

impl TabularTermination {
    /// Probability `p` in each of `states` states.
    pub fn constant(states: usize, p: f64, pseudo_count: f64) -> Self {
        TabularTermination {
            probs: vec![p; states],
            pseudo_count,
        }
    }

    /// The termination probability of each state.
    pub fn probs(&self) -> &[f64] {
        &self.probs
    }

    fn from_settings_as(
        s: TabularTerminationSettings,
        ctx: &ComponentContext,
        kind: &str,
    ) -> Result<Self> {
        s.check_as(&ctx.place, kind)?;
        let n = discrete_input(ctx, "tabular termination")?;
        check_size(&ctx.place, kind, "states", n, 1)?;
        let bad = |message: String| -> Error { invalid(&ctx.place, kind, message).into() };
        let mut t = TabularTermination::constant(n, s.init_prob, s.pseudo_count);
        if let Some(p) = s.probs {
            if p.len() != n {
                return Err(bad(format!(
                    "`probs` has {} entries, expected {n}",
                    p.len()
                )));
            }
            if p.iter().any(|v| !(0.0..=1.0).contains(v)) {
                return Err(bad("`probs` entries must be probabilities in [0, 1]".into()));
            }
            t.probs = p;
        }
        Ok(t)
    }
}

crate::kind_settings::factories!(
    TabularTermination,
    TabularTerminationSettings,
    ComponentContext,
    Termination
);

impl Parametric for TabularTermination {
    fn kind(&self) -> &str {
        "tabular"
    }

    fn to_spec(&self) -> Value {
        json!({"pseudo_count": self.pseudo_count, "probs": self.probs})
    }

    fn parameters(&self) -> Vec<f64> {
        self.probs.clone()
    }

    fn set_parameters(&mut self, parameters: &[f64]) -> Result<()> {
        if parameters.len() != self.probs.len()
            || parameters.iter().any(|p| !(0.0..=1.0).contains(p))
        {
            return Err(Error::input(
                PLACE,
                format!("expected {} probabilities in [0, 1]", self.probs.len()),
            ));
        }
        self.probs.copy_from_slice(parameters);
        Ok(())
    }
}

impl Termination for TabularTermination {
    fn input_dim(&self) -> usize {
        1
    }

    fn prob_terminate(&self, phi: &DMatrix<f64>) -> Result<DVector<f64>> {
        check_state_indices(PLACE, phi, self.probs.len())?;
        let probs: Vec<f64> = phi
            .as_slice()
            .iter()
            .map(|s| self.probs[*s as usize])
            .collect();
        Ok(DVector::from_vec(probs))
    }

    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        targets: &[f64],
        weights: SampleWeights<'_>,
    ) -> Result<FitReport> {
        let idx = state_indices(PLACE, phi, self.probs.len())?;
        weights.check(PLACE, idx.len())?;
        if targets.len() != idx.len() {
            return Err(Error::input(
                PLACE,
                format!("{} targets for {} rows", targets.len(), idx.len()),
            ));
        }
        if let Some(t) = targets.iter().position(|y| !(0.0..=1.0).contains(y)) {
            return Err(Error::input(
                PLACE,
                format!("target {t} is {}, expected a probability", targets[t]),
            ));
        }
        let w = weights.normalized();
        let n = self.probs.len();
        let (mut n1, mut n0) = (vec![0.0; n], vec![0.0; n]);
        for (t, &s) in idx.iter().enumerate() {
            n1[s] += w[t] * targets[t];
            n0[s] += w[t] * (1.0 - targets[t]);
        }
        let c = self.pseudo_count;
        let mut all_kept = true;
        for s in 0..n {
            let total = n1[s] + n0[s];
            if total > 0.0 {
                all_kept = false;
                self.probs[s] = (n1[s] + c) / (total + 2.0 * c);
            }
        }
        Ok(if all_kept {
            FitReport::kept()
        } else {
            FitReport::closed_form()
        })
    }

    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        for p in &mut self.probs {
            let e: f64 = StandardNormal.sample(rng);
            if *p > 0.0 && *p < 1.0 {
                let z = (*p / (1.0 - *p)).ln() + scale * e;
                *p = 1.0 / (1.0 + (-z).exp());
            }
        }
        Ok(())
    }
}
