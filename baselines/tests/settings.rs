//! The typed baseline spec: a `BaselineSpec` value and the hand-written `"baseline"` object it
//! stands for run the same baseline (the same steps, returns, options and diagnostics, to the
//! bit); the spec and its groups serialise and parse back to equal values; misspelt fields and
//! invalid ranges are refused with today's messages; its JSON Schema describes every field,
//! accepts the baseline objects of the checked-in comparison and refuses what `from_json`
//! refuses.

// Test helpers as well as tests may unwrap: a failed unwrap is a failed test (clippy.toml's
// allow-unwrap-in-tests covers only #[test] functions).
#![allow(clippy::unwrap_used)]

use std::fmt::Debug;
use std::path::Path;

use optinf_baselines::{
    BaselineRun, BaselineSpec, LCutSettings, LearnerSettings, OptionQInit, QCutSettings,
    ReplayMethod, ReplaySettings, run_baseline,
};
use optinf_envs::GridWorld;
use serde_json::{Value, json};

fn round_trip<S: serde::Serialize + serde::de::DeserializeOwned + PartialEq + Debug>(
    settings: &S,
) -> Value {
    let value = serde_json::to_value(settings).unwrap();
    let back: S = serde_json::from_value(value.clone()).unwrap();
    assert_eq!(&back, settings, "{value}");
    value
}

/// A run as bits: steps, returns, options and diagnostics.
type Bits = (Vec<usize>, Vec<u64>, Value, Vec<(String, u64)>);

/// A run as bits.
fn bits(run: &BaselineRun) -> Bits {
    (
        run.steps_to_goal.clone(),
        run.returns.iter().map(|r| r.to_bits()).collect(),
        serde_json::to_value(&run.options).unwrap(),
        run.diagnostics
            .iter()
            .map(|(k, v)| (k.clone(), v.to_bits()))
            .collect(),
    )
}

/// Runs the typed spec and the hand-written object; returns the kind and the options found.
fn case(typed: BaselineSpec, hand: Value) -> (&'static str, usize) {
    let from_hand = BaselineSpec::from_json(&hand).unwrap();
    assert_eq!(from_hand, typed, "{hand}");
    let round = round_trip(&typed);
    assert_eq!(BaselineSpec::from_json(&round).unwrap(), typed, "{round}");
    let world = GridWorld::named("two_rooms").unwrap();
    let a = run_baseline(&typed, &world, 6, 11).unwrap();
    let b = run_baseline(&from_hand, &world, 6, 11).unwrap();
    assert_eq!(bits(&a), bits(&b), "{}", typed.kind());
    (typed.kind(), a.options.len())
}

#[test]
fn typed_specs_run_what_the_hand_written_objects_run() {
    let results = [
        case(BaselineSpec::q_learning(), json!({"type": "q_learning"})),
        case(
            BaselineSpec::QLearning {
                learner: LearnerSettings {
                    alpha: 0.2,
                    epsilon: 0.05,
                    q0: 1.0,
                    ..LearnerSettings::default()
                },
            },
            json!({"type": "q_learning", "learner": {"alpha": 0.2, "epsilon": 0.05, "q0": 1.0}}),
        ),
        case(BaselineSpec::q_cut(), json!({"type": "q_cut"})),
        case(
            BaselineSpec::QCut {
                learner: LearnerSettings {
                    gamma: 0.95,
                    ..LearnerSettings::default()
                },
                replay: ReplaySettings {
                    method: ReplayMethod::ReverseSweeps,
                    n_sweeps: 5,
                    ..ReplaySettings::default()
                },
                cut: QCutSettings {
                    k_cut: 1,
                    n_opt_max: 2,
                    segmented: false,
                    replay_episodes: Some(3),
                    ..QCutSettings::default()
                },
            },
            json!({
                "type": "q_cut",
                "learner": {"gamma": 0.95},
                "replay": {"method": "reverse_sweeps", "n_sweeps": 5},
                "cut": {"k_cut": 1, "n_opt_max": 2, "segmented": false, "replay_episodes": 3}
            }),
        ),
        case(BaselineSpec::l_cut(), json!({"type": "l_cut"})),
        case(
            BaselineSpec::LCut {
                learner: LearnerSettings {
                    intra_option: true,
                    option_q_init: OptionQInit::Q0,
                    ..LearnerSettings::default()
                },
                replay: ReplaySettings {
                    gamma_o: 0.8,
                    ..ReplaySettings::default()
                },
                cut: LCutSettings {
                    t_o: 2,
                    t_p: 0.1,
                    goal_exclusion_hops: 1,
                    ..LCutSettings::default()
                },
            },
            json!({
                "type": "l_cut",
                "learner": {"intra_option": true, "option_q_init": "q0"},
                "replay": {"gamma_o": 0.8},
                "cut": {"t_o": 2, "t_p": 0.1, "goal_exclusion_hops": 1}
            }),
        ),
    ];
    println!("kind, options found: {results:?}");
    let mut kinds: Vec<&str> = results.iter().map(|(k, _)| *k).collect();
    kinds.sort_unstable();
    kinds.dedup();
    assert_eq!(kinds, ["l_cut", "q_cut", "q_learning"]);
    // The comparison covers option discovery, not only the flat learner.
    for kind in ["q_cut", "l_cut"] {
        assert!(
            results.iter().any(|(k, n)| *k == kind && *n > 0),
            "{kind} found no option: {results:?}"
        );
    }
}

