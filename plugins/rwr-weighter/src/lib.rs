//! # optinf example plugin: `rwr/reward_weighted`
//!
//! Reward-weighted regression (Peters & Schaal 2007; Dayan & Hinton 1997) as an RL weighter:
//! w_t = exp(β · G_t / s), G_t = Σ_{k ≥ t} γ^{k−t} r_k the discounted return-to-go and s its
//! standard deviation over the batch (so β is dimensionless; s = 1 when `normalize` is false).
//! The weights multiply every M-step weight (Sect. 3.2). It reads only the batch's rewards, and
//! reports `beta` and the effective sample size fraction `ess` in its diagnostics.
//!
//! Spec: `{"type": "rwr/reward_weighted", "beta": 1.0, "gamma": 1.0, "normalize": true}`.

use std::collections::BTreeMap;

use optinf_framework::data::Dataset;
use optinf_framework::error::{Error, Result, SpecError};
use optinf_framework::nalgebra::DVector;
use optinf_framework::plugin::PluginDeclaration;
use optinf_framework::rand::Rng;
use optinf_framework::registry::{Params, WeighterContext};
use optinf_framework::serde::Deserialize;
use optinf_framework::serde_json::{Value, json};
use optinf_framework::space::Space;
use optinf_framework::weighter::{ModelView, RlWeights, Weighter};

/// The reward-weighted-regression weighter.
#[derive(Debug, Clone)]
pub struct RewardWeighted {
    beta: f64,
    gamma: f64,
    normalize: bool,
}

#[derive(Deserialize)]
#[serde(crate = "optinf_framework::serde", deny_unknown_fields)]
struct Settings {
    #[serde(default = "one")]
    beta: f64,
    #[serde(default = "one")]
    gamma: f64,
    #[serde(default = "yes")]
    normalize: bool,
}

fn one() -> f64 {
    1.0
}
fn yes() -> bool {
    true
}

impl RewardWeighted {
    /// The registry factory.
    pub fn build(params: &Params<'_>, ctx: &WeighterContext) -> Result<Box<dyn Weighter>> {
        let s: Settings = params.parse()?;
        if !(s.beta >= 0.0 && s.beta.is_finite()) {
            return Err(SpecError::invalid(
                &ctx.place,
                format!("beta = {} must be a finite number ≥ 0", s.beta),
            )
            .into());
        }
        if !(s.gamma > 0.0 && s.gamma <= 1.0) {
            return Err(SpecError::invalid(
                &ctx.place,
                format!("gamma = {} must be in (0, 1]", s.gamma),
            )
            .into());
        }
        Ok(Box::new(RewardWeighted {
            beta: s.beta,
            gamma: s.gamma,
            normalize: s.normalize,
        }))
    }
}

impl Weighter for RewardWeighted {
    fn kind(&self) -> &str {
        "rwr/reward_weighted"
    }

    fn weights(
        &mut self,
        batch: &Dataset,
        _model: &dyn ModelView,
        _rng: &mut dyn Rng,
    ) -> Result<RlWeights> {
        let mut togo = Vec::with_capacity(batch.len());
        for (i, t) in batch.trajectories().iter().enumerate() {
            let r = t.rewards().ok_or_else(|| {
                Error::input(
                    "rwr/reward_weighted",
                    format!("trajectory {i} has no rewards; RL weights need rewards"),
                )
            })?;
            let mut g = vec![0.0; r.len()];
            let mut acc = 0.0;
            for k in (0..r.len()).rev() {
                acc = r[k] + self.gamma * acc;
                g[k] = acc;
            }
            togo.push(g);
        }
        let all: Vec<f64> = togo.iter().flatten().copied().collect();
        let n = all.len().max(1) as f64;
        let mean = all.iter().sum::<f64>() / n;
        let sd = (all.iter().map(|g| (g - mean).powi(2)).sum::<f64>() / n).sqrt();
        let scale = if self.normalize && sd > 0.0 { sd } else { 1.0 };
        let log_weights: Vec<DVector<f64>> = togo
            .iter()
            .map(|g| {
                DVector::from_iterator(g.len(), g.iter().map(|v| self.beta * (v - mean) / scale))
            })
            .collect();
        // Effective sample size of the normalised weights, as a fraction of the batch.
        let max = log_weights
            .iter()
            .flat_map(|v| v.iter().copied())
            .fold(f64::NEG_INFINITY, f64::max);
        let w: Vec<f64> = log_weights
            .iter()
            .flat_map(|v| v.iter().map(|l| (l - max).exp()))
            .collect();
        let (s1, s2) = (w.iter().sum::<f64>(), w.iter().map(|x| x * x).sum::<f64>());
        let mut diagnostics = BTreeMap::new();
        diagnostics.insert("beta".into(), self.beta);
        diagnostics.insert("ess".into(), if s2 > 0.0 { s1 * s1 / s2 / n } else { 0.0 });
        Ok(RlWeights {
            log_weights,
            posterior_power: 1.0,
            diagnostics,
        })
    }

    fn to_spec(&self) -> Value {
        json!({"beta": self.beta, "gamma": self.gamma, "normalize": self.normalize})
    }
}

/// The plugin's kinds.
pub fn declare() -> PluginDeclaration {
    PluginDeclaration::new("rwr").weighter(
        "reward_weighted",
        "reward-weighted regression: w = exp(beta · return-to-go / its std)",
        RewardWeighted::build,
        json!({"beta": 2.0}),
        2,
        Space::discrete(4),
        Space::discrete(3),
    )
}

optinf_framework::export_plugin!(declare);
