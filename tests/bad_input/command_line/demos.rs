//! Command-line cases: `optinf demos`.

use crate::harness::CliCase;

pub fn cases() -> Vec<CliCase> {
    vec![
        // --- optinf demos ---
        CliCase {
            name: "demos: grid map file without a start",
            files: &[("map.txt", "....\n...G\n")],
            args: &[
                "demos",
                "--env",
                "grid",
                "--env-params",
                r#"{"map": "map.txt"}"#,
                "--out",
                "d.json",
            ],
            contains: &[
                "map file map.txt",
                "line 2, column 5",
                "without a start `S`",
            ],
        },
        CliCase {
            name: "demos: malformed --env-params",
            files: &[],
            args: &[
                "demos",
                "--env",
                "pendulum",
                "--env-params",
                "{steps: 3}",
                "--out",
                "d.json",
            ],
            contains: &["--env-params", "line 1, column 2"],
        },
        CliCase {
            name: "demos: unknown environment kind",
            files: &[],
            args: &["demos", "--env", "pendlum", "--out", "d.json"],
            contains: &["`pendlum`", "known kinds", "pendulum"],
        },
        CliCase {
            name: "demos: unknown demonstrator setting",
            files: &[],
            args: &[
                "demos",
                "--env",
                "pendulum",
                "--settings",
                r#"{"noise": 1}"#,
                "--out",
                "d.json",
            ],
            contains: &[
                "--settings",
                "demonstrator",
                "unknown field `noise`",
                "noise_std",
            ],
        },
    ]
}
