//! SMDP ("macro") Q-learning over primitives and options (`docs/algorithms.md#smdp-q-learning`;
//! **\[STD\]**: Sutton, Precup & Singh 1999; McGovern, Sutton & Fagg 1997), with the optional
//! one-step updates inside options (`update_primitives_inside_options`) and intra-option learning
//! (`intra_option`).
//!
//! One episode ([`Agent::run_episode`]): from the start, at each decision point choose ε-greedily
//! among `O(s)` = the primitives and the options with `s ∈ I_o`; run the choice until it ends
//! (a primitive after one step; an option when `β_o(s') = 1`, at the goal, at the episode cap
//! `T_max`, or after `k_max` steps), then
//!
//! ```text
//! Q(s_t, o) ← Q(s_t, o) + α [ R + γ^k (1 − done) max_{o' ∈ O(s_{t+k})} Q(s_{t+k}, o') − Q(s_t, o) ]
//! ```
//!
//! with `R = Σ_j γ^j r_{t+j+1}` (for a primitive, k = 1: one-step Q-learning). Every backup's max
//! ranges over `O(s')`, options included (a primitive's one-step target too). `done` is 1 only at
//! the goal, never for the time-out.
//!
//! When `intra_option` is on, after every primitive transition `(s, a, r, s')` every option with
//! `s ∈ I_o` and `π_o(s) = a` — the executing one included — gets the intra-option update
//! (its target bootstraps from `Q(s', o)` if `o` continues in `s'`, from `max_{O(s')} Q` if it
//! terminates); the SMDP update of the executing option is applied as well ("Macro-Q plus intra-option",
//! **\[MEM\]**).

use rand::Rng;

use crate::experience::{GridDynamics, N_ACTIONS, Transition};
use crate::options::{GridOption, OptionSet};
use crate::q_learning::{LearnerSettings, QTable};

/// What one episode did.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeOutcome {
    /// Every primitive transition, options' steps included, in time order.
    pub transitions: Vec<Transition>,
    /// Undiscounted return.
    pub ret: f64,
    /// Whether the goal was reached (otherwise the episode hit `T_max`).
    pub reached_goal: bool,
    /// Option executions started.
    pub option_calls: usize,
    /// Primitive steps taken inside options.
    pub option_steps: usize,
}

impl EpisodeOutcome {
    /// Primitive steps (= steps to goal when the goal was reached; `T_max` otherwise).
    pub fn steps(&self) -> usize {
        self.transitions.len()
    }
}

/// A tabular SMDP Q-learner with its options (module docs).
#[derive(Debug, Clone)]
pub struct Agent {
    settings: LearnerSettings,
    q: QTable,
    options: OptionSet,
}

impl Agent {
    /// A learner over `cells` states with no options; `settings` must have been validated.
    pub fn new(settings: LearnerSettings, cells: usize) -> Self {
        Agent {
            q: QTable::new(cells, settings.q0),
            options: OptionSet::new(cells),
            settings,
        }
    }

    /// The settings.
    pub fn settings(&self) -> &LearnerSettings {
        &self.settings
    }

    /// The Q-table.
    pub fn q(&self) -> &QTable {
        &self.q
    }

    /// The options.
    pub fn options(&self) -> &OptionSet {
        &self.options
    }

    /// Adds an option, its Q-values initialised by `option_q_init`.
    pub fn add_option(&mut self, option: GridOption) {
        self.q
            .add_option(&option.initiation(), self.settings.option_q_init);
        self.options.push(option);
    }

    fn choices_into(&self, s: usize, out: &mut Vec<usize>) {
        out.clear();
        out.extend(0..N_ACTIONS);
        out.extend(self.options.available(s).iter().map(|&k| N_ACTIONS + k));
    }

    /// `max_{o ∈ O(s)} Q(s, o)`.
    fn value(&self, s: usize, buf: &mut Vec<usize>) -> f64 {
        self.choices_into(s, buf);
        self.q.max_over(s, buf)
    }

    /// The per-primitive updates: one-step Q-learning for `(s, a)` when `one_step`, and the
    /// intra-option updates when enabled.
    fn primitive_updates(&mut self, tr: &Transition, one_step: bool, buf: &mut Vec<usize>) {
        let (alpha, gamma) = (self.settings.alpha, self.settings.gamma);
        let v_next = if tr.done {
            0.0
        } else {
            self.value(tr.next, buf)
        };
        if one_step {
            self.q
                .update(tr.state, tr.action, alpha, tr.reward + gamma * v_next);
        }
        if self.settings.intra_option {
            for i in 0..self.options.available(tr.state).len() {
                let k = self.options.available(tr.state)[i];
                let Some(o) = self.options.get(k) else {
                    continue;
                };
                if o.action(tr.state) != tr.action {
                    continue;
                }
                let u = if tr.done {
                    0.0
                } else if o.terminates(tr.next) {
                    v_next
                } else {
                    self.q.get(tr.next, N_ACTIONS + k)
                };
                self.q
                    .update(tr.state, N_ACTIONS + k, alpha, tr.reward + gamma * u);
            }
        }
    }

