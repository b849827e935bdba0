//! EM on degenerate data: identical actions, single-step trajectories, a million steps, one
//! option taking all the weight, and features of extreme scales.

use std::time::Instant;

use optinf_framework::OptionModel;
use optinf_framework::data::{Action, Actions};
use optinf_framework::em::{EmWarning, Silent, run_em};
use optinf_framework::rng::seeded;
use rand::RngExt;
use serde_json::json;

use crate::common::{IidStates, sample, tabular_model, two_option_truth};
use crate::harness::{
    assert_all_finite, continuous_data, continuous_spec, copy, covariance, em, fit_checked, has,
    noisy_line, normal, print_warnings,
};

// ---------------------------------------------------------------------------------------------
// Identical actions

/// All 40 actions identical: the residual scatter is zero, every option's variance is exactly the
/// documented floor min_std² (min_std = 1e-3 → 1e-6), the log-likelihood is large but finite, and
/// the warning says which option, how many actions, and the floor.
pub fn identical_actions_hold_the_variance_at_its_floor_and_warn() {
    let mut rng = seeded(1, 0);
    let states: Vec<Vec<f64>> = (0..40).map(|_| vec![normal(&mut rng)]).collect();
    let actions = vec![vec![0.7]; 40];
    let data = continuous_data(&[states], &[actions], 1);
    let spec = continuous_spec(2, json!({}), json!({}), "b");
    let (model, outcome) = fit_checked("identical", &spec, &data);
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
    let (model, outcome) = fit_checked("identical, one dimension", &spec, &data);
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
pub fn single_step_trajectories_fit_and_keep_the_terminations() {
    let data = continuous_data(&[vec![vec![0.4]]], &[vec![vec![-0.2]]], 1);
    let spec = continuous_spec(2, json!({}), json!({}), "b");
    let registry = optinf::registry().unwrap();
    let parsed = OptionModel::parse_spec(&spec.to_string(), "stress spec").unwrap();
    let unfitted = OptionModel::for_data(&parsed, &registry, &data).unwrap();
    let (model, outcome) = fit_checked("single step", &spec, &data);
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
    let truth = two_option_truth(0.0);
    let mut env = IidStates::new(2, 3, 1);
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
pub fn a_million_steps_of_em_stay_finite_and_monotone() {
    let truth = tabular_model(
        &[vec![0.6, 0.4], vec![0.3, 0.7]],
        &[vec![0.05, 0.1], vec![0.08, 0.02]],
        &[vec![0.7, 0.2, 0.1], vec![0.1, 0.2, 0.7]],
        0.0,
    );
    let mut env = IidStates::new(2, 3, 1_000_000);
    let start = Instant::now();
    let data = sample(&truth, &mut env, 1, 9);
    assert_eq!(data.total_steps(), 1_000_000);
    let sampled = start.elapsed().as_secs_f64();
    let mut model = tabular_model(
        &[vec![0.5, 0.5], vec![0.5, 0.5]],
        &[vec![0.2, 0.2], vec![0.2, 0.2]],
        &[vec![0.5, 0.3, 0.2], vec![0.2, 0.3, 0.5]],
        1.0,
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
pub fn one_option_taking_all_the_weight_keeps_the_others_and_warns() {
    let truth = two_option_truth(0.0);
    let mut env = IidStates::new(2, 3, 50);
    let data = sample(&truth, &mut env, 4, 13);
    let mut model = tabular_model(
        &[vec![1.0, 0.0, 0.0], vec![1.0, 0.0, 0.0]],
        &[vec![0.3, 0.3], vec![0.4, 0.4], vec![0.5, 0.5]],
        &[
            vec![0.4, 0.3, 0.3],
            vec![0.3, 0.4, 0.3],
            vec![0.3, 0.3, 0.4],
        ],
        0.0,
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
    let (states, actions) = noisy_line(2, 80, 0.1);
    let data = continuous_data(&[states], &[actions], 1);
    let mut spec = continuous_spec(3, json!({}), json!({}), "b");
    spec["activation"]["weights"] = json!([[0.0, 800.0], [0.0, 0.0]]);
    spec["activation"]["l2"] = json!(0.0);
    spec["init"] = json!({"type": "perturb", "scale": 0.5});
    let (_, outcome) = fit_checked("one option, continuous", &spec, &data);
    assert!(outcome.history.last().unwrap().option_usage[0] > 1.0 - 1e-12);
    assert!(has(&outcome.warnings, |w| matches!(
        w,
        EmWarning::UnusedOption { option: 1, .. }
    )));
}

// ---------------------------------------------------------------------------------------------
// Extreme feature scales

/// States of magnitude 1e12 read raw (a bias node on the state): the warning names the node and
/// says to scale the inputs; everything stays finite. The same states through a polynomial node
/// scaled by bounds of ±1e12 give no warning and recover the slope of the actions.
pub fn features_of_magnitude_1e12_warn_and_stay_finite() {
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
    let (_, outcome) = fit_checked("1e12", &spec, &data);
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
    let (model, outcome) = fit_checked("1e12 scaled", &spec, &data);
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
pub fn features_of_scale_1e_12_warn_that_the_regularisers_dominate() {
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
    let (_, outcome) = fit_checked("1e-12", &spec, &data);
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
    let (model, outcome) = fit_checked("1e-12 scaled", &spec, &data);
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
