//! `optinf._optinf.RawDataset`: a validated data set ([`optinf_framework::Dataset`]) built from
//! numpy arrays or read from a demonstrations file, and its trajectories as numpy arrays.

use nalgebra::DMatrix;
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use optinf_framework::error::DataError;
use optinf_framework::io::Overwrite;
use optinf_framework::{Actions, Dataset, Space, Trajectory};
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use crate::errors::{About, guard, to_py};

/// A data set: trajectories of states and actions (and rewards) with their spaces.
#[pyclass(module = "optinf._optinf", frozen)]
pub struct RawDataset {
    pub(crate) data: Dataset,
}

/// A space from its JSON form (`{"type": "box", "low": [...], "high": [...]}`).
pub fn space_from_json(text: &str, name: &'static str) -> PyResult<Space> {
    let space: Space = serde_json::from_str(text).map_err(|e| {
        to_py(
            &DataError::InvalidSpace {
                space_name: name,
                message: e.to_string(),
            }
            .into(),
            About::Data,
        )
    })?;
    space
        .validate(name)
        .map_err(|e| to_py(&e.into(), About::Data))?;
    Ok(space)
}

/// The JSON form of a space.
pub fn space_to_json(space: &Space) -> String {
    serde_json::to_string(space).unwrap_or_default()
}

/// The same data error placed in trajectory `i` ([`Trajectory::new`] names trajectory 0).
fn in_trajectory(e: DataError, i: usize) -> DataError {
    match e {
        DataError::EmptyTrajectory { .. } => DataError::EmptyTrajectory { trajectory: i },
        DataError::LengthMismatch {
            field,
            expected,
            found,
            ..
        } => DataError::LengthMismatch {
            trajectory: i,
            field,
            expected,
            found,
        },
        other => other,
    }
}

fn matrix(a: &PyReadonlyArray2<'_, f64>) -> DMatrix<f64> {
    let v = a.as_array();
    let (t, d) = v.dim();
    DMatrix::from_fn(t, d, |i, j| v[(i, j)])
}

/// The actions of one trajectory: whole numbers in the discrete case (each value is checked
/// against the space first, so that a bad one is named by trajectory and step).
fn actions(a: &PyReadonlyArray2<'_, f64>, space: &Space, i: usize) -> Result<Actions, DataError> {
    let m = matrix(a);
    match space {
        Space::Discrete { .. } => {
            let mut out = Vec::with_capacity(m.nrows());
            for t in 0..m.nrows() {
                let row: Vec<f64> = m.row(t).iter().copied().collect();
                space
                    .check_row(&row)
                    .map_err(|e| e.at(i, t, "actions", "action"))?;
                out.push(row[0] as usize);
            }
            Ok(Actions::Discrete(out))
        }
        Space::Box { .. } => Ok(Actions::Continuous(m)),
    }
}

