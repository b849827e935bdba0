//! The RL side: degenerate RL weights in the weighted M-step, and the REPS and HiREPS duals and
//! weighters on constant and huge returns.

use nalgebra::{DMatrix, DVector};
use optinf_framework::data::{Action, Trajectory};
use optinf_framework::em::{EmWarning, PreparedData, Silent, e_step, m_step, run_em};
use optinf_framework::registry::WeighterContext;
use optinf_framework::rng::seeded;
use optinf_framework::{Dataset, OptionModel, RlWeights, Space};
use optinf_rl::dual::{DualOptions, HiRepsProblem, RepsProblem};
use rand::{Rng, RngExt};
use serde_json::json;

use crate::common::{IidStates, all_parameters, build, sample, two_option_truth};
use crate::harness::{
    assert_all_finite, continuous_data, continuous_spec, copy, em, fit_spec, has, noisy_line,
    normal, print_warnings,
};

// ---------------------------------------------------------------------------------------------
// Degenerate RL weights

fn tabular_batch(seed: u64, episodes: usize, horizon: usize) -> (OptionModel, Dataset) {
    let truth = two_option_truth(0.5);
    let mut env = IidStates::new(2, 3, horizon);
    let data = sample(&truth, &mut env, episodes, seed);
    (truth, data)
}

/// Every log-weight −∞ (all weights zero): the M-step is skipped, every parameter is kept bit for
/// bit, EM stops after the initial E-step, and the warning says so — tabular and continuous.
pub fn all_zero_rl_weights_skip_the_m_step_and_keep_every_parameter() {
    let (mut model, data) = tabular_batch(17, 3, 40);
    let zero = RlWeights::new(
        data.trajectories()
            .iter()
            .map(|t| DVector::from_element(t.len(), f64::NEG_INFINITY))
            .collect(),
    );
    let before = all_parameters(&model);
    let prepared = PreparedData::new(&model, &data).unwrap();
    let e = e_step(&model, &prepared).unwrap();
    let m = m_step(&mut model, &prepared, &e.posteriors, Some(&zero), &em(1)).unwrap();
    assert!(m.skipped);
    assert!(m.sub_policies.iter().all(|r| r.kept_parameters));
    assert_eq!(all_parameters(&model), before);
    let outcome = run_em(&mut model, &data, Some(&zero), &em(10), &mut Silent).unwrap();
    print_warnings("zero weights", &outcome.warnings);
    assert_eq!(all_parameters(&model), before);
    assert_eq!(outcome.history.len(), 1);
    assert!(!outcome.converged);
    assert_all_finite(&model, &data, Some(&outcome));
    assert_eq!(
        outcome.warnings,
        vec![EmWarning::ZeroRlWeights { steps: 120 }]
    );
    let msg = outcome.warnings[0].to_string();
    assert!(
        msg.contains("RL weights are all zero") && msg.contains("M-step skipped, parameters kept"),
        "{msg}"
    );

    // Continuous.
    let (states, actions) = noisy_line(4, 50, 0.1);
    let data = continuous_data(&[states], &[actions], 1);
    let spec = continuous_spec(2, json!({}), json!({}), "b");
    let (mut model, _) = fit_spec(&spec, &data);
    let before = all_parameters(&model);
    let zero = RlWeights::new(vec![DVector::from_element(50, f64::NEG_INFINITY)]);
    let outcome = run_em(&mut model, &data, Some(&zero), &em(10), &mut Silent).unwrap();
    assert_eq!(all_parameters(&model), before);
    assert_all_finite(&model, &data, Some(&outcome));
    assert!(has(&outcome.warnings, |w| matches!(
        w,
        EmWarning::ZeroRlWeights { steps: 50 }
    )));
}

