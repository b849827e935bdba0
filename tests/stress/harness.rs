//! What every stress test uses: short EM settings, the continuous model and data builders, and
//! the check that nothing a fit produces is NaN or infinite.

use optinf_framework::data::{Action, Actions, Trajectory};
use optinf_framework::em::{EmOutcome, EmWarning, PreparedData, Silent, e_step};
use optinf_framework::policy::ActionMode;
use optinf_framework::rand_distr::{Distribution, StandardNormal};
use optinf_framework::rng::seeded;
use optinf_framework::spec::EmSpec;
use optinf_framework::{Dataset, OptionModel, Space};
use rand::Rng;
use serde_json::{Value, json};

use crate::common::all_parameters;

/// EM for exactly `iterations` iterations (no tolerance stop).
pub fn em(iterations: usize) -> EmSpec {
    EmSpec {
        iterations,
        tolerance: 0.0,
        ..EmSpec::default()
    }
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
pub fn assert_all_finite(model: &OptionModel, data: &Dataset, outcome: Option<&EmOutcome>) {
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
pub fn copy(model: &OptionModel) -> OptionModel {
    let registry = optinf::registry().unwrap();
    let spec = OptionModel::parse_spec(&model.to_json_string(), "copy").unwrap();
    OptionModel::build(&spec, &registry, None, None).unwrap()
}

pub fn fit_spec(spec: &Value, data: &Dataset) -> (OptionModel, EmOutcome) {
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

/// Fits `spec` to `data` as [`fit_spec`], prints the warnings under `case`, and checks that
/// everything the fit produced is finite ([`assert_all_finite`]).
pub fn fit_checked(case: &str, spec: &Value, data: &Dataset) -> (OptionModel, EmOutcome) {
    let (model, outcome) = fit_spec(spec, data);
    print_warnings(case, &outcome.warnings);
    assert_all_finite(&model, data, Some(&outcome));
    (model, outcome)
}

/// A continuous model: softmax activation, logistic terminations and linear-Gaussian
/// sub-policies, all on the feature node `node` (`b` = `[x, 1]`, or one of `features`).
pub fn continuous_spec(k: usize, sub_policy: Value, features: Value, node: &str) -> Value {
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

pub fn continuous_data(states: &[Vec<Vec<f64>>], actions: &[Vec<Vec<f64>>], da: usize) -> Dataset {
    let d = states[0][0].len();
    let trajectories = states
        .iter()
        .zip(actions)
        .map(|(s, a)| Trajectory::from_rows(s, Actions::from_rows(a, da)).unwrap())
        .collect();
    Dataset::new(Space::unbounded(d), Space::unbounded(da), trajectories).unwrap()
}

/// A noisy line on one dimension from stream 0 of `seed`: `steps` states x ~ N(0, 1), then
/// their actions x + noise · N(0, 1).
pub fn noisy_line(seed: u64, steps: usize, noise: f64) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let mut rng = seeded(seed, 0);
    let states: Vec<Vec<f64>> = (0..steps).map(|_| vec![normal(&mut rng)]).collect();
    let actions = states
        .iter()
        .map(|s| vec![s[0] + noise * normal(&mut rng)])
        .collect();
    (states, actions)
}

pub fn normal(rng: &mut dyn Rng) -> f64 {
    StandardNormal.sample(rng)
}

pub fn has(warnings: &[EmWarning], f: impl Fn(&EmWarning) -> bool) -> bool {
    warnings.iter().any(f)
}

pub fn print_warnings(case: &str, warnings: &[EmWarning]) {
    for w in warnings {
        println!("[{case}] warning: {w}");
    }
}

pub fn covariance(model: &OptionModel, o: usize) -> Vec<f64> {
    let spec = model.sub_policies()[o].component.to_spec();
    spec["cov"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|r| r.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()))
        .collect()
}