pub(crate) fn build(
    states: &[PyReadonlyArray2<'_, f64>],
    acts: &[PyReadonlyArray2<'_, f64>],
    rewards: Option<&[Option<PyReadonlyArray1<'_, f64>>]>,
    observation_space: Space,
    action_space: Space,
) -> Result<Dataset, DataError> {
    observation_space.validate("observation")?;
    action_space.validate("action")?;
    let mut trajectories = Vec::with_capacity(states.len());
    for (i, s) in states.iter().enumerate() {
        let a = acts.get(i).ok_or(DataError::LengthMismatch {
            trajectory: i,
            field: "actions",
            expected: s.as_array().nrows(),
            found: 0,
        })?;
        let s = matrix(s);
        if s.nrows() == 0 {
            return Err(DataError::EmptyTrajectory { trajectory: i });
        }
        if a.as_array().nrows() != s.nrows() {
            return Err(DataError::LengthMismatch {
                trajectory: i,
                field: "actions",
                expected: s.nrows(),
                found: a.as_array().nrows(),
            });
        }
        // Widths are checked by the data set, step by step, against the spaces.
        let mut traj =
            Trajectory::new(s, actions(a, &action_space, i)?).map_err(|e| in_trajectory(e, i))?;
        if let Some(r) = rewards.and_then(|r| r.get(i)).and_then(Option::as_ref) {
            let r = r.as_array().to_vec();
            for (t, x) in r.iter().enumerate() {
                if !x.is_finite() {
                    return Err(DataError::NonFinite {
                        trajectory: i,
                        step: t,
                        field: "rewards",
                        column: 0,
                        value: *x,
                    });
                }
            }
            traj = traj.with_rewards(r).map_err(|e| in_trajectory(e, i))?;
        }
        trajectories.push(traj);
    }
    Dataset::new(observation_space, action_space, trajectories)
}

#[pymethods]
impl RawDataset {
    /// A data set from per-trajectory arrays: states `(T, d)`, actions `(T, d_a)` (`(T, 1)` of
    /// whole numbers for a discrete space), rewards `(T,)` or None; spaces as JSON.
    #[staticmethod]
    #[pyo3(signature = (states, actions, rewards, observation_space, action_space))]
    fn from_arrays(
        states: Vec<PyReadonlyArray2<'_, f64>>,
        actions: Vec<PyReadonlyArray2<'_, f64>>,
        rewards: Option<Vec<Option<PyReadonlyArray1<'_, f64>>>>,
        observation_space: &str,
        action_space: &str,
    ) -> PyResult<Self> {
        guard(|| {
            if actions.len() != states.len() {
                return Err(to_py(
                    &optinf_framework::Error::input(
                        "data set",
                        format!(
                            "{} state arrays but {} action arrays; give one of each per trajectory",
                            states.len(),
                            actions.len()
                        ),
                    ),
                    About::Data,
                ));
            }
            let obs = space_from_json(observation_space, "observation")?;
            let act = space_from_json(action_space, "action")?;
            let data = build(&states, &actions, rewards.as_deref(), obs, act)
                .map_err(|e| to_py(&e.into(), About::Data))?;
            Ok(RawDataset { data })
        })
    }

    /// Reads a demonstrations file.
    #[staticmethod]
    fn load(path: std::path::PathBuf) -> PyResult<Self> {
        guard(|| {
            let data = Dataset::read(&path).map_err(|e| to_py(&e, About::Data))?;
            Ok(RawDataset { data })
        })
    }

    /// Parses the demonstrations format.
    #[staticmethod]
    fn from_json(text: &str, place: &str) -> PyResult<Self> {
        guard(|| {
            let data = Dataset::from_json_str(text, place).map_err(|e| to_py(&e, About::Data))?;
            Ok(RawDataset { data })
        })
    }

    /// Writes the demonstrations file atomically.
    fn save(&self, path: std::path::PathBuf, overwrite: bool) -> PyResult<()> {
        guard(|| {
            let mode = if overwrite {
                Overwrite::Replace
            } else {
                Overwrite::Never
            };
            self.data
                .write(&path, mode)
                .map_err(|e| to_py(&e, About::Data))
        })
    }

    /// The demonstrations format as JSON text.
    fn to_json(&self) -> String {
        self.data.to_json_string()
    }

    fn __len__(&self) -> usize {
        self.data.len()
    }

    /// Total number of steps.
    fn total_steps(&self) -> usize {
        self.data.total_steps()
    }

    /// The observation space as JSON.
    fn observation_space(&self) -> String {
        space_to_json(self.data.observation_space())
    }

    /// The action space as JSON.
    fn action_space(&self) -> String {
        space_to_json(self.data.action_space())
    }

    /// Trajectory `i` as `(states (T, d) float64, actions (T,) int64 or (T, d_a) float64,
    /// rewards (T,) float64 or None)`.
    fn trajectory<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyTuple>> {
        let t = self.data.trajectories().get(i).ok_or_else(|| {
            pyo3::exceptions::PyIndexError::new_err(format!(
                "trajectory {i} of a data set of {} trajectories",
                self.data.len()
            ))
        })?;
        let states = matrix_to_py(py, t.states());
        let actions: Bound<'py, PyAny> = match t.actions() {
            Actions::Discrete(v) => {
                let v: Vec<i64> = v.iter().map(|a| *a as i64).collect();
                PyArray1::from_vec(py, v).into_any()
            }
            Actions::Continuous(m) => matrix_to_py(py, m).into_any(),
        };
        let rewards = t.rewards().map(|r| PyArray1::from_slice(py, r));
        PyTuple::new(
            py,
            [
                states.into_any(),
                actions,
                rewards.map_or_else(|| py.None().into_bound(py), Bound::into_any),
            ],
        )
    }
}

/// A matrix as a `(rows, cols)` float64 array.
pub fn matrix_to_py<'py>(py: Python<'py>, m: &DMatrix<f64>) -> Bound<'py, PyArray2<f64>> {
    let (r, c) = (m.nrows(), m.ncols());
    Array2::from_shape_fn((r, c), |(i, j)| m[(i, j)]).into_pyarray(py)
}