    /// Runs one learning episode from `start` (module docs). `choice_rng` draws the ε-greedy
    /// choices, `env_rng` the moves.
    pub fn run_episode(
        &mut self,
        dynamics: &GridDynamics<'_>,
        start: usize,
        choice_rng: &mut dyn Rng,
        env_rng: &mut dyn Rng,
    ) -> EpisodeOutcome {
        let (alpha, gamma, t_max, k_max) = (
            self.settings.alpha,
            self.settings.gamma,
            self.settings.t_max,
            self.settings.k_max,
        );
        let inside = self.settings.update_primitives_inside_options;
        let mut buf = Vec::new();
        let mut choices = Vec::new();
        let mut out = EpisodeOutcome {
            transitions: Vec::new(),
            ret: 0.0,
            reached_goal: false,
            option_calls: 0,
            option_steps: 0,
        };
        let mut s = start;
        while out.transitions.len() < t_max && !out.reached_goal {
            self.choices_into(s, &mut choices);
            let c = self
                .q
                .epsilon_greedy(s, &choices, self.settings.epsilon, choice_rng);
            if c < N_ACTIONS {
                let t = out.transitions.len() + 1;
                let (next, reward, done) = dynamics.step(s, c, t, env_rng);
                let tr = Transition {
                    state: s,
                    action: c,
                    reward,
                    next,
                    done,
                };
                self.primitive_updates(&tr, true, &mut buf);
                out.transitions.push(tr);
                out.ret += reward;
                out.reached_goal = done;
                s = next;
                continue;
            }
            let k = c - N_ACTIONS;
            out.option_calls += 1;
            let s0 = s;
            let (mut big_r, mut discount, mut steps) = (0.0, 1.0, 0usize);
            while let Some(o) = self.options.get(k) {
                let a = o.action(s);
                let t = out.transitions.len() + 1;
                let (next, reward, done) = dynamics.step(s, a, t, env_rng);
                let tr = Transition {
                    state: s,
                    action: a,
                    reward,
                    next,
                    done,
                };
                self.primitive_updates(&tr, inside, &mut buf);
                out.transitions.push(tr);
                out.ret += reward;
                out.option_steps += 1;
                big_r += discount * reward;
                discount *= gamma;
                steps += 1;
                s = next;
                out.reached_goal = done;
                let ends = self.options.get(k).is_none_or(|o| o.terminates(s));
                if done || ends || steps >= k_max || out.transitions.len() >= t_max {
                    break;
                }
            }
            let v_next = if out.reached_goal {
                0.0
            } else {
                self.value(s, &mut buf)
            };
            self.q.update(s0, c, alpha, big_r + discount * v_next);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use optinf_envs::grid::{GridSettings, MapSource};
    use optinf_envs::{GridMap, GridWorld};
    use optinf_framework::rng::seeded;

    fn corridor() -> GridWorld {
        // S . . G in one row, deterministic moves.
        GridWorld::new(
            "corridor",
            GridMap::parse("S..G").unwrap(),
            MapSource::Text,
            GridSettings {
                success_prob: 1.0,
                steps: 500,
            },
        )
        .unwrap()
    }

    #[test]
    fn an_option_runs_to_its_target_and_gets_the_smdp_update() {
        let world = corridor();
        let dynamics = GridDynamics::new(&world);
        let settings = LearnerSettings {
            epsilon: 0.0,
            alpha: 1.0,
            gamma: 0.5,
            ..LearnerSettings::default()
        };
        let mut agent = Agent::new(settings, 4);
        // Make every primitive look bad in state 0, so the option (Q = 0) is chosen.
        for a in 0..4 {
            agent.q.update(0, a, 1.0, -100.0);
        }
        agent.add_option(GridOption::new(4, &[0, 1], &[2], vec![3; 4]).unwrap());
        agent.q.update(0, 4, 1.0, 0.0);
        agent.q.update(2, 3, 1.0, 50.0);
        let (mut c, mut e) = (seeded(1, 0), seeded(1, 1));
        let out = agent.run_episode(&dynamics, 0, &mut c, &mut e);
        assert_eq!(out.option_calls, 1);
        assert_eq!(out.transitions[0].next, 1);
        assert_eq!(out.transitions[1].next, 2);
        // R = −1 + 0.5·(−1) = −1.5, k = 2, then + γ² max Q(2, ·) = 0.25 · 50.
        assert_eq!(agent.q.get(0, 4), 11.0);
        assert!(out.reached_goal);
        assert_eq!(out.steps(), 3);
        // The last step onto the goal at t = 3 pays T − t = 497.
        assert_eq!(out.ret, -2.0 + 497.0);
    }

    #[test]
    fn the_episode_stops_at_t_max() {
        let world = corridor();
        let dynamics = GridDynamics::new(&world);
        let settings = LearnerSettings {
            epsilon: 0.0,
            t_max: 7,
            ..LearnerSettings::default()
        };
        let mut agent = Agent::new(settings, 4);
        // Only "left" looks good: the agent bumps into the wall forever.
        agent.q.update(0, 2, 1.0, 10.0);
        let out = agent.run_episode(&dynamics, 0, &mut seeded(1, 0), &mut seeded(1, 1));
        assert_eq!(out.steps(), 7);
        assert!(!out.reached_goal);
    }
}
