//! The typed settings of every weighter kind: a settings value and the hand-written spec object
//! it stands for build the same weighter (the same saved form and state, and the same weights on
//! a seeded batch, to the bit), whether the settings go through the registry or straight to the
//! kind's `from_settings`; the settings serialise and parse back to an equal value; a weighter's
//! saved form parses into its settings; misspelt fields and invalid ranges are refused with the
//! messages of the untyped factories; every kind publishes a JSON Schema whose fields are all
//! described.

// Test helpers as well as tests may unwrap: a failed unwrap is a failed test (clippy.toml's
// allow-unwrap-in-tests covers only #[test] functions).
#![allow(clippy::unwrap_used)]

mod common;

use std::fmt::Debug;

use common::{Chain, context, registry, tabular_model, with_reward_noise};
use optinf_framework::registry::WeighterContext;
use optinf_framework::rng::seeded;
use optinf_framework::settings::KindSettings;
use optinf_framework::weighter::{RlWeights, Weighter};
use optinf_framework::{Dataset, OptionModel, Result};
use optinf_rl::advantage::ValueBaseline;
use optinf_rl::dual::DualSolver;
use optinf_rl::lspi::LstdqSolver;
use optinf_rl::{
    HiReps, HiRepsSettings, Lspi, LspiSettings, QLearning, QLearningSettings, Reps, RepsSettings,
};
use serde_json::{Value, json};

const CHAIN: Chain = Chain {
    n: 6,
    actions: 3,
    p: 0.8,
};

fn ctx() -> WeighterContext {
    context(CHAIN.n, CHAIN.actions, 2)
}

fn batch(seed: u64) -> Dataset {
    with_reward_noise(&CHAIN.random_walks(10, 25, seed), 2.0, seed)
}

fn model() -> OptionModel {
    tabular_model(
        CHAIN.n,
        CHAIN.actions,
        &[vec![0.7, 0.2, 0.1], vec![0.1, 0.2, 0.7]],
    )
}

/// Everything a weighter computes for a batch, as bits: the log-weights, the posterior power
/// and the diagnostics.
type Bits = (Vec<u64>, u64, Vec<(String, u64)>);

/// Everything a weighter computes for a batch, as bits.
fn bits(w: &RlWeights) -> Bits {
    (
        w.log_weights
            .iter()
            .flat_map(|t| t.iter().map(|v| v.to_bits()))
            .collect(),
        w.posterior_power.to_bits(),
        w.diagnostics
            .iter()
            .map(|(k, v)| (k.clone(), v.to_bits()))
            .collect(),
    )
}

/// Two calls on two batches (a stateful weighter learns from the first), as bits.
fn run(w: &mut dyn Weighter) -> Vec<Bits> {
    let m = model();
    (1..=2)
        .map(|seed| bits(&w.weights(&batch(seed), &m, &mut seeded(seed, 3)).unwrap()))
        .collect()
}

fn round_trip<S: serde::Serialize + serde::de::DeserializeOwned + PartialEq + Debug>(
    settings: &S,
) -> Value {
    let value = serde_json::to_value(settings).unwrap();
    let back: S = serde_json::from_value(value.clone()).unwrap();
    assert_eq!(&back, settings, "{value}");
    value
}

/// The kind's typed constructor, boxed.
type Direct<S> = fn(S, &WeighterContext) -> Result<Box<dyn Weighter>>;

fn case<S: KindSettings + PartialEq + Debug + Clone>(
    typed: S,
    hand: Value,
    direct: Direct<S>,
) -> &'static str {
    let r = registry();
    let ctx = ctx();
    let mut from_hand = r.build_weighter(S::KIND, &hand, &ctx).unwrap();
    let mut from_typed = r
        .build_weighter(S::KIND, &round_trip(&typed), &ctx)
        .unwrap();
    let mut from_direct = direct(typed.clone(), &ctx).unwrap();
    for w in [&from_typed, &from_direct] {
        assert_eq!(w.kind(), S::KIND);
        assert_eq!(w.to_spec(), from_hand.to_spec(), "{}", S::KIND);
        assert_eq!(w.state(), from_hand.state(), "{}", S::KIND);
    }
    // The saved form is the settings' JSON, and parses back into them.
    assert_eq!(from_hand.to_spec(), serde_json::to_value(&typed).unwrap());
    let saved: S = serde_json::from_value(from_hand.to_spec())
        .unwrap_or_else(|e| panic!("{}: {} does not parse: {e}", S::KIND, from_hand.to_spec()));
    assert_eq!(saved, typed, "{}", S::KIND);
    let want = run(from_hand.as_mut());
    assert_eq!(run(from_typed.as_mut()), want, "{}", S::KIND);
    assert_eq!(run(from_direct.as_mut()), want, "{}", S::KIND);
    // The state after learning (a Q-table) is the same, and restores into a typed weighter.
    assert_eq!(from_typed.state(), from_hand.state(), "{}", S::KIND);
    let mut restored = direct(saved, &ctx).unwrap();
    restored.restore_state(&from_hand.state()).unwrap();
    assert_eq!(
        run(restored.as_mut()),
        run(from_hand.as_mut()),
        "{}",
        S::KIND
    );
    S::KIND
}

