//! Learning an option's policy by experience replay on stored transitions (Lin 1992;
//! `docs/algorithms.md#option-replay` — **\[MEM\]** for its use in Q-Cut and L-Cut, **\[OURS\]** for the details).
//!
//! The option's sub-task over its initiation set `I_o` and target set `T_o`:
//!
//! ```text
//! r̃(s, a, s') = R_sub   if s' ∈ T_o          (terminal)
//!               0       if s' ∉ I_o ∪ T_o    (terminal: the option has left its domain)
//!               0       otherwise
//! ```
//!
//! Two ways to get `Q_o(s, a)` for `s ∈ I_o` ([`ReplayMethod`]):
//! * `empirical_model` (default, deterministic): `P̂(s'|s, a)` from the counts of the stored
//!   transitions, then value iteration (in place, states in increasing order) until
//!   `max |ΔQ| < vi_tolerance` (1e-8) or `vi_max_sweeps`; unseen `(s, a)` keep `Q_o = 0`.
//! * `reverse_sweeps` (faithful replay): `n_sweeps` passes of the Q-learning rule with
//!   `α_replay` over the stored transitions with `s ∈ I_o`, each pass in reverse time order.
//!
//! `π_o(s) = argmax_a Q_o(s, a)`, ties broken by the given seeded RNG; a state of `I_o` without
//! stored transitions gets a random action. The policy is then frozen (**\[OURS\]**).

use std::collections::BTreeMap;

use optinf_framework::error::SpecError;
use rand::{Rng, RngExt};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::experience::{N_ACTIONS, Transition};

/// How an option's `Q_o` is computed from the stored transitions (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ReplayMethod {
    /// Value iteration on the empirical model (default).
    #[default]
    EmpiricalModel,
    /// Q-learning sweeps over the transitions in reverse time order.
    ReverseSweeps,
}

/// The settings of the option policies' experience replay (the defaults, all **\[OURS\]**, are
/// listed in `docs/algorithms.md#constants`): `"replay": {...}`, every field optional.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct ReplaySettings {
    /// The method: `empirical_model` (value iteration on the empirical model) or
    /// `reverse_sweeps` (Q-learning over the transitions in reverse time order). Default
    /// `empirical_model`.
    pub method: ReplayMethod,
    /// The pseudo-reward R_sub for reaching a target: a finite number > 0. Default 1.
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub r_sub: f64,
    /// The discount γ_o of the sub-task: in (0, 1), so that shorter paths to the target win.
    /// Default 0.9.
    #[schemars(extend("exclusiveMinimum" = 0.0, "exclusiveMaximum" = 1.0))]
    pub gamma_o: f64,
    /// `reverse_sweeps`: the passes over the transitions, an integer ≥ 1. Default 20.
    #[schemars(range(min = 1))]
    pub n_sweeps: usize,
    /// `reverse_sweeps`: the step size α_replay, in (0, 1]. Default 0.5.
    #[schemars(range(max = 1.0), extend("exclusiveMinimum" = 0.0))]
    pub alpha_replay: f64,
    /// `empirical_model`: value iteration stops when `max |ΔQ|` falls below this: a finite
    /// number > 0. Default 1e-8.
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub vi_tolerance: f64,
    /// `empirical_model`: the most value-iteration sweeps, an integer ≥ 1. Default 10000.
    #[schemars(range(min = 1))]
    pub vi_max_sweeps: usize,
}

impl Default for ReplaySettings {
    fn default() -> Self {
        ReplaySettings {
            method: ReplayMethod::EmpiricalModel,
            r_sub: 1.0,
            gamma_o: 0.9,
            n_sweeps: 20,
            alpha_replay: 0.5,
            vi_tolerance: 1e-8,
            vi_max_sweeps: 10_000,
        }
    }
}

