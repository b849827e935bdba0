//! Library cases: demonstrations files and data sets built through the API (their JSON, format,
//! spaces, non-finite values, empty data, rows that do not fit), and the RL and sample weights EM
//! takes with them.

use nalgebra::{DMatrix, DVector};
use optinf_framework::component::SampleWeights;
use optinf_framework::em::{PreparedData, Silent, fit};
use optinf_framework::error::{DataError, Error};
use optinf_framework::spec::{EmSpec, InitSpec};
use optinf_framework::{Actions, Dataset, OptionModel, RlWeights, Space, Trajectory};

use super::{base, parse, registry};
use crate::harness::{LibCase, Res};

pub fn cases() -> Vec<LibCase> {
    vec![
        // --- malformed JSON ---
        LibCase {
            name: "demonstrations: malformed JSON",
            run: || demos(r#"{"format": "optinf-demonstrations", "version": 1"#),
            expect: |e| matches!(e, Error::Json { line: 1, .. }),
            contains: &["demos.json", "line 1"],
        },
        LibCase {
            name: "demonstrations: NaN is not JSON",
            run: || demos_b(r#"[{"states": [[0, NaN]], "actions": [0]}]"#),
            expect: |e| matches!(e, Error::Json { line: 1, .. }),
            contains: &[
                "demos.json",
                "column",
                "`NaN` is not a number in JSON (JSON has no NaN or Infinity",
                "remove the step",
            ],
        },
        LibCase {
            name: "demonstrations: -Infinity on a later line",
            run: || {
                demos_b(
                    "[{\"states\": [[0, 0]],\n  \"actions\": [0],\n  \"rewards\": [-Infinity]}]",
                )
            },
            expect: |e| {
                matches!(
                    e,
                    Error::Json {
                        line: 3,
                        column: 15,
                        ..
                    }
                )
            },
            contains: &[
                "demos.json: line 3, column 15: `-Infinity` is not a number in JSON",
                "must be finite",
            ],
        },
        LibCase {
            name: "demonstrations: a number too large for a float",
            run: || demos_b(r#"[{"states": [[0, 1e999]], "actions": [0]}]"#),
            expect: |e| matches!(e, Error::Json { .. }),
            contains: &["demos.json", "out of range"],
        },
        // --- the file's format, version and spaces ---
        LibCase {
            name: "demonstrations: wrong format name",
            run: || {
                demos(&format!(
                    "{}[]}}",
                    HEAD_D.replace("optinf-demonstrations", "optinf-model")
                ))
            },
            expect: |e| matches!(e, Error::Json { .. }),
            contains: &[
                "demos.json",
                "\"optinf-model\"",
                "expected \"optinf-demonstrations\"",
            ],
        },
        LibCase {
            name: "demonstrations: unsupported version",
            run: || {
                demos(&format!(
                    "{}[]}}",
                    HEAD_D.replace("\"version\":1", "\"version\":2")
                ))
            },
            expect: |e| matches!(e, Error::Json { .. }),
            contains: &["demos.json", "version 2", "reads version 1"],
        },
        LibCase {
            name: "space: Box with low and high of other lengths",
            run: || {
                demos(
                    r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"box","low":[0, 0],"high":[1]},"action_space":{"type":"discrete","n":2},"trajectories":[]}"#,
                )
            },
            expect: |e| matches!(e, Error::Json { line: 1, .. }),
            contains: &["demos.json", "low has 2 entries but high has 1"],
        },
        LibCase {
            name: "space: Discrete(0)",
            run: || {
                demos(
                    r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"discrete","n":0},"action_space":{"type":"discrete","n":2},"trajectories":[]}"#,
                )
            },
            expect: |e| matches!(e, Error::Json { line: 1, .. }),
            contains: &[
                "demos.json",
                "invalid space: field `n`",
                "must be a whole number ≥ 1; it is 0",
            ],
        },
        LibCase {
            name: "space: Discrete with a negative n",
            run: || {
                demos(
                    r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"discrete","n":2},"action_space":{"type":"discrete","n":-4},"trajectories":[]}"#,
                )
            },
            expect: |e| matches!(e, Error::Json { line: 1, .. }),
            contains: &[
                "demos.json",
                "invalid space: field `n` (the number of values of a discrete space)",
                "must be a whole number ≥ 1; it is -4",
            ],
        },
        LibCase {
            name: "space: Box with low above high",
            run: || {
                demos(
                    r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"box","low":[1],"high":[0]},"action_space":{"type":"discrete","n":2},"trajectories":[]}"#,
                )
            },
            expect: |e| matches!(e, Error::Json { line: 1, .. }),
            contains: &["demos.json", "invalid space: dimension 0", "interval"],
        },
        // --- NaN and infinities ---
        LibCase {
            name: "data: NaN in a state (API)",
            run: || {
                let t = Trajectory::from_rows(
                    &[vec![0.0, f64::NAN]],
                    Actions::Continuous(DMatrix::zeros(1, 1)),
                )?;
                Dataset::new(Space::unbounded(2), Space::unbounded(1), vec![t])
                    .map(|_| ())
                    .map_err(Error::from)
            },
            expect: |e| {
                matches!(
                    e,
                    Error::Data(DataError::NonFinite {
                        field: "states",
                        column: 1,
                        ..
                    })
                )
            },
            contains: &["trajectory 0, step 0", "states[1] is NaN", "finite"],
        },
        LibCase {
            name: "data: infinite action (API)",
            run: || {
                let t = Trajectory::from_rows(
                    &[vec![0.0, 0.0], vec![1.0, 1.0]],
                    Actions::Continuous(DMatrix::from_row_slice(2, 1, &[0.0, f64::INFINITY])),
                )?;
                Dataset::new(Space::unbounded(2), Space::unbounded(1), vec![t])
                    .map(|_| ())
                    .map_err(Error::from)
            },
            expect: |e| {
                matches!(
                    e,
                    Error::Data(DataError::NonFinite {
                        field: "actions",
                        step: 1,
                        ..
                    })
                )
            },
            contains: &["trajectory 0, step 1", "inf"],
        },
        LibCase {
            name: "data: infinite reward (API)",
            run: || {
                let t = Trajectory::from_rows(&[vec![0.0]], Actions::Discrete(vec![0]))?
                    .with_rewards(vec![f64::NEG_INFINITY])?;
                Dataset::new(Space::discrete(3), Space::discrete(2), vec![t])
                    .map(|_| ())
                    .map_err(Error::from)
            },
            expect: |e| {
                matches!(
                    e,
                    Error::Data(DataError::NonFinite {
                        field: "rewards",
                        ..
                    })
                )
            },
            contains: &["rewards[0] is -inf"],
        },
        // --- empty data ---
        LibCase {
            name: "data: empty data set (file)",
            run: || demos_d("[]"),
            expect: |e| matches!(e, Error::Data(DataError::NoTrajectories)),
            contains: &["demos.json", "no trajectories"],
        },
        LibCase {
            name: "data: empty data set (API)",
            run: || {
                Dataset::new(Space::discrete(3), Space::discrete(2), vec![])
                    .map(|_| ())
                    .map_err(Error::from)
            },
            expect: |e| matches!(e, Error::Data(DataError::NoTrajectories)),
            contains: &["at least one"],
        },
        LibCase {
            name: "data: zero-length trajectory (file)",
            run: || {
                demos_d(r#"[{"states": [[0]], "actions": [0]}, {"states": [], "actions": []}]"#)
            },
            expect: |e| matches!(e, Error::Data(DataError::EmptyTrajectory { trajectory: 1 })),
            contains: &["demos.json", "trajectory 1 has no steps"],
        },
        LibCase {
            name: "data: zero-length trajectory (API)",
            run: || {
                Trajectory::new(DMatrix::zeros(0, 1), Actions::Discrete(vec![]))
                    .map(|_| ())
                    .map_err(Error::from)
            },
            expect: |e| matches!(e, Error::Data(DataError::EmptyTrajectory { .. })),
            contains: &["no steps"],
        },
        // --- rows that do not fit their space ---
        LibCase {
            name: "data: action outside its Discrete space",
            run: || demos_d(r#"[{"states": [[0], [1]], "actions": [2, 3]}]"#),
            expect: |e| matches!(e, Error::Data(DataError::OutOfSpace { step: 1, .. })),
            contains: &["demos.json", "trajectory 0, step 1", "Discrete(3)", "0..3"],
        },
        LibCase {
            name: "data: a fractional discrete action",
            run: || demos_d(r#"[{"states": [[0]], "actions": [1.5]}]"#),
            expect: |e| matches!(e, Error::Data(DataError::OutOfSpace { .. })),
            contains: &["demos.json", "1.5", "integer"],
        },
        LibCase {
            name: "data: a state outside its Discrete space",
            run: || demos_d(r#"[{"states": [[0], [-1]], "actions": [0, 0]}]"#),
            expect: |e| {
                matches!(
                    e,
                    Error::Data(DataError::OutOfSpace {
                        field: "states",
                        ..
                    })
                )
            },
            contains: &["demos.json", "trajectory 0, step 1", "Discrete(2)"],
        },
        LibCase {
            name: "data: a continuous action for a discrete space",
            run: || demos_d(r#"[{"states": [[0]], "actions": [[0.5, 1]]}]"#),
            expect: |e| matches!(e, Error::Data(DataError::ActionKind { .. })),
            contains: &["demos.json", "expected a discrete"],
        },
        LibCase {
            name: "data: a state that is not numbers",
            run: || demos_b(r#"[{"states": [[0, 0], "left"], "actions": [0, 0]}]"#),
            expect: |e| {
                matches!(
                    e,
                    Error::Data(DataError::NotARow {
                        trajectory: 0,
                        step: 1,
                        field: "states",
                        ..
                    })
                )
            },
            contains: &[
                "demos.json: trajectory 0, step 1: the states value must be a row of 2 numbers, such as [0.5, 0.5]; found \"left\"",
            ],
        },
        LibCase {
            name: "data: a discrete state that is not a number",
            run: || demos_d(r#"[{"states": [[0], [1], null], "actions": [0, 0, 0]}]"#),
            expect: |e| matches!(e, Error::Data(DataError::NotARow { step: 2, .. })),
            contains: &[
                "demos.json: trajectory 0, step 2: the states value must be a whole number, such as 0 or [0]; found null",
            ],
        },
        LibCase {
            name: "data: state row of the wrong width",
            run: || demos_b(r#"[{"states": [[0, 0], [1]], "actions": [0, 0]}]"#),
            expect: |e| {
                matches!(
                    e,
                    Error::Data(DataError::Ragged {
                        step: 1,
                        expected: 2,
                        found: 1,
                        ..
                    })
                )
            },
            contains: &["demos.json", "trajectory 0, step 1", "expected 2"],
        },
        LibCase {
            name: "data: action row of the wrong width",
            run: || demos_b(r#"[{"states": [[0, 0]], "actions": [[1, 2]]}]"#),
            expect: |e| {
                matches!(
                    e,
                    Error::Data(DataError::Ragged {
                        field: "actions",
                        ..
                    })
                )
            },
            contains: &["demos.json", "actions has 2 values, expected 1"],
        },
        LibCase {
            name: "data: fewer actions than states",
            run: || demos_d(r#"[{"states": [[0], [1]], "actions": [0]}]"#),
            expect: |e| matches!(e, Error::Data(DataError::LengthMismatch { .. })),
            contains: &["demos.json", "actions has 1 entries but there are 2 states"],
        },
        LibCase {
            name: "data: rewards of the wrong length",
            run: || demos_d(r#"[{"states": [[0], [1]], "actions": [0, 1], "rewards": [1]}]"#),
            expect: |e| {
                matches!(
                    e,
                    Error::Data(DataError::LengthMismatch {
                        field: "rewards",
                        ..
                    })
                )
            },
            contains: &["demos.json", "rewards has 1 entries"],
        },
        LibCase {
            name: "data: latent options without terminations",
            run: || demos_d(r#"[{"states": [[0]], "actions": [0], "options": [0]}]"#),
            expect: |e| matches!(e, Error::Json { .. }),
            contains: &["demos.json", "trajectory 0", "give both or neither"],
        },
        LibCase {
            name: "data: latent option outside the model's options (fit)",
            run: || {
                let data = Dataset::from_json_str(
                    &format!(
                        "{HEAD_D}{}}}",
                        r#"[{"states": [[0], [1]], "actions": [0, 1]}, {"states": [[0], [1], [1]], "actions": [0, 2, 1], "options": [1, 0, 2], "terminations": [true, true, false]}]"#
                    ),
                    "demos.json",
                )?;
                let spec = parse(&base())?;
                let mut model = OptionModel::for_data(&spec, &registry(), &data)?;
                fit(
                    &mut model,
                    &data,
                    None,
                    &InitSpec::Perturb { scale: 0.5 },
                    1,
                    &EmSpec::default(),
                    &mut Silent,
                )
                .map(|_| ())
            },
            expect: |e| {
                matches!(
                    e,
                    Error::Data(DataError::LatentOutOfRange {
                        trajectory: 1,
                        step: 2,
                        value: 2,
                        options: 2
                    })
                )
            },
            contains: &[
                "trajectory 1, step 2: latent option 2 is outside 0..2",
                "the model has 2 options, numbered 0 to 1",
                "remove the trajectory's \"options\" and \"terminations\"",
            ],
        },
        LibCase {
            name: "data: unknown trajectory field",
            run: || demos_d(r#"[{"states": [[0]], "actions": [0], "reward": [1]}]"#),
            expect: |e| matches!(e, Error::Json { .. }),
            contains: &["demos.json", "unknown field `reward`", "rewards"],
        },
        LibCase {
            name: "data: final state of the wrong width",
            run: || demos_b(r#"[{"states": [[0, 0]], "actions": [0], "final_state": [1]}]"#),
            expect: |e| {
                matches!(
                    e,
                    Error::Data(DataError::Ragged {
                        field: "final_state",
                        ..
                    })
                )
            },
            contains: &["demos.json", "final_state has 1 values, expected 2"],
        },
        LibCase {
            name: "space mismatch: data of other spaces than the model",
            run: || {
                let spec = parse(&base()).unwrap();
                let model = OptionModel::build(
                    &spec,
                    &registry(),
                    Some(&Space::discrete(5)),
                    Some(&Space::discrete(2)),
                )
                .unwrap();
                PreparedData::new(&model, &small_data()).map(|_| ())
            },
            expect: |e| matches!(e, Error::Data(DataError::SpaceMismatch { .. })),
            contains: &["observation", "Discrete(3)", "Discrete(5)"],
        },
        // --- RL weights and sample weights ---
        LibCase {
            name: "RL weights: NaN",
            run: || {
                fit_weighted(RlWeights::new(vec![DVector::from_vec(vec![
                    0.0,
                    f64::NAN,
                    0.0,
                    0.0,
                ])]))
            },
            expect: |e| matches!(e, Error::Input { .. }),
            contains: &["RL weights", "trajectory 0, step 1", "NaN"],
        },
        LibCase {
            name: "RL weights: infinite",
            run: || {
                fit_weighted(RlWeights::new(vec![DVector::from_vec(vec![
                    0.0,
                    0.0,
                    f64::INFINITY,
                    0.0,
                ])]))
            },
            expect: |e| matches!(e, Error::Input { .. }),
            contains: &["RL weights", "step 2", "finite"],
        },
        LibCase {
            name: "RL weights: one per trajectory",
            run: || fit_weighted(RlWeights::new(vec![DVector::zeros(4), DVector::zeros(4)])),
            expect: |e| matches!(e, Error::Input { .. }),
            contains: &["RL weights", "2 weight vectors for 1 trajectories"],
        },
        LibCase {
            name: "RL weights: one per step",
            run: || fit_weighted(RlWeights::new(vec![DVector::zeros(3)])),
            expect: |e| matches!(e, Error::Input { .. }),
            contains: &["RL weights", "3 weights for 4 steps"],
        },
        LibCase {
            name: "RL weights: negative posterior power",
            run: || {
                let mut w = RlWeights::new(vec![DVector::zeros(4)]);
                w.posterior_power = -1.0;
                fit_weighted(w)
            },
            expect: |e| matches!(e, Error::Input { .. }),
            contains: &["RL weights", "posterior power -1"],
        },
        LibCase {
            name: "sample weights: negative",
            run: || {
                let mut model = small_model();
                let phi = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
                model
                    .sub_policy_mut(0)
                    .fit(
                        &phi,
                        &Actions::Discrete(vec![0, 1]),
                        SampleWeights::new(&[1.0, -1.0]),
                    )
                    .map(|_| ())
            },
            expect: |e| matches!(e, Error::Input { .. }),
            contains: &["weight 1 is -1", "non-negative"],
        },
        LibCase {
            name: "sample weights: NaN",
            run: || {
                let mut model = small_model();
                let phi = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
                model
                    .termination_mut(0)
                    .fit(&phi, &[1.0, 0.0], SampleWeights::new(&[f64::NAN, 1.0]))
                    .map(|_| ())
            },
            expect: |e| matches!(e, Error::Input { .. }),
            contains: &["weight 0 is NaN", "finite"],
        },
    ]
}

// ---------------------------------------------------------------------------------------------
// Helpers for these cases
// ---------------------------------------------------------------------------------------------

/// Header of a demonstrations file on Discrete(2) states and Discrete(3) actions.
const HEAD_D: &str = r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"discrete","n":2},"action_space":{"type":"discrete","n":3},"trajectories":"#;
/// Header of a demonstrations file on Box(2) states and Box(1) actions.
const HEAD_B: &str = r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"box","low":[null,null],"high":[null,null]},"action_space":{"type":"box","low":[-2],"high":[2]},"trajectories":"#;

fn demos(text: &str) -> Res {
    Dataset::from_json_str(text, "demos.json").map(|_| ())
}

fn demos_d(trajectories: &str) -> Res {
    demos(&format!("{HEAD_D}{trajectories}}}"))
}

fn demos_b(trajectories: &str) -> Res {
    demos(&format!("{HEAD_B}{trajectories}}}"))
}

/// A valid small data set on Discrete(3) states and Discrete(2) actions.
fn small_data() -> Dataset {
    let t = Trajectory::from_rows(
        &[vec![0.0], vec![1.0], vec![2.0], vec![1.0]],
        Actions::Discrete(vec![0, 1, 1, 0]),
    )
    .unwrap();
    Dataset::new(Space::discrete(3), Space::discrete(2), vec![t]).unwrap()
}

/// The model of [`base`] for [`small_data`], not yet fitted.
fn small_model() -> OptionModel {
    let spec = parse(&base()).unwrap();
    OptionModel::for_data(&spec, &registry(), &small_data()).unwrap()
}

/// EM on `small_data` with the given RL weights.
fn fit_weighted(w: RlWeights) -> Res {
    let data = small_data();
    let mut model = small_model();
    fit(
        &mut model,
        &data,
        Some(&w),
        &InitSpec::Perturb { scale: 0.5 },
        1,
        &EmSpec::default(),
        &mut Silent,
    )
    .map(|_| ())
}
