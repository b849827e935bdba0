//! Numerical stress (issue 9): identical actions, single-step trajectories, 10^6 steps, one
//! option taking all the weight, degenerate RL weights, extreme feature scales, and REPS/HiREPS
//! on constant and huge returns. Every case checks that no output is NaN or infinite (parameters,
//! log-likelihoods, posteriors, predictions, the saved model JSON) and the specific behaviour the
//! docs promise (the variance floor, kept parameters, the warning that names the problem).
//!
//! Existing edge cases not repeated here: forward–backward alone on 10^6 steps of e^-500
//! likelihoods, one option and one step on hand-made tables, and impossible data as a typed error
//! (`framework/tests/forward_backward.rs`); a zero RL weight on one trajectory
//! (`tests/em_weights.rs`); a zero responsibility in the HiREPS dual (`rl/tests/duals.rs`).

#![allow(clippy::unwrap_used)]

mod common;

use std::time::Instant;

use common::{IidStates, build, sample, tabular_spec};
use nalgebra::{DMatrix, DVector};
use optinf_framework::data::{Action, Actions, Trajectory};
use optinf_framework::em::{EmOutcome, EmWarning, PreparedData, Silent, e_step, m_step, run_em};
use optinf_framework::policy::ActionMode;
use optinf_framework::rand_distr::{Distribution, StandardNormal};
use optinf_framework::registry::WeighterContext;
use optinf_framework::rng::seeded;
use optinf_framework::spec::EmSpec;
use optinf_framework::{Dataset, OptionModel, RlWeights, Space};
use optinf_rl::dual::{DualOptions, HiRepsProblem, RepsProblem};
use rand::{Rng, RngExt};
use serde_json::{Value, json};

// ---------------------------------------------------------------------------------------------
// Helpers

fn em(iterations: usize) -> EmSpec {
    EmSpec {
        iterations,
        tolerance: 0.0,
        ..EmSpec::default()
    }
}

fn all_parameters(m: &OptionModel) -> Vec<f64> {
    let mut v = m.activation().component.parameters();
    for o in 0..m.options() {
        v.extend(m.terminations()[o].component.parameters());
        v.extend(m.sub_policies()[o].component.parameters());
    }
    v
}

/// Every number in a JSON value is finite, and there is no `null` (serde_json writes NaN and ±∞
/// as `null`).
fn assert_json_finite(v: &Value, path: &str) {
    match v {
        Value::Null => panic!("null (a NaN or ∞) at {path}"),
        Value::Number(n) => {
            let x = n.as_f64().unwrap();
            assert!(x.is_finite(), "{x} at {path}");
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                assert_json_finite(x, &format!("{path}[{i}]"));
            }
        }
        Value::Object(o) => {
            for (k, x) in o {
                assert_json_finite(x, &format!("{path}.{k}"));
            }
        }
        _ => {}
    }
}

