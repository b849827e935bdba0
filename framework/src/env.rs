//! The environment interface, in Gymnasium's vocabulary: `reset` gives the first observation,
//! `step` the next observation, the reward and whether the episode `terminated` (a terminal
//! state) or was `truncated` (a time limit).

use std::fmt::Debug;

use rand::Rng;
use serde_json::Value;

use crate::data::Action;
use crate::error::Result;
use crate::space::Space;

/// The outcome of one step.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// The observation after the action.
    pub observation: Vec<f64>,
    /// The reward of the transition.
    pub reward: f64,
    /// The episode reached a terminal state.
    pub terminated: bool,
    /// The episode hit its time limit.
    pub truncated: bool,
}

/// An episodic environment. All randomness comes from the `rng` passed in, so an episode is a
/// function of the seed.
pub trait Environment: Send + Debug {
    /// The registered kind, e.g. `pendulum` (a plugin's: its namespaced name, `plugin/kind`).
    fn kind(&self) -> &str;

    /// The space of observations.
    fn observation_space(&self) -> Space;

    /// The space of actions.
    fn action_space(&self) -> Space;

    /// The number of steps after which an episode is truncated.
    fn max_steps(&self) -> usize;

    /// Starts an episode and gives the first observation.
    fn reset(&mut self, rng: &mut dyn Rng) -> Result<Vec<f64>>;

    /// Applies an action.
    fn step(&mut self, action: &Action, rng: &mut dyn Rng) -> Result<Step>;

    /// The environment's settings as a JSON object (without `"type"`).
    fn to_spec(&self) -> Value;
}