fn q_learning(s: QLearningSettings, c: &WeighterContext) -> Result<Box<dyn Weighter>> {
    Ok(Box::new(QLearning::from_settings(s, c)?))
}

fn lspi(s: LspiSettings, c: &WeighterContext) -> Result<Box<dyn Weighter>> {
    Ok(Box::new(Lspi::from_settings(s, c)?))
}

fn reps(s: RepsSettings, c: &WeighterContext) -> Result<Box<dyn Weighter>> {
    Ok(Box::new(Reps::from_settings(s, c)?))
}

fn hireps(s: HiRepsSettings, c: &WeighterContext) -> Result<Box<dyn Weighter>> {
    Ok(Box::new(HiReps::from_settings(s, c)?))
}

#[test]
fn weighter_settings_build_what_the_hand_written_objects_build() {
    let mut covered = vec![
        case(QLearningSettings::default(), json!({}), q_learning),
        case(
            QLearningSettings {
                alpha: 0.3,
                gamma: 0.9,
                q0: 0.5,
                sweeps: 2,
                eta: 2.0,
                v: ValueBaseline::Soft,
            },
            json!({"alpha": 0.3, "gamma": 0.9, "q0": 0.5, "sweeps": 2, "eta": 2.0, "v": "soft"}),
            q_learning,
        ),
        case(LspiSettings::default(), json!({}), lspi),
        case(
            LspiSettings {
                gamma: 0.8,
                max_iterations: 5,
                features: Some("onehot".into()),
                solver: LstdqSolver::Dense,
                v: ValueBaseline::Mean,
                ..LspiSettings::default()
            },
            json!({"gamma": 0.8, "max_iterations": 5, "features": "onehot", "solver": "dense", "v": "mean"}),
            lspi,
        ),
        case(
            RepsSettings::new("onehot"),
            json!({"value_features": "onehot"}),
            reps,
        ),
        case(
            RepsSettings {
                epsilon: 0.2,
                lambda_v: 1e-4,
                solver: DualSolver::Lbfgs,
                discount: Some(0.95),
                ..RepsSettings::new("onehot")
            },
            json!({"value_features": "onehot", "epsilon": 0.2, "lambda_v": 1e-4, "solver": "lbfgs", "discount": 0.95}),
            reps,
        ),
        case(
            HiRepsSettings::new("onehot"),
            json!({"value_features": "onehot"}),
            hireps,
        ),
        case(
            HiRepsSettings {
                kappa: Some(0.05),
                tolerance: 1e-8,
                ..HiRepsSettings::new("onehot")
            },
            json!({"value_features": "onehot", "kappa": 0.05, "tolerance": 1e-8}),
            hireps,
        ),
        case(
            HiRepsSettings {
                kappa_factor: Some(0.5),
                max_iterations: 200,
                discount: Some(0.99),
                ..HiRepsSettings::new("onehot")
            },
            json!({"value_features": "onehot", "kappa_factor": 0.5, "max_iterations": 200, "discount": 0.99}),
            hireps,
        ),
    ];
    covered.sort_unstable();
    covered.dedup();
    assert_eq!(covered, registry().weighters().known());
}

#[test]
fn optional_fields_stay_out_of_the_saved_form() {
    assert_eq!(
        round_trip(&LspiSettings::default()),
        json!({"gamma": 0.99, "delta": 1e-6, "epsilon": 1e-5, "max_iterations": 20,
               "solver": "auto", "eta": 1.0, "v": "max"})
    );
    let saved = round_trip(&HiRepsSettings::new("fourier"));
    for field in ["kappa", "kappa_factor", "discount"] {
        assert!(saved.get(field).is_none(), "{saved}");
    }
    assert_eq!(saved["value_features"], "fourier");
}