/// Parameters, log-likelihoods, usage, posteriors, predictions and the saved JSON are finite,
/// and the saved model reloads with the same parameters and log-likelihood.
fn assert_all_finite(model: &OptionModel, data: &Dataset, outcome: Option<&EmOutcome>) {
    let p = all_parameters(model);
    assert!(p.iter().all(|v| v.is_finite()), "parameters: {p:?}");
    if let Some(o) = outcome {
        for r in &o.history {
            assert!(r.log_likelihood.is_finite(), "{r:?}");
            assert!(r.option_usage.iter().all(|u| u.is_finite()), "{r:?}");
            assert!(r.mean_duration.iter().all(|u| u.is_finite()), "{r:?}");
            assert!(r.relative_change.is_none_or(f64::is_finite), "{r:?}");
        }
    }
    let prepared = PreparedData::new(model, data).unwrap();
    let e = e_step(model, &prepared).unwrap();
    assert!(e.log_likelihood.is_finite(), "{}", e.log_likelihood);
    for post in &e.posteriors {
        assert!(post.raw().iter().all(|g| g.is_finite() && *g >= 0.0));
        for t in [0, post.steps() - 1] {
            let s: f64 = post.stay(t).iter().chain(post.switch(t)).sum();
            assert!((s - 1.0).abs() < 1e-9, "posterior sums to {s} at step {t}");
        }
    }
    // Predictions: the hierarchical policy's decisions on the first states of the data.
    let mut rng = seeded(3, 0);
    for traj in data.trajectories().iter().take(3) {
        let mut previous = None;
        for t in 0..traj.len().min(5) {
            let state: Vec<f64> = traj.states().row(t).iter().copied().collect();
            for mode in [ActionMode::Mean, ActionMode::Sample] {
                let d = model.decide(&state, previous, mode, &mut rng).unwrap();
                if let Action::Continuous(a) = &d.action {
                    assert!(a.iter().all(|v| v.is_finite()), "prediction {a:?}");
                }
                previous = Some(d.option);
            }
        }
    }
    // The saved model: finite JSON that rebuilds the same model.
    let text = model.to_json_string();
    let v: Value = serde_json::from_str(&text).unwrap();
    for key in ["activation", "termination", "sub_policy"] {
        assert_json_finite(&v[key], key);
    }
    let registry = optinf::registry().unwrap();
    let spec = OptionModel::parse_spec(&text, "saved model").unwrap();
    let back = OptionModel::build(&spec, &registry, None, None).unwrap();
    assert_eq!(all_parameters(&back), all_parameters(model));
    let e2 = e_step(&back, &PreparedData::new(&back, data).unwrap()).unwrap();
    assert_eq!(e2.log_likelihood, e.log_likelihood);
}

/// A copy of a model through its saved JSON (the model is not `Clone`).
fn copy(model: &OptionModel) -> OptionModel {
    let registry = optinf::registry().unwrap();
    let spec = OptionModel::parse_spec(&model.to_json_string(), "copy").unwrap();
    OptionModel::build(&spec, &registry, None, None).unwrap()
}

fn fit_spec(spec: &Value, data: &Dataset) -> (OptionModel, EmOutcome) {
    let registry = optinf::registry().unwrap();
    let spec = OptionModel::parse_spec(&spec.to_string(), "stress spec").unwrap();
    let mut model = OptionModel::for_data(&spec, &registry, data).unwrap();
    let fitted = optinf_framework::em::fit(
        &mut model,
        data,
        None,
        &spec.init,
        spec.seed,
        &spec.em,
        &mut Silent,
    )
    .unwrap();
    (model, fitted)
}

/// A continuous model: softmax activation, logistic terminations and linear-Gaussian
/// sub-policies, all on the feature node `node` (`b` = `[x, 1]`, or one of `features`).
fn continuous_spec(k: usize, sub_policy: Value, features: Value, node: &str) -> Value {
    let mut f = json!({"b": {"type": "bias", "input": "state"}});
    if let Value::Object(extra) = features {
        for (key, v) in extra {
            f[key] = v;
        }
    }
    let mut sp = sub_policy;
    sp["type"] = json!("linear_gaussian");
    sp["features"] = json!(node);
    json!({
        "options": k,
        "seed": 11,
        "features": f,
        "activation": {"type": "softmax", "features": node},
        "termination": {"type": "logistic", "features": node, "init_prob": 0.2},
        "sub_policy": sp,
        "init": {"type": "kmeans"},
        "em": {"iterations": 10, "tolerance": 1e-9}
    })
}

fn continuous_data(states: &[Vec<Vec<f64>>], actions: &[Vec<Vec<f64>>], da: usize) -> Dataset {
    let d = states[0][0].len();
    let trajectories = states
        .iter()
        .zip(actions)
        .map(|(s, a)| Trajectory::from_rows(s, Actions::from_rows(a, da)).unwrap())
        .collect();
    Dataset::new(Space::unbounded(d), Space::unbounded(da), trajectories).unwrap()
}

fn normal(rng: &mut dyn Rng) -> f64 {
    StandardNormal.sample(rng)
}

fn has(warnings: &[EmWarning], f: impl Fn(&EmWarning) -> bool) -> bool {
    warnings.iter().any(f)
}

fn print_warnings(case: &str, warnings: &[EmWarning]) {
    for w in warnings {
        println!("[{case}] warning: {w}");
    }
}

fn covariance(model: &OptionModel, o: usize) -> Vec<f64> {
    let spec = model.sub_policies()[o].component.to_spec();
    spec["cov"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|r| r.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()))
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Identical actions

