//! EM end to end with the tabular components: the termination off-by-one, monotonicity of the
//! marginal log-likelihood, and recovery of a known option model.

#![allow(clippy::unwrap_used)]

mod common;

use common::{IidStates, build, sample, tabular_spec};
use optinf_framework::data::{Actions, Dataset, Trajectory};
use optinf_framework::em::{PreparedData, Silent, e_step, initialize, run_em};
use optinf_framework::rng::seeded;
use optinf_framework::space::Space;
use optinf_framework::spec::{EmSpec, InitSpec};
use rand::{Rng, RngExt};
use serde_json::json;

/// Termination is evaluated at the NEW state s_t for the option active at t−1
/// (`docs/algorithms.md#option-model`).
/// β(s=0) = 0, β(s=1) = 1; option 0 emits action 0, option 1 action 1. The data switches at step 2
/// (state 1) and stays at step 3 (state 0): p = η(0) · β(s_2) η(1) · (1 − β(s_3)) = 0.25. Evaluating
/// the termination at s_{t−1} instead makes the switch at step 2 impossible.
#[test]
fn termination_is_evaluated_at_the_new_state() {
    let spec = tabular_spec(
        &[vec![0.5, 0.5], vec![0.5, 0.5]],
        &[vec![0.0, 1.0], vec![0.0, 1.0]],
        &[vec![1.0, 0.0], vec![0.0, 1.0]],
        0.0,
    );
    let (obs, act) = (Space::discrete(2), Space::discrete(2));
    let model = build(&spec, &obs, &act);
    let t = Trajectory::from_rows(
        &[vec![0.0], vec![1.0], vec![0.0]],
        Actions::Discrete(vec![0, 1, 1]),
    )
    .unwrap();
    let data = Dataset::new(obs, act, vec![t]).unwrap();
    let prepared = PreparedData::new(&model, &data).unwrap();
    let e = e_step(&model, &prepared).unwrap();
    assert!(
        (e.log_likelihood - 0.25f64.ln()).abs() < 1e-12,
        "log p = {}",
        e.log_likelihood
    );
    let p = &e.posteriors[0];
    assert!((p.gamma(1, 1, true) - 1.0).abs() < 1e-12);
    assert!((p.gamma(2, 1, false) - 1.0).abs() < 1e-12);
}

fn random_simplex(rng: &mut dyn Rng, n: usize) -> Vec<f64> {
    let v: Vec<f64> = (0..n).map(|_| rng.random::<f64>() + 0.05).collect();
    let s: f64 = v.iter().sum();
    v.into_iter().map(|x| x / s).collect()
}

/// EM never lowers the marginal log-likelihood in imitation mode: random tabular models, random
/// data sets sampled from other random models, with and without damping (a damped update is a
/// convex mix of the old and new tables, so it cannot lower the expected complete-data
/// log-likelihood either). Pseudo-counts are 0 so that the M-step is exact maximum likelihood.
#[test]
fn em_never_lowers_the_log_likelihood() {
    let mut rng = seeded(21, 0);
    for case in 0..40 {
        let k = 1 + case % 3;
        let n = 1 + (case / 3) % 3;
        let m = 2 + case % 3;
        let random_spec = |rng: &mut dyn Rng| {
            let act: Vec<Vec<f64>> = (0..n).map(|_| random_simplex(rng, k)).collect();
            let term: Vec<Vec<f64>> = (0..k)
                .map(|_| (0..n).map(|_| rng.random::<f64>()).collect())
                .collect();
            let sub: Vec<Vec<f64>> = (0..k).map(|_| random_simplex(rng, m)).collect();
            tabular_spec(&act, &term, &sub, 0.0)
        };
        let truth = build(
            &random_spec(&mut rng),
            &Space::discrete(n),
            &Space::discrete(m),
        );
        let mut env = IidStates {
            states: n,
            actions: m,
            horizon: 5 + case * 3,
            t: 0,
        };
        let data = sample(&truth, &mut env, 2 + case % 4, case as u64);
        let mut spec = random_spec(&mut rng);
        spec["init"] = json!({"type": "perturb", "scale": 0.3});
        let mut model = build(&spec, &Space::discrete(n), &Space::discrete(m));
        initialize(
            &mut model,
            Some(&data),
            &InitSpec::Perturb { scale: 0.3 },
            case as u64,
        )
        .unwrap();
        let em = EmSpec {
            iterations: 25,
            tolerance: 0.0,
            damping: if case % 2 == 0 { 1.0 } else { 0.4 },
            min_option_mass: 0.0,
            restarts: 1,
        };
        let out = run_em(&mut model, &data, None, &em, &mut Silent).unwrap();
        for w in out.history.windows(2) {
            let (a, b) = (w[0].log_likelihood, w[1].log_likelihood);
            assert!(
                b >= a - 1e-9 * a.abs().max(1.0),
                "case {case}: iteration {}: {a} → {b}",
                w[1].iteration
            );
        }
        assert!(out.history.len() > 1);
    }
}

