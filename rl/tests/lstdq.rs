//! LSTDQ and LSPI: exactness on chain MDPs, the structured tabular solver against the dense LU,
//! and LSPI's policy.

#![allow(clippy::unwrap_used)]

mod common;

use common::{Chain, context, registry, tabular_model, weighter};
use nalgebra::{DMatrix, DVector};
use optinf_framework::rng::seeded;
use optinf_rl::lspi::{LspiSettings, LstdqSolver, lspi_tabular};
use optinf_rl::lstdq::{
    DenseSamples, TabularSample, TabularStats, lstdq_dense, lstdq_tabular, lstdq_tabular_with,
};
use optinf_rl::transitions::Transitions;
use rand::RngExt;
use serde_json::json;

const GAMMA: f64 = 0.9;
const DELTA: f64 = 1e-6;

fn tabular_samples(tr: &Transitions, n: usize) -> Vec<TabularSample> {
    let (s, s2) = tr.discrete_states(n, "test").unwrap();
    let a = tr.discrete_actions("test").unwrap();
    (0..tr.len())
        .filter(|&i| tr.has_target(i))
        .map(|i| TabularSample {
            s: s[i],
            a: a[i],
            r: tr.rewards()[i],
            next: (!tr.done()[i]).then_some(s2[i]),
        })
        .collect()
}

/// Dense LSTDQ of a tabular policy through one-hot ψ: w at a·|S| + s, returned as an |S| × |A| table.
fn dense_tabular(
    tr: &Transitions,
    n: usize,
    na: usize,
    policy: &[usize],
    gamma: f64,
    delta: f64,
) -> DMatrix<f64> {
    let (s, s2) = tr.discrete_states(n, "test").unwrap();
    let psi = DMatrix::from_fn(tr.len(), n, |i, j| f64::from(u8::from(s[i] == j)));
    let next_psi = DMatrix::from_fn(tr.len(), n, |i, j| f64::from(u8::from(s2[i] == j)));
    let include: Vec<bool> = (0..tr.len()).map(|i| tr.has_target(i)).collect();
    let bootstrap: Vec<bool> = (0..tr.len())
        .map(|i| tr.has_next()[i] && !tr.done()[i])
        .collect();
    let next_actions: Vec<usize> = s2.iter().map(|&x| policy[x]).collect();
    let w = lstdq_dense(
        &DenseSamples {
            psi: &psi,
            next_psi: &next_psi,
            actions: tr.discrete_actions("test").unwrap(),
            rewards: tr.rewards(),
            include: &include,
            bootstrap: &bootstrap,
            n_actions: na,
        },
        &next_actions,
        gamma,
        delta,
    );
    DMatrix::from_fn(n, na, |st, a| w[a * n + st])
}

/// The ridge perturbs the exact solution: with n samples per pair the system is
/// n (I − γ P_π) w + δ w = n R̄, so ‖w_δ − w‖∞ ≤ (δ/n) ‖w‖∞ / (1 − γ) (to first order in δ).
fn ridge_bound(q: &DMatrix<f64>, per_pair: usize, delta: f64) -> f64 {
    1.01 * delta / per_pair as f64 * q.amax() / (1.0 - GAMMA) + 1e-12
}

#[test]
fn lstdq_equals_the_exact_q_of_the_policy_on_a_chain_both_solvers() {
    let chain = Chain {
        n: 7,
        actions: 3,
        p: 0.8,
    };
    let data = chain.exact_samples(10);
    let tr = Transitions::from_dataset(&data, "test").unwrap();
    // A deliberately poor, mixed policy (goal entry is terminal so its action does not matter).
    let policy = vec![1, 0, 2, 1, 1, 0, 0];
    let exact = chain.q_of_policy(&policy, GAMMA);
    let stats = TabularStats::new(chain.n, chain.actions, &tabular_samples(&tr, chain.n)).unwrap();
    for delta in [DELTA, 1e-12] {
        // Ridge bound plus the tabular solver's own tolerance (1e-12 relative).
        let bound = ridge_bound(&exact, 10, delta) + 1e-12 * exact.amax();
        let sol = lstdq_tabular(&stats, &policy, GAMMA, delta, None).unwrap();
        let tab = DMatrix::from_fn(chain.n, chain.actions, |s, a| sol.w[s * chain.actions + a]);
        let err_tab = (&tab - &exact).amax();
        let dense = dense_tabular(&tr, chain.n, chain.actions, &policy, GAMMA, delta);
        let err_dense = (&dense - &exact).amax();
        println!(
            "chain LSTDQ, δ = {delta:e}: max |Q − Q^π| tabular {err_tab:.3e}, dense {err_dense:.3e} (bound {bound:.3e}), solver {:?}",
            sol.method
        );
        assert!(err_tab <= bound, "tabular {err_tab} > {bound}");
        assert!(err_dense <= bound, "dense {err_dense} > {bound}");
    }
}