/// All 40 actions identical: the residual scatter is zero, every option's variance is exactly the
/// documented floor min_std² (min_std = 1e-3 → 1e-6), the log-likelihood is large but finite, and
/// the warning says which option, how many actions, and the floor.
#[test]
fn identical_actions_hold_the_variance_at_its_floor_and_warn() {
    let mut rng = seeded(1, 0);
    let states: Vec<Vec<f64>> = (0..40).map(|_| vec![normal(&mut rng)]).collect();
    let actions = vec![vec![0.7]; 40];
    let data = continuous_data(&[states], &[actions], 1);
    let spec = continuous_spec(2, json!({}), json!({}), "b");
    let (model, outcome) = fit_spec(&spec, &data);
    print_warnings("identical", &outcome.warnings);
    assert_all_finite(&model, &data, Some(&outcome));
    for o in 0..2 {
        assert_eq!(covariance(&model, o), vec![1e-6], "option {o}");
        let Action::Continuous(a) = model.sub_policies()[o]
            .component
            .mean_action(&[0.3, 1.0])
            .unwrap()
        else {
            panic!()
        };
        assert!((a[0] - 0.7).abs() < 1e-6, "{a:?}");
    }
    // log N(0.7; 0.7, 1e-6) = −½ log(2π·1e-6) ≈ 5.99 per step.
    let want = -0.5 * (2.0 * std::f64::consts::PI * 1e-6).ln() * 40.0;
    assert!((outcome.log_likelihood() - want).abs() < 1e-3 * want);
    let w = outcome
        .warnings
        .iter()
        .find(|w| matches!(w, EmWarning::VarianceAtFloor { .. }))
        .unwrap();
    assert!(matches!(
        w,
        EmWarning::VarianceAtFloor {
            samples: 40,
            identical_actions: true,
            raised: 1,
            dims: 1,
            ..
        }
    ));
    let msg = w.to_string();
    assert!(
        msg.contains("all 40 actions identical; variance held at the floor 1e-6"),
        "{msg}"
    );

    // Two action dimensions, diagonal covariance, only the second constant: exactly that
    // variance sits at the floor (here min_std = 0.01 → 1e-4), the first is fitted.
    let states: Vec<Vec<f64>> = (0..60).map(|_| vec![normal(&mut rng)]).collect();
    let actions: Vec<Vec<f64>> = states
        .iter()
        .map(|s| vec![2.0 * s[0] + 0.3 * normal(&mut rng), -1.5])
        .collect();
    let data = continuous_data(&[states], &[actions], 2);
    let spec = continuous_spec(
        1,
        json!({"covariance": "diagonal", "min_std": 0.01}),
        json!({}),
        "b",
    );
    let (model, outcome) = fit_spec(&spec, &data);
    print_warnings("identical, one dimension", &outcome.warnings);
    assert_all_finite(&model, &data, Some(&outcome));
    let cov = covariance(&model, 0);
    assert_eq!(cov[3], 1e-4);
    assert!((cov[0] - 0.09).abs() < 0.04, "{cov:?}");
    assert!(has(&outcome.warnings, |w| matches!(
        w,
        EmWarning::VarianceAtFloor {
            option: 0,
            identical_actions: false,
            raised: 1,
            dims: 2,
            ..
        }
    )));
}

// ---------------------------------------------------------------------------------------------
// A single step

