//! Transitions (s, a, r, s', done) of a batch of rollouts, the input of every weighter.
//!
//! Step t of a trajectory gives the sample (s_t, a_t, r_t, s_{t+1}, done = false) for t < T; the
//! last step takes s' = the trajectory's [`final_state`](optinf_framework::Trajectory::final_state)
//! and done = [`terminated`](optinf_framework::Trajectory::terminated). `done` is true only for a
//! true terminal state, never for a time-out (`docs/algorithms.md#transitions`).
//!
//! **A trajectory without a final state.** Its last step has no successor (`has_next = false`):
//! * TD targets (Q-learning, LSTDQ) need s' only when the step is not terminal, so a
//!   successor-less step that is not `terminated` is left out of the TD updates and of the LSTDQ
//!   system; a `terminated` one keeps its target r (nothing is bootstrapped).
//! * REPS / HiREPS evaluate its successor's features at its own state (s' := s, V(s') ≈ V(s)):
//!   Δφ = 0 in the average-reward form, and Δφ = γ φ(s) − φ(s) + (1 − γ) φ̄₀ = (1 − γ)(φ̄₀ − φ(s))
//!   with a `discount` γ (before the per-feature scaling; see [`crate::reps`]).
//! * Every step still gets a weight: Q-based weighters read Q(s, ·) at the step's own state.
//!
//! Internally the next state of a successor-less step is stored as the step's own state, so that
//! features can be evaluated on one matrix; [`Transitions::has_next`] tells them apart.

use nalgebra::{DMatrix, DVector};
use optinf_framework::data::{Actions, Dataset};
use optinf_framework::error::{Error, Result};

/// The transitions of a batch, stacked trajectory after trajectory in time order.
#[derive(Debug, Clone, PartialEq)]
pub struct Transitions {
    states: DMatrix<f64>,
    next_states: DMatrix<f64>,
    actions: Actions,
    rewards: Vec<f64>,
    done: Vec<bool>,
    has_next: Vec<bool>,
    starts: Vec<usize>,
}

impl Transitions {
    /// The transitions of every step of `data`. A trajectory without rewards is an error naming
    /// it (`place` is the caller, e.g. `weighter (lspi)`).
    pub fn from_dataset(data: &Dataset, place: &str) -> Result<Self> {
        let d = data.observation_space().dim();
        let n = data.total_steps();
        let mut states = DMatrix::zeros(n, d);
        let mut next_states = DMatrix::zeros(n, d);
        let mut rewards = Vec::with_capacity(n);
        let mut done = Vec::with_capacity(n);
        let mut has_next = Vec::with_capacity(n);
        let mut starts = Vec::with_capacity(data.len() + 1);
        let mut row = 0;
        for (i, traj) in data.trajectories().iter().enumerate() {
            let r = traj.rewards().ok_or_else(|| {
                Error::input(
                    place,
                    format!(
                        "trajectory {i} has no rewards; an RL weighter needs rollouts that record \
                         the reward of every step (`rewards` in the demonstrations file), or use no \
                         weighter for imitation learning"
                    ),
                )
            })?;
            let len = traj.len();
            starts.push(row);
            states.rows_mut(row, len).copy_from(traj.states());
            for t in 0..len {
                let dst = row + t;
                if t + 1 < len {
                    next_states
                        .row_mut(dst)
                        .copy_from(&traj.states().row(t + 1));
                    done.push(false);
                    has_next.push(true);
                } else {
                    match traj.final_state() {
                        Some(f) if f.len() == d => {
                            for (j, v) in f.iter().enumerate() {
                                next_states[(dst, j)] = *v;
                            }
                            has_next.push(true);
                        }
                        Some(f) => {
                            return Err(Error::input(
                                place,
                                format!(
                                    "trajectory {i}: final_state has {} values, the observation space has width {d}",
                                    f.len()
                                ),
                            ));
                        }
                        None => {
                            next_states.row_mut(dst).copy_from(&traj.states().row(t));
                            has_next.push(false);
                        }
                    }
                    done.push(traj.terminated());
                }
            }
            rewards.extend_from_slice(r);
            row += len;
        }
        starts.push(row);
        let actions = Actions::concat(data.trajectories().iter().map(|t| t.actions()))?;
        Ok(Transitions {
            states,
            next_states,
            actions,
            rewards,
            done,
            has_next,
            starts,
        })
    }

    /// Number of transitions N (= steps of the batch).
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// True when there is no transition (a data set always has one).
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// The `N × d` states s_i.
    pub fn states(&self) -> &DMatrix<f64> {
        &self.states
    }

    /// The `N × d` next states s'_i (a successor-less step repeats its own state).
    pub fn next_states(&self) -> &DMatrix<f64> {
        &self.next_states
    }

    /// The stacked actions.
    pub fn actions(&self) -> &Actions {
        &self.actions
    }

