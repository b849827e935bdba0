//! Trajectories and data sets, and the demonstrations file format.
//!
//! # The demonstrations file (`optinf-demonstrations`, version 1)
//!
//! ```json
//! {
//!   "format": "optinf-demonstrations",
//!   "version": 1,
//!   "observation_space": {"type": "box", "low": [-1, -1, -16], "high": [1, 1, 16]},
//!   "action_space": {"type": "box", "low": [null], "high": [null]},
//!   "trajectories": [
//!     {"states": [[0.0, -1.0, 0.0], [0.01, -0.99, 0.3]],
//!      "actions": [[300.0], [295.1]],
//!      "rewards": [-3.14, -3.13]}
//!   ]
//! }
//! ```
//!
//! * `states`: one row per step, each of the observation space's width. A `Discrete(n)` state is
//!   one whole number in `0..n` (written `[3]` or `3`).
//! * `actions`: one per state. A `Discrete(n)` action is a whole number in `0..n`; a `Box(d)`
//!   action a row of `d` numbers (a bare number when `d = 1`). Box bounds are not enforced:
//!   environments clip, and demonstrations may record the commanded value before the clip.
//! * Optional per trajectory: `rewards` (one per step, the reward after the action), `final_state`
//!   (the observation after the last action), `terminated` (the episode ended in a terminal
//!   state), and, for data sampled from an option model, the latent `options` and `terminations`.
//!
//! Every value must be finite; every trajectory needs at least one step. A file that breaks a rule
//! is refused with a [`DataError`] naming the trajectory and the step.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::error::{DataError, Error, Result};
use crate::space::Space;

mod dataset;
pub use dataset::{DEMONSTRATIONS_FORMAT, DEMONSTRATIONS_VERSION, Dataset};

/// One action.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// An element of `Discrete(n)`.
    Discrete(usize),
    /// An element of `Box(d)`.
    Continuous(Vec<f64>),
}

impl Action {
    /// The action as a row of numbers (a discrete action as one number).
    pub fn to_row(&self) -> Vec<f64> {
        match self {
            Action::Discrete(a) => vec![*a as f64],
            Action::Continuous(v) => v.clone(),
        }
    }
}

/// The actions of a trajectory or of a batch of steps.
#[derive(Debug, Clone, PartialEq)]
pub enum Actions {
    /// Discrete actions, one per step.
    Discrete(Vec<usize>),
    /// Continuous actions, a `T × d_a` matrix (one row per step).
    Continuous(DMatrix<f64>),
}

impl Actions {
    /// Number of steps.
    pub fn len(&self) -> usize {
        match self {
            Actions::Discrete(v) => v.len(),
            Actions::Continuous(m) => m.nrows(),
        }
    }

    /// True when there is no step.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// `discrete` or `continuous`.
    pub fn kind_name(&self) -> &'static str {
        match self {
            Actions::Discrete(_) => "discrete",
            Actions::Continuous(_) => "continuous",
        }
    }

    /// The action of step `t`, if it exists.
    pub fn get(&self, t: usize) -> Option<Action> {
        match self {
            Actions::Discrete(v) => v.get(t).map(|a| Action::Discrete(*a)),
            Actions::Continuous(m) => {
                (t < m.nrows()).then(|| Action::Continuous(m.row(t).iter().copied().collect()))
            }
        }
    }

    /// Steps `start..start + len`.
    pub fn slice(&self, start: usize, len: usize) -> Actions {
        match self {
            Actions::Discrete(v) => Actions::Discrete(v[start..start + len].to_vec()),
            Actions::Continuous(m) => Actions::Continuous(m.rows(start, len).into_owned()),
        }
    }

    /// The actions of several batches one after the other. All parts must be of one kind and width
    /// (the data set guarantees it).
    pub fn concat<'a>(parts: impl IntoIterator<Item = &'a Actions>) -> Result<Actions> {
        let parts: Vec<&Actions> = parts.into_iter().collect();
        match parts.first() {
            None => Ok(Actions::Discrete(Vec::new())),
            Some(Actions::Discrete(_)) => {
                let mut out = Vec::new();
                for p in &parts {
                    match p {
                        Actions::Discrete(v) => out.extend_from_slice(v),
                        Actions::Continuous(_) => {
                            return Err(Error::input(
                                "Actions::concat",
                                "mixed discrete and continuous actions",
                            ));
                        }
                    }
                }
                Ok(Actions::Discrete(out))
            }
            Some(Actions::Continuous(first)) => {
                let d = first.ncols();
                let total: usize = parts.iter().map(|p| p.len()).sum();
                let mut out = DMatrix::zeros(total, d);
                let mut row = 0;
                for p in &parts {
                    match p {
                        Actions::Continuous(m) if m.ncols() == d => {
                            out.rows_mut(row, m.nrows()).copy_from(m);
                            row += m.nrows();
                        }
                        _ => {
                            return Err(Error::input(
                                "Actions::concat",
                                "actions of different kinds or widths",
                            ));
                        }
                    }
                }
                Ok(Actions::Continuous(out))
            }
        }
    }

    /// Builds continuous actions from rows.
    pub fn from_rows(rows: &[Vec<f64>], d: usize) -> Actions {
        let mut m = DMatrix::zeros(rows.len(), d);
        for (t, r) in rows.iter().enumerate() {
            for (j, v) in r.iter().enumerate().take(d) {
                m[(t, j)] = *v;
            }
        }
        Actions::Continuous(m)
    }
}

