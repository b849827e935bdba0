//! The registered weighters through the registry: the conformance kit on every kind, HiREPS with
//! one option against REPS, HiREPS on a model with informative responsibilities, and typed errors
//! for bad settings and bad input.

#![allow(clippy::unwrap_used)]

mod common;

use common::{Chain, context, registry, tabular_model, weighter, with_reward_noise};
use optinf_framework::conformance::{WeighterReport, check_registered_weighter};
use optinf_framework::registry::WeighterContext;
use optinf_framework::rng::seeded;
use optinf_framework::{Dataset, OptionModel, Space};
use serde_json::{Value, json};

fn chain() -> Chain {
    Chain {
        n: 6,
        actions: 3,
        p: 0.8,
    }
}

fn batch() -> Dataset {
    with_reward_noise(&chain().random_walks(12, 30, 21), 2.0, 1)
}

fn model(k: usize) -> OptionModel {
    let subs: Vec<Vec<f64>> = match k {
        1 => vec![vec![0.3, 0.4, 0.3]],
        2 => vec![vec![0.8, 0.1, 0.1], vec![0.1, 0.1, 0.8]],
        _ => (0..k)
            .map(|o| (0..3).map(|a| if a == o % 3 { 0.6 } else { 0.2 }).collect())
            .collect(),
    };
    tabular_model(chain().n, chain().actions, &subs)
}

fn run(
    kind: &str,
    params: Value,
    ctx: &WeighterContext,
    data: &Dataset,
    m: &OptionModel,
) -> WeighterReport {
    check_registered_weighter(&registry(), kind, &params, ctx, data, m, 7)
}

#[test]
fn every_weighter_passes_the_conformance_kit() {
    let data = batch();
    let cases: Vec<(&str, Value, usize)> = vec![
        ("q_learning", json!({}), 1),
        ("q_learning", json!({"v": "soft", "sweeps": 3}), 1),
        ("q_learning", json!({"v": "mean"}), 1),
        ("lspi", json!({}), 1),
        ("lspi", json!({"v": "soft"}), 1),
        ("lspi", json!({"solver": "dense"}), 1),
        ("lspi", json!({"features": "onehot"}), 1),
        ("reps", json!({"value_features": "onehot"}), 1),
        (
            "reps",
            json!({"value_features": "onehot", "epsilon": 0.1}),
            2,
        ),
        ("hireps", json!({"value_features": "onehot"}), 2),
        (
            "hireps",
            json!({"value_features": "onehot", "kappa": 0.05}),
            3,
        ),
        ("hireps", json!({"value_features": "onehot"}), 1),
    ];
    for (kind, params, k) in cases {
        let m = model(k);
        let report = run(
            kind,
            params.clone(),
            &context(chain().n, chain().actions, k),
            &data,
            &m,
        );
        println!("{report}");
        assert!(report.passed(), "{kind} {params}: {report}");
        assert_eq!(report.checks.len(), 7);
    }
}

#[test]
fn the_kit_catches_a_broken_weighter() {
    use optinf_framework::conformance::check_weighter;
    use optinf_framework::weighter::{RlWeights, Weighter};
    #[derive(Debug)]
    struct Broken;
    impl Weighter for Broken {
        fn kind(&self) -> &str {
            "broken"
        }
        fn weights(
            &mut self,
            batch: &Dataset,
            _: &dyn optinf_framework::weighter::ModelView,
            _: &mut dyn rand::Rng,
        ) -> optinf_framework::Result<RlWeights> {
            if batch.trajectories()[0].rewards().is_none() {
                panic!("no rewards");
            }
            let mut w = RlWeights::uniform(batch);
            w.log_weights[0][0] = f64::NAN;
            w.log_weights.pop();
            Ok(w)
        }
        fn to_spec(&self) -> Value {
            json!({})
        }
    }
    let data = batch();
    let m = model(1);
    let report = check_weighter(&|| Ok(Box::new(Broken)), &data, &m, 1);
    let failed: Vec<&str> = report.failures().iter().map(|c| c.name).collect();
    assert!(
        failed.contains(&"lengths")
            && failed.contains(&"finite")
            && failed.contains(&"no_rewards_is_an_error"),
        "{report}"
    );
}

