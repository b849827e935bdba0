//! RL weighters (Sect. 3.1–3.2, Table 1): a reinforcement learner turns a batch of rollouts into
//! one weight w_t per step, and the M-step multiplies every weight by it.

use std::collections::BTreeMap;
use std::fmt::Debug;

use nalgebra::DVector;
use rand::Rng;
use serde_json::Value;

use nalgebra::DMatrix;

use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::space::Space;

/// The RL weights of a batch, as log-weights: advantages of ±70 give weights spanning 60 orders of
/// magnitude, so they are carried in log space and shifted before exponentiating.
#[derive(Debug, Clone, PartialEq)]
pub struct RlWeights {
    /// log w_t for every step of every trajectory of the batch.
    pub log_weights: Vec<DVector<f64>>,
    /// Exponent applied to the E-step's option posteriors before the M-step (HiREPS' sharpened
    /// responsibilities, 1 + ξ/η; 1 leaves them alone).
    pub posterior_power: f64,
    /// What the learner reports (achieved KL, entropy, temperature, ...), by name.
    pub diagnostics: BTreeMap<String, f64>,
}

impl RlWeights {
    /// Log-weights with no posterior sharpening and no diagnostics.
    pub fn new(log_weights: Vec<DVector<f64>>) -> Self {
        RlWeights {
            log_weights,
            posterior_power: 1.0,
            diagnostics: BTreeMap::new(),
        }
    }

    /// Unit weights (imitation learning) for a data set.
    pub fn uniform(data: &Dataset) -> Self {
        RlWeights::new(
            data.trajectories()
                .iter()
                .map(|t| DVector::zeros(t.len()))
                .collect(),
        )
    }

    /// Checks the weights against a data set: one per step, no NaN, no +inf (−inf is a weight of 0).
    pub fn check(&self, data: &Dataset, place: &str) -> Result<()> {
        if self.log_weights.len() != data.len() {
            return Err(Error::input(
                place,
                format!(
                    "{} weight vectors for {} trajectories; give one per trajectory",
                    self.log_weights.len(),
                    data.len()
                ),
            ));
        }
        for (i, (w, t)) in self.log_weights.iter().zip(data.trajectories()).enumerate() {
            if w.len() != t.len() {
                return Err(Error::input(
                    place,
                    format!("trajectory {i}: {} weights for {} steps", w.len(), t.len()),
                ));
            }
            if let Some(s) = w.iter().position(|v| v.is_nan() || *v == f64::INFINITY) {
                return Err(Error::input(
                    place,
                    format!(
                        "trajectory {i}, step {s}: log-weight is {}; RL weights must be finite and non-negative",
                        w[s]
                    ),
                ));
            }
        }
        if !self.posterior_power.is_finite() || self.posterior_power <= 0.0 {
            return Err(Error::input(
                place,
                format!("posterior power {} must be positive", self.posterior_power),
            ));
        }
        Ok(())
    }
}

/// What a weighter may ask of the current option model: its spaces, the features of a named
/// node, and the E-step's option posteriors. A narrow, object-safe view, so that a weighter
/// compiled into a plugin sees the host's model through the plugin boundary exactly as a
/// built-in one does.
pub trait ModelView {
    /// Number of options K.
    fn options(&self) -> usize;

    /// The observation space.
    fn observation_space(&self) -> &Space;

    /// The action space.
    fn action_space(&self) -> &Space;

    /// φ of the feature node `node` (or `state`) for a `T × d` batch of states; an unknown node is
    /// a spec error naming `place` and the known nodes.
    fn node_features(&self, node: &str, states: &DMatrix<f64>, place: &str)
    -> Result<DMatrix<f64>>;

    /// p(o_t = o | τ) for every step of every trajectory of `batch` (one `T_i × K` matrix each),
    /// from the structured forward–backward recursion.
    fn option_posteriors(&self, batch: &Dataset) -> Result<Vec<DMatrix<f64>>>;
}

/// A reinforcement learner that proposes RL weights for a batch of rollouts.
pub trait Weighter: Send + Debug {
    /// The registered kind, e.g. `lspi` (a plugin's: its namespaced name, `plugin/kind`).
    fn kind(&self) -> &str;

    /// RL weights for every step of `batch` (which carries rewards), given a view of the current
    /// model.
    fn weights(
        &mut self,
        batch: &Dataset,
        model: &dyn ModelView,
        rng: &mut dyn Rng,
    ) -> Result<RlWeights>;

    /// The weighter's settings as a JSON object (without `"type"`).
    fn to_spec(&self) -> Value;

    /// The state the weighter carries from one batch to the next (a Q-table, say), for
    /// checkpoints; `null` for a stateless weighter (the default).
    fn state(&self) -> Value {
        Value::Null
    }

    /// Restores a [`Weighter::state`] (resuming a checkpointed run). The default accepts `null`.
    fn restore_state(&mut self, state: &Value) -> Result<()> {
        if state.is_null() {
            Ok(())
        } else {
            Err(Error::input(
                self.kind().to_string(),
                "this weighter keeps no state, but the checkpoint holds some",
            ))
        }
    }
}
