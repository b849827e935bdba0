//! Command-line cases: `optinf score`.

use crate::harness::CliCase;

/// `optinf score` of `model.json` (the case's file) on the tabular example's demonstrations.
const SCORE: &[&str] = &[
    "score",
    "--model",
    "model.json",
    "--data",
    "{ex}/tabular-demos.json",
];

pub fn cases() -> Vec<CliCase> {
    vec![
        // --- optinf score ---
        CliCase {
            name: "score: model file that does not exist",
            files: &[],
            args: &[
                "score",
                "--model",
                "nope.json",
                "--data",
                "{ex}/tabular-demos.json",
            ],
            contains: &["nope.json", "No such file"],
        },
        CliCase {
            name: "score: corrupted model file",
            files: &[(
                "model.json",
                "{\"format\": \"optinf-model\", \"version\": 1, \"options\": 2, \"activation\": {\"type\": \"tab",
            )],
            args: SCORE,
            contains: &["model.json", "line 1"],
        },
        CliCase {
            name: "score: a demonstrations file given as the model",
            files: &[],
            args: &[
                "score",
                "--model",
                "{ex}/tabular-demos.json",
                "--data",
                "{ex}/tabular-demos.json",
            ],
            contains: &["tabular-demos.json", "unknown field"],
        },
        CliCase {
            name: "score: a spec without spaces given as the model",
            files: &[],
            args: &[
                "score",
                "--model",
                "{ex}/tabular-spec.json",
                "--data",
                "{ex}/tabular-demos.json",
            ],
            contains: &[
                "tabular-spec.json",
                "observation_space",
                "saved by `optinf fit`",
            ],
        },
        CliCase {
            name: "score: model of another format version",
            files: &[(
                "model.json",
                r#"{"format": "optinf-model", "version": 99, "options": 2, "observation_space": {"type": "discrete", "n": 2}, "action_space": {"type": "discrete", "n": 3}, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}, "init": {"type": "none"}}"#,
            )],
            args: SCORE,
            contains: &["model.json", "version 99", "reads version 1"],
        },
        CliCase {
            name: "score: data of other spaces than the model",
            files: &[(
                "model.json",
                r#"{"format": "optinf-model", "version": 1, "options": 2, "observation_space": {"type": "discrete", "n": 5}, "action_space": {"type": "discrete", "n": 3}, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}, "init": {"type": "none"}}"#,
            )],
            args: SCORE,
            contains: &[
                "tabular-demos.json",
                "observation space is Discrete(2)",
                "Discrete(5)",
            ],
        },
        CliCase {
            name: "score: latent option outside the model's options",
            files: &[
                (
                    "model.json",
                    r#"{"format": "optinf-model", "version": 1, "options": 2, "observation_space": {"type": "discrete", "n": 2}, "action_space": {"type": "discrete", "n": 3}, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}, "init": {"type": "none"}}"#,
                ),
                (
                    "demos.json",
                    r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"discrete","n":2},"action_space":{"type":"discrete","n":3},"trajectories":[{"states":[[0],[1],[0]],"actions":[0,1,2],"options":[1,1,2],"terminations":[true,false,true]}]}"#,
                ),
            ],
            args: &["score", "--model", "model.json", "--data", "demos.json"],
            contains: &[
                "demos.json: trajectory 0, step 2: latent option 2 is outside 0..2",
                "numbered 0 to 1",
            ],
        },
        CliCase {
            name: "score: --posteriors exists",
            files: &[("post.json", "{}")],
            args: &[
                "score",
                "--model",
                "{ex}/tabular-spec.json",
                "--data",
                "{ex}/tabular-demos.json",
                "--posteriors",
                "post.json",
            ],
            contains: &["post.json", "already exists", "--force"],
        },
    ]
}
