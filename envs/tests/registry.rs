//! `register` adds every environment kind; specs round-trip through `to_spec`.

use optinf_framework::conformance::environment::sample_action;
use optinf_framework::env::Environment;
use optinf_framework::registry::{EnvironmentContext, Registry};
use optinf_framework::rng::seeded;
use serde_json::{Value, json};

fn registry() -> Registry {
    let mut r = Registry::new();
    optinf_envs::register(&mut r).expect("register the built-in environments");
    r
}

fn ctx() -> EnvironmentContext {
    EnvironmentContext {
        place: "environment".into(),
    }
}

#[test]
fn every_kind_is_registered_with_a_summary() {
    let reg = registry();
    assert_eq!(
        reg.environments().known(),
        vec!["corridors", "grid", "obstacles", "pendulum", "two_rooms"]
    );
    for (kind, entry) in reg.environments().entries() {
        assert!(
            !entry.summary.is_empty() && !entry.summary.contains('\n'),
            "{kind}"
        );
    }
    // Registering twice is a typed error, not a panic.
    let mut reg = registry();
    assert!(optinf_envs::register(&mut reg).is_err());
}

fn episode(env: &mut dyn Environment, seed: u64) -> Vec<(Vec<f64>, f64)> {
    let mut rng = seeded(seed, 1);
    let mut actions = seeded(seed, 2);
    let mut out = vec![(env.reset(&mut rng).expect("reset"), 0.0)];
    loop {
        let a = sample_action(&env.action_space(), &mut actions);
        let s = env.step(&a, &mut rng).expect("a valid action");
        out.push((s.observation, s.reward));
        if s.terminated || s.truncated {
            return out;
        }
    }
}

#[test]
fn to_spec_rebuilds_an_identical_environment() {
    let reg = registry();
    let cases = [
        (
            "pendulum",
            json!({"mass": 8.0, "start_std": 0.1, "steps": 30}),
        ),
        ("two_rooms", json!({})),
        ("corridors", json!({"success_prob": 0.6})),
        ("obstacles", json!({"steps": 40})),
        ("grid", json!({"map_text": "S..\n.#.\n..G", "steps": 25})),
    ];
    for (kind, params) in cases {
        let mut a = reg.build_environment(kind, &params, &ctx()).unwrap();
        let spec = a.to_spec();
        assert!(
            spec.is_object() && spec.get("type").is_none(),
            "{kind}: {spec}"
        );
        let mut b = reg.build_environment(kind, &spec, &ctx()).unwrap();
        assert_eq!(b.to_spec(), spec, "{kind}");
        assert_eq!(episode(a.as_mut(), 9), episode(b.as_mut(), 9), "{kind}");
    }
}

#[test]
fn bad_parameters_are_typed_errors_naming_the_field() {
    let reg = registry();
    let cases: [(&str, Value, &str); 5] = [
        ("pendulum", json!({"lenght": 1.0}), "unknown field `lenght`"),
        ("pendulum", json!({"mass": "heavy"}), "field `mass`"),
        ("pendulum", json!({"max_torque": -1.0}), "max_torque"),
        (
            "two_rooms",
            json!({"map_text": "SG"}),
            "unknown field `map_text`",
        ),
        ("grid", json!({"success_prob": 0.5}), "needs `map`"),
    ];
    for (kind, params, fragment) in cases {
        let err = reg
            .build_environment(kind, &params, &ctx())
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(fragment) && err.contains("environment"),
            "{kind}: {err}"
        );
    }
}