#[test]
fn hireps_with_one_option_equals_reps() {
    let data = batch();
    let m = model(1);
    let ctx = context(chain().n, chain().actions, 1);
    for eps in [0.5, 0.2] {
        let params = json!({"value_features": "onehot", "epsilon": eps});
        let a = weighter("reps", params.clone(), &ctx)
            .weights(&data, &m, &mut seeded(0, 0))
            .unwrap();
        let b = weighter("hireps", params, &ctx)
            .weights(&data, &m, &mut seeded(0, 0))
            .unwrap();
        let diff = a
            .log_weights
            .iter()
            .zip(&b.log_weights)
            .map(|(x, y)| (x - y).amax())
            .fold(0.0, f64::max);
        println!(
            "ε = {eps}: max |log w_REPS − log w_HiREPS| = {diff:e}; KL {} vs {}; η {} vs {}; ξ = {}",
            a.diagnostics["kl"],
            b.diagnostics["kl"],
            a.diagnostics["eta"],
            b.diagnostics["eta"],
            b.diagnostics["xi"]
        );
        assert!(diff < 1e-9, "{diff}");
        assert_eq!(b.posterior_power, 1.0);
        assert_eq!(b.diagnostics["xi"], 0.0);
        assert!((a.diagnostics["kl"] - eps).abs() < 1e-3);
    }
}

#[test]
fn hireps_on_a_model_reports_its_bounds() {
    let data = with_reward_noise(&chain().random_walks(40, 30, 5), 2.0, 2);
    let m = model(2);
    let ctx = context(chain().n, chain().actions, 2);
    let r = weighter(
        "hireps",
        json!({"value_features": "onehot", "epsilon": 0.5}),
        &ctx,
    )
    .weights(&data, &m, &mut seeded(0, 0))
    .unwrap();
    let d = &r.diagnostics;
    println!("HiREPS on a 2-option model: {d:?}");
    assert_eq!(d["converged"], 1.0);
    assert!((d["kl"] - 0.5).abs() < 1e-3);
    assert!((d["kappa"] - 0.9 * d["entropy_old"]).abs() < 1e-12);
    if d["xi"] > 0.0 {
        assert!((d["cross_entropy"] - d["kappa"]).abs() < 1e-3);
        assert!((r.posterior_power - (1.0 + d["xi"] / d["eta"])).abs() < 1e-12);
        assert!(d["entropy"] < d["entropy_old"]);
    } else {
        assert!(d["cross_entropy"] <= d["kappa"] + 1e-9);
    }
    // A fixed κ above the old entropy is never binding.
    let r = weighter(
        "hireps",
        json!({"value_features": "onehot", "kappa": 5.0}),
        &ctx,
    )
    .weights(&data, &m, &mut seeded(0, 0))
    .unwrap();
    assert_eq!(r.diagnostics["xi"], 0.0);
    assert_eq!(r.posterior_power, 1.0);
}

fn build_err(kind: &str, params: Value, ctx: &WeighterContext) -> String {
    registry()
        .build_weighter(kind, &params, ctx)
        .unwrap_err()
        .to_string()
}

#[test]
fn bad_settings_are_refused_when_built_with_what_to_change() {
    let ctx = context(6, 3, 1);
    let e = build_err("q_learning", json!({"alpha": 2.0}), &ctx);
    assert!(
        e.contains("weighter") && e.contains("alpha = 2") && e.contains("(0, 1]"),
        "{e}"
    );
    let e = build_err("q_learning", json!({"alpah": 0.2}), &ctx);
    assert!(e.contains("unknown field `alpah`"), "{e}");
    let e = build_err("lspi", json!({"gamma": 1.0}), &ctx);
    assert!(e.contains("gamma = 1") && e.contains("[0, 1)"), "{e}");
    let e = build_err("lspi", json!({"v": "median"}), &ctx);
    assert!(e.contains("field `v`") && e.contains("max"), "{e}");
    let e = build_err("reps", json!({}), &ctx);
    assert!(e.contains("missing field `value_features`"), "{e}");
    let e = build_err(
        "reps",
        json!({"value_features": "onehot", "epsilon": 0.0}),
        &ctx,
    );
    assert!(e.contains("epsilon = 0"), "{e}");
    let e = build_err(
        "hireps",
        json!({"value_features": "onehot", "kappa": 0.5, "kappa_factor": 0.9}),
        &ctx,
    );
    assert!(e.contains("not both"), "{e}");
    // Spaces the weighter cannot use.
    let boxed = WeighterContext {
        observation_space: Space::unbounded(2),
        ..context(6, 3, 1)
    };
    let e = build_err("q_learning", json!({}), &boxed);
    assert!(
        e.contains("Discrete observation") && e.contains("Box(2)"),
        "{e}"
    );
    let e = build_err("lspi", json!({}), &boxed);
    assert!(
        e.contains("tabular features need a Discrete") && e.contains("\"features\""),
        "{e}"
    );
    let e = build_err("lspi", json!({"features": "poly", "v": "mean"}), &boxed);
    assert!(
        e.contains("v = \"mean\"") && e.contains("use v = \"max\""),
        "{e}"
    );
    let cont = WeighterContext {
        action_space: Space::unbounded(1),
        ..context(6, 3, 1)
    };
    let e = build_err("lspi", json!({"features": "onehot"}), &cont);
    assert!(e.contains("Discrete action"), "{e}");
}