#[test]
fn structured_tabular_solver_equals_the_dense_lu_on_random_problems() {
    let mut worst: f64 = 0.0;
    for seed in 0..40u64 {
        let mut rng = seeded(seed, 9);
        let n = rng.random_range(2..9usize);
        let na = rng.random_range(1..4usize);
        let count = rng.random_range(1..60usize);
        let gamma = [0.0, 0.5, 0.9, 0.99][seed as usize % 4];
        let samples: Vec<TabularSample> = (0..count)
            .map(|_| TabularSample {
                s: rng.random_range(0..n),
                a: rng.random_range(0..na),
                r: rng.random_range(-3.0..3.0),
                next: (rng.random::<f64>() > 0.2).then(|| rng.random_range(0..n)),
            })
            .collect();
        let policy: Vec<usize> = (0..n).map(|_| rng.random_range(0..na)).collect();
        let stats = TabularStats::new(n, na, &samples).unwrap();
        // Dense reference: A + δI with one-hot features, LU.
        let k = n * na;
        let mut a = DMatrix::<f64>::zeros(k, k);
        let mut b = DVector::<f64>::zeros(k);
        for x in &samples {
            let p = x.s * na + x.a;
            a[(p, p)] += 1.0;
            b[p] += x.r;
            if let Some(s2) = x.next {
                a[(p, s2 * na + policy[s2])] -= gamma;
            }
        }
        for j in 0..k {
            a[(j, j)] += DELTA;
        }
        let reference = a.lu().solve(&b).unwrap();
        for max_sweeps in [optinf_rl::lstdq::TABULAR_MAX_SWEEPS, 0] {
            let sol = lstdq_tabular_with(&stats, &policy, gamma, DELTA, None, max_sweeps).unwrap();
            let err = sol
                .w
                .iter()
                .zip(reference.iter())
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max)
                / reference.amax().max(1.0);
            worst = worst.max(err);
            assert!(
                err < 1e-9,
                "seed {seed} max_sweeps {max_sweeps}: relative error {err}"
            );
        }
    }
    println!("structured vs dense LU: worst relative error {worst:.3e}");
}

#[test]
fn lspi_finds_the_optimal_policy_of_a_small_mdp() {
    let chain = Chain {
        n: 8,
        actions: 3,
        p: 0.8,
    };
    let data = chain.exact_samples(10);
    let tr = Transitions::from_dataset(&data, "test").unwrap();
    let q_star = chain.q_star(GAMMA);
    let optimal: Vec<usize> = (0..chain.n - 1)
        .map(|s| optinf_rl::lstdq::argmax(&q_star.row(s).iter().copied().collect::<Vec<_>>()))
        .collect();
    assert!(
        optimal.iter().all(|a| *a == 1),
        "moving right is optimal: {optimal:?}"
    );
    for solver in [LstdqSolver::Auto, LstdqSolver::Dense] {
        let settings = LspiSettings {
            gamma: GAMMA,
            solver,
            ..LspiSettings::default()
        };
        let r = lspi_tabular(&tr, chain.n, chain.actions, &settings, "test").unwrap();
        assert!(r.converged, "{solver:?}: {r:?}");
        let q = DMatrix::from_fn(chain.n, chain.actions, |s, a| r.w[s * chain.actions + a]);
        let greedy: Vec<usize> = (0..chain.n - 1)
            .map(|s| optinf_rl::lstdq::argmax(&q.row(s).iter().copied().collect::<Vec<_>>()))
            .collect();
        assert_eq!(greedy, optimal, "{solver:?}");
        let err = (q.rows(0, chain.n - 1) - q_star.rows(0, chain.n - 1)).amax();
        let bound = ridge_bound(&q_star, 10, DELTA);
        println!(
            "LSPI {solver:?}: {} iterations, max |Q − Q*| = {err:.3e} (bound {bound:.3e})",
            r.iterations
        );
        assert!(err <= bound, "{solver:?}: {err} > {bound}");
    }
}

