//! Command-line cases: `optinf fit` (its spec, its data, its flags) and an unknown subcommand.

use crate::harness::CliCase;

/// `optinf fit` of `spec.json` (the case's file) on the tabular example's demonstrations.
const FIT: &[&str] = &[
    "fit",
    "--spec",
    "spec.json",
    "--data",
    "{ex}/tabular-demos.json",
    "--out",
    "model.json",
];
/// `optinf fit` of the tabular example's spec on `demos.json` (the case's file).
const FIT_DATA: &[&str] = &[
    "fit",
    "--spec",
    "{ex}/tabular-spec.json",
    "--data",
    "demos.json",
    "--out",
    "model.json",
];

/// [`FIT_DATA`] with `--quiet`, for a case that fails after the fit has begun (so that the
/// error is the only line on stderr).
const FIT_DATA_QUIET: &[&str] = &[
    "fit",
    "--quiet",
    "--spec",
    "{ex}/tabular-spec.json",
    "--data",
    "demos.json",
    "--out",
    "model.json",
];

pub fn cases() -> Vec<CliCase> {
    vec![
        // --- optinf fit: the spec ---
        CliCase {
            name: "fit: malformed spec JSON",
            files: &[("spec.json", r#"{"options": 2,"#)],
            args: FIT,
            contains: &["spec.json", "line 1"],
        },
        CliCase {
            name: "fit: Infinity in the spec",
            files: &[(
                "spec.json",
                "{\"options\": 2,\n \"activation\": {\"type\": \"tabular\"},\n \"termination\": {\"type\": \"tabular\", \"init_prob\": Infinity},\n \"sub_policy\": {\"type\": \"categorical\"}}",
            )],
            args: FIT,
            contains: &[
                "spec.json: line 3, column 50: `Infinity` is not a number in JSON",
                "must be finite",
            ],
        },
        CliCase {
            name: "fit: unknown kind",
            files: &[(
                "spec.json",
                r#"{"options": 2, "activation": {"type": "tabular"}, "termination": {"type": "logisitc"}, "sub_policy": {"type": "categorical"}}"#,
            )],
            args: FIT,
            contains: &["spec.json", "termination[0]", "`logisitc`", "known kinds"],
        },
        CliCase {
            name: "fit: unknown field",
            files: &[(
                "spec.json",
                r#"{"options": 2, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}, "extra": 1}"#,
            )],
            args: FIT,
            contains: &["spec.json", "unknown field `extra`", "expected one of"],
        },
        CliCase {
            name: "fit: unknown component field",
            files: &[(
                "spec.json",
                r#"{"options": 2, "activation": {"type": "tabular"}, "termination": {"type": "tabular", "init_prb": 0.5}, "sub_policy": {"type": "categorical"}}"#,
            )],
            args: FIT,
            contains: &[
                "spec.json",
                "termination[0]",
                "unknown field `init_prb`",
                "init_prob",
            ],
        },
        CliCase {
            name: "fit: missing field",
            files: &[(
                "spec.json",
                r#"{"options": 2, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}}"#,
            )],
            args: FIT,
            contains: &["spec.json", "missing field `activation`"],
        },
        CliCase {
            name: "fit: wrongly typed field",
            files: &[(
                "spec.json",
                r#"{"options": "two", "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}}"#,
            )],
            args: FIT,
            contains: &[
                "spec.json",
                "field `options`",
                "expected a whole number of options",
                "found \"two\"",
            ],
        },
        CliCase {
            name: "fit: feature-graph cycle",
            files: &[(
                "spec.json",
                r#"{"options": 2, "features": {"a": {"type": "concat", "input": ["b"]}, "b": {"type": "concat", "input": ["a"]}}, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}}"#,
            )],
            args: FIT,
            contains: &["spec.json", "a -> b -> a", "lead back to `state`"],
        },
        CliCase {
            name: "fit: unknown feature node",
            files: &[(
                "spec.json",
                r#"{"options": 2, "activation": {"type": "tabular", "features": "quad"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}}"#,
            )],
            args: FIT,
            contains: &["spec.json", "activation", "`quad`", "known nodes: state"],
        },
        CliCase {
            name: "fit: component that does not fit the action space",
            files: &[(
                "spec.json",
                r#"{"options": 2, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "linear_gaussian"}}"#,
            )],
            args: FIT,
            contains: &["spec.json", "sub_policy[0]", "categorical"],
        },
        CliCase {
            name: "fit: spec space that disagrees with the data",
            files: &[(
                "spec.json",
                r#"{"options": 2, "observation_space": {"type": "discrete", "n": 5}, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}}"#,
            )],
            args: FIT,
            contains: &["spec.json", "Discrete(5)", "Discrete(2)"],
        },
        CliCase {
            name: "fit: zero options",
            files: &[(
                "spec.json",
                r#"{"options": 0, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}}"#,
            )],
            args: FIT,
            contains: &["spec.json", "options", "at least one"],
        },
        CliCase {
            name: "fit: damping 0",
            files: &[(
                "spec.json",
                r#"{"options": 2, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}, "em": {"damping": 0}}"#,
            )],
            args: FIT,
            contains: &["spec.json", "em.damping", "(0, 1]"],
        },
        CliCase {
            name: "fit: spec names a plugin that does not exist",
            files: &[(
                "spec.json",
                r#"{"options": 2, "plugins": ["no-such-plugin.so"], "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}}"#,
            )],
            args: FIT,
            contains: &["no-such-plugin.so", "cannot load the plugin library"],
        },
        // --- optinf fit: the data ---
        CliCase {
            name: "fit: malformed demonstrations JSON (was in tests/cli.rs)",
            files: &[(
                "demos.json",
                r#"{"format": "optinf-demonstrations", "version": 1,"#,
            )],
            args: FIT_DATA,
            contains: &["demos.json", "line 1"],
        },
        CliCase {
            name: "fit: NaN in the data",
            files: &[(
                "demos.json",
                r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"discrete","n":2},"action_space":{"type":"discrete","n":3},"trajectories":[{"states":[[NaN]],"actions":[0]}]}"#,
            )],
            args: FIT_DATA,
            contains: &[
                "demos.json: line 1, column 162: `NaN` is not a number in JSON",
                "remove the step or the field",
            ],
        },
        CliCase {
            name: "fit: a negative n in the data's space",
            files: &[(
                "demos.json",
                r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"discrete","n":-4},"action_space":{"type":"discrete","n":3},"trajectories":[{"states":[[0]],"actions":[0]}]}"#,
            )],
            args: FIT_DATA,
            contains: &[
                "demos.json: line 1",
                "invalid space: field `n`",
                "must be a whole number ≥ 1; it is -4",
            ],
        },
        CliCase {
            name: "fit: a state that is not numbers",
            files: &[(
                "demos.json",
                r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"discrete","n":2},"action_space":{"type":"discrete","n":3},"trajectories":[{"states":[[0],"one"],"actions":[0,1]}]}"#,
            )],
            args: FIT_DATA,
            contains: &[
                "demos.json: trajectory 0, step 1: the states value must be a whole number, such as 0 or [0]; found \"one\"",
            ],
        },
        CliCase {
            name: "fit: latent option outside the model's options",
            files: &[(
                "demos.json",
                r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"discrete","n":2},"action_space":{"type":"discrete","n":3},"trajectories":[{"states":[[0],[1]],"actions":[0,1],"options":[0,5],"terminations":[true,true]}]}"#,
            )],
            args: FIT_DATA_QUIET,
            contains: &[
                "demos.json: trajectory 0, step 1: latent option 5 is outside 0..2",
                "numbered 0 to 1",
                "\"options\" and \"terminations\"",
            ],
        },
        CliCase {
            name: "fit: byte-order marks are read past (the error is the data's latent option)",
            files: &[
                (
                    "spec.json",
                    "\u{feff}{\"options\": 3, \"activation\": {\"type\": \"tabular\"}, \"termination\": {\"type\": \"tabular\"}, \"sub_policy\": {\"type\": \"categorical\"}}",
                ),
                (
                    "demos.json",
                    "\u{feff}{\"format\":\"optinf-demonstrations\",\"version\":1,\"observation_space\":{\"type\":\"discrete\",\"n\":2},\"action_space\":{\"type\":\"discrete\",\"n\":3},\"trajectories\":[{\"states\":[[0],[1]],\"actions\":[0,1],\"options\":[2,3],\"terminations\":[true,true]}]}",
                ),
            ],
            args: &[
                "fit",
                "--quiet",
                "--spec",
                "spec.json",
                "--data",
                "demos.json",
                "--out",
                "model.json",
            ],
            contains: &["demos.json: trajectory 0, step 1: latent option 3 is outside 0..3"],
        },
        CliCase {
            name: "fit: empty data set",
            files: &[(
                "demos.json",
                r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"discrete","n":2},"action_space":{"type":"discrete","n":3},"trajectories":[]}"#,
            )],
            args: FIT_DATA,
            contains: &["demos.json", "no trajectories", "give at least one"],
        },
        CliCase {
            name: "fit: zero-length trajectory",
            files: &[(
                "demos.json",
                r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"discrete","n":2},"action_space":{"type":"discrete","n":3},"trajectories":[{"states":[],"actions":[]}]}"#,
            )],
            args: FIT_DATA,
            contains: &["demos.json", "trajectory 0 has no steps", "remove it"],
        },
        CliCase {
            name: "fit: action outside its space",
            files: &[(
                "demos.json",
                r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"discrete","n":2},"action_space":{"type":"discrete","n":3},"trajectories":[{"states":[[0],[1]],"actions":[0,3]}]}"#,
            )],
            args: FIT_DATA,
            contains: &["demos.json", "trajectory 0, step 1", "Discrete(3)", "0..3"],
        },
        CliCase {
            name: "fit: state row of the wrong width",
            files: &[(
                "demos.json",
                r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"discrete","n":2},"action_space":{"type":"discrete","n":3},"trajectories":[{"states":[[0],[1,0]],"actions":[0,1]}]}"#,
            )],
            args: FIT_DATA,
            contains: &["demos.json", "trajectory 0, step 1", "expected 1"],
        },
        CliCase {
            name: "fit: demonstrations of another version",
            files: &[(
                "demos.json",
                r#"{"format":"optinf-demonstrations","version":7,"observation_space":{"type":"discrete","n":2},"action_space":{"type":"discrete","n":3},"trajectories":[]}"#,
            )],
            args: FIT_DATA,
            contains: &["demos.json", "version 7", "reads version 1"],
        },
        CliCase {
            name: "fit: a model file given as demonstrations",
            files: &[(
                "demos.json",
                r#"{"format": "optinf-model", "version": 1, "options": 2}"#,
            )],
            args: FIT_DATA,
            contains: &["demos.json"],
        },
        CliCase {
            name: "fit: data file that does not exist",
            files: &[],
            args: FIT_DATA,
            contains: &["demos.json", "No such file"],
        },
        CliCase {
            name: "fit: data whose spaces do not fit the spec",
            files: &[(
                "demos.json",
                r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"box","low":[null],"high":[null]},"action_space":{"type":"discrete","n":3},"trajectories":[{"states":[[0.5]],"actions":[0]}]}"#,
            )],
            args: FIT_DATA,
            contains: &["tabular-spec.json", "activation"],
        },
        // --- optinf fit: the command line ---
        CliCase {
            name: "fit: --out exists",
            files: &[("model.json", "{}")],
            args: &[
                "fit",
                "--spec",
                "{ex}/tabular-spec.json",
                "--data",
                "{ex}/tabular-demos.json",
                "--out",
                "model.json",
            ],
            contains: &["model.json", "already exists", "--force"],
        },
        CliCase {
            name: "fit: --seed that is not a number",
            files: &[],
            args: &[
                "fit",
                "--spec",
                "{ex}/tabular-spec.json",
                "--data",
                "{ex}/tabular-demos.json",
                "--out",
                "model.json",
                "--seed",
                "seven",
            ],
            contains: &["'seven'", "--seed <SEED>", "invalid digit", "--help"],
        },
        CliCase {
            name: "fit: a required flag left out",
            files: &[],
            args: &[
                "fit",
                "--spec",
                "{ex}/tabular-spec.json",
                "--out",
                "model.json",
            ],
            contains: &["--data <DATA>", "usage: optinf fit", "--help"],
        },
        CliCase {
            name: "unknown subcommand",
            files: &[],
            args: &["fitt"],
            contains: &["fitt", "fit", "--help"],
        },
        CliCase {
            name: "fit: a plugin method panics during EM",
            files: &[
                (
                    "spec.json",
                    r#"{"options": 1, "plugins": ["{lib:optinf_test_plugin_misbehaving}"], "activation": {"type": "softmax"}, "termination": {"type": "constant", "p": 0.5}, "sub_policy": {"type": "misbehaving/panicky"}, "init": {"type": "none"}}"#,
                ),
                (
                    "demos.json",
                    r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"box","low":[-1,-1],"high":[1,1]},"action_space":{"type":"box","low":[-1],"high":[1]},"trajectories":[{"states":[[0,0],[0.5,0.5]],"actions":[0,0.5]}]}"#,
                ),
            ],
            args: &[
                "fit",
                "--quiet",
                "--spec",
                "spec.json",
                "--data",
                "demos.json",
                "--out",
                "model.json",
            ],
            contains: &[
                "demos.json",
                "misbehaving/panicky",
                "panicked",
                "broken on purpose",
            ],
        },
    ]
}