impl ReplaySettings {
    /// Checks every setting; `place` is the spec path.
    pub fn validate(&self, place: &str) -> Result<(), SpecError> {
        let bad = |field: &str, message: String| {
            Err(SpecError::invalid(format!("{place}.{field}"), message))
        };
        if !(self.r_sub > 0.0 && self.r_sub.is_finite()) {
            return bad(
                "r_sub",
                format!("{} must be a positive number (default 1)", self.r_sub),
            );
        }
        if !(self.gamma_o > 0.0 && self.gamma_o < 1.0) {
            return bad(
                "gamma_o",
                format!(
                    "{} must be in (0, 1) so that shorter paths to the target win (default 0.9)",
                    self.gamma_o
                ),
            );
        }
        if self.n_sweeps == 0 {
            return bad(
                "n_sweeps",
                "0 would learn nothing; give at least 1 (default 20)".into(),
            );
        }
        if !(self.alpha_replay > 0.0 && self.alpha_replay <= 1.0) {
            return bad(
                "alpha_replay",
                format!("{} must be in (0, 1] (default 0.5)", self.alpha_replay),
            );
        }
        if !(self.vi_tolerance > 0.0 && self.vi_tolerance.is_finite()) {
            return bad(
                "vi_tolerance",
                format!(
                    "{} must be a positive number (default 1e-8)",
                    self.vi_tolerance
                ),
            );
        }
        if self.vi_max_sweeps == 0 {
            return bad("vi_max_sweeps", "give at least 1 (default 10000)".into());
        }
        Ok(())
    }
}

/// The sub-task of one option over `cells` states.
#[derive(Debug, Clone, Copy)]
pub struct SubTask<'a> {
    /// `I_o` as a mask (targets must not be in it).
    pub initiation: &'a [bool],
    /// `T_o` as a mask.
    pub targets: &'a [bool],
}

impl SubTask<'_> {
    fn inside(&self, s: usize) -> bool {
        self.initiation.get(s).copied().unwrap_or(false) && !self.is_target(s)
    }

    fn is_target(&self, s: usize) -> bool {
        self.targets.get(s).copied().unwrap_or(false)
    }

    /// `(r̃, terminal)` of arriving in `s'`.
    fn arrive(&self, next: usize, r_sub: f64) -> (f64, bool) {
        if self.is_target(next) {
            (r_sub, true)
        } else if !self.inside(next) {
            (0.0, true)
        } else {
            (0.0, false)
        }
    }
}

/// What [`learn_option_policy`] computed.
#[derive(Debug, Clone, PartialEq)]
pub struct OptionPolicy {
    /// `π_o(s)` for every state (a fixed random action outside `I_o` is never read).
    pub policy: Vec<usize>,
    /// `max_a Q_o(s, a)` per state (0 outside `I_o`).
    pub value: Vec<f64>,
    /// Value-iteration sweeps done (`empirical_model`) or passes (`reverse_sweeps`).
    pub sweeps: usize,
    /// States of `I_o` without a stored transition (given a random action).
    pub unseen_states: usize,
}

/// Learns `π_o` for `task` from `episodes` (in time order; module docs). `rng` breaks ties.
pub fn learn_option_policy<'a>(
    cells: usize,
    task: SubTask<'_>,
    episodes: impl IntoIterator<Item = &'a [Transition]>,
    settings: &ReplaySettings,
    rng: &mut dyn Rng,
) -> OptionPolicy {
    let relevant: Vec<&Transition> = episodes
        .into_iter()
        .flatten()
        .filter(|t| t.state < cells && t.action < N_ACTIONS && task.inside(t.state))
        .collect();
    let mut q = vec![[0.0f64; N_ACTIONS]; cells];
    let mut seen = vec![false; cells];
    for t in &relevant {
        seen[t.state] = true;
    }
    let sweeps = match settings.method {
        ReplayMethod::EmpiricalModel => value_iteration(&relevant, task, settings, &mut q),
        ReplayMethod::ReverseSweeps => {
            for _ in 0..settings.n_sweeps {
                for t in relevant.iter().rev() {
                    let (r, terminal) = task.arrive(t.next, settings.r_sub);
                    let v = if terminal { 0.0 } else { max4(&q[t.next]) };
                    let cur = &mut q[t.state][t.action];
                    *cur += settings.alpha_replay * (r + settings.gamma_o * v - *cur);
                }
            }
            settings.n_sweeps
        }
    };
    let mut policy = vec![0usize; cells];
    let mut value = vec![0.0; cells];
    let mut unseen_states = 0;
    for s in 0..cells {
        if !task.inside(s) {
            continue;
        }
        if !seen[s] {
            unseen_states += 1;
            policy[s] = rng.random_range(0..N_ACTIONS);
            continue;
        }
        let best = max4(&q[s]);
        let ties: Vec<usize> = (0..N_ACTIONS).filter(|&a| q[s][a] == best).collect();
        policy[s] = if ties.len() > 1 {
            ties[rng.random_range(0..ties.len())]
        } else {
            ties[0]
        };
        value[s] = best;
    }
    OptionPolicy {
        policy,
        value,
        sweeps,
        unseen_states,
    }
}