/// One trajectory of one step (continuous, k-means initialisation with two options) and a data
/// set of single-step trajectories (tabular): no termination decision exists, so the
/// terminations keep their parameters and the run says so.
#[test]
fn single_step_trajectories_fit_and_keep_the_terminations() {
    let data = continuous_data(&[vec![vec![0.4]]], &[vec![vec![-0.2]]], 1);
    let spec = continuous_spec(2, json!({}), json!({}), "b");
    let registry = optinf::registry().unwrap();
    let parsed = OptionModel::parse_spec(&spec.to_string(), "stress spec").unwrap();
    let unfitted = OptionModel::for_data(&parsed, &registry, &data).unwrap();
    let (model, outcome) = fit_spec(&spec, &data);
    print_warnings("single step", &outcome.warnings);
    assert_all_finite(&model, &data, Some(&outcome));
    for o in 0..2 {
        assert_eq!(
            model.terminations()[o].component.parameters(),
            unfitted.terminations()[o].component.parameters()
        );
    }
    assert!(has(&outcome.warnings, |w| matches!(
        w,
        EmWarning::NoTerminationData { trajectories: 1 }
    )));

    // Tabular: 30 trajectories of one step each.
    let truth = build(
        &tabular_spec(
            &[vec![0.6, 0.4], vec![0.3, 0.7]],
            &[vec![0.2, 0.3], vec![0.25, 0.1]],
            &[vec![0.7, 0.2, 0.1], vec![0.1, 0.2, 0.7]],
            0.0,
        ),
        &Space::discrete(2),
        &Space::discrete(3),
    );
    let mut env = IidStates {
        states: 2,
        actions: 3,
        horizon: 1,
        t: 0,
    };
    let data = sample(&truth, &mut env, 30, 5);
    assert!(data.trajectories().iter().all(|t| t.len() == 1));
    let mut model = copy(&truth);
    let before: Vec<Vec<f64>> = (0..2)
        .map(|o| model.terminations()[o].component.parameters())
        .collect();
    let outcome = run_em(&mut model, &data, None, &em(5), &mut Silent).unwrap();
    assert_all_finite(&model, &data, Some(&outcome));
    for (o, b) in before.iter().enumerate() {
        assert_eq!(&model.terminations()[o].component.parameters(), b);
    }
    assert!(has(&outcome.warnings, |w| matches!(
        w,
        EmWarning::NoTerminationData { trajectories: 30 }
    )));
}

// ---------------------------------------------------------------------------------------------
// A million steps

/// One trajectory of 10^6 steps through the whole EM (component tables, forward–backward,
/// M-step) with a tabular model: finite and never lowering the log-likelihood, in seconds.
#[test]
fn a_million_steps_of_em_stay_finite_and_monotone() {
    let truth = build(
        &tabular_spec(
            &[vec![0.6, 0.4], vec![0.3, 0.7]],
            &[vec![0.05, 0.1], vec![0.08, 0.02]],
            &[vec![0.7, 0.2, 0.1], vec![0.1, 0.2, 0.7]],
            0.0,
        ),
        &Space::discrete(2),
        &Space::discrete(3),
    );
    let mut env = IidStates {
        states: 2,
        actions: 3,
        horizon: 1_000_000,
        t: 0,
    };
    let start = Instant::now();
    let data = sample(&truth, &mut env, 1, 9);
    assert_eq!(data.total_steps(), 1_000_000);
    let sampled = start.elapsed().as_secs_f64();
    let mut model = build(
        &tabular_spec(
            &[vec![0.5, 0.5], vec![0.5, 0.5]],
            &[vec![0.2, 0.2], vec![0.2, 0.2]],
            &[vec![0.5, 0.3, 0.2], vec![0.2, 0.3, 0.5]],
            1.0,
        ),
        &Space::discrete(2),
        &Space::discrete(3),
    );
    let outcome = run_em(&mut model, &data, None, &em(4), &mut Silent).unwrap();
    let seconds = start.elapsed().as_secs_f64() - sampled;
    println!("10^6 steps: sampled in {sampled:.2} s, 4 EM iterations in {seconds:.2} s");
    assert_all_finite(&model, &data, Some(&outcome));
    let ll: Vec<f64> = outcome.history.iter().map(|r| r.log_likelihood).collect();
    for w in ll.windows(2) {
        assert!(w[1] >= w[0] - 1e-9 * w[0].abs(), "{ll:?}");
    }
    // The true log-likelihood is of order −10^6 · H(actions) ≈ −10^6.
    assert!(ll[0] < -5e5 && ll[0] > -2e6, "{ll:?}");
    let usage: f64 = outcome.history.last().unwrap().option_usage.iter().sum();
    assert!((usage - 1.0).abs() < 1e-9);
    assert!(outcome.warnings.is_empty(), "{:?}", outcome.warnings);
}

// ---------------------------------------------------------------------------------------------
// One option takes all the weight