fn build_err(kind: &str, params: Value) -> String {
    registry()
        .build_weighter(kind, &params, &ctx())
        .err()
        .unwrap()
        .to_string()
}

#[test]
fn misspelt_fields_are_refused_naming_the_field() {
    for (kind, params, field) in [
        ("q_learning", json!({"alpah": 0.2}), "alpah"),
        ("lspi", json!({"featurs": "onehot"}), "featurs"),
        (
            "reps",
            json!({"value_features": "onehot", "epsilom": 0.1}),
            "epsilom",
        ),
        (
            "hireps",
            json!({"value_features": "onehot", "kapa": 0.1}),
            "kapa",
        ),
    ] {
        let e = build_err(kind, params.clone());
        assert!(
            e.starts_with(&format!("weighter (kind `{kind}`): ")),
            "{kind}: {e}"
        );
        assert!(
            e.contains(&format!("unknown field `{field}`")) && e.contains("expected one of"),
            "{kind}: {e}"
        );
    }
    // Straight through serde, too.
    let e = serde_json::from_value::<RepsSettings>(json!({"value_features": "x", "epsilom": 1}))
        .unwrap_err()
        .to_string();
    assert!(e.contains("unknown field `epsilom`"), "{e}");
    let e = serde_json::from_value::<HiRepsSettings>(json!({"epsilon": 0.5}))
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing field `value_features`"), "{e}");
}

/// The settings' own check and the registry (parse, check, factory) give the same message.
fn check_err<S: KindSettings>(settings: S) -> String {
    let checked = settings.check("weighter").unwrap_err().to_string();
    let built = build_err(S::KIND, serde_json::to_value(&settings).unwrap());
    assert_eq!(checked, built, "{}", S::KIND);
    checked
}

#[test]
fn out_of_range_values_are_refused_with_the_messages_of_the_untyped_factories() {
    let q = QLearningSettings::default;
    assert_eq!(
        check_err(QLearningSettings { alpha: 2.0, ..q() }),
        "weighter (kind `q_learning`): alpha = 2 must be in (0, 1]; the paper's discrete experiments use 0.1"
    );
    assert_eq!(
        check_err(QLearningSettings { gamma: -0.1, ..q() }),
        "weighter (kind `q_learning`): gamma = -0.1 must be in [0, 1] (default 0.99)"
    );
    assert_eq!(
        check_err(QLearningSettings { sweeps: 0, ..q() }),
        "weighter (kind `q_learning`): sweeps = 0 would learn nothing; give at least 1"
    );
    assert_eq!(
        check_err(QLearningSettings { eta: 0.0, ..q() }),
        "weighter (kind `q_learning`): eta = 0 must be a positive number (the paper: 1)"
    );
    let l = LspiSettings::default;
    assert_eq!(
        check_err(LspiSettings { gamma: 1.0, ..l() }),
        "weighter (kind `lspi`): gamma = 1 must be in [0, 1) (default 0.99)"
    );
    assert_eq!(
        check_err(LspiSettings { delta: 0.0, ..l() }),
        "weighter (kind `lspi`): delta = 0 must be positive (default 1e-6): it keeps A + δI non-singular"
    );
    assert_eq!(
        check_err(LspiSettings {
            max_iterations: 0,
            ..l()
        }),
        "weighter (kind `lspi`): max_iterations = 0 would evaluate no policy; give at least 1 (default 20)"
    );
    assert_eq!(
        check_err(LspiSettings {
            features: Some(String::new()),
            ..l()
        }),
        "weighter (kind `lspi`): features = \"\" names no node; remove the field for tabular features"
    );
    let r = || RepsSettings::new("onehot");
    assert_eq!(
        check_err(RepsSettings {
            epsilon: 0.0,
            ..r()
        }),
        "weighter (kind `reps`): epsilon = 0 must be a positive KL bound (default 0.5; try 0.1–1.0)"
    );
    assert_eq!(
        check_err(RepsSettings {
            lambda_v: -1.0,
            ..r()
        }),
        "weighter (kind `reps`): lambda_v = -1 must be ≥ 0 (default 1e-6)"
    );
    assert_eq!(
        check_err(RepsSettings {
            discount: Some(1.5),
            ..r()
        }),
        "weighter (kind `reps`): discount = 1.5 must be in (0, 1] (e.g. 0.99 for 100-step episodes)"
    );
    assert_eq!(
        check_err(RepsSettings::new("")),
        "weighter (kind `reps`): value_features = \"\" names no node; name a feature node of the model (e.g. a Fourier basis)"
    );
    let h = || HiRepsSettings::new("onehot");
    assert_eq!(
        check_err(HiRepsSettings {
            kappa: Some(0.5),
            kappa_factor: Some(0.9),
            ..h()
        }),
        "weighter (kind `hireps`): give either kappa (a fixed bound) or kappa_factor (κ = c_κ · H̄_old), not both"
    );
    assert_eq!(
        check_err(HiRepsSettings {
            kappa: Some(-1.0),
            ..h()
        }),
        "weighter (kind `hireps`): kappa = -1 must be a finite entropy bound ≥ 0 (nats)"
    );
    assert_eq!(
        check_err(HiRepsSettings {
            kappa_factor: Some(0.0),
            ..h()
        }),
        "weighter (kind `hireps`): kappa_factor = 0 must be positive (default 0.9)"
    );
    assert_eq!(
        check_err(HiRepsSettings {
            tolerance: 0.0,
            ..h()
        }),
        "weighter (kind `hireps`): tolerance = 0 must be positive (default 1e-6)"
    );
    // `validate`, the older name of the check, says the same.
    assert_eq!(
        QLearningSettings { alpha: 2.0, ..q() }
            .validate("weighter")
            .unwrap_err()
            .to_string(),
        check_err(QLearningSettings { alpha: 2.0, ..q() })
    );
}