/// Matches learned options to true ones by the sub-policies (all permutations, smallest L1).
fn best_permutation(learned: &[Vec<f64>], truth: &[Vec<f64>]) -> Vec<usize> {
    fn perms(k: usize) -> Vec<Vec<usize>> {
        if k == 1 {
            return vec![vec![0]];
        }
        let mut out = Vec::new();
        for p in perms(k - 1) {
            for i in 0..k {
                let mut q = p.clone();
                q.insert(i, k - 1);
                out.push(q);
            }
        }
        out
    }
    let k = truth.len();
    perms(k)
        .into_iter()
        .min_by(|a, b| {
            let cost = |p: &Vec<usize>| -> f64 {
                (0..k)
                    .map(|o| {
                        learned[p[o]]
                            .iter()
                            .zip(&truth[o])
                            .map(|(x, y)| (x - y).abs())
                            .sum::<f64>()
                    })
                    .sum()
            };
            cost(a).total_cmp(&cost(b))
        })
        .unwrap()
}

struct Truth {
    activation: Vec<Vec<f64>>,
    termination: Vec<Vec<f64>>,
    sub_policy: Vec<Vec<f64>>,
}

/// Samples 20 trajectories of 200 steps from `truth` (states i.i.d. uniform over two states),
/// fits a fresh model by EM from k-means initialisation and compares.
///
/// Tolerances. Each compared quantity q is a proportion; its complete-data estimator (latent path
/// known) has standard error √(q(1 − q)/n), n the number of relevant steps counted on the true
/// latent path of the sample. The latent path is missing, which inflates the variance; we allow a
/// factor 2 (so √2 on the standard error) and 5 standard errors, i.e. tol = 5·√2·√(q(1−q)/n).
/// For K = 2 the termination probability β_s(o) is identifiable only through the probability of
/// actually leaving the option, β_s(o)(1 − η_s(o)): re-activating the same option is
/// indistinguishable from not terminating. With K = 3 the switch targets separate the two, and β
/// itself is recovered, with standard error √(q(1−q)/n)/(1 − η_s(o)).
fn recover(truth: &Truth, seed: u64) {
    let k = truth.sub_policy.len();
    let m = truth.sub_policy[0].len();
    let (obs, act) = (Space::discrete(2), Space::discrete(m));
    let true_model = build(
        &tabular_spec(
            &truth.activation,
            &truth.termination,
            &truth.sub_policy,
            0.0,
        ),
        &obs,
        &act,
    );
    let mut env = IidStates {
        states: 2,
        actions: m,
        horizon: 200,
        t: 0,
    };
    let data = sample(&true_model, &mut env, 20, seed);

    // Complete-data counts from the true latent paths: steps t ≥ 2 with o_{t−1} = o in state s.
    let mut n_so = vec![vec![0.0f64; 2]; k];
    let mut n_o = vec![0.0f64; k];
    for t in data.trajectories() {
        let lat = t.latent().unwrap();
        for s in 0..t.len() {
            n_o[lat.options[s]] += 1.0;
            if s > 0 {
                n_so[lat.options[s - 1]][t.states()[(s, 0)] as usize] += 1.0;
            }
        }
    }

    let spec = json!({
        "options": k,
        "activation": {"type": "tabular"},
        "termination": {"type": "tabular", "init_prob": 0.5},
        "sub_policy": {"type": "categorical"},
        "init": {"type": "kmeans"},
    });
    let mut model = build(&spec, &obs, &act);
    let init = model.init_spec().clone();
    initialize(&mut model, Some(&data), &init, seed).unwrap();
    let em = EmSpec {
        iterations: 300,
        tolerance: 1e-10,
        damping: 1.0,
        min_option_mass: 1e-3,
        restarts: 1,
    };
    let out = run_em(&mut model, &data, None, &em, &mut Silent).unwrap();
    // With K = 2 the likelihood is flat along the (β, η) direction that leaves β(1 − η) fixed, so
    // EM creeps along it; the identifiable quantities converge long before the tolerance is met.
    let last = out.history.last().unwrap();
    assert!(
        last.relative_change.unwrap() < 1e-6,
        "EM still moving: {:?}",
        last.relative_change
    );

    let learned_sub: Vec<Vec<f64>> = (0..k)
        .map(|o| model.sub_policies()[o].component.parameters())
        .collect();
    let perm = best_permutation(&learned_sub, &truth.sub_policy);
    let learned_act = model.activation().component.parameters(); // n × K row-major
    let eta = |s: usize, o: usize| learned_act[s * k + perm[o]];
    for o in 0..k {
        for (a, (&q, &got)) in truth.sub_policy[o]
            .iter()
            .zip(&learned_sub[perm[o]])
            .enumerate()
        {
            let tol = 5.0 * 2f64.sqrt() * (q * (1.0 - q) / n_o[o]).sqrt();
            assert!(
                (got - q).abs() < tol,
                "K={k}: sub-policy {o} action {a}: {got:.4} vs {q} (tol {tol:.4})"
            );
        }
        let beta = model.terminations()[perm[o]].component.parameters();
        for s in 0..2 {
            let (b_true, eta_true) = (truth.termination[o][s], truth.activation[s][o]);
            let leave_true = b_true * (1.0 - eta_true);
            let se = (leave_true * (1.0 - leave_true) / n_so[o][s]).sqrt();
            let tol = 5.0 * 2f64.sqrt() * se;
            let leave = beta[s] * (1.0 - eta(s, o));
            assert!(
                (leave - leave_true).abs() < tol,
                "K={k}: option {o} state {s}: leave probability {leave:.4} vs {leave_true:.4} (tol {tol:.4})"
            );
            if k >= 3 {
                let tol_b = tol / (1.0 - eta_true);
                assert!(
                    (beta[s] - b_true).abs() < tol_b,
                    "K={k}: option {o} state {s}: termination {:.4} vs {b_true} (tol {tol_b:.4})",
                    beta[s]
                );
            }
        }
    }
}

#[test]
fn em_recovers_a_two_option_model() {
    recover(
        &Truth {
            activation: vec![vec![0.7, 0.3], vec![0.3, 0.7]],
            termination: vec![vec![0.1, 0.3], vec![0.25, 0.05]],
            sub_policy: vec![vec![0.8, 0.15, 0.05], vec![0.05, 0.15, 0.8]],
        },
        5,
    );
}

#[test]
fn em_recovers_a_three_option_model() {
    recover(
        &Truth {
            activation: vec![vec![0.5, 0.3, 0.2], vec![0.2, 0.3, 0.5]],
            termination: vec![vec![0.1, 0.3], vec![0.2, 0.2], vec![0.3, 0.1]],
            sub_policy: vec![
                vec![0.85, 0.05, 0.05, 0.05],
                vec![0.05, 0.85, 0.05, 0.05],
                vec![0.05, 0.05, 0.05, 0.85],
            ],
        },
        6,
    );
}