#[test]
fn lspi_weighter_tabular_fast_path_equals_dense_and_feature_node() {
    let chain = Chain {
        n: 6,
        actions: 3,
        p: 0.8,
    };
    let data = chain.random_walks(30, 40, 3);
    let model = tabular_model(chain.n, chain.actions, &[vec![0.3, 0.4, 0.3]]);
    let ctx = context(chain.n, chain.actions, 1);
    let mut rng = seeded(0, 0);
    let get = |params: serde_json::Value| {
        let mut w = weighter("lspi", params, &ctx);
        let mut rng = seeded(0, 0);
        w.weights(&data, &model, &mut rng).unwrap()
    };
    let _ = &mut rng;
    let fast = get(json!({}));
    let dense = get(json!({"solver": "dense"}));
    let node = get(json!({"features": "onehot"}));
    for (name, other) in [("dense", &dense), ("feature node", &node)] {
        for (a, b) in fast.log_weights.iter().zip(&other.log_weights) {
            let d = (a - b).amax();
            assert!(d < 1e-9, "{name}: {d}");
        }
    }
    assert!(
        fast.log_weights.iter().all(|v| v.iter().all(|x| *x <= 0.0)),
        "V = max gives w ≤ 1"
    );
}

/// The benchmark case: 10 000 tabular transitions over 100 states × 4 actions (run with
/// `cargo test -p optinf-rl --release --test lstdq -- --ignored --nocapture`).
#[test]
#[ignore = "timing; run by hand in release"]
fn lspi_timing_10k_transitions() {
    // (states, grid width, episodes of 100 steps): the benchmark's 100 × 4 with 10 000
    // transitions, and a 20 × 20 grid world's 400 × 4 with 20 000.
    for (n, width, episodes) in [(100usize, 10i64, 100usize), (400, 20, 200)] {
        let na = 4;
        let mut rng = seeded(1, 1);
        let mut trajs = Vec::new();
        for _ in 0..episodes {
            let mut states = Vec::new();
            let mut actions = Vec::new();
            let mut rewards = Vec::new();
            let mut s = 0usize;
            for _ in 0..100 {
                let a = rng.random_range(0..na);
                let s2 = (s as i64 + [-width, width, -1, 1][a]).clamp(0, n as i64 - 1) as usize;
                states.push(vec![s as f64]);
                actions.push(a);
                rewards.push(if s2 == n - 1 { 1.0 } else { -1.0 });
                s = s2;
            }
            trajs.push(
                optinf_framework::Trajectory::from_rows(
                    &states,
                    optinf_framework::Actions::Discrete(actions),
                )
                .unwrap()
                .with_rewards(rewards)
                .unwrap()
                .with_final_state(vec![s as f64], false),
            );
        }
        let data = optinf_framework::Dataset::new(
            optinf_framework::Space::discrete(n),
            optinf_framework::Space::discrete(na),
            trajs,
        )
        .unwrap();
        let model = tabular_model(n, na, &[vec![0.25; 4]]);
        let mut w = registry()
            .build_weighter("lspi", &json!({}), &context(n, na, 1))
            .unwrap();
        let mut best = f64::INFINITY;
        let mut diag = None;
        for _ in 0..5 {
            let t = std::time::Instant::now();
            let r = w.weights(&data, &model, &mut seeded(0, 0)).unwrap();
            best = best.min(t.elapsed().as_secs_f64());
            diag = Some(r.diagnostics);
        }
        println!(
            "LSPI on {} transitions, {n} states × {na} actions: best of 5 = {:.2} ms; {:?}",
            data.total_steps(),
            best * 1e3,
            diag
        );
    }
}
