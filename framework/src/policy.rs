//! The hierarchical policy (Eq. 2) and its sampling loop (Table 1): at every step
//! b ~ π(b | s, ō); if b = 1 then o ~ π(o | s), else o = ō (Eq. 1); a ~ π(a | s, o). The first step
//! always activates (b_1 = 1).

use nalgebra::DMatrix;
use rand::{Rng, RngExt};

use crate::data::{Action, Actions, Latent, Trajectory};
use crate::env::Environment;
use crate::error::{Error, Result};
use crate::model::OptionModel;
pub use crate::rng::sample_index;

/// How the sub-policy's action is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActionMode {
    /// Sample a ~ π(a | s, o) (the stochastic hierarchical policy).
    Sample,
    /// Take the sub-policy's mean (or most probable) action; options and terminations are still
    /// sampled.
    Mean,
}

/// One decision of the hierarchical policy.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// Whether the previous option terminated (always true on the first step).
    pub terminated: bool,
    /// The active option.
    pub option: usize,
    /// The action.
    pub action: Action,
}

impl OptionModel {
    /// One step of the hierarchical policy in state `state`, given the option active before it.
    pub fn decide(
        &self,
        state: &[f64],
        previous: Option<usize>,
        mode: ActionMode,
        rng: &mut dyn Rng,
    ) -> Result<Decision> {
        let states = DMatrix::from_row_slice(1, state.len(), state);
        // Only the nodes the components read (a weighter's value features are not needed here).
        let features = self.component_features(&states)?;
        let terminated = match previous {
            None => true,
            Some(o) if o >= self.options() => {
                return Err(Error::input(
                    "policy",
                    format!(
                        "previous option {o} is not one of the {} options",
                        self.options()
                    ),
                ));
            }
            Some(o) => {
                let b = &self.terminations()[o];
                let p = b.component.prob_terminate(features.get(b.node))?;
                let p = p.get(0).copied().unwrap_or(1.0);
                rng.random::<f64>() < p
            }
        };
        let option = match (terminated, previous) {
            (false, Some(o)) => o,
            _ => {
                let a = self.activation();
                let lp = a.component.log_probs(features.get(a.node))?;
                let probs: Vec<f64> = (0..self.options()).map(|o| lp[(0, o)].exp()).collect();
                sample_index(&probs, rng)
            }
        };
        let sp = &self.sub_policies()[option];
        let phi = features.get(sp.node);
        let row: Vec<f64> = phi.row(0).iter().copied().collect();
        let action = match mode {
            ActionMode::Sample => sp.component.sample(&row, rng)?,
            ActionMode::Mean => sp.component.mean_action(&row)?,
        };
        Ok(Decision {
            terminated,
            option,
            action,
        })
    }

    /// Runs one episode of the hierarchical policy in `env`, for at most `max_steps` steps (the
    /// environment's own limit when `None`), and records states, actions, rewards, options and
    /// terminations.
    pub fn rollout(
        &self,
        env: &mut dyn Environment,
        mode: ActionMode,
        max_steps: Option<usize>,
        rng: &mut dyn Rng,
    ) -> Result<Trajectory> {
        if env.observation_space() != *self.observation_space() {
            return Err(Error::input(
                "rollout",
                format!(
                    "environment `{}` observes {} but the model expects {}",
                    env.kind(),
                    env.observation_space().describe(),
                    self.observation_space().describe()
                ),
            ));
        }
        let limit = max_steps.unwrap_or_else(|| env.max_steps()).max(1);
        let mut state = env.reset(rng)?;
        let mut states: Vec<Vec<f64>> = Vec::with_capacity(limit);
        let mut actions: Vec<Action> = Vec::with_capacity(limit);
        let mut rewards = Vec::with_capacity(limit);
        let mut options = Vec::with_capacity(limit);
        let mut terminations = Vec::with_capacity(limit);
        let mut previous = None;
        let mut terminated = false;
        for _ in 0..limit {
            let d = self.decide(&state, previous, mode, rng)?;
            let step = env.step(&d.action, rng)?;
            states.push(std::mem::replace(&mut state, step.observation));
            actions.push(d.action);
            rewards.push(step.reward);
            options.push(d.option);
            terminations.push(d.terminated);
            previous = Some(d.option);
            if step.terminated || step.truncated {
                terminated = step.terminated;
                break;
            }
        }
        let acts = match self.action_space().discrete_size() {
            Some(_) => Actions::Discrete(
                actions
                    .iter()
                    .map(|a| match a {
                        Action::Discrete(i) => Ok(*i),
                        Action::Continuous(_) => Err(Error::input(
                            "rollout",
                            "a sub-policy gave a continuous action for a discrete action space",
                        )),
                    })
                    .collect::<Result<_>>()?,
            ),
            None => {
                let d = self.action_space().dim();
                let rows: Vec<Vec<f64>> = actions.iter().map(Action::to_row).collect();
                if let Some(r) = rows.iter().find(|r| r.len() != d) {
                    return Err(Error::input(
                        "rollout",
                        format!(
                            "a sub-policy gave an action of width {}, expected {d}",
                            r.len()
                        ),
                    ));
                }
                Actions::from_rows(&rows, d)
            }
        };
        let traj = Trajectory::from_rows(&states, acts)?
            .with_rewards(rewards)?
            .with_latent(Latent {
                options,
                terminations,
            })?
            .with_final_state(state, terminated);
        Ok(traj)
    }
}