/// One log-weight 800 above the others: the rest are e^-800 (zero in floating point) or e^-700
/// (tiny but representable). The M-step fits essentially one step, without NaN; the warning
/// reports an effective sample size of 1.
pub fn one_huge_rl_weight_and_the_rest_tiny_fit_one_effective_step() {
    for rest in [-800.0, -700.0] {
        let (states, actions) = noisy_line(6, 60, 0.3);
        let data = continuous_data(&[states], std::slice::from_ref(&actions), 1);
        let spec = continuous_spec(2, json!({}), json!({}), "b");
        let (mut model, _) = fit_spec(&spec, &data);
        let mut lw = DVector::from_element(60, rest);
        lw[17] = 0.0;
        let weights = RlWeights::new(vec![lw]);
        let outcome = run_em(&mut model, &data, Some(&weights), &em(3), &mut Silent).unwrap();
        print_warnings("one huge weight", &outcome.warnings);
        assert_all_finite(&model, &data, Some(&outcome));
        let ess = outcome
            .warnings
            .iter()
            .find_map(|w| match w {
                EmWarning::ConcentratedRlWeights {
                    effective_steps,
                    steps: 60,
                } => Some(*effective_steps),
                _ => None,
            })
            .unwrap();
        assert!((ess - 1.0).abs() < 1e-9, "{ess}");
        // Both options are fitted to step 17 alone: the mean passes through its action and the
        // variance is at the floor.
        let s17 = [data.trajectories()[0].states()[(17, 0)], 1.0];
        for o in 0..2 {
            let Action::Continuous(a) =
                model.sub_policies()[o].component.mean_action(&s17).unwrap()
            else {
                panic!()
            };
            assert!(
                (a[0] - actions[17][0]).abs() < 1e-3,
                "{a:?} vs {:?}",
                actions[17]
            );
        }
    }

    // Tabular with pseudo-counts: finite, and the warning.
    let (mut model, data) = tabular_batch(19, 2, 30);
    let mut lw: Vec<DVector<f64>> = data
        .trajectories()
        .iter()
        .map(|t| DVector::from_element(t.len(), -1000.0))
        .collect();
    lw[1][4] = 1000.0;
    let outcome = run_em(
        &mut model,
        &data,
        Some(&RlWeights::new(lw)),
        &em(3),
        &mut Silent,
    )
    .unwrap();
    assert_all_finite(&model, &data, Some(&outcome));
    assert!(has(&outcome.warnings, |w| matches!(
        w,
        EmWarning::ConcentratedRlWeights { .. }
    )));
}

// ---------------------------------------------------------------------------------------------
// REPS and HiREPS on constant and huge returns

fn reps_dphi(seed: u64, n: usize, m: usize) -> DMatrix<f64> {
    let mut rng = seeded(seed, 0);
    DMatrix::from_fn(n, m, |_, _| normal(&mut rng))
}

fn assert_reps_finite(kl: f64, eta: f64, log_weights: &[f64]) {
    assert!(kl.is_finite() && kl >= -1e-12, "kl {kl}");
    assert!(eta.is_finite() && eta > 0.0, "eta {eta}");
    assert!(log_weights.iter().all(|l| !l.is_nan() && *l <= 1e-12));
    assert!(log_weights.iter().any(|l| *l == 0.0 || l.abs() < 1e-12));
}