fn max4(row: &[f64; N_ACTIONS]) -> f64 {
    row.iter().copied().fold(f64::NEG_INFINITY, f64::max)
}

/// One successor of an empirical `(s, a)`: `(s', P̂(s'|s, a), r̃, terminal)`.
type ModelEntry = (usize, f64, f64, bool);

/// Value iteration on the empirical model; returns the sweeps done.
fn value_iteration(
    relevant: &[&Transition],
    task: SubTask<'_>,
    settings: &ReplaySettings,
    q: &mut [[f64; N_ACTIONS]],
) -> usize {
    // (s, a) → (s' → count), in increasing order.
    let mut counts: BTreeMap<(usize, usize), BTreeMap<usize, u64>> = BTreeMap::new();
    for t in relevant {
        *counts
            .entry((t.state, t.action))
            .or_default()
            .entry(t.next)
            .or_insert(0) += 1;
    }
    let model: Vec<((usize, usize), Vec<ModelEntry>)> = counts
        .into_iter()
        .map(|(sa, next)| {
            let n: u64 = next.values().sum();
            let row = next
                .into_iter()
                .map(|(s2, c)| {
                    let (r, terminal) = task.arrive(s2, settings.r_sub);
                    (s2, c as f64 / n as f64, r, terminal)
                })
                .collect();
            (sa, row)
        })
        .collect();
    let mut sweeps = 0;
    while sweeps < settings.vi_max_sweeps {
        sweeps += 1;
        let mut delta: f64 = 0.0;
        for ((s, a), row) in &model {
            let new: f64 = row
                .iter()
                .map(|&(s2, p, r, terminal)| {
                    p * (r + if terminal {
                        0.0
                    } else {
                        settings.gamma_o * max4(&q[s2])
                    })
                })
                .sum();
            delta = delta.max((new - q[*s][*a]).abs());
            q[*s][*a] = new;
        }
        if delta < settings.vi_tolerance {
            break;
        }
    }
    sweeps
}

#[cfg(test)]
mod tests {
    use super::*;
    use optinf_framework::rng::seeded;

    fn tr(state: usize, action: usize, next: usize) -> Transition {
        Transition {
            state,
            action,
            reward: -1.0,
            next,
            done: false,
        }
    }

    /// A chain 0 – 1 – 2 – 3 (target 3): "right" (3) moves up the chain, "left" (2) down.
    fn chain_experience() -> Vec<Transition> {
        let mut v = Vec::new();
        for s in 0..3 {
            v.push(tr(s, 3, s + 1));
            v.push(tr(s + 1, 2, s));
            v.push(tr(s, 0, s));
        }
        v
    }

    #[test]
    fn both_methods_walk_to_the_target() {
        let init = [true, true, true, false, false];
        let targets = [false, false, false, true, false];
        let task = SubTask {
            initiation: &init,
            targets: &targets,
        };
        let data = chain_experience();
        for method in [ReplayMethod::EmpiricalModel, ReplayMethod::ReverseSweeps] {
            let settings = ReplaySettings {
                method,
                ..ReplaySettings::default()
            };
            let p = learn_option_policy(5, task, [data.as_slice()], &settings, &mut seeded(1, 0));
            assert_eq!(&p.policy[..3], &[3, 3, 3], "{method:?}");
            assert_eq!(p.unseen_states, 0);
        }
        let settings = ReplaySettings::default();
        let p = learn_option_policy(5, task, [data.as_slice()], &settings, &mut seeded(1, 0));
        // V(2) = 1, V(1) = 0.9, V(0) = 0.81.
        assert!((p.value[2] - 1.0).abs() < 1e-9);
        assert!((p.value[1] - 0.9).abs() < 1e-9);
        assert!((p.value[0] - 0.81).abs() < 1e-9);
    }

    #[test]
    fn leaving_the_domain_pays_nothing() {
        // From 1: action 3 reaches the target 2, action 2 leaves to 0 (outside I_o).
        let init = [false, true, false];
        let targets = [false, false, true];
        let task = SubTask {
            initiation: &init,
            targets: &targets,
        };
        let data = [tr(1, 2, 0), tr(1, 3, 2)];
        let p = learn_option_policy(
            3,
            task,
            [data.as_slice()],
            &ReplaySettings::default(),
            &mut seeded(1, 0),
        );
        assert_eq!(p.policy[1], 3);
    }
}
