//! The data set and its file format (the demonstrations file of the module docs above).

use std::path::Path;

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::{Actions, Latent, Trajectory};
use crate::error::{DataError, Error, Result};
use crate::io::{Overwrite, parse_json, read_text, write_atomic};
use crate::space::Space;

/// A validated set of trajectories with their spaces.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    observation_space: Space,
    action_space: Space,
    trajectories: Vec<Trajectory>,
}

/// Name of the demonstrations file format.
pub const DEMONSTRATIONS_FORMAT: &str = "optinf-demonstrations";
/// Version of the demonstrations file format written by this library.
pub const DEMONSTRATIONS_VERSION: u32 = 1;

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDataset {
    format: String,
    version: u32,
    observation_space: Space,
    action_space: Space,
    trajectories: Vec<RawTrajectory>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTrajectory {
    states: Vec<Value>,
    actions: Vec<Value>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    rewards: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    final_state: Option<Value>,
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    terminated: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    options: Option<Vec<usize>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    terminations: Option<Vec<bool>>,
}

/// A JSON value as a row of numbers: `[1, 2]`, or a bare number as a row of one.
fn value_row(v: &Value) -> Option<Vec<f64>> {
    match v {
        Value::Number(n) => n.as_f64().map(|x| vec![x]),
        Value::Array(a) => a.iter().map(Value::as_f64).collect(),
        _ => None,
    }
}

/// What a state of `space` is written as, with an example: the `expected` of
/// [`DataError::NotARow`].
fn row_example(space: &Space) -> String {
    match space {
        Space::Discrete { .. } => "a whole number, such as 0 or [0]".into(),
        Space::Box { low, .. } if low.len() == 1 => "a number, such as 0.5 or [0.5]".into(),
        Space::Box { low, .. } => {
            let d = low.len();
            let example = match d {
                2 | 3 => vec!["0.5"; d].join(", "),
                _ => "0.5, 0.5, …".into(),
            };
            format!("a row of {d} numbers, such as [{example}]")
        }
    }
}

fn describe_value(v: &Value) -> String {
    let s = v.to_string();
    match s.char_indices().nth(40) {
        // Cut at a character boundary: a byte index could fall inside a multi-byte character.
        Some((cut, _)) => format!("{}…", &s[..cut]),
        None => s,
    }
}

impl Dataset {
    /// A data set after checking every trajectory against the spaces.
    pub fn new(
        observation_space: Space,
        action_space: Space,
        trajectories: Vec<Trajectory>,
    ) -> Result<Self, DataError> {
        observation_space.validate("observation")?;
        action_space.validate("action")?;
        if trajectories.is_empty() {
            return Err(DataError::NoTrajectories);
        }
        for (i, t) in trajectories.iter().enumerate() {
            t.validate(i, &observation_space, &action_space)?;
        }
        Ok(Dataset {
            observation_space,
            action_space,
            trajectories,
        })
    }

    /// The observation space.
    pub fn observation_space(&self) -> &Space {
        &self.observation_space
    }

    /// The action space.
    pub fn action_space(&self) -> &Space {
        &self.action_space
    }

    /// The trajectories.
    pub fn trajectories(&self) -> &[Trajectory] {
        &self.trajectories
    }

    /// Consumes the data set, giving its trajectories.
    pub fn into_trajectories(self) -> Vec<Trajectory> {
        self.trajectories
    }

    /// Number of trajectories.
    pub fn len(&self) -> usize {
        self.trajectories.len()
    }

    /// Always false: a data set has at least one trajectory.
    pub fn is_empty(&self) -> bool {
        self.trajectories.is_empty()
    }

    /// Total number of steps over all trajectories.
    pub fn total_steps(&self) -> usize {
        self.trajectories.iter().map(Trajectory::len).sum()
    }

    /// The data set without the trajectories' latent option paths: what a model of any number
    /// of options may be fitted to when the labels came from a model of more.
    pub fn without_latent(&self) -> Dataset {
        Dataset {
            observation_space: self.observation_space.clone(),
            action_space: self.action_space.clone(),
            trajectories: self
                .trajectories
                .iter()
                .map(|t| t.clone().without_latent())
                .collect(),
        }
    }

    /// Checks the latent option labels (the `options` of trajectories that record them) against a
    /// model of `options` options: each must be in `0..options`.
    pub fn check_latent_options(&self, options: usize) -> Result<(), DataError> {
        for (trajectory, t) in self.trajectories.iter().enumerate() {
            let labels = t.latent().map_or(&[][..], |l| &l.options);
            if let Some((step, &value)) = labels.iter().enumerate().find(|(_, o)| **o >= options) {
                return Err(DataError::LatentOutOfRange {
                    trajectory,
                    step,
                    value,
                    options,
                });
            }
        }
        Ok(())
    }

    /// Reads a demonstrations file.
    pub fn read(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = read_text(path)?;
        Dataset::from_json_str(&text, &path.display().to_string())
    }

    /// Parses the demonstrations format; `place` names the source in errors (a [`DataError`]
    /// comes placed in it, see [`Error::within`]).
    pub fn from_json_str(text: &str, place: &str) -> Result<Self> {
        Dataset::parse_json(text, place).map_err(|e| match e {
            Error::Data(_) => e.within(place),
            other => other,
        })
    }

    fn parse_json(text: &str, place: &str) -> Result<Self> {
        let raw: RawDataset = parse_json(text, place)?;
        Dataset::from_raw(raw, place)
    }

    fn from_raw(raw: RawDataset, place: &str) -> Result<Self> {
        if raw.format != DEMONSTRATIONS_FORMAT {
            return Err(Error::Json {
                place: place.into(),
                line: 0,
                column: 0,
                message: format!(
                    "\"format\" is \"{}\", expected \"{DEMONSTRATIONS_FORMAT}\"",
                    raw.format
                ),
            });
        }
        if raw.version != DEMONSTRATIONS_VERSION {
            return Err(Error::Json {
                place: place.into(),
                line: 0,
                column: 0,
                message: format!(
                    "demonstrations version {} is not supported by this build (it reads version {DEMONSTRATIONS_VERSION})",
                    raw.version
                ),
            });
        }
        let obs = raw.observation_space;
        let act = raw.action_space;
        let d = obs.dim();
        let mut trajectories = Vec::with_capacity(raw.trajectories.len());
        for (i, rt) in raw.trajectories.into_iter().enumerate() {
            let t_len = rt.states.len();
            if t_len == 0 {
                return Err(DataError::EmptyTrajectory { trajectory: i }.into());
            }
            let mut states = DMatrix::zeros(t_len, d);
            for (t, v) in rt.states.iter().enumerate() {
                let row = value_row(v).ok_or_else(|| DataError::NotARow {
                    trajectory: i,
                    step: t,
                    field: "states",
                    expected: row_example(&obs),
                    found: describe_value(v),
                })?;
                obs.check_row(&row)
                    .map_err(|e| e.at(i, t, "states", "observation"))?;
                for (j, x) in row.iter().enumerate() {
                    states[(t, j)] = *x;
                }
            }
            if rt.actions.len() != t_len {
                return Err(DataError::LengthMismatch {
                    trajectory: i,
                    field: "actions",
                    expected: t_len,
                    found: rt.actions.len(),
                }
                .into());
            }
            let actions = match &act {
                Space::Discrete { .. } => {
                    let mut v = Vec::with_capacity(t_len);
                    for (t, a) in rt.actions.iter().enumerate() {
                        let row = value_row(a).filter(|r| r.len() == 1).ok_or_else(|| {
                            DataError::ActionKind {
                                trajectory: i,
                                step: t,
                                expected: "discrete (a whole number)",
                                found: describe_value(a),
                            }
                        })?;
                        act.check_row(&row)
                            .map_err(|e| e.at(i, t, "actions", "action"))?;
                        v.push(row[0] as usize);
                    }
                    Actions::Discrete(v)
                }
                Space::Box { .. } => {
                    let da = act.dim();
                    let mut m = DMatrix::zeros(t_len, da);
                    for (t, a) in rt.actions.iter().enumerate() {
                        let row = value_row(a).ok_or_else(|| DataError::ActionKind {
                            trajectory: i,
                            step: t,
                            expected: "continuous (a row of numbers)",
                            found: describe_value(a),
                        })?;
                        act.check_row(&row)
                            .map_err(|e| e.at(i, t, "actions", "action"))?;
                        for (j, x) in row.iter().enumerate() {
                            m[(t, j)] = *x;
                        }
                    }
                    Actions::Continuous(m)
                }
            };
            let mut traj = Trajectory {
                states,
                actions,
                rewards: rt.rewards,
                final_state: None,
                terminated: rt.terminated,
                latent: None,
            };
            if let Some(f) = rt.final_state {
                let row = value_row(&f).ok_or_else(|| DataError::NotARow {
                    trajectory: i,
                    step: t_len,
                    field: "final_state",
                    expected: row_example(&obs),
                    found: describe_value(&f),
                })?;
                traj.final_state = Some(row);
            }
            match (rt.options, rt.terminations) {
                (Some(options), Some(terminations)) => {
                    traj.latent = Some(Latent {
                        options,
                        terminations,
                    })
                }
                (None, None) => {}
                _ => {
                    return Err(Error::Json {
                        place: format!("{place}: trajectory {i}"),
                        line: 0,
                        column: 0,
                        message:
                            "\"options\" and \"terminations\" come together; give both or neither"
                                .into(),
                    });
                }
            }
            traj.validate(i, &obs, &act)?;
            trajectories.push(traj);
        }
        Ok(Dataset::new(obs, act, trajectories)?)
    }

    /// The demonstrations format as a JSON string.
    pub fn to_json_string(&self) -> String {
        // Serialising plain numbers and strings cannot fail.
        serde_json::to_string(&self.raw()).unwrap_or_default()
    }

    fn raw(&self) -> RawDataset {
        let trajectories = self
            .trajectories
            .iter()
            .map(|t| {
                let states = (0..t.len())
                    .map(|i| Value::from(t.states.row(i).iter().copied().collect::<Vec<f64>>()))
                    .collect();
                let actions = match &t.actions {
                    Actions::Discrete(v) => v.iter().map(|a| Value::from(*a)).collect(),
                    Actions::Continuous(m) => (0..m.nrows())
                        .map(|i| Value::from(m.row(i).iter().copied().collect::<Vec<f64>>()))
                        .collect(),
                };
                RawTrajectory {
                    states,
                    actions,
                    rewards: t.rewards.clone(),
                    final_state: t.final_state.clone().map(Value::from),
                    terminated: t.terminated,
                    options: t.latent.as_ref().map(|l| l.options.clone()),
                    terminations: t.latent.as_ref().map(|l| l.terminations.clone()),
                }
            })
            .collect();
        RawDataset {
            format: DEMONSTRATIONS_FORMAT.into(),
            version: DEMONSTRATIONS_VERSION,
            observation_space: self.observation_space.clone(),
            action_space: self.action_space.clone(),
            trajectories,
        }
    }

    /// Writes the demonstrations file atomically; refuses to replace an existing file unless
    /// `overwrite` is [`Overwrite::Replace`].
    pub fn write(&self, path: impl AsRef<Path>, overwrite: Overwrite) -> Result<()> {
        write_atomic(path.as_ref(), self.to_json_string().as_bytes(), overwrite)
    }
}

/// A data set serialises as the demonstrations format (the same JSON as a demonstrations file),
/// so it can sit inside other JSON documents, such as a run folder's job records.
impl Serialize for Dataset {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        self.raw().serialize(serializer)
    }
}

