//! REPS and HiREPS drive a continuous policy in the RL loop: a one-step problem whose best action
//! is known.

#![allow(clippy::unwrap_used)]

use optinf_framework::data::Action;
use optinf_framework::em::initialize;
use optinf_framework::env::{Environment, Step};
use optinf_framework::registry::{Registry, WeighterContext};
use optinf_framework::spec::InitSpec;
use optinf_framework::{Error, OptionModel, Result, Space};
use optinf_rl::rl_loop::{RlSettings, run_rl};
use rand::{Rng, RngExt};
use serde_json::{Value, json};

/// Ten steps; the state is drawn uniformly in [−1, 1]; the reward is −(a − 3 s − 2)²: the best
/// action is linear in the state, 3 s + 2.
#[derive(Debug, Default)]
struct LinearTarget {
    s: f64,
    t: usize,
}

impl Environment for LinearTarget {
    fn kind(&self) -> &str {
        "linear_target"
    }
    fn observation_space(&self) -> Space {
        Space::boxed(vec![-1.0], vec![1.0])
    }
    fn action_space(&self) -> Space {
        Space::unbounded(1)
    }
    fn max_steps(&self) -> usize {
        10
    }
    fn reset(&mut self, rng: &mut dyn Rng) -> Result<Vec<f64>> {
        self.t = 0;
        self.s = rng.random::<f64>() * 2.0 - 1.0;
        Ok(vec![self.s])
    }
    fn step(&mut self, action: &Action, rng: &mut dyn Rng) -> Result<Step> {
        let Action::Continuous(a) = action else {
            return Err(Error::input("linear_target", "continuous actions"));
        };
        let r = -(a[0] - 3.0 * self.s - 2.0).powi(2);
        self.t += 1;
        self.s = rng.random::<f64>() * 2.0 - 1.0;
        Ok(Step {
            observation: vec![self.s],
            reward: r,
            terminated: false,
            truncated: self.t >= 10,
        })
    }
    fn to_spec(&self) -> Value {
        json!({})
    }
}

fn run(weighter: &str, options: usize) -> (f64, f64) {
    let mut reg = Registry::new();
    optinf_components::register(&mut reg).unwrap();
    optinf_rl::register(&mut reg).unwrap();
    let make_env = || -> Result<Box<dyn Environment>> { Ok(Box::new(LinearTarget::default())) };
    let spec = json!({
        "options": options,
        "features": {
            "lin": {"type": "bias", "input": "state"},
            "quad": {"type": "polynomial", "input": "state", "degree": 2},
            "value": {"type": "fourier", "input": "state", "order": 3}
        },
        "activation": {"type": "softmax", "features": "quad"},
        "termination": {"type": "logistic", "features": "quad"},
        "sub_policy": {"type": "linear_gaussian", "features": "lin", "init_std": 3.0}
    });
    let spec = OptionModel::parse_spec(&spec.to_string(), "test").unwrap();
    let env = make_env().unwrap();
    let mut model = OptionModel::build(
        &spec,
        &reg,
        Some(&env.observation_space()),
        Some(&env.action_space()),
    )
    .unwrap();
    initialize(&mut model, None, &InitSpec::Perturb { scale: 0.3 }, 1).unwrap();
    let ctx = WeighterContext {
        place: "weighter".into(),
        options,
        observation_space: env.observation_space(),
        action_space: env.action_space(),
    };
    let mut w = reg
        .build_weighter(
            weighter,
            &json!({"value_features": "value", "epsilon": 0.5}),
            &ctx,
        )
        .unwrap();
    let settings = RlSettings {
        iterations: 30,
        episodes: 20,
        em_iterations: 1,
        damping: 1.0,
        reuse: 1,
        min_option_mass: 1e-3,
        evaluation_every: 0,
        evaluation_episodes: 20,
        skip_unconverged: false,
        restarts: None,
    };
    let reports = run_rl(
        &mut model,
        &make_env,
        w.as_mut(),
        &settings,
        3,
        &mut |_: &_| Ok(()),
    )
    .unwrap();
    (
        reports[0].training.average_reward,
        reports
            .last()
            .unwrap()
            .evaluation
            .as_ref()
            .unwrap()
            .average_reward,
    )
}

#[test]
fn reps_learns_a_linear_policy() {
    let (first, last) = run("reps", 1);
    // The initial policy (W ≈ 0, σ = 3) loses about E[(3s + 2)²] + 9 = 3 + 4 + 9 = 16 per step;
    // the optimum loses 0 in the limit of a vanishing σ.
    assert!(
        first < -8.0 && last > 0.25 * first,
        "reward per step {first} → {last}"
    );
}

#[test]
fn hireps_learns_with_two_options() {
    let (first, last) = run("hireps", 2);
    assert!(
        first < -8.0 && last > 0.25 * first,
        "reward per step {first} → {last}"
    );
}
