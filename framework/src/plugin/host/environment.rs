//! The host-side wrapper of a plugin's environment: [`Environment`] over the foreign object,
//! refusing a non-finite observation or reward.

use rand::{Rng, RngExt};
use serde_json::Value;

use crate::data::Action;
use crate::env::{Environment, Step};
use crate::error::Result;
use crate::plugin::abi::{Args, Floats, method};
use crate::plugin::wire::action_to_wire;
use crate::space::Space;

use super::foreign::Foreign;

/// A plugin's environment.
#[derive(Debug)]
pub struct ForeignEnvironment(pub(super) Foreign);

impl Environment for ForeignEnvironment {
    fn kind(&self) -> &str {
        &self.0.kind
    }
    fn observation_space(&self) -> Space {
        self.0.space(method::OBSERVATION_SPACE, "observation_space")
    }
    fn action_space(&self) -> Space {
        self.0.space(method::ACTION_SPACE, "action_space")
    }
    fn max_steps(&self) -> usize {
        self.0.scalar(method::MAX_STEPS, "max_steps")
    }
    fn reset(&mut self, rng: &mut dyn Rng) -> Result<Vec<f64>> {
        let args = Args {
            seed: rng.random(),
            ..Args::empty()
        };
        let r = self.0.call_mut(method::RESET, &args, "reset")?;
        if r.floats.iter().any(|v| !v.is_finite()) {
            return Err(self
                .0
                .bad("reset", format!("a non-finite observation {:?}", r.floats)));
        }
        Ok(r.floats)
    }
    fn step(&mut self, action: &Action, rng: &mut dyn Rng) -> Result<Step> {
        let (values, flag) = action_to_wire(action);
        let args = Args {
            floats: Floats::of(&values),
            flag,
            seed: rng.random(),
            ..Args::empty()
        };
        let r = self.0.call_mut(method::STEP, &args, "step")?;
        if r.floats.iter().any(|v| !v.is_finite()) || !r.scalar.is_finite() {
            return Err(self.0.bad(
                "step",
                format!(
                    "a non-finite observation or reward ({:?}, {})",
                    r.floats, r.scalar
                ),
            ));
        }
        Ok(Step {
            observation: r.floats,
            reward: r.scalar,
            terminated: r.flag & 1 == 1,
            truncated: r.flag & 2 == 2,
        })
    }
    fn to_spec(&self) -> Value {
        self.0.to_spec()
    }
}
