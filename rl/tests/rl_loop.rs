//! The RL loop of Table 1 on a small grid world with a reward-to-go weighter: the policy improves,
//! and a run is a function of its seed.

#![allow(clippy::unwrap_used)]

use nalgebra::DVector;
use optinf_framework::em::initialize;
use optinf_framework::registry::{EnvironmentContext, Registry};
use optinf_framework::spec::InitSpec;
use optinf_framework::weighter::ModelView;
use optinf_framework::{Dataset, OptionModel, Result, RlWeights, Weighter};
use optinf_rl::rl_loop::{RlSettings, run_rl};
use rand::Rng;
use serde_json::{Value, json};

/// w_t = exp(β · return-to-go / T): reward-weighted regression on the return still to come.
#[derive(Debug)]
struct RewardToGo {
    beta: f64,
}

impl Weighter for RewardToGo {
    fn kind(&self) -> &str {
        "reward_to_go"
    }
    fn weights(
        &mut self,
        batch: &Dataset,
        _: &dyn ModelView,
        _: &mut dyn Rng,
    ) -> Result<RlWeights> {
        let w = batch
            .trajectories()
            .iter()
            .map(|t| {
                let r = t.rewards().unwrap();
                let mut togo = vec![0.0; r.len()];
                let mut acc = 0.0;
                for i in (0..r.len()).rev() {
                    acc += r[i];
                    togo[i] = acc;
                }
                DVector::from_iterator(r.len(), togo.into_iter().map(|g| self.beta * g / 100.0))
            })
            .collect();
        Ok(RlWeights::new(w))
    }
    fn to_spec(&self) -> Value {
        json!({"beta": self.beta})
    }
}

const MAP: &str = ".....G\n......\n......\n......\n......\nS.....\n";

fn registry() -> Registry {
    let mut r = Registry::new();
    optinf_components::register(&mut r).unwrap();
    optinf_envs::register(&mut r).unwrap();
    r
}

fn run(seed: u64, iterations: usize) -> Vec<optinf_rl::rl_loop::RlIteration> {
    let reg = registry();
    let env_spec = json!({"map_text": MAP, "steps": 100});
    let make_env = || {
        reg.build_environment(
            "grid",
            &env_spec,
            &EnvironmentContext {
                place: "env".into(),
            },
        )
    };
    let env = make_env().unwrap();
    let spec = json!({
        "options": 2,
        "activation": {"type": "tabular"},
        "termination": {"type": "tabular", "init_prob": 0.5},
        "sub_policy": {"type": "categorical"}
    });
    let spec = OptionModel::parse_spec(&spec.to_string(), "test").unwrap();
    let mut model = OptionModel::build(
        &spec,
        &reg,
        Some(&env.observation_space()),
        Some(&env.action_space()),
    )
    .unwrap();
    initialize(&mut model, None, &InitSpec::Perturb { scale: 0.5 }, seed).unwrap();
    let settings = RlSettings {
        iterations,
        episodes: 10,
        em_iterations: 1,
        damping: 0.5,
        reuse: 1,
        min_option_mass: 1e-3,
        evaluation_every: 0,
        evaluation_episodes: 20,
    };
    let mut w = RewardToGo { beta: 5.0 };
    run_rl(
        &mut model,
        &make_env,
        &mut w,
        &settings,
        seed,
        &mut |_: &_| Ok(()),
    )
    .unwrap()
}

#[test]
fn the_policy_improves_on_a_small_grid() {
    let reports = run(3, 25);
    let first = reports[0].training.steps_to_goal;
    let last = reports.last().unwrap().evaluation.as_ref().unwrap();
    // A uniformly random policy needs far more than the 10 steps of the shortest path (the
    // 6×6 open grid, 0.8 success); the learned one must at least halve the first iteration's.
    assert!(
        last.steps_to_goal < 0.5 * first,
        "steps to goal {first} → {}",
        last.steps_to_goal
    );
    assert!(
        last.terminated > 0.9,
        "goal reached in {} of evaluation episodes",
        last.terminated
    );
}

#[test]
fn a_run_is_a_function_of_its_seed() {
    let a = run(5, 3);
    let b = run(5, 3);
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.training, y.training);
        assert_eq!(x.log_likelihood.to_bits(), y.log_likelihood.to_bits());
    }
    let c = run(6, 3);
    assert_ne!(a[0].training, c[0].training);
}