#[test]
fn the_groups_round_trip_with_every_field_written() {
    let learner = round_trip(&LearnerSettings::default());
    assert_eq!(learner.as_object().unwrap().len(), 9);
    round_trip(&ReplaySettings {
        method: ReplayMethod::ReverseSweeps,
        ..ReplaySettings::default()
    });
    let cut = round_trip(&QCutSettings::default());
    assert_eq!(cut["replay_episodes"], Value::Null);
    round_trip(&LCutSettings {
        neighbour_suppression: false,
        ..LCutSettings::default()
    });
    assert_eq!(
        round_trip(&BaselineSpec::l_cut())["cut"]["t_p"],
        json!(0.25)
    );
}

fn err(value: Value) -> String {
    BaselineSpec::from_json(&value).unwrap_err().to_string()
}

#[test]
fn misspelt_fields_are_refused_naming_the_field() {
    assert_eq!(
        err(json!({"type": "q_cut", "alpha": 0.1})),
        "baseline (kind `q_cut`): unknown field `alpha`, expected one of `learner`, `replay`, `cut`; known types: q_learning, q_cut, l_cut"
    );
    assert_eq!(
        err(json!({"type": "q_learning", "learner": {"alpah": 0.1}})),
        "baseline (kind `q_learning`): unknown field `alpah`, expected one of `alpha`, `gamma`, `epsilon`, `q0`, `k_max`, `t_max`, `update_primitives_inside_options`, `intra_option`, `option_q_init`; known types: q_learning, q_cut, l_cut"
    );
    assert_eq!(
        err(json!({"type": "z_cut"})),
        "baseline (kind `z_cut`): unknown variant `z_cut`, expected one of `q_learning`, `q_cut`, `l_cut`; known types: q_learning, q_cut, l_cut"
    );
    for (bad, field) in [
        (json!({"type": "q_cut", "cut": {"qmin": 5}}), "qmin"),
        (
            json!({"type": "l_cut", "replay": {"metod": "reverse_sweeps"}}),
            "metod",
        ),
        (json!({"type": "l_cut", "cut": {"q_min": 3}}), "q_min"),
        (json!({"type": "q_learning", "replay": {}}), "replay"),
    ] {
        let e = err(bad.clone());
        assert!(
            e.contains(&format!("unknown field `{field}`")),
            "{bad}: {e}"
        );
    }
}

#[test]
fn out_of_range_values_are_refused_with_todays_messages() {
    let cases = [
        (
            json!({"type": "l_cut", "cut": {"t_p": 2}}),
            "baseline.l_cut.cut.t_p: 2 must be a ratio in (0, 1] (default 0.25)",
        ),
        (
            json!({"type": "l_cut", "cut": {"h_max": 1}}),
            "baseline.l_cut.cut.h_max: 1 must be at least 2 transitions (default 1000)",
        ),
        (
            json!({"type": "q_cut", "cut": {"n_min_fraction": 0.6}}),
            "baseline.q_cut.cut.n_min_fraction: 0.6 must be in [0, 0.5] (default 0.05)",
        ),
        (
            json!({"type": "q_cut", "cut": {"replay_episodes": 0}}),
            "baseline.q_cut.cut.replay_episodes: 0 episodes leave nothing to replay; give at least 1, or null for the whole history",
        ),
        (
            json!({"type": "q_learning", "learner": {"alpha": 0}}),
            "baseline.q_learning.learner.alpha: 0 must be in (0, 1] (default 0.1)",
        ),
        (
            json!({"type": "q_cut", "learner": {"epsilon": -0.5}}),
            "baseline.q_cut.learner.epsilon: -0.5 must be a probability in [0, 1] (default 0.1)",
        ),
        (
            json!({"type": "q_cut", "replay": {"gamma_o": 1}}),
            "baseline.q_cut.replay.gamma_o: 1 must be in (0, 1) so that shorter paths to the target win (default 0.9)",
        ),
        (
            json!({"type": "l_cut", "replay": {"vi_max_sweeps": 0}}),
            "baseline.l_cut.replay.vi_max_sweeps: give at least 1 (default 10000)",
        ),
    ];
    for (bad, want) in cases {
        assert_eq!(err(bad.clone()), want);
        // The typed value (which serde accepts) fails `validate` and `run_baseline` alike.
        let spec: BaselineSpec = serde_json::from_value(bad).unwrap();
        assert_eq!(spec.validate().unwrap_err().to_string(), want);
        let world = GridWorld::named("two_rooms").unwrap();
        assert_eq!(
            run_baseline(&spec, &world, 1, 0).unwrap_err().to_string(),
            want
        );
    }
}

