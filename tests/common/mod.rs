//! Helpers shared by the workspace integration tests. A test file includes them with
//! `mod common;`, a test directory's `main.rs` with `#[path = "../common/mod.rs"] mod common;`.
//! The plugin builder beside this file, `plugin_libs.rs`, is included on its own by the tests that
//! load plugin libraries.
#![allow(dead_code, clippy::unwrap_used)]

use optinf_framework::data::{Action, Dataset};
use optinf_framework::env::{Environment, Step};
use optinf_framework::error::{Error, Result};
use optinf_framework::model::OptionModel;
use optinf_framework::policy::ActionMode;
use optinf_framework::rng::{seeded, streams};
use optinf_framework::space::Space;
use rand::{Rng, RngExt};
use serde_json::{Value, json};

/// An environment whose discrete states are drawn i.i.d. uniformly at every step, whatever the
/// action: the option model does not model transitions, so any state sequence is valid data.
#[derive(Debug, Clone)]
pub struct IidStates {
    pub states: usize,
    pub actions: usize,
    pub horizon: usize,
    pub t: usize,
}

impl IidStates {
    /// `states` states and `actions` actions, episodes of `horizon` steps.
    pub fn new(states: usize, actions: usize, horizon: usize) -> Self {
        Self {
            states,
            actions,
            horizon,
            t: 0,
        }
    }
}

impl Environment for IidStates {
    fn kind(&self) -> &str {
        "iid_states"
    }
    fn observation_space(&self) -> Space {
        Space::discrete(self.states)
    }
    fn action_space(&self) -> Space {
        Space::discrete(self.actions)
    }
    fn max_steps(&self) -> usize {
        self.horizon
    }
    fn reset(&mut self, rng: &mut dyn Rng) -> Result<Vec<f64>> {
        self.t = 0;
        Ok(vec![rng.random_range(0..self.states) as f64])
    }
    fn step(&mut self, action: &Action, rng: &mut dyn Rng) -> Result<Step> {
        match action {
            Action::Discrete(a) if *a < self.actions => {}
            _ => return Err(Error::input("iid_states", "bad action")),
        }
        self.t += 1;
        Ok(Step {
            observation: vec![rng.random_range(0..self.states) as f64],
            reward: 0.0,
            terminated: false,
            truncated: self.t >= self.horizon,
        })
    }
    fn to_spec(&self) -> Value {
        json!({})
    }
}

/// A tabular option model spec with the given tables (rows: states).
pub fn tabular_spec(
    activation: &[Vec<f64>],
    termination: &[Vec<f64>],
    sub_policy: &[Vec<f64>],
    pseudo_count: f64,
) -> Value {
    let k = sub_policy.len();
    json!({
        "options": k,
        "activation": {"type": "tabular", "pseudo_count": pseudo_count, "probs": activation},
        "termination": termination.iter().map(|p| json!({"type": "tabular", "pseudo_count": pseudo_count, "probs": p})).collect::<Vec<_>>(),
        "sub_policy": sub_policy.iter().map(|p| json!({"type": "categorical", "pseudo_count": pseudo_count, "probs": p})).collect::<Vec<_>>(),
        "init": {"type": "none"}
    })
}

/// A tabular model with the given tables, on the spaces they imply: Discrete(rows of
/// `activation`) states and Discrete(length of a `sub_policy` row) actions.
pub fn tabular_model(
    activation: &[Vec<f64>],
    termination: &[Vec<f64>],
    sub_policy: &[Vec<f64>],
    pseudo_count: f64,
) -> OptionModel {
    build(
        &tabular_spec(activation, termination, sub_policy, pseudo_count),
        &Space::discrete(activation.len()),
        &Space::discrete(sub_policy[0].len()),
    )
}

/// The two-option tabular model on Discrete(2) states and Discrete(3) actions that the EM tests
/// sample their data from: option 0 prefers action 0, option 1 action 2.
pub fn two_option_truth(pseudo_count: f64) -> OptionModel {
    tabular_model(
        &[vec![0.6, 0.4], vec![0.3, 0.7]],
        &[vec![0.2, 0.3], vec![0.25, 0.1]],
        &[vec![0.7, 0.2, 0.1], vec![0.1, 0.2, 0.7]],
        pseudo_count,
    )
}

/// Every parameter of `m`: the activation's, then each option's termination and sub-policy.
pub fn all_parameters(m: &OptionModel) -> Vec<f64> {
    let mut v = m.activation().component.parameters();
    for o in 0..m.options() {
        v.extend(m.terminations()[o].component.parameters());
        v.extend(m.sub_policies()[o].component.parameters());
    }
    v
}

/// Builds a model from a JSON spec against the given spaces.
pub fn build(spec: &Value, obs: &Space, act: &Space) -> OptionModel {
    let registry = optinf::registry().unwrap();
    let spec = OptionModel::parse_spec(&spec.to_string(), "test spec").unwrap();
    OptionModel::build(&spec, &registry, Some(obs), Some(act)).unwrap()
}

/// `episodes` rollouts of `model` in `env`, episode i on its own seeded stream.
pub fn sample(
    model: &OptionModel,
    env: &mut dyn Environment,
    episodes: usize,
    seed: u64,
) -> Dataset {
    let trajectories = (0..episodes)
        .map(|i| {
            let mut rng = seeded(seed, streams::ROLLOUT_BASE + i as u64);
            model
                .rollout(env, ActionMode::Sample, None, &mut rng)
                .unwrap()
        })
        .collect();
    Dataset::new(env.observation_space(), env.action_space(), trajectories).unwrap()
}