/// The latent path of a trajectory sampled from an option model (known only for synthetic data).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Latent {
    /// The active option o_t of every step.
    pub options: Vec<usize>,
    /// The termination event b_t of every step (`b_1 = true` by convention).
    pub terminations: Vec<bool>,
}

/// One trajectory: states s_1..s_T, actions a_1..a_T, optional rewards r_1..r_T.
///
/// Built by [`Trajectory::new`], which checks lengths and finiteness; the data set checks the rows
/// against its spaces.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    states: DMatrix<f64>,
    actions: Actions,
    rewards: Option<Vec<f64>>,
    final_state: Option<Vec<f64>>,
    terminated: bool,
    latent: Option<Latent>,
}

impl Trajectory {
    /// A trajectory from a `T × d` state matrix and `T` actions.
    pub fn new(states: DMatrix<f64>, actions: Actions) -> Result<Self, DataError> {
        let t = Trajectory {
            states,
            actions,
            rewards: None,
            final_state: None,
            terminated: false,
            latent: None,
        };
        t.check_lengths(0)?;
        Ok(t)
    }

    /// A trajectory from rows of states.
    pub fn from_rows(states: &[Vec<f64>], actions: Actions) -> Result<Self, DataError> {
        let d = states.first().map_or(0, Vec::len);
        for (step, r) in states.iter().enumerate() {
            if r.len() != d {
                return Err(DataError::Ragged {
                    trajectory: 0,
                    step,
                    field: "states",
                    expected: d,
                    found: r.len(),
                    space_name: "observation",
                });
            }
        }
        let m = DMatrix::from_fn(states.len(), d, |t, j| states[t][j]);
        Trajectory::new(m, actions)
    }

    /// Adds the rewards, one per step.
    pub fn with_rewards(mut self, rewards: Vec<f64>) -> Result<Self, DataError> {
        self.rewards = Some(rewards);
        self.check_lengths(0)?;
        Ok(self)
    }

    /// Adds the observation after the last action and whether the episode ended in a terminal state.
    pub fn with_final_state(mut self, final_state: Vec<f64>, terminated: bool) -> Self {
        self.final_state = Some(final_state);
        self.terminated = terminated;
        self
    }

    /// Adds the latent option path.
    pub fn with_latent(mut self, latent: Latent) -> Result<Self, DataError> {
        self.latent = Some(latent);
        self.check_lengths(0)?;
        Ok(self)
    }

