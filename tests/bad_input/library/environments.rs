//! Library cases: environments and weighters: unknown kinds, bad settings, bad steps, and grid
//! maps.

use optinf_framework::Action;
use optinf_framework::Space;
use optinf_framework::error::{Error, RegistryError, SpecError};
use optinf_framework::registry::{EnvironmentContext, WeighterContext};
use optinf_framework::rng::seeded;
use serde_json::{Value, json};

use super::registry;
use crate::harness::{LibCase, Res};

pub fn cases() -> Vec<LibCase> {
    vec![
        // --- unknown kinds ---
        LibCase {
            name: "unknown environment kind",
            run: || env("pendlum", json!({})).map(|_| ()),
            expect: |e| {
                matches!(
                    e,
                    Error::Registry(RegistryError::UnknownKind {
                        family: "environment",
                        ..
                    })
                )
            },
            contains: &["`pendlum`", "pendulum", "two_rooms"],
        },
        LibCase {
            name: "unknown weighter kind",
            run: || weighter("lspj", json!({})),
            expect: |e| {
                matches!(
                    e,
                    Error::Registry(RegistryError::UnknownKind {
                        family: "weighter",
                        ..
                    })
                )
            },
            contains: &["`lspj`", "lspi"],
        },
        // --- settings ---
        LibCase {
            name: "environment: negative time step",
            run: || env("pendulum", json!({"dt": -0.1})).map(|_| ()),
            expect: |e| matches!(e, Error::Spec(_)),
            contains: &["environment", "`dt` is -0.1", "> 0"],
        },
        LibCase {
            name: "environment: zero steps per episode",
            run: || env("two_rooms", json!({"steps": 0})).map(|_| ()),
            expect: |e| matches!(e, Error::Spec(_)),
            contains: &["environment", "`steps` is 0", "at least 1"],
        },
        LibCase {
            name: "environment: unknown setting",
            run: || env("pendulum", json!({"max_torqe": 5})).map(|_| ()),
            expect: |e| matches!(e, Error::Spec(SpecError::InvalidParams { .. })),
            contains: &["environment", "unknown field `max_torqe`"],
        },
        LibCase {
            name: "grid: success probability above 1",
            run: || env("two_rooms", json!({"success_prob": 1.5})).map(|_| ()),
            expect: |e| matches!(e, Error::Spec(_)),
            contains: &["success_prob"],
        },
        LibCase {
            name: "weighter: discount outside [0, 1)",
            run: || weighter("lspi", json!({"gamma": 1.5})),
            expect: |e| matches!(e, Error::Spec(_)),
            contains: &["weighter", "gamma = 1.5", "[0, 1)"],
        },
        // --- steps ---
        LibCase {
            name: "action outside its space: environment step",
            run: || grid_step(Action::Discrete(7)),
            expect: |e| matches!(e, Error::Input { .. }),
            contains: &["two_rooms", "action 7 is outside Discrete(4)"],
        },
        LibCase {
            name: "action of the wrong kind: environment step",
            run: || grid_step(Action::Continuous(vec![0.5])),
            expect: |e| matches!(e, Error::Input { .. }),
            contains: &["two_rooms", "discrete action in 0..4"],
        },
        LibCase {
            name: "environment: step before reset",
            run: || {
                let mut e = env("two_rooms", json!({}))?;
                e.step(&Action::Discrete(0), &mut seeded(1, 0)).map(|_| ())
            },
            expect: |e| matches!(e, Error::Input { .. }),
            contains: &["two_rooms", "call reset"],
        },
        // --- grid maps ---
        LibCase {
            name: "grid map: no start",
            run: || grid("...\n..G\n"),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &[
                "environment",
                "map_text",
                "line 2, column 4",
                "without a start `S`",
                "mark exactly one",
            ],
        },
        LibCase {
            name: "grid map: no goal",
            run: || grid("S..\n...\n"),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["without a goal `G`"],
        },
        LibCase {
            name: "grid map: two starts",
            run: || grid("S.S\n..G\n"),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["line 1, column 3", "second start"],
        },
        LibCase {
            name: "grid map: goal walled off",
            run: || grid("S#.\n##G\n"),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["cannot be reached", "open a path"],
        },
        LibCase {
            name: "grid map: unknown character",
            run: || grid("S.x\n..G\n"),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["line 1, column 3", "'x'"],
        },
        LibCase {
            name: "grid map: ragged rows",
            run: || grid("S..\n.G\n"),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["line 2", "same length"],
        },
        LibCase {
            name: "grid map: empty",
            run: || grid("\n\n"),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["map is empty"],
        },
        LibCase {
            name: "grid map: file that does not exist",
            run: || env("grid", json!({"map": "no-such-map.txt"})).map(|_| ()),
            expect: |e| matches!(e, Error::Io { .. }),
            contains: &["no-such-map.txt"],
        },
        LibCase {
            name: "grid map: both a file and a text",
            run: || env("grid", json!({"map": "m.txt", "map_text": "S.G"})).map(|_| ()),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["not both"],
        },
    ]
}

// ---------------------------------------------------------------------------------------------
// Helpers for these cases
// ---------------------------------------------------------------------------------------------

fn env(
    kind: &str,
    params: Value,
) -> optinf_framework::Result<Box<dyn optinf_framework::Environment>> {
    registry().build_environment(
        kind,
        &params,
        &EnvironmentContext {
            place: "environment".into(),
        },
    )
}

fn grid(map: &str) -> Res {
    env("grid", json!({ "map_text": map })).map(|_| ())
}

fn grid_step(action: Action) -> Res {
    let mut e = env("two_rooms", json!({}))?;
    let mut rng = seeded(1, 0);
    e.reset(&mut rng)?;
    e.step(&action, &mut rng).map(|_| ())
}

/// Builds weighter `kind` with `params` for 2 options on Discrete(3) states and Discrete(2)
/// actions.
fn weighter(kind: &str, params: Value) -> Res {
    let ctx = WeighterContext {
        place: "weighter".into(),
        options: 2,
        observation_space: Space::discrete(3),
        action_space: Space::discrete(2),
    };
    registry().build_weighter(kind, &params, &ctx).map(|_| ())
}