/// An activation that never chooses options 1 and 2: all the posterior mass goes to option 0, the
/// other options keep their sub-policies and terminations bit for bit, and each is reported.
#[test]
fn one_option_taking_all_the_weight_keeps_the_others_and_warns() {
    let truth = build(
        &tabular_spec(
            &[vec![0.6, 0.4], vec![0.3, 0.7]],
            &[vec![0.2, 0.3], vec![0.25, 0.1]],
            &[vec![0.7, 0.2, 0.1], vec![0.1, 0.2, 0.7]],
            0.0,
        ),
        &Space::discrete(2),
        &Space::discrete(3),
    );
    let mut env = IidStates {
        states: 2,
        actions: 3,
        horizon: 50,
        t: 0,
    };
    let data = sample(&truth, &mut env, 4, 13);
    let mut model = build(
        &tabular_spec(
            &[vec![1.0, 0.0, 0.0], vec![1.0, 0.0, 0.0]],
            &[vec![0.3, 0.3], vec![0.4, 0.4], vec![0.5, 0.5]],
            &[
                vec![0.4, 0.3, 0.3],
                vec![0.3, 0.4, 0.3],
                vec![0.3, 0.3, 0.4],
            ],
            0.0,
        ),
        &Space::discrete(2),
        &Space::discrete(3),
    );
    let before = copy(&model);
    let outcome = run_em(&mut model, &data, None, &em(5), &mut Silent).unwrap();
    print_warnings("one option", &outcome.warnings);
    assert_all_finite(&model, &data, Some(&outcome));
    let last = outcome.history.last().unwrap();
    // Options 1 and 2 can never be active: their usage is exactly 0, and option 0's is 1 up to
    // the rounding of a sum of 200 posteriors (each 1 within an ulp or two).
    assert_eq!(last.option_usage[1..], [0.0, 0.0]);
    assert!(
        (last.option_usage[0] - 1.0).abs() < 1e-13,
        "{:?}",
        last.option_usage
    );
    assert_eq!(last.kept_options, vec![1, 2]);
    for o in [1, 2] {
        assert_eq!(
            model.sub_policies()[o].component.parameters(),
            before.sub_policies()[o].component.parameters()
        );
        assert_eq!(
            model.terminations()[o].component.parameters(),
            before.terminations()[o].component.parameters()
        );
        assert!(has(&outcome.warnings, |w| matches!(
            w,
            EmWarning::UnusedOption { option, mass, .. } if *option == o && *mass == 0.0
        )));
    }
    // Option 0's sub-policy is the action frequency of the data.
    let counts = data
        .trajectories()
        .iter()
        .flat_map(|t| match t.actions() {
            Actions::Discrete(v) => v.clone(),
            Actions::Continuous(_) => unreachable!(),
        })
        .fold([0.0; 3], |mut c, a| {
            c[a] += 1.0;
            c
        });
    let p0 = model.sub_policies()[0].component.parameters();
    for a in 0..3 {
        assert!((p0[a] - counts[a] / 200.0).abs() < 1e-12, "{p0:?}");
    }

    // Continuous: a softmax activation whose logits give options 1 and 2 a probability of
    // e^-800 (zero in floating point) from the start.
    let mut rng = seeded(2, 0);
    let states: Vec<Vec<f64>> = (0..80).map(|_| vec![normal(&mut rng)]).collect();
    let actions: Vec<Vec<f64>> = states
        .iter()
        .map(|s| vec![s[0] + 0.1 * normal(&mut rng)])
        .collect();
    let data = continuous_data(&[states], &[actions], 1);
    let mut spec = continuous_spec(3, json!({}), json!({}), "b");
    spec["activation"]["weights"] = json!([[0.0, 800.0], [0.0, 0.0]]);
    spec["activation"]["l2"] = json!(0.0);
    spec["init"] = json!({"type": "perturb", "scale": 0.5});
    let (model, outcome) = fit_spec(&spec, &data);
    print_warnings("one option, continuous", &outcome.warnings);
    assert_all_finite(&model, &data, Some(&outcome));
    assert!(outcome.history.last().unwrap().option_usage[0] > 1.0 - 1e-12);
    assert!(has(&outcome.warnings, |w| matches!(
        w,
        EmWarning::UnusedOption { option: 1, .. }
    )));
}