/// Every object schema under `schema` (the variants and the groups): its properties all have
/// descriptions, it refuses unknown fields, and its defaults are `defaults`' values.
fn check_object(schema: &Value, defaults: &Value, at: &str) {
    assert_eq!(schema["type"], "object", "{at}");
    assert_eq!(schema["additionalProperties"], json!(false), "{at}");
    let properties = schema["properties"].as_object().unwrap();
    for (field, property) in properties {
        let here = format!("{at}.{field}");
        if field == "type" {
            continue;
        }
        let description = property["description"].as_str().unwrap_or_default();
        assert!(!description.is_empty(), "{here} has no description");
        assert!(
            !description.contains("[`"),
            "{here}: a rustdoc link in {description}"
        );
        let default = &defaults[field.as_str()];
        if let Some(d) = property.get("default") {
            assert_eq!(d, default, "{here}");
        }
        if property.get("properties").is_some() {
            check_object(property, default, &here);
        }
    }
    for field in defaults.as_object().unwrap().keys() {
        assert!(properties.contains_key(field), "{at}: {field}");
    }
}

#[test]
fn the_schema_describes_every_field_of_every_kind() {
    let schema = BaselineSpec::schema();
    assert!(schema.get("$schema").is_none());
    let variants = schema["oneOf"].as_array().unwrap();
    let mut kinds = Vec::new();
    for v in variants {
        let kind = v["properties"]["type"]["const"].as_str().unwrap();
        kinds.push(kind);
        assert_eq!(v["required"], json!(["type"]), "{kind}");
        assert!(
            !v["description"].as_str().unwrap_or_default().is_empty(),
            "{kind}"
        );
        let defaults = serde_json::to_value(match kind {
            "q_learning" => BaselineSpec::q_learning(),
            "q_cut" => BaselineSpec::q_cut(),
            "l_cut" => BaselineSpec::l_cut(),
            other => panic!("unknown kind {other}"),
        })
        .unwrap();
        check_object(v, &defaults, kind);
    }
    assert_eq!(kinds, ["q_learning", "q_cut", "l_cut"]);
}

/// The baseline objects of the checked-in comparison spec.
fn checked_in_baselines() -> Vec<Value> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../experiments/compare-grid.json");
    let spec: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    spec["methods"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|m| m.get("baseline").cloned())
        .collect()
}

#[test]
fn the_schema_accepts_what_from_json_accepts_and_refuses_the_rest() {
    let validator = jsonschema::validator_for(&BaselineSpec::schema()).unwrap();
    let shipped = checked_in_baselines();
    assert!(shipped.len() >= 3, "{shipped:?}");
    let typed = [
        BaselineSpec::q_learning(),
        BaselineSpec::q_cut(),
        BaselineSpec::l_cut(),
    ]
    .map(|s| serde_json::to_value(s).unwrap());
    for good in shipped.iter().chain(&typed) {
        BaselineSpec::from_json(good).unwrap();
        let errors: Vec<String> = validator.iter_errors(good).map(|e| e.to_string()).collect();
        assert!(errors.is_empty(), "{good}: {errors:?}");
    }
    for bad in [
        json!({"type": "q_cut", "alpha": 0.1}),
        json!({"type": "q_cut", "cut": {"qmin": 5}}),
        json!({"type": "q_learning", "replay": {}}),
        json!({"type": "z_cut"}),
        json!({"cut": {}}),
        json!({"type": "l_cut", "cut": {"t_p": 2}}),
        json!({"type": "l_cut", "cut": {"h_max": 1}}),
        json!({"type": "q_cut", "learner": {"alpha": 0}}),
        json!({"type": "q_cut", "replay": {"method": "forward"}}),
    ] {
        assert!(BaselineSpec::from_json(&bad).is_err(), "{bad}");
        assert!(!validator.is_valid(&bad), "the schema accepts {bad}");
    }
}
