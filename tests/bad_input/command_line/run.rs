//! Command-line cases: `optinf run` and `optinf plot`.

use crate::harness::CliCase;

/// A valid imitation experiment spec.
const EXP_OK: &str = r#"{"name": "bad-input", "environment": {"type": "two_rooms"}, "data": {"type": "demonstrator", "episodes": 1}, "model": {"options": 2, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}}, "seeds": 1, "evaluation": {"rollouts": 1}}"#;

pub fn cases() -> Vec<CliCase> {
    vec![
        // --- optinf run / plot ---
        CliCase {
            name: "run: experiment spec that does not exist",
            files: &[],
            args: &["run", "nope.json", "--out", "run"],
            contains: &["nope.json", "No such file"],
        },
        CliCase {
            name: "run: malformed experiment spec",
            files: &[("exp.json", r#"{"name": "x",,}"#)],
            args: &["run", "exp.json", "--out", "run"],
            contains: &["exp.json", "line 1, column 14", "key must be a string"],
        },
        CliCase {
            name: "run: unknown field",
            files: &[(
                "exp.json",
                r#"{"name": "bad-input", "environment": {"type": "two_rooms"}, "data": {"type": "demonstrator", "episodes": 1}, "model": {}, "sedes": 3}"#,
            )],
            args: &["run", "exp.json", "--out", "run"],
            contains: &["exp.json", "unknown field `sedes`", "seeds"],
        },
        CliCase {
            name: "run: sweep path that names no setting",
            files: &[(
                "exp.json",
                r#"{"name": "bad-input", "environment": {"type": "two_rooms"}, "data": {"type": "demonstrator", "episodes": 1}, "model": {"options": 2, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}}, "sweep": {"name": "k", "path": "model/options", "values": [1, 2]}}"#,
            )],
            args: &["run", "exp.json", "--out", "run"],
            contains: &[
                "exp.json",
                "sweep.path",
                "`model/options`",
                "JSON pointer such as /model/options",
            ],
        },
        CliCase {
            name: "run: zero seeds",
            files: &[(
                "exp.json",
                r#"{"name": "bad-input", "environment": {"type": "two_rooms"}, "data": {"type": "demonstrator", "episodes": 1}, "model": {}, "seeds": 0}"#,
            )],
            args: &["run", "exp.json", "--out", "run"],
            contains: &["exp.json", "seeds", "a count ≥ 1"],
        },
        CliCase {
            name: "run: seeds that are not whole numbers",
            files: &[(
                "exp.json",
                r#"{"name": "bad-input", "environment": {"type": "two_rooms"}, "data": {"type": "demonstrator", "episodes": 1}, "model": {}, "seeds": 2.5}"#,
            )],
            args: &["run", "exp.json", "--out", "run"],
            contains: &["exp.json", "field `seeds`", "2.5", "whole number"],
        },
        CliCase {
            name: "run: unknown environment kind",
            files: &[(
                "exp.json",
                r#"{"name": "bad-input", "environment": {"type": "two_room"}, "data": {"type": "demonstrator", "episodes": 1}, "model": {"options": 2, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}}}"#,
            )],
            args: &["run", "exp.json", "--out", "run"],
            contains: &["exp.json", "`two_room`", "known kinds", "two_rooms"],
        },
        CliCase {
            name: "run: grid map without a start",
            files: &[(
                "exp.json",
                r#"{"name": "bad-input", "environment": {"type": "grid", "map_text": "...\n..G"}, "data": {"type": "demonstrator", "episodes": 1}, "model": {"options": 2, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}}}"#,
            )],
            args: &["run", "exp.json", "--out", "run"],
            contains: &[
                "exp.json",
                "environment",
                "without a start `S`",
                "mark exactly one",
            ],
        },
        CliCase {
            name: "run: model with zero options",
            files: &[(
                "exp.json",
                r#"{"name": "bad-input", "environment": {"type": "two_rooms"}, "data": {"type": "demonstrator", "episodes": 1}, "model": {"options": 0, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}}}"#,
            )],
            args: &["run", "exp.json", "--out", "run"],
            contains: &["exp.json", "variant main: model", "at least one"],
        },
        CliCase {
            name: "run: model with an unknown field",
            files: &[(
                "exp.json",
                r#"{"name": "bad-input", "environment": {"type": "two_rooms"}, "data": {"type": "demonstrator", "episodes": 1}, "model": {"options": 2, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}, "em": {"iters": 3}}}"#,
            )],
            args: &["run", "exp.json", "--out", "run"],
            contains: &["exp.json", "model", "em", "unknown field `iters`"],
        },
        CliCase {
            name: "run: --resume of a folder that does not exist",
            files: &[("exp.json", EXP_OK)],
            args: &["run", "exp.json", "--resume", "--out", "nowhere"],
            contains: &["nowhere", "not a run folder", "optinf run"],
        },
        CliCase {
            name: "run: --resume without --out",
            files: &[("exp.json", EXP_OK)],
            args: &["run", "exp.json", "--resume"],
            contains: &["--resume", "--out DIR"],
        },
        CliCase {
            name: "run: --out exists",
            files: &[("exp.json", EXP_OK), ("run/x", "")],
            args: &["run", "exp.json", "--out", "run"],
            contains: &["run", "already exists", "--force"],
        },
        CliCase {
            name: "run: data file that does not exist",
            files: &[(
                "exp.json",
                r#"{"name": "bad-input", "environment": {"type": "two_rooms"}, "data": {"type": "file", "path": "missing-demos.json"}, "model": {"options": 2, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}}, "evaluation": {"rollouts": 1}}"#,
            )],
            args: &["run", "exp.json", "--out", "run"],
            contains: &["missing-demos.json", "No such file"],
        },
        CliCase {
            name: "plot: not a run folder",
            files: &[("empty/x", "")],
            args: &["plot", "empty"],
            contains: &["empty", "not a run folder", "spec.json"],
        },
    ]
}