/// Reads the demonstrations format with every check of [`Dataset::from_json_str`].
impl<'de> Deserialize<'de> for Dataset {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let raw = RawDataset::deserialize(deserializer)?;
        Dataset::from_raw(raw, "data set").map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn serde_is_the_demonstrations_format() {
        let d = Dataset::new(
            Space::discrete(3),
            Space::discrete(2),
            vec![
                Trajectory::new(
                    DMatrix::from_row_slice(2, 1, &[0.0, 2.0]),
                    Actions::Discrete(vec![1, 0]),
                )
                .unwrap()
                .with_rewards(vec![-1.0, 1.0])
                .unwrap(),
            ],
        )
        .unwrap();
        let value = serde_json::to_value(&d).unwrap();
        let text: Value = serde_json::from_str(&d.to_json_string()).unwrap();
        assert_eq!(value, text);
        let back: Dataset = serde_json::from_value(value.clone()).unwrap();
        assert_eq!(back, d);
        let mut bad = value;
        bad["trajectories"][0]["states"][1] = serde_json::json!([7.0]);
        let e = serde_json::from_value::<Dataset>(bad)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("trajectory 0, step 1") && e.contains("value 7"),
            "{e}"
        );
    }

    fn small() -> Dataset {
        let t = Trajectory::from_rows(&[vec![0.0], vec![1.0]], Actions::Discrete(vec![1, 0]))
            .unwrap()
            .with_rewards(vec![-1.0, 2.0])
            .unwrap();
        Dataset::new(Space::discrete(2), Space::discrete(3), vec![t]).unwrap()
    }

    #[test]
    fn file_round_trip() {
        let d = small();
        let back = Dataset::from_json_str(&d.to_json_string(), "test").unwrap();
        assert_eq!(back, d);
    }

    fn parse_err(text: &str) -> String {
        Dataset::from_json_str(text, "demo.json")
            .unwrap_err()
            .to_string()
    }

    const HEAD: &str = r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"box","low":[null,null],"high":[null,null]},"action_space":{"type":"discrete","n":2},"trajectories":"#;

    #[test]
    fn bad_files_name_trajectory_and_step() {
        let e = parse_err(&format!("{HEAD}[]}}"));
        assert!(e.contains("no trajectories"), "{e}");
        let e = parse_err(&format!(r#"{HEAD}[{{"states":[],"actions":[]}}]}}"#));
        assert!(e.contains("trajectory 0 has no steps"), "{e}");
        let e = parse_err(&format!(
            r#"{HEAD}[{{"states":[[0,0],[1]],"actions":[0,1]}}]}}"#
        ));
        assert!(
            e.contains("trajectory 0, step 1") && e.contains("expected 2"),
            "{e}"
        );
        let e = parse_err(&format!(
            r#"{HEAD}[{{"states":[[0,0]],"actions":[[0.5, 1]]}}]}}"#
        ));
        assert!(e.contains("expected a discrete"), "{e}");
        let e = parse_err(&format!(
            r#"{HEAD}[{{"states":[[0,0]],"actions":[0]}},{{"states":[[0,0],[0,0]],"actions":[1,2]}}]}}"#
        ));
        assert!(
            e.contains("trajectory 1, step 1") && e.contains("Discrete(2)"),
            "{e}"
        );
        let e = parse_err(&format!(
            r#"{HEAD}[{{"states":[[0,0]],"actions":[0,1]}}]}}"#
        ));
        assert!(e.contains("actions has 2 entries"), "{e}");
        let e = parse_err(r#"{"format":"optinf-demonstrations","version":1"#);
        assert!(e.contains("line 1"), "{e}");
        let e = parse_err(&format!(
            r#"{HEAD}[{{"states":[[0,0]],"actions":[0],"extra":1}}]}}"#
        ));
        assert!(e.contains("unknown field `extra`"), "{e}");
    }

    #[test]
    fn a_state_that_is_not_numbers_names_trajectory_step_and_form() {
        let e = parse_err(&format!(
            r#"{HEAD}[{{"states":[[0,0],"up"],"actions":[0,1]}}]}}"#
        ));
        assert_eq!(
            e,
            "demo.json: trajectory 0, step 1: the states value must be a row of 2 numbers, \
             such as [0.5, 0.5]; found \"up\""
        );
        let e = parse_err(&format!(
            r#"{HEAD}[{{"states":[[0,0]],"actions":[0],"final_state":{{"x":1}}}}]}}"#
        ));
        assert!(
            e.contains("trajectory 0, step 1: the final_state value must be a row of 2 numbers"),
            "{e}"
        );
    }

    #[test]
    fn latent_options_are_checked_against_the_number_of_options() {
        let text = format!(
            r#"{HEAD}[{{"states":[[0,0],[0,0]],"actions":[0,1]}},{{"states":[[0,0],[0,0],[0,0]],"actions":[0,1,0],"options":[1,2,0],"terminations":[true,true,false]}}]}}"#
        );
        let d = Dataset::from_json_str(&text, "demo.json").unwrap();
        assert_eq!(d.check_latent_options(3), Ok(()));
        assert_eq!(
            d.check_latent_options(2),
            Err(DataError::LatentOutOfRange {
                trajectory: 1,
                step: 1,
                value: 2,
                options: 2
            })
        );
        let e = d.check_latent_options(2).unwrap_err().to_string();
        assert!(
            e.contains("outside 0..2") && e.contains("numbered 0 to 1"),
            "{e}"
        );
    }

    #[test]
    fn a_file_with_a_byte_order_mark_reads_the_same() {
        let d = small();
        let text = d.to_json_string();
        let dir = std::env::temp_dir().join(format!("optinf-bom-data-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (plain, marked) = (dir.join("plain.json"), dir.join("marked.json"));
        std::fs::write(&plain, &text).unwrap();
        std::fs::write(&marked, format!("\u{feff}{text}")).unwrap();
        assert_eq!(
            Dataset::read(&marked).unwrap(),
            Dataset::read(&plain).unwrap()
        );
        assert_eq!(Dataset::read(&marked).unwrap(), d);
        std::fs::remove_dir_all(&dir).unwrap();
        let from_text = Dataset::from_json_str(&format!("\u{feff}{text}"), "text").unwrap();
        assert_eq!(from_text, d);
    }

    #[test]
    fn non_finite_values_from_the_api_are_refused() {
        let t = Trajectory::from_rows(&[vec![0.0, f64::NAN]], Actions::Discrete(vec![0])).unwrap();
        let e = Dataset::new(Space::unbounded(2), Space::discrete(2), vec![t]).unwrap_err();
        assert!(
            matches!(
                e,
                DataError::NonFinite {
                    trajectory: 0,
                    step: 0,
                    column: 1,
                    ..
                }
            ),
            "{e}"
        );
        let t = Trajectory::from_rows(&[vec![0.0]], Actions::Discrete(vec![0]))
            .unwrap()
            .with_rewards(vec![f64::INFINITY])
            .unwrap();
        let e = Dataset::new(Space::unbounded(1), Space::discrete(2), vec![t]).unwrap_err();
        assert!(
            matches!(
                e,
                DataError::NonFinite {
                    field: "rewards",
                    ..
                }
            ),
            "{e}"
        );
    }

    #[test]
    fn empty_trajectory_is_refused_by_the_constructor() {
        let e = Trajectory::new(DMatrix::zeros(0, 2), Actions::Discrete(vec![])).unwrap_err();
        assert_eq!(e, DataError::EmptyTrajectory { trajectory: 0 });
    }
}
