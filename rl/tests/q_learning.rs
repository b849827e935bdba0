//! Tabular Q-learning: the update rule in time order, and convergence to Q* on a tiny
//! deterministic MDP.

#![allow(clippy::unwrap_used)]

mod common;

use common::{Chain, context, tabular_model, weighter};
use optinf_framework::Space;
use optinf_framework::data::{Actions, Dataset, Trajectory};
use optinf_framework::rng::seeded;
use optinf_rl::transitions::Transitions;
use optinf_rl::{QLearning, QLearningSettings};
use serde_json::json;

#[test]
fn one_sweep_applies_the_rule_in_time_order() {
    // s0 -a1-> s1 -a1-> s2 (terminal), rewards 1 and 2; α = 0.5, γ = 0.9, Q₀ = 0.
    let t = Trajectory::from_rows(&[vec![0.0], vec![1.0]], Actions::Discrete(vec![1, 1]))
        .unwrap()
        .with_rewards(vec![1.0, 2.0])
        .unwrap()
        .with_final_state(vec![2.0], true);
    let data = Dataset::new(Space::discrete(3), Space::discrete(2), vec![t]).unwrap();
    let settings = QLearningSettings {
        alpha: 0.5,
        gamma: 0.9,
        ..QLearningSettings::default()
    };
    let mut q = QLearning::new(settings, 3, 2).unwrap();
    let tr = Transitions::from_dataset(&data, "test").unwrap();
    q.learn(&tr).unwrap();
    // Step 1 sees Q(s1, ·) = 0 (not yet updated): Q(0,1) = 0.5·1; step 2: Q(1,1) = 0.5·2.
    assert_eq!(q.q_table()[(0, 1)], 0.5);
    assert_eq!(q.q_table()[(1, 1)], 1.0);
    q.learn(&tr).unwrap();
    // Second sweep: Q(0,1) += 0.5 (1 + 0.9·1 − 0.5) = 1.2; Q(1,1) += 0.5 (2 − 1) = 1.5.
    assert!((q.q_table()[(0, 1)] - 1.2).abs() < 1e-15);
    assert!((q.q_table()[(1, 1)] - 1.5).abs() < 1e-15);
}

#[test]
fn q_learning_converges_to_q_star_on_a_tiny_deterministic_mdp() {
    let chain = Chain {
        n: 5,
        actions: 2,
        p: 1.0,
    };
    let gamma = 0.9;
    let alpha = 0.1;
    let q_star = chain.q_star(gamma);
    // Every (s, a) once per sweep. Each update gives |e'| ≤ (1 − α)|e| + αγ‖e‖∞, so after a sweep
    // ‖e‖∞ ≤ ρ‖e₀‖∞ with ρ = 1 − α(1 − γ): after k sweeps ‖Q − Q*‖∞ ≤ ρ^k ‖Q*‖∞ (Q₀ = 0).
    let data = chain.exact_samples(1);
    let model = tabular_model(chain.n, chain.actions, &[vec![0.5, 0.5]]);
    let calls: u64 = 30;
    let sweeps: usize = 100;
    let mut w = weighter(
        "q_learning",
        json!({"alpha": alpha, "gamma": gamma, "sweeps": sweeps}),
        &context(chain.n, chain.actions, 1),
    );
    let mut last = None;
    for c in 0..calls {
        last = Some(w.weights(&data, &model, &mut seeded(0, c)).unwrap());
    }
    let rho: f64 = 1.0 - alpha * (1.0 - gamma);
    let bound = rho.powi((calls as usize * sweeps) as i32) * q_star.amax();
    // Read the table back through a directly built weighter run the same way.
    let mut q = QLearning::new(
        QLearningSettings {
            alpha,
            gamma,
            sweeps,
            ..QLearningSettings::default()
        },
        chain.n,
        chain.actions,
    )
    .unwrap();
    let tr = Transitions::from_dataset(&data, "test").unwrap();
    for _ in 0..calls {
        q.learn(&tr).unwrap();
    }
    let err = (q.q_table().rows(0, chain.n - 1) - q_star.rows(0, chain.n - 1)).amax();
    println!(
        "Q-learning: max |Q − Q*| = {err:.3e} after {} sweeps (bound {bound:.3e})",
        calls as usize * sweeps
    );
    assert!(err <= bound, "{err} > {bound}");
    // The weights of the optimal action (right) are exp(0) = 1, the others below.
    let r = last.unwrap();
    for (traj, lw) in data.trajectories().iter().zip(&r.log_weights) {
        let a = match traj.actions() {
            Actions::Discrete(v) => v[0],
            Actions::Continuous(_) => unreachable!(),
        };
        if a == 1 {
            assert!(lw[0].abs() < 1e-6, "{lw}");
        } else {
            assert!(lw[0] < -0.1, "{lw}");
        }
    }
}

#[test]
fn the_q_table_persists_across_calls() {
    let chain = Chain {
        n: 4,
        actions: 2,
        p: 1.0,
    };
    let data = chain.exact_samples(1);
    let model = tabular_model(chain.n, chain.actions, &[vec![0.5, 0.5]]);
    let mut w = weighter("q_learning", json!({}), &context(chain.n, chain.actions, 1));
    let a = w.weights(&data, &model, &mut seeded(0, 0)).unwrap();
    let b = w.weights(&data, &model, &mut seeded(0, 0)).unwrap();
    assert_ne!(
        a.log_weights, b.log_weights,
        "a second call continues learning"
    );
}

#[test]
fn a_step_without_a_successor_gets_no_td_update_but_a_weight() {
    // No final state: the last step (s1, a0) has no s' and is not terminal.
    let t = Trajectory::from_rows(&[vec![0.0], vec![1.0]], Actions::Discrete(vec![1, 0]))
        .unwrap()
        .with_rewards(vec![1.0, 5.0])
        .unwrap();
    let data = Dataset::new(Space::discrete(3), Space::discrete(2), vec![t]).unwrap();
    let settings = QLearningSettings {
        alpha: 0.5,
        ..QLearningSettings::default()
    };
    let mut q = QLearning::new(settings, 3, 2).unwrap();
    q.learn(&Transitions::from_dataset(&data, "test").unwrap())
        .unwrap();
    assert_eq!(q.q_table()[(0, 1)], 0.5);
    assert_eq!(q.q_table()[(1, 0)], 0.0, "no TD target without s'");
    let model = tabular_model(3, 2, &[vec![0.5, 0.5]]);
    let mut w = weighter("q_learning", json!({}), &context(3, 2, 1));
    let r = w.weights(&data, &model, &mut seeded(0, 0)).unwrap();
    assert_eq!(r.log_weights[0].len(), 2);
    assert!(r.log_weights[0].iter().all(|x| x.is_finite()));
}
