//! Writes `examples/tabular-demos.json`: 10 demonstrations of 100 steps sampled from a known
//! two-option tabular model (two discrete states drawn at random each step, three actions). The
//! file is committed; this program shows how it was made.
//!
//! `cargo run --example make_tabular_demos -- [OUT] [--force]`

use optinf_framework::data::{Action, Dataset};
use optinf_framework::env::{Environment, Step};
use optinf_framework::io::Overwrite;
use optinf_framework::policy::ActionMode;
use optinf_framework::rng::{seeded, streams};
use optinf_framework::{Error, OptionModel, Result, Space};
use rand::{Rng, RngExt};
use serde_json::{Value, json};

/// States drawn uniformly at random at every step, whatever the action.
#[derive(Debug)]
struct RandomStates {
    t: usize,
}

impl Environment for RandomStates {
    fn kind(&self) -> &str {
        "random_states"
    }
    fn observation_space(&self) -> Space {
        Space::discrete(2)
    }
    fn action_space(&self) -> Space {
        Space::discrete(3)
    }
    fn max_steps(&self) -> usize {
        100
    }
    fn reset(&mut self, rng: &mut dyn Rng) -> Result<Vec<f64>> {
        self.t = 0;
        Ok(vec![rng.random_range(0..2) as f64])
    }
    fn step(&mut self, _: &Action, rng: &mut dyn Rng) -> Result<Step> {
        self.t += 1;
        Ok(Step {
            observation: vec![rng.random_range(0..2) as f64],
            reward: 0.0,
            terminated: false,
            truncated: self.t >= 100,
        })
    }
    fn to_spec(&self) -> Value {
        json!({})
    }
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let force = args.iter().any(|a| a == "--force");
    let out = args
        .iter()
        .find(|a| !a.starts_with("--"))
        .cloned()
        .unwrap_or_else(|| "examples/tabular-demos.json".into());
    let truth = json!({
        "options": 2,
        "activation": {"type": "tabular", "probs": [[0.7, 0.3], [0.3, 0.7]]},
        "termination": [
            {"type": "tabular", "probs": [0.1, 0.3]},
            {"type": "tabular", "probs": [0.25, 0.05]}
        ],
        "sub_policy": [
            {"type": "categorical", "probs": [0.8, 0.15, 0.05]},
            {"type": "categorical", "probs": [0.05, 0.15, 0.8]}
        ]
    });
    let registry = optinf::registry()?;
    let spec = OptionModel::parse_spec(&truth.to_string(), "true model")?;
    let mut env = RandomStates { t: 0 };
    let model = OptionModel::build(
        &spec,
        &registry,
        Some(&env.observation_space()),
        Some(&env.action_space()),
    )?;
    let mut trajectories = Vec::new();
    for i in 0..10 {
        let mut rng = seeded(2016, streams::ROLLOUT_BASE + i);
        trajectories.push(model.rollout(&mut env, ActionMode::Sample, None, &mut rng)?);
    }
    let data = Dataset::new(env.observation_space(), env.action_space(), trajectories)
        .map_err(Error::from)?;
    data.write(
        &out,
        if force {
            Overwrite::Replace
        } else {
            Overwrite::Never
        },
    )?;
    println!("wrote {out}");
    Ok(())
}