#[test]
fn bad_input_is_an_error_naming_the_place_and_the_fix() {
    let data = batch();
    let m = model(1);
    let ctx = context(chain().n, chain().actions, 1);
    // A value-feature node that does not exist.
    for kind in ["reps", "hireps"] {
        let e = weighter(kind, json!({"value_features": "fourier"}), &ctx)
            .weights(&data, &m, &mut seeded(0, 0))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("value_features") && e.contains("`fourier`") && e.contains("onehot"),
            "{kind}: {e}"
        );
    }
    let e = weighter("lspi", json!({"features": "nope"}), &ctx)
        .weights(&data, &m, &mut seeded(0, 0))
        .unwrap_err()
        .to_string();
    assert!(e.contains("features") && e.contains("`nope`"), "{e}");
    // A batch without rewards.
    let bare = optinf_framework::conformance::weighter::without_rewards(&data).unwrap();
    for (kind, params) in [
        ("q_learning", json!({})),
        ("lspi", json!({})),
        ("reps", json!({"value_features": "onehot"})),
        ("hireps", json!({"value_features": "onehot"})),
    ] {
        let e = weighter(kind, params, &ctx)
            .weights(&bare, &m, &mut seeded(0, 0))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("trajectory 0 has no rewards") && e.contains(kind),
            "{kind}: {e}"
        );
    }
    // A batch of other spaces than the weighter's.
    let other = Chain {
        n: 9,
        actions: 3,
        p: 0.8,
    }
    .random_walks(2, 5, 1);
    let e = weighter("q_learning", json!({}), &ctx)
        .weights(&other, &m, &mut seeded(0, 0))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("Discrete(9)") && e.contains("Discrete(6)"),
        "{e}"
    );
    let e = weighter("hireps", json!({"value_features": "onehot"}), &ctx)
        .weights(&other, &m, &mut seeded(0, 0))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("Discrete(9)") && e.contains("Discrete(6)"),
        "{e}"
    );
}

#[test]
fn public_types_are_send_sync_unpin() {
    fn check<T: Send + Sync + Unpin>() {}
    check::<optinf_rl::QLearning>();
    check::<optinf_rl::Lspi>();
    check::<optinf_rl::Reps>();
    check::<optinf_rl::HiReps>();
    check::<optinf_rl::Transitions>();
    check::<optinf_rl::lstdq::TabularStats>();
    check::<optinf_rl::dual::HiRepsSolution>();
    check::<WeighterReport>();
}

#[test]
fn settings_round_trip_through_to_spec() {
    let ctx = context(6, 3, 1);
    for (kind, params) in [
        ("q_learning", json!({"alpha": 0.3, "v": "soft"})),
        ("lspi", json!({"features": "onehot", "max_iterations": 5})),
        ("reps", json!({"value_features": "onehot", "epsilon": 0.3})),
        (
            "hireps",
            json!({"value_features": "onehot", "kappa_factor": 0.5}),
        ),
    ] {
        let w = weighter(kind, params, &ctx);
        let spec = w.to_spec();
        let again = weighter(kind, spec.clone(), &ctx);
        assert_eq!(again.to_spec(), spec, "{kind}");
        assert_eq!(w.kind(), kind);
    }
}