// ---------------------------------------------------------------------------------------------
// Degenerate RL weights

fn tabular_batch(seed: u64, episodes: usize, horizon: usize) -> (OptionModel, Dataset) {
    let truth = build(
        &tabular_spec(
            &[vec![0.6, 0.4], vec![0.3, 0.7]],
            &[vec![0.2, 0.3], vec![0.25, 0.1]],
            &[vec![0.7, 0.2, 0.1], vec![0.1, 0.2, 0.7]],
            0.5,
        ),
        &Space::discrete(2),
        &Space::discrete(3),
    );
    let mut env = IidStates {
        states: 2,
        actions: 3,
        horizon,
        t: 0,
    };
    let data = sample(&truth, &mut env, episodes, seed);
    (truth, data)
}

/// Every log-weight −∞ (all weights zero): the M-step is skipped, every parameter is kept bit for
/// bit, EM stops after the initial E-step, and the warning says so — tabular and continuous.
#[test]
fn all_zero_rl_weights_skip_the_m_step_and_keep_every_parameter() {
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
    let mut rng = seeded(4, 0);
    let states: Vec<Vec<f64>> = (0..50).map(|_| vec![normal(&mut rng)]).collect();
    let actions: Vec<Vec<f64>> = states
        .iter()
        .map(|s| vec![s[0] + 0.1 * normal(&mut rng)])
        .collect();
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
#[test]
fn one_huge_rl_weight_and_the_rest_tiny_fit_one_effective_step() {
    for rest in [-800.0, -700.0] {
        let mut rng = seeded(6, 0);
        let states: Vec<Vec<f64>> = (0..60).map(|_| vec![normal(&mut rng)]).collect();
        let actions: Vec<Vec<f64>> = states
            .iter()
            .map(|s| vec![s[0] + 0.3 * normal(&mut rng)])
            .collect();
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
// Extreme feature scales

/// States of magnitude 1e12 read raw (a bias node on the state): the warning names the node and
/// says to scale the inputs; everything stays finite. The same states through a polynomial node
/// scaled by bounds of ±1e12 give no warning and recover the slope of the actions.
#[test]
fn features_of_magnitude_1e12_warn_and_stay_finite() {
    let mut rng = seeded(8, 0);
    let states: Vec<Vec<f64>> = (0..200)
        .map(|_| vec![1e12 * (2.0 * rng.random::<f64>() - 1.0)])
        .collect();
    let actions: Vec<Vec<f64>> = states
        .iter()
        .map(|s| vec![3e-12 * s[0] + 0.1 * normal(&mut rng)])
        .collect();
    let data = continuous_data(
        std::slice::from_ref(&states),
        std::slice::from_ref(&actions),
        1,
    );
    let spec = continuous_spec(2, json!({}), json!({}), "b");
    let (model, outcome) = fit_spec(&spec, &data);
    print_warnings("1e12", &outcome.warnings);
    assert_all_finite(&model, &data, Some(&outcome));
    let w = outcome
        .warnings
        .iter()
        .find(|w| matches!(w, EmWarning::HugeFeatures { .. }))
        .unwrap();
    assert!(
        matches!(w, EmWarning::HugeFeatures { node, column: 0, max_abs } if node == "b" && *max_abs > 9e11)
    );
    assert!(
        w.to_string()
            .contains("scale the inputs or set the space bounds")
    );

    let spec = continuous_spec(
        2,
        json!({}),
        json!({"poly": {"type": "polynomial", "input": "state", "degree": 1,
                        "scale": {"low": [-1e12], "high": [1e12]}}}),
        "poly",
    );
    let (model, outcome) = fit_spec(&spec, &data);
    print_warnings("1e12 scaled", &outcome.warnings);
    assert_all_finite(&model, &data, Some(&outcome));
    assert!(
        !has(&outcome.warnings, |w| matches!(
            w,
            EmWarning::HugeFeatures { .. }
        )),
        "{:?}",
        outcome.warnings
    );
    // At x = 5e11 (scaled 0.5) every option's mean is near 3e-12 · 5e11 = 1.5.
    for o in 0..2 {
        let Action::Continuous(a) = model.sub_policies()[o]
            .component
            .mean_action(&[1.0, 0.5])
            .unwrap()
        else {
            panic!()
        };
        assert!((a[0] - 1.5).abs() < 0.3, "option {o}: {a:?}");
    }
}

/// States of scale 1e-12 read raw: the ridge dominates the column, the warning says so; the same
/// states scaled by bounds of ±1e-12 give no warning and recover the slope.
#[test]
fn features_of_scale_1e_12_warn_that_the_regularisers_dominate() {
    let mut rng = seeded(9, 0);
    let states: Vec<Vec<f64>> = (0..200)
        .map(|_| vec![1e-12 * (2.0 * rng.random::<f64>() - 1.0)])
        .collect();
    let actions: Vec<Vec<f64>> = states
        .iter()
        .map(|s| vec![2e12 * s[0] + 0.1 * normal(&mut rng)])
        .collect();
    let data = continuous_data(&[states], &[actions], 1);
    let spec = continuous_spec(2, json!({}), json!({}), "b");
    let (model, outcome) = fit_spec(&spec, &data);
    print_warnings("1e-12", &outcome.warnings);
    assert_all_finite(&model, &data, Some(&outcome));
    assert!(has(&outcome.warnings, |w| matches!(
        w,
        EmWarning::TinyFeatures { node, column: 0, max_abs } if node == "b" && *max_abs < 1e-11
    )));

    let spec = continuous_spec(
        1,
        json!({}),
        json!({"poly": {"type": "polynomial", "input": "state", "degree": 1,
                        "scale": {"low": [-1e-12], "high": [1e-12]}}}),
        "poly",
    );
    let (model, outcome) = fit_spec(&spec, &data);
    print_warnings("1e-12 scaled", &outcome.warnings);
    assert_all_finite(&model, &data, Some(&outcome));
    assert!(
        !has(&outcome.warnings, |w| matches!(
            w,
            EmWarning::TinyFeatures { .. }
        )),
        "{:?}",
        outcome.warnings
    );
    let Action::Continuous(a) = model.sub_policies()[0]
        .component
        .mean_action(&[1.0, 0.5])
        .unwrap()
    else {
        panic!()
    };
    assert!((a[0] - 1.0).abs() < 0.1, "{a:?}");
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
#[test]
fn reps_and_hireps_duals_on_constant_and_huge_returns() {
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
#[test]
fn reps_and_hireps_updates_on_constant_and_huge_returns() {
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
    let mut env = IidStates {
        states: 4,
        actions: 3,
        horizon: 30,
        t: 0,
    };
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

// ---------------------------------------------------------------------------------------------
// Where the warnings surface

/// `optinf fit` on identical actions prints each warning once (not once per EM iteration) and
/// records it in the saved model's `fitted.warnings`.
#[test]
fn the_cli_prints_each_warning_once_and_saves_it_with_the_model() {
    let dir = std::env::temp_dir().join(format!("optinf-stress-{}-cli", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let mut rng = seeded(1, 0);
    let states: Vec<Vec<f64>> = (0..40).map(|_| vec![normal(&mut rng)]).collect();
    let data = continuous_data(&[states], &[vec![vec![0.7]; 40]], 1);
    std::fs::write(dir.join("data.json"), data.to_json_string()).unwrap();
    let spec = continuous_spec(2, json!({}), json!({}), "b");
    std::fs::write(dir.join("spec.json"), spec.to_string()).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_optinf"))
        .args(["fit", "--spec"])
        .arg(dir.join("spec.json"))
        .arg("--data")
        .arg(dir.join("data.json"))
        .arg("--out")
        .arg(dir.join("model.json"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let line = "warning: option 0 of sub_policy (linear_gaussian): all 40 actions identical; variance held at the floor 1e-6";
    assert_eq!(err.matches(line).count(), 1, "{err}");
    assert_eq!(err.matches("warning:").count(), 2, "{err}");
    let saved: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("model.json")).unwrap()).unwrap();
    let warnings = saved["fitted"]["warnings"].as_array().unwrap();
    assert_eq!(warnings.len(), 2);
    assert!(
        warnings[0]
            .as_str()
            .unwrap()
            .contains("all 40 actions identical")
    );
    let _ = std::fs::remove_dir_all(&dir);
}