#[test]
fn checks_against_the_context_still_run_in_from_settings() {
    let boxed = WeighterContext {
        observation_space: optinf_framework::Space::unbounded(2),
        ..ctx()
    };
    let e = QLearning::from_settings(QLearningSettings::default(), &boxed)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("Discrete observation") && e.contains("Box(2)"),
        "{e}"
    );
    let e = Lspi::from_settings(LspiSettings::default(), &boxed)
        .unwrap_err()
        .to_string();
    assert!(e.contains("tabular features need a Discrete"), "{e}");
    // And the settings' own checks run first.
    let e = Reps::from_settings(RepsSettings::new(""), &ctx())
        .unwrap_err()
        .to_string();
    assert!(e.contains("names no node"), "{e}");
}

/// The serialised defaults of a kind, for its schema's `default`s.
fn defaults(kind: &str) -> Value {
    match kind {
        "q_learning" => serde_json::to_value(QLearningSettings::default()),
        "lspi" => serde_json::to_value(LspiSettings::default()),
        "reps" => serde_json::to_value(RepsSettings::new("x")),
        "hireps" => serde_json::to_value(HiRepsSettings::new("x")),
        other => panic!("no defaults for {other}"),
    }
    .unwrap()
}

#[test]
fn every_weighter_publishes_its_schema() {
    let r = registry();
    assert_eq!(r.weighters().entries().count(), 4);
    for (kind, entry) in r.weighters().entries() {
        let schema = entry.schema.as_ref().unwrap_or_else(|| panic!("{kind}"));
        assert_eq!(schema["properties"]["type"]["const"], json!(kind), "{kind}");
        assert_eq!(schema["additionalProperties"], json!(false), "{kind}");
        let required = schema["required"].as_array().unwrap();
        let want: &[&str] = if kind.ends_with("reps") {
            &["type", "value_features"]
        } else {
            &["type"]
        };
        assert_eq!(required, &want.iter().map(|f| json!(f)).collect::<Vec<_>>());
        let properties = schema["properties"].as_object().unwrap();
        let defaults = defaults(kind);
        for (field, property) in properties {
            if field == "type" {
                continue;
            }
            let description = property["description"].as_str().unwrap_or_default();
            assert!(!description.is_empty(), "{kind}.{field} has no description");
            // A documented default is the one the settings use.
            if let Some(d) = property.get("default") {
                assert_eq!(Some(d), defaults.get(field), "{kind}.{field}");
                assert!(description.contains("Default"), "{kind}.{field}");
            }
        }
        for field in defaults.as_object().unwrap().keys() {
            assert!(properties.contains_key(field), "{kind}: {field}");
        }
    }
}