/// The duals on constant returns (0, 3, 1e9, with value features whose differences are zero): the
/// weights are uniform and the achieved KL is 0 (nothing to prefer). On returns of magnitude 1e9
/// (Gaussian with standard deviation 1e9 around 1e9) the KL bound is met as for unit returns:
/// REPS is equivariant in the scale of the returns.
pub fn reps_and_hireps_duals_on_constant_and_huge_returns() {
    let n = 300;
    let zero_dphi = DMatrix::zeros(n, 2);
    let resp = {
        let mut rng = seeded(10, 0);
        DMatrix::from_fn(n, 3, |_, _| rng.random::<f64>() + 0.05)
    };
    let log_resp = DMatrix::from_fn(n, 3, |i, o| {
        let s: f64 = resp.row(i).iter().sum();
        (resp[(i, o)] / s).ln()
    });
    let opts = DualOptions::default();
    for c in [0.0, 3.0, 1e9, -1e9] {
        let rewards = vec![c; n];
        let p = RepsProblem {
            rewards: &rewards,
            dphi: &zero_dphi,
            epsilon: 0.5,
            lambda_v: 1e-6,
        };
        let s = p.solve(&opts).unwrap();
        println!(
            "REPS, constant return {c:e}: kl {:e}, eta {:e}, iterations {}, converged {}",
            s.kl, s.eta, s.iterations, s.converged
        );
        assert_reps_finite(s.kl, s.eta, &s.log_weights);
        assert!(s.kl.abs() < 1e-9, "{}", s.kl);
        assert!(s.log_weights.iter().all(|l| *l == 0.0));
        assert!(s.value.is_finite());
        let h = HiRepsProblem {
            rewards: &rewards,
            dphi: &zero_dphi,
            log_resp: &log_resp,
            epsilon: 0.5,
            kappa: 0.9 * 1.0,
            lambda_v: 1e-6,
        }
        .solve(&opts)
        .unwrap();
        println!(
            "HiREPS, constant return {c:e}: kl {:e}, eta {:e}, xi {:e}, cross-entropy {}, converged {}",
            h.kl, h.eta, h.xi, h.cross_entropy, h.converged
        );
        assert!(h.kl.is_finite() && h.kl <= 0.5 + 1e-3, "{}", h.kl);
        assert!(h.log_weights.iter().all(|l| l.is_finite()));
        assert!(h.normalized.iter().all(|w| w.is_finite() && *w >= 0.0));
        assert!(h.posterior_power.is_finite() && h.posterior_power >= 1.0);
        assert!(h.value.is_finite() && h.eta.is_finite() && h.xi.is_finite());
    }

    // Returns of magnitude 1e9, against the same returns divided by 1e9.
    let dphi = reps_dphi(11, n, 2);
    let mut rng = seeded(12, 0);
    let unit: Vec<f64> = (0..n).map(|_| 1.0 + normal(&mut rng)).collect();
    let huge: Vec<f64> = unit.iter().map(|r| 1e9 * r).collect();
    let solve = |r: &[f64]| {
        RepsProblem {
            rewards: r,
            dphi: &dphi,
            epsilon: 0.5,
            lambda_v: 0.0,
        }
        .solve(&opts)
        .unwrap()
    };
    let (a, b) = (solve(&unit), solve(&huge));
    println!(
        "REPS, returns ~1: kl {}, eta {:e}; returns ~1e9: kl {}, eta {:e}, converged {}",
        a.kl, a.eta, b.kl, b.eta, b.converged
    );
    assert_reps_finite(b.kl, b.eta, &b.log_weights);
    assert!(b.converged);
    assert!((b.kl - 0.5).abs() < 1e-3, "kl {}", b.kl);
    assert!(
        (b.eta / a.eta / 1e9 - 1.0).abs() < 1e-3,
        "{} vs {}",
        b.eta,
        a.eta
    );
    for (x, y) in a.normalized.iter().zip(&b.normalized) {
        assert!((x - y).abs() < 1e-4 * x.max(1.0 / n as f64), "{x} vs {y}");
    }
    // HiREPS with κ = 0.95 H̄_old: the huge returns give the solution of the unit ones, η and ξ
    // scaled by 1e9, and the KL bound is met.
    let entropy_old = (0..n)
        .map(|i| -log_resp.row(i).iter().map(|l| l.exp() * l).sum::<f64>())
        .sum::<f64>()
        / n as f64;
    let hsolve = |r: &[f64]| {
        HiRepsProblem {
            rewards: r,
            dphi: &dphi,
            log_resp: &log_resp,
            epsilon: 0.5,
            kappa: 0.95 * entropy_old,
            lambda_v: 0.0,
        }
        .solve(&opts)
        .unwrap()
    };
    let (ha, hb) = (hsolve(&unit), hsolve(&huge));
    println!(
        "HiREPS, returns ~1e9: kl {}, eta {:e}, xi {:e}, cross-entropy {} (κ {}), converged {}, binding {}",
        hb.kl,
        hb.eta,
        hb.xi,
        hb.cross_entropy,
        0.95 * entropy_old,
        hb.converged,
        hb.binding
    );
    assert!(hb.log_weights.iter().all(|l| l.is_finite()));
    assert!(hb.normalized.iter().all(|w| w.is_finite()));
    assert!(hb.converged && hb.binding);
    assert!((hb.kl - 0.5).abs() < 1e-3, "kl {}", hb.kl);
    assert!((hb.cross_entropy - 0.95 * entropy_old).abs() < 1e-3);
    assert!((hb.eta / ha.eta / 1e9 - 1.0).abs() < 1e-3);
    assert!((hb.xi / ha.xi / 1e9 - 1.0).abs() < 1e-3);
    assert!((hb.posterior_power - ha.posterior_power).abs() < 1e-3 * ha.posterior_power);
}