    /// The rewards r_i.
    pub fn rewards(&self) -> &[f64] {
        &self.rewards
    }

    /// done_i: s'_i is a terminal state (no bootstrap).
    pub fn done(&self) -> &[bool] {
        &self.done
    }

    /// Whether s'_i is known (false only for the last step of a trajectory without a final state).
    pub fn has_next(&self) -> &[bool] {
        &self.has_next
    }

    /// Whether transition i gives a TD target: it is terminal, or its successor is known.
    pub fn has_target(&self, i: usize) -> bool {
        self.done[i] || self.has_next[i]
    }

    /// Number of trajectories.
    pub fn trajectories(&self) -> usize {
        self.starts.len() - 1
    }

    /// First row and length of trajectory `i`.
    pub fn span(&self, i: usize) -> (usize, usize) {
        (self.starts[i], self.starts[i + 1] - self.starts[i])
    }

    /// Splits one value per transition into one vector per trajectory (the layout of
    /// [`RlWeights::log_weights`](optinf_framework::RlWeights)).
    pub fn split(&self, values: &[f64]) -> Vec<DVector<f64>> {
        (0..self.trajectories())
            .map(|i| {
                let (s, l) = self.span(i);
                DVector::from_column_slice(&values[s..s + l])
            })
            .collect()
    }

    /// The discrete actions, or an error for continuous ones.
    pub fn discrete_actions(&self, place: &str) -> Result<&[usize]> {
        match &self.actions {
            Actions::Discrete(v) => Ok(v),
            Actions::Continuous(_) => Err(Error::input(
                place,
                "needs discrete actions (a Discrete action space), found continuous ones",
            )),
        }
    }

    /// The states and next states as indices of `Discrete(n)`.
    pub fn discrete_states(&self, n: usize, place: &str) -> Result<(Vec<usize>, Vec<usize>)> {
        let index = |m: &DMatrix<f64>, what: &str| -> Result<Vec<usize>> {
            if m.ncols() != 1 {
                return Err(Error::input(
                    place,
                    format!(
                        "needs Discrete states (one whole number per row), found rows of width {}",
                        m.ncols()
                    ),
                ));
            }
            m.column(0)
                .iter()
                .enumerate()
                .map(|(i, &v)| {
                    if v >= 0.0 && v.fract() == 0.0 && v < n as f64 {
                        Ok(v as usize)
                    } else {
                        Err(Error::input(
                            place,
                            format!("{what} {i} is {v}, not a state of Discrete({n})"),
                        ))
                    }
                })
                .collect()
        };
        Ok((
            index(&self.states, "state")?,
            index(&self.next_states, "next state")?,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use optinf_framework::{Space, Trajectory};

    fn traj(states: &[f64], actions: &[usize], rewards: &[f64]) -> Trajectory {
        let rows: Vec<Vec<f64>> = states.iter().map(|s| vec![*s]).collect();
        Trajectory::from_rows(&rows, Actions::Discrete(actions.to_vec()))
            .unwrap()
            .with_rewards(rewards.to_vec())
            .unwrap()
    }

    #[test]
    fn successors_final_states_and_done() {
        let a = traj(&[0.0, 1.0, 2.0], &[1, 1, 0], &[-1.0, -1.0, 5.0])
            .with_final_state(vec![3.0], true);
        let b = traj(&[2.0, 1.0], &[0, 0], &[-1.0, -2.0]);
        let data = Dataset::new(Space::discrete(4), Space::discrete(2), vec![a, b]).unwrap();
        let tr = Transitions::from_dataset(&data, "test").unwrap();
        assert_eq!(tr.len(), 5);
        assert_eq!(tr.trajectories(), 2);
        assert_eq!(tr.span(1), (3, 2));
        let (s, s2) = tr.discrete_states(4, "test").unwrap();
        assert_eq!(s, vec![0, 1, 2, 2, 1]);
        assert_eq!(s2, vec![1, 2, 3, 1, 1]);
        assert_eq!(tr.done(), &[false, false, true, false, false]);
        assert_eq!(tr.has_next(), &[true, true, true, true, false]);
        assert!(tr.has_target(2) && !tr.has_target(4));
        let parts = tr.split(&[1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!(parts[1].as_slice(), &[4.0, 5.0]);
    }

    #[test]
    fn missing_rewards_is_an_error_naming_the_trajectory() {
        let a = traj(&[0.0], &[0], &[1.0]);
        let b = Trajectory::from_rows(&[vec![1.0]], Actions::Discrete(vec![0])).unwrap();
        let data = Dataset::new(Space::discrete(2), Space::discrete(1), vec![a, b]).unwrap();
        let e = Transitions::from_dataset(&data, "weighter (x)")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("weighter (x)") && e.contains("trajectory 1 has no rewards"),
            "{e}"
        );
    }
}