    fn check_lengths(&self, trajectory: usize) -> Result<(), DataError> {
        let t = self.states.nrows();
        if t == 0 {
            return Err(DataError::EmptyTrajectory { trajectory });
        }
        let mismatch = |field, found| DataError::LengthMismatch {
            trajectory,
            field,
            expected: t,
            found,
        };
        if self.actions.len() != t {
            return Err(mismatch("actions", self.actions.len()));
        }
        if let Some(r) = &self.rewards
            && r.len() != t
        {
            return Err(mismatch("rewards", r.len()));
        }
        if let Some(l) = &self.latent {
            if l.options.len() != t {
                return Err(mismatch("options", l.options.len()));
            }
            if l.terminations.len() != t {
                return Err(mismatch("terminations", l.terminations.len()));
            }
        }
        Ok(())
    }

    /// Number of steps T.
    pub fn len(&self) -> usize {
        self.states.nrows()
    }

    /// Always false: a trajectory has at least one step.
    pub fn is_empty(&self) -> bool {
        self.states.nrows() == 0
    }

    /// The `T × d` state matrix.
    pub fn states(&self) -> &DMatrix<f64> {
        &self.states
    }

    /// The actions.
    pub fn actions(&self) -> &Actions {
        &self.actions
    }

    /// The rewards, if recorded.
    pub fn rewards(&self) -> Option<&[f64]> {
        self.rewards.as_deref()
    }

    /// The observation after the last action, if recorded.
    pub fn final_state(&self) -> Option<&[f64]> {
        self.final_state.as_deref()
    }

    /// Whether the episode ended in a terminal state after the last action.
    pub fn terminated(&self) -> bool {
        self.terminated
    }

    /// The latent option path, if known.
    pub fn latent(&self) -> Option<&Latent> {
        self.latent.as_ref()
    }

    /// The trajectory without its latent option path (fitting never reads it).
    pub fn without_latent(mut self) -> Self {
        self.latent = None;
        self
    }

    /// The undiscounted return Σ r_t (0 without rewards).
    pub fn total_reward(&self) -> f64 {
        self.rewards.as_ref().map_or(0.0, |r| r.iter().sum())
    }

    /// Checks every row against the spaces; errors name trajectory `index`.
    fn validate(&self, index: usize, obs: &Space, act: &Space) -> Result<(), DataError> {
        self.check_lengths(index).map_err(|e| match e {
            DataError::EmptyTrajectory { .. } => DataError::EmptyTrajectory { trajectory: index },
            DataError::LengthMismatch {
                field,
                expected,
                found,
                ..
            } => DataError::LengthMismatch {
                trajectory: index,
                field,
                expected,
                found,
            },
            other => other,
        })?;
        let mut row = vec![0.0; self.states.ncols()];
        for t in 0..self.len() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = self.states[(t, j)];
            }
            obs.check_row(&row)
                .map_err(|e| e.at(index, t, "states", "observation"))?;
        }
        match (&self.actions, act) {
            (Actions::Discrete(v), Space::Discrete { n }) => {
                for (t, &a) in v.iter().enumerate() {
                    if a >= *n {
                        return Err(DataError::OutOfSpace {
                            trajectory: index,
                            step: t,
                            field: "actions",
                            value: a as f64,
                            n: *n,
                        });
                    }
                }
            }
            (Actions::Continuous(m), Space::Box { .. }) => {
                let mut row = vec![0.0; m.ncols()];
                for t in 0..m.nrows() {
                    for (j, v) in row.iter_mut().enumerate() {
                        *v = m[(t, j)];
                    }
                    act.check_row(&row)
                        .map_err(|e| e.at(index, t, "actions", "action"))?;
                }
            }
            (a, s) => {
                return Err(DataError::ActionKind {
                    trajectory: index,
                    step: 0,
                    expected: if s.is_discrete() {
                        "discrete"
                    } else {
                        "continuous"
                    },
                    found: format!("{} actions", a.kind_name()),
                });
            }
        }
        if let Some(r) = &self.rewards {
            for (t, &v) in r.iter().enumerate() {
                if !v.is_finite() {
                    return Err(DataError::NonFinite {
                        trajectory: index,
                        step: t,
                        field: "rewards",
                        column: 0,
                        value: v,
                    });
                }
            }
        }
        if let Some(f) = &self.final_state {
            obs.check_row(f)
                .map_err(|e| e.at(index, self.len(), "final_state", "observation"))?;
        }
        Ok(())
    }
}