type RewardFn = Box<dyn Fn(&mut dyn Rng) -> f64>;

/// The registered `reps` and `hireps` weighters on a tabular model and a batch with constant
/// returns and with returns of magnitude 1e9, followed by the weighted EM update: finite weights,
/// the achieved KL in the diagnostics, finite updated model.
pub fn reps_and_hireps_updates_on_constant_and_huge_returns() {
    let registry = optinf::registry().unwrap();
    let spec = json!({
        "options": 2,
        "features": {"onehot": {"type": "tabular"}},
        "activation": {"type": "tabular"},
        "termination": {"type": "tabular", "init_prob": 0.3},
        "sub_policy": [{"type": "categorical", "probs": [0.7, 0.2, 0.1]},
                       {"type": "categorical", "probs": [0.1, 0.2, 0.7]}],
        "init": {"type": "none"}
    });
    let (obs, act) = (Space::discrete(4), Space::discrete(3));
    let model = build(&spec, &obs, &act);
    let mut env = IidStates::new(4, 3, 30);
    let plain = sample(&model, &mut env, 8, 21);
    let ctx = WeighterContext {
        place: "weighter".into(),
        options: 2,
        observation_space: obs.clone(),
        action_space: act.clone(),
    };
    let mut rng = seeded(22, 0);
    let returns: Vec<(&str, RewardFn)> = vec![
        ("constant 1", Box::new(|_| 1.0)),
        ("constant 1e9", Box::new(|_| 1e9)),
        ("gaussian 1e9", Box::new(|r| 1e9 * normal(r))),
    ];
    for (name, reward) in &returns {
        let trajectories: Vec<Trajectory> = plain
            .trajectories()
            .iter()
            .map(|t| {
                let r: Vec<f64> = (0..t.len()).map(|_| reward(&mut rng)).collect();
                t.clone().with_rewards(r).unwrap()
            })
            .collect();
        let batch = Dataset::new(obs.clone(), act.clone(), trajectories).unwrap();
        for kind in ["reps", "hireps"] {
            let mut w = registry
                .build_weighter(kind, &json!({"value_features": "onehot"}), &ctx)
                .unwrap();
            let weights = w.weights(&batch, &model, &mut seeded(23, 0)).unwrap();
            let d = &weights.diagnostics;
            println!("{kind}, {name} returns: {d:?}");
            assert!(d.values().all(|v| v.is_finite()), "{d:?}");
            assert!(d["kl"] >= -1e-12 && d["kl"] <= 0.5 + 1e-3, "{d:?}");
            if kind == "reps" {
                assert_eq!(d["converged"], 1.0, "{d:?}");
            }
            // Constant returns: the only reason to reweight is the feature constraint (the
            // stationary distribution of the one-hot value features), so the KL stays far below
            // the bound; Gaussian returns use the whole bound.
            if name.starts_with("constant") {
                assert!(d["kl"] < 0.1, "{d:?}");
            } else {
                assert!((d["kl"] - 0.5).abs() < 1e-3, "{d:?}");
            }
            assert!(
                weights
                    .log_weights
                    .iter()
                    .flat_map(|v| v.iter())
                    .all(|l| l.is_finite())
            );
            assert!(weights.posterior_power.is_finite());
            let mut m = copy(&model);
            let outcome = run_em(&mut m, &batch, Some(&weights), &em(3), &mut Silent).unwrap();
            assert_all_finite(&m, &batch, Some(&outcome));
        }
    }
}
