//! Library cases: experiment specs (`optinf run`'s input), refused before any work.

use std::path::PathBuf;

use optinf::experiment::RunOptions;
use optinf_framework::error::{Error, SpecError};
use serde_json::{Value, json};

use super::{base, file, with, without};
use crate::harness::{LibCase, Res, scratch};

pub fn cases() -> Vec<LibCase> {
    vec![
        LibCase {
            name: "experiment: NaN is not JSON",
            run: || {
                let text = imitation()
                    .to_string()
                    .replace("\"rollouts\":1", "\"rollouts\":NaN");
                let p = file("exp-nan.json", &text);
                optinf::experiment::read_spec(&p, false).map(|_| ())
            },
            expect: |e| matches!(e, Error::Json { line: 1, .. }),
            contains: &[
                "exp-nan.json: line 1, column",
                "`NaN` is not a number in JSON",
            ],
        },
        LibCase {
            name: "experiment: unknown field",
            run: || {
                let mut s = imitation();
                s["sede"] = json!(1);
                experiment("exp-extra.json", s)
            },
            expect: |e| matches!(e, Error::Json { .. }),
            contains: &["exp-extra.json", "unknown field `sede`"],
        },
        LibCase {
            name: "experiment: zero seeds",
            run: || experiment("exp-seeds.json", with(imitation(), "/seeds", json!(0))),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { place, .. }) if place == "seeds"),
            contains: &["exp-seeds.json", "seeds", "a count ≥ 1"],
        },
        LibCase {
            name: "experiment: negative seed",
            run: || experiment("exp-neg.json", with(imitation(), "/seeds", json!([0, -1]))),
            expect: |e| matches!(e, Error::Json { .. }),
            contains: &["exp-neg.json", "field `seeds`", "whole numbers ≥ 0"],
        },
        LibCase {
            name: "experiment: imitation without data",
            run: || experiment("exp-nodata.json", without(imitation(), "data")),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { place, .. }) if place == "data"),
            contains: &["exp-nodata.json", "\"type\": \"demonstrator\""],
        },
        LibCase {
            name: "experiment: reinforcement without a weighter",
            run: || {
                experiment(
                    "exp-rl.json",
                    with(imitation(), "/kind", json!("reinforcement")),
                )
            },
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { place, .. }) if place == "weighter"),
            contains: &["exp-rl.json", "lspi", "optinf list"],
        },
        LibCase {
            name: "experiment: RL loop with zero episodes",
            run: || {
                let mut s = with(imitation(), "/kind", json!("reinforcement"));
                s["weighter"] = json!({"type": "lspi"});
                s["rl"] = json!({"iterations": 3, "episodes": 0});
                experiment("exp-rl0.json", s)
            },
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["exp-rl0.json", "episodes must be at least 1"],
        },
        LibCase {
            name: "experiment: RL restarts that learn as long as the run",
            run: || {
                let mut s = with(imitation(), "/kind", json!("reinforcement"));
                s["weighter"] = json!({"type": "lspi"});
                s["rl"] = json!({"iterations": 3, "episodes": 2, "restarts": {"candidates": 2, "iterations": 3}});
                experiment("exp-restarts.json", s)
            },
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { place, .. }) if place == "rl.restarts.iterations"),
            contains: &["exp-restarts.json", "below rl.iterations = 3"],
        },
        LibCase {
            name: "experiment: RL restarts with pruning",
            run: || {
                let mut s = with(imitation(), "/kind", json!("reinforcement"));
                s["weighter"] = json!({"type": "lspi"});
                s["model"]["options"] = json!({"auto": {"max": 4, "strategy": "prune_merge"}});
                s["rl"] = json!({"iterations": 3, "episodes": 2, "restarts": {"candidates": 2, "iterations": 1, "window": 1}});
                experiment("exp-restarts-prune.json", s)
            },
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { place, .. }) if place == "rl.restarts"),
            contains: &[
                "exp-restarts-prune.json",
                "cannot be combined",
                "remove one",
            ],
        },
        LibCase {
            name: "experiment: sweep with a misspelt field",
            run: || {
                let mut s = imitation();
                s["sweep"] = json!({"name": "options", "pth": "/model/options", "values": [1, 2]});
                experiment("exp-sweep-field.json", s)
            },
            expect: |e| matches!(e, Error::Json { .. }),
            contains: &["exp-sweep-field.json", "sweep", "unknown field `pth`"],
        },
        LibCase {
            name: "experiment: sweep labels of the wrong count",
            run: || {
                let mut s = imitation();
                s["sweep"] = json!({"name": "options", "path": "/model/options", "values": [1, 2], "labels": ["one"]});
                experiment("exp-labels.json", s)
            },
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["exp-labels.json", "1 labels for 2 values"],
        },
        LibCase {
            name: "experiment: sweep path that names no setting",
            run: || {
                let mut s = imitation();
                s["sweep"] = json!({"name": "options", "path": "/model/optoins", "values": [1, 2]});
                let dir = scratch("sweep-path");
                run_experiment("exp-path.json", s, false, Some(dir.join("run")))
            },
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { place, .. }) if place == "sweep.path"),
            contains: &["exp-path.json", "/model/optoins", "JSON pointer"],
        },
        LibCase {
            name: "experiment: a variant that does not build",
            run: || {
                let mut s = imitation();
                s["sweep"] = json!({"name": "options", "path": "/model/options", "values": [2, 0]});
                let dir = scratch("sweep-zero");
                run_experiment("exp-zero.json", s, false, Some(dir.join("run")))
            },
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { place, .. }) if place == "options"),
            contains: &["exp-zero.json", "variant options-0", "at least one"],
        },
        LibCase {
            name: "experiment: --resume of a folder that does not exist",
            run: || {
                let dir = scratch("resume");
                run_experiment(
                    "exp-resume.json",
                    imitation(),
                    true,
                    Some(dir.join("nowhere")),
                )
            },
            expect: |e| matches!(e, Error::Input { .. }),
            contains: &["nowhere", "not a run folder"],
        },
    ]
}

// ---------------------------------------------------------------------------------------------
// Helpers for these cases
// ---------------------------------------------------------------------------------------------

fn experiment(name: &str, spec: Value) -> Res {
    let p = file(name, &spec.to_string());
    optinf::experiment::read_spec(&p, false).map(|_| ())
}

/// Runs an experiment spec (which must fail before any work).
fn run_experiment(name: &str, spec: Value, resume: bool, out: Option<PathBuf>) -> Res {
    let p = file(name, &spec.to_string());
    let options = RunOptions {
        out,
        resume,
        ..RunOptions::default()
    };
    optinf::experiment::run(&p, &options).map(|_| ())
}

/// A minimal valid imitation experiment on the two-rooms grid.
fn imitation() -> Value {
    json!({
        "name": "bad-input",
        "environment": {"type": "two_rooms"},
        "data": {"type": "demonstrator", "episodes": 1},
        "model": base(),
        "seeds": 1,
        "evaluation": {"rollouts": 1}
    })
}
