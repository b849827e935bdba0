//! The typed settings of every environment kind: a settings value and the hand-written spec
//! object it stands for build the same environment (the same saved form and the same episodes,
//! to the bit); the settings serialise and parse back to an equal value; an environment's saved
//! form parses into its settings; misspelt fields and invalid ranges are refused with the
//! messages of the untyped factories.

// Test helpers as well as tests may unwrap: a failed unwrap is a failed test (clippy.toml's
// allow-unwrap-in-tests covers only #[test] functions).
#![allow(clippy::unwrap_used)]

use std::fmt::Debug;

use optinf_envs::{
    CorridorsSettings, GridDemoSettings, GridSettings, GridWorld, GridWorldSettings,
    ObstaclesSettings, PendulumDemoSettings, PendulumSettings, TwoRoomsSettings,
};
use optinf_framework::Registry;
use optinf_framework::conformance::environment::sample_action;
use optinf_framework::env::Environment;
use optinf_framework::registry::EnvironmentContext;
use optinf_framework::rng::seeded;
use optinf_framework::settings::KindSettings;
use serde_json::{Value, json};

fn registry() -> Registry {
    let mut r = Registry::new();
    optinf_envs::register(&mut r).unwrap();
    r
}

fn ctx() -> EnvironmentContext {
    EnvironmentContext {
        place: "environment".into(),
    }
}

/// The observations and rewards of one episode, as bits.
fn episode(env: &mut dyn Environment, seed: u64) -> Vec<u64> {
    let mut rng = seeded(seed, 1);
    let mut actions = seeded(seed, 2);
    let mut out: Vec<u64> = env
        .reset(&mut rng)
        .unwrap()
        .iter()
        .map(|v| v.to_bits())
        .collect();
    loop {
        let a = sample_action(&env.action_space(), &mut actions);
        let s = env.step(&a, &mut rng).unwrap();
        out.extend(s.observation.iter().map(|v| v.to_bits()));
        out.push(s.reward.to_bits());
        if s.terminated || s.truncated {
            return out;
        }
    }
}

fn round_trip<S: serde::Serialize + serde::de::DeserializeOwned + PartialEq + Debug>(
    settings: &S,
) -> Value {
    let value = serde_json::to_value(settings).unwrap();
    let back: S = serde_json::from_value(value.clone()).unwrap();
    assert_eq!(&back, settings, "{value}");
    value
}

fn case<S: KindSettings + PartialEq + Debug>(typed: S, hand: Value) -> &'static str {
    let r = registry();
    let mut a = r.build_environment(S::KIND, &hand, &ctx()).unwrap();
    let mut b = r
        .build_environment(S::KIND, &round_trip(&typed), &ctx())
        .unwrap();
    assert_eq!(a.to_spec(), b.to_spec(), "{}", S::KIND);
    assert_eq!(
        episode(a.as_mut(), 5),
        episode(b.as_mut(), 5),
        "{}",
        S::KIND
    );
    let saved: S = serde_json::from_value(a.to_spec())
        .unwrap_or_else(|e| panic!("{}: {} does not parse: {e}", S::KIND, a.to_spec()));
    let mut c = r
        .build_environment(S::KIND, &round_trip(&saved), &ctx())
        .unwrap();
    assert_eq!(c.to_spec(), a.to_spec(), "{}", S::KIND);
    assert_eq!(
        episode(c.as_mut(), 6),
        episode(a.as_mut(), 6),
        "{}",
        S::KIND
    );
    S::KIND
}

#[test]
fn environment_settings_build_what_the_hand_written_objects_build() {
    let mut covered = vec![
        case(PendulumSettings::default(), json!({})),
        case(
            PendulumSettings {
                mass: 8.0,
                start_std: 0.1,
                steps: 30,
                ..PendulumSettings::default()
            },
            json!({"mass": 8.0, "start_std": 0.1, "steps": 30}),
        ),
        case(
            GridWorldSettings {
                steps: 25,
                ..GridWorldSettings::from_text("S..\n.#.\n..G")
            },
            json!({"map_text": "S..\n.#.\n..G", "steps": 25}),
        ),
        case(TwoRoomsSettings::default(), json!({})),
        case(
            CorridorsSettings(GridSettings {
                success_prob: 0.6,
                ..GridSettings::default()
            }),
            json!({"success_prob": 0.6}),
        ),
        case(
            ObstaclesSettings::from(GridSettings {
                steps: 40,
                ..GridSettings::default()
            }),
            json!({"steps": 40}),
        ),
    ];
    covered.sort_unstable();
    covered.dedup();
    assert_eq!(covered, registry().environments().known());
}

#[test]
fn a_grid_map_file_round_trips() {
    let dir = std::env::temp_dir().join(format!("optinf-typed-grid-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("map.txt");
    std::fs::write(&path, "S.#\n...\n#.G\n").unwrap();
    case(
        GridWorldSettings::from_file(&path),
        json!({"map": path.display().to_string()}),
    );
    let from_settings = GridWorld::from_settings(GridWorldSettings::from_file(&path), "env");
    assert_eq!(from_settings.unwrap().map().cells(), 9);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn every_environment_publishes_its_schema() {
    let r = registry();
    for (kind, entry) in r.environments().entries() {
        let schema = entry.schema.as_ref().unwrap_or_else(|| panic!("{kind}"));
        assert_eq!(schema["properties"]["type"]["const"], json!(kind), "{kind}");
        let properties = schema["properties"].as_object().unwrap();
        assert!(properties.contains_key("steps"), "{kind}: {schema}");
        for (field, property) in properties {
            assert!(
                field == "type"
                    || property["description"]
                        .as_str()
                        .is_some_and(|d| !d.is_empty()),
                "{kind}.{field} has no description"
            );
        }
    }
}

#[test]
fn demonstrator_settings_round_trip() {
    round_trip(&PendulumDemoSettings::default());
    round_trip(&GridDemoSettings { epsilon: 0.3 });
}

#[test]
fn misspelt_fields_and_invalid_ranges_are_refused_as_before() {
    let r = registry();
    let err = |kind: &str, params: Value| {
        r.build_environment(kind, &params, &ctx())
            .err()
            .unwrap()
            .to_string()
    };
    let e = err("pendulum", json!({"max_torqe": 1.0}));
    assert!(
        e.contains("environment (kind `pendulum`)")
            && e.contains("unknown field `max_torqe`")
            && e.contains("`max_torque`"),
        "{e}"
    );
    assert_eq!(
        err("pendulum", json!({"substeps": 0})),
        "environment: `substeps` is 0 but must be at least 1 (kind `pendulum`)"
    );
    assert_eq!(
        err("two_rooms", json!({"success_prob": 1.5})),
        "environment: `success_prob` is 1.5 but must be a probability in [0, 1]"
    );
    assert_eq!(
        err("grid", json!({})),
        "environment: kind `grid` needs `map` (a map file) or `map_text` (the map itself); the built-in maps are the kinds two_rooms, corridors and obstacles"
    );
    assert_eq!(
        err("grid", json!({"map": "a.txt", "map_text": "S.G"})),
        "environment: give either `map` (a file) or `map_text`, not both"
    );
    // The typed settings run the same checks.
    assert_eq!(
        PendulumSettings {
            substeps: 0,
            ..PendulumSettings::default()
        }
        .check("environment")
        .unwrap_err()
        .to_string(),
        "environment: `substeps` is 0 but must be at least 1 (kind `pendulum`)"
    );
}
