//! L-Cut (Şimşek, Wolfe & Barto, ICML 2005; `docs/algorithms.md#l-cut`): after every episode,
//! split the local graph of its transitions with the spectral normalized cut ([`crate::ncut`]),
//! count how often each state lies on the boundary of an accepted split, and make states that are
//! hit consistently into subgoals with an option each.
//!
//! * Window (**\[OURS\]**): the transitions of the episode just ended, at most the last `h_max`.
//! * Accept a split iff `NCut ≤ t_c` (**\[OURS\]** 0.1).
//! * Hits (**\[MEM\]**; defaults from third-party code, unverified): `n_v(s) += 1` for every
//!   state of the local graph; `n_h(s) += 1` for every endpoint of a cut edge of an accepted split.
//!   `s` passes when `n_v(s) ≥ t_o` and `n_h(s)/n_v(s) ≥ t_p`.
//! * Neighbour suppression (**\[OURS\]**, flag `neighbour_suppression`): among passing states
//!   that are adjacent in the global observed transition graph, only the one with the largest
//!   `n_h/n_v` (ties: larger `n_h`, then the smaller state) is kept; and (our extension, same
//!   flag) a state adjacent to an existing subgoal is not made a new one — the door's neighbour
//!   is the same bottleneck as the door. The goal and existing subgoals are never new subgoals
//!   (the goal still takes part in the comparison when it passes the test).
//! * Option: `T_o = {g}`; `I_o` = the union of the vertex sets of the (at most `m_i`)
//!   most recent local graphs in which `g` was hit, minus `g`; policy by replay
//!   (`docs/algorithms.md#option-replay`) on the last `replay_episodes` episodes; created once, when `g` first passes; never deleted.

use std::collections::{BTreeSet, VecDeque};

use optinf_framework::error::{Result, SpecError};
use rand::Rng;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::DiscoveredOption;
use crate::experience::Transition;
use crate::graph::TransitionCounts;
use crate::ncut::{LocalGraph, NCutSplit, spectral_ncut};
use crate::options::GridOption;
use crate::qcut::NewOption;
use crate::replay::{ReplaySettings, SubTask, learn_option_policy};

/// L-Cut's settings (`docs/algorithms.md#l-cut`): `"cut": {...}` of an `l_cut` baseline, every
/// field optional.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct LCutSettings {
    /// At most this many (the last) transitions of an episode form the local graph, an integer
    /// ≥ 2. Default 1000.
    #[schemars(range(min = 2))]
    pub h_max: usize,
    /// Accept a split iff its NCut (in [0, 2]) is at most `t_c`: a finite number ≥ 0 (≥ 2
    /// accepts every split). Default 0.1.
    #[schemars(range(min = 0.0))]
    pub t_c: f64,
    /// A state needs at least `t_o` local graphs before it can pass, an integer ≥ 1. Default
    /// 10.
    #[schemars(range(min = 1))]
    pub t_o: usize,
    /// ... and a hit ratio `n_h/n_v ≥ t_p`, in (0, 1]. Default 0.25.
    #[schemars(range(max = 1.0), extend("exclusiveMinimum" = 0.0))]
    pub t_p: f64,
    /// `M_I`: the initiation set joins the vertex sets of this many recent hit graphs, an
    /// integer ≥ 1. Default 10.
    #[schemars(range(min = 1))]
    pub m_i: usize,
    /// The replay memory of the option policies: the last this many episodes, an integer ≥ 1.
    /// Default 50.
    #[schemars(range(min = 1))]
    pub replay_episodes: usize,
    /// Neighbour suppression (of passing states next to a better one or to a subgoal) on or
    /// off. Default true.
    pub neighbour_suppression: bool,
    /// An extension, **\[OURS\]** (opt-in): states within this many hops of the goal in the
    /// observed graph are never subgoals, an integer ≥ 0. Default 0 (L-Cut's rule that only the
    /// goal itself is excluded). With the defaults L-Cut puts a subgoal 1–2 cells from the goal in
    /// every run on the three maps (see the crate README); this switch lets that effect be
    /// measured.
    pub goal_exclusion_hops: usize,
}

impl Default for LCutSettings {
    fn default() -> Self {
        LCutSettings {
            h_max: 1000,
            t_c: 0.1,
            t_o: 10,
            t_p: 0.25,
            m_i: 10,
            replay_episodes: 50,
            neighbour_suppression: true,
            goal_exclusion_hops: 0,
        }
    }
}

impl LCutSettings {
    /// Checks every setting; `place` is the spec path.
    pub fn validate(&self, place: &str) -> Result<(), SpecError> {
        let bad = |field: &str, message: String| {
            Err(SpecError::invalid(format!("{place}.{field}"), message))
        };
        if self.h_max < 2 {
            return bad(
                "h_max",
                format!(
                    "{} must be at least 2 transitions (default 1000)",
                    self.h_max
                ),
            );
        }
        if !(self.t_c >= 0.0 && self.t_c.is_finite()) {
            return bad(
                "t_c",
                format!(
                    "{} must be a number ≥ 0 (default 0.1; NCut lies in [0, 2])",
                    self.t_c
                ),
            );
        }
        if self.t_o == 0 {
            return bad("t_o", "give at least 1 local graph (default 10)".into());
        }
        if !(self.t_p > 0.0 && self.t_p <= 1.0) {
            return bad(
                "t_p",
                format!("{} must be a ratio in (0, 1] (default 0.25)", self.t_p),
            );
        }
        if self.m_i == 0 {
            return bad("m_i", "give at least 1 graph (default 10)".into());
        }
        if self.replay_episodes == 0 {
            return bad(
                "replay_episodes",
                "give at least 1 episode (default 50)".into(),
            );
        }
        Ok(())
    }
}

/// What one local graph gave.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalCutReport {
    /// Vertices of the local graph.
    pub vertices: usize,
    /// The best spectral split (if any).
    pub split: Option<NCutSplit>,
    /// Whether it was accepted (`NCut ≤ t_c`).
    pub accepted: bool,
}

/// L-Cut's state across episodes (module docs).
#[derive(Debug, Clone)]
pub struct LCutDiscovery {
    settings: LCutSettings,
    replay: ReplaySettings,
    goal: usize,
    counts: TransitionCounts,
    memory: VecDeque<Vec<Transition>>,
    n_v: Vec<usize>,
    n_h: Vec<usize>,
    /// Per state: indices into `graphs` of the most recent local graphs where it was a hit.
    hit_graphs: Vec<VecDeque<usize>>,
    /// The vertex sets of the local graphs with an accepted split.
    graphs: Vec<Vec<usize>>,
    subgoals: Vec<usize>,
    /// Local graphs built.
    pub local_graphs: usize,
    /// Splits accepted.
    pub accepted_splits: usize,
}

impl LCutDiscovery {
    /// L-Cut over `cells` states with goal `goal`; the settings must have been validated.
    pub fn new(settings: LCutSettings, replay: ReplaySettings, cells: usize, goal: usize) -> Self {
        LCutDiscovery {
            settings,
            replay,
            goal,
            counts: TransitionCounts::new(cells),
            memory: VecDeque::new(),
            n_v: vec![0; cells],
            n_h: vec![0; cells],
            hit_graphs: vec![VecDeque::new(); cells],
            graphs: Vec::new(),
            subgoals: Vec::new(),
            local_graphs: 0,
            accepted_splits: 0,
        }
    }

    /// `(n_v(s), n_h(s))`.
    pub fn hits(&self, s: usize) -> (usize, usize) {
        (
            self.n_v.get(s).copied().unwrap_or(0),
            self.n_h.get(s).copied().unwrap_or(0),
        )
    }

    /// `n_h(s)/n_v(s)` (0 when `n_v(s) = 0`).
    pub fn hit_ratio(&self, s: usize) -> f64 {
        let (v, h) = self.hits(s);
        if v == 0 { 0.0 } else { h as f64 / v as f64 }
    }

    /// The subgoals made so far, in order.
    pub fn subgoals(&self) -> &[usize] {
        &self.subgoals
    }

    /// The global observed transition graph.
    pub fn counts(&self) -> &TransitionCounts {
        &self.counts
    }

    /// Builds and splits the local graph of `window` (the last `h_max` of it) and counts the hits.
    /// Transitions naming a state outside the `cells` states are left out.
    pub fn observe_window(&mut self, window: &[Transition]) -> LocalCutReport {
        let cells = self.n_v.len();
        let window: Vec<Transition> = window[window.len().saturating_sub(self.settings.h_max)..]
            .iter()
            .filter(|t| t.state < cells && t.next < cells)
            .copied()
            .collect();
        let graph = LocalGraph::from_window(&window);
        self.local_graphs += 1;
        let id = self.graphs.len();
        for &s in graph.vertices() {
            self.n_v[s] += 1;
        }
        let split = spectral_ncut(&graph);
        let accepted = split.as_ref().is_some_and(|s| s.ncut <= self.settings.t_c);
        if accepted {
            self.accepted_splits += 1;
            // Only graphs of accepted splits can be a hit graph: keep just those.
            self.graphs.push(graph.vertices().to_vec());
            if let Some(split) = &split {
                for &s in &split.boundary {
                    self.n_h[s] += 1;
                    let recent = &mut self.hit_graphs[s];
                    recent.push_back(id);
                    while recent.len() > self.settings.m_i {
                        recent.pop_front();
                    }
                }
            }
        }
        LocalCutReport {
            vertices: graph.vertices().len(),
            split,
            accepted,
        }
    }

    fn passes(&self, s: usize) -> bool {
        self.n_v[s] >= self.settings.t_o && self.hit_ratio(s) >= self.settings.t_p
    }

    /// The states that would become subgoals now (the hit test and the neighbour suppression).
    pub fn new_subgoals(&self) -> Vec<usize> {
        let cells = self.n_v.len();
        let passing: Vec<usize> = (0..cells).filter(|&s| self.passes(s)).collect();
        let passing_set: BTreeSet<usize> = passing.iter().copied().collect();
        let better = |a: usize, b: usize| {
            // Whether a beats b.
            let (ra, rb) = (self.hit_ratio(a), self.hit_ratio(b));
            ra > rb
                || (ra == rb
                    && (self.n_h[a] > self.n_h[b] || (self.n_h[a] == self.n_h[b] && a < b)))
        };
        let near_goal = self.near_goal();
        passing
            .into_iter()
            .filter(|&s| s != self.goal && !near_goal[s] && !self.subgoals.contains(&s))
            .filter(|&s| {
                if !self.settings.neighbour_suppression {
                    return true;
                }
                let nbrs = self.counts.neighbours(s);
                !nbrs.iter().any(|&n| {
                    self.subgoals.contains(&n) || (passing_set.contains(&n) && better(n, s))
                })
            })
            .collect()
    }

    /// States within `goal_exclusion_hops` observed hops (either direction) of the goal.
    fn near_goal(&self) -> Vec<bool> {
        let cells = self.n_v.len();
        let mut near = vec![false; cells];
        if self.goal >= cells {
            return near;
        }
        near[self.goal] = true;
        let mut frontier = vec![self.goal];
        for _ in 0..self.settings.goal_exclusion_hops {
            let mut next = Vec::new();
            for &u in &frontier {
                for v in self.counts.neighbours(u) {
                    if !near[v] {
                        near[v] = true;
                        next.push(v);
                    }
                }
            }
            frontier = next;
        }
        near
    }

    /// Records an episode (0-based index `episode`), splits its local graph and creates the options
    /// of the states that became subgoals.
    pub fn after_episode(
        &mut self,
        episode: usize,
        transitions: &[Transition],
        rng: &mut dyn Rng,
    ) -> Result<Vec<NewOption>> {
        self.counts.add_all(transitions);
        self.memory.push_back(transitions.to_vec());
        while self.memory.len() > self.settings.replay_episodes {
            self.memory.pop_front();
        }
        if transitions.is_empty() {
            return Ok(Vec::new());
        }
        self.observe_window(transitions);
        let mut made = Vec::new();
        for g in self.new_subgoals() {
            // A subgoal made in this loop suppresses its neighbours too.
            if self.settings.neighbour_suppression
                && self
                    .counts
                    .neighbours(g)
                    .iter()
                    .any(|n| self.subgoals.contains(n))
            {
                continue;
            }
            if let Some(option) = self.make_option(episode, g, rng)? {
                made.push(option);
            }
            self.subgoals.push(g);
        }
        Ok(made)
    }

    fn make_option(
        &self,
        episode: usize,
        g: usize,
        rng: &mut dyn Rng,
    ) -> Result<Option<NewOption>> {
        let cells = self.n_v.len();
        let mut init = vec![false; cells];
        for &id in &self.hit_graphs[g] {
            for &s in &self.graphs[id] {
                init[s] = true;
            }
        }
        init[g] = false;
        let initiation: Vec<usize> = (0..cells).filter(|&s| init[s]).collect();
        if initiation.is_empty() {
            return Ok(None);
        }
        let mut targets = vec![false; cells];
        targets[g] = true;
        let learned = learn_option_policy(
            cells,
            SubTask {
                initiation: &init,
                targets: &targets,
            },
            self.memory.iter().map(Vec::as_slice),
            &self.replay,
            rng,
        );
        let option = GridOption::new(cells, &initiation, &[g], learned.policy.clone())?;
        let (n_v, n_h) = self.hits(g);
        let info = DiscoveredOption {
            episode,
            initiation,
            targets: vec![g],
            kind: "l_cut".into(),
            detail: json!({
                "subgoal": g,
                "n_v": n_v,
                "n_h": n_h,
                "hit_ratio": self.hit_ratio(g),
                "hit_graphs": self.hit_graphs[g].len(),
                "replay_sweeps": learned.sweeps,
                "unseen_states": learned.unseen_states,
                "policy": option.policy_pairs(),
            }),
        };
        Ok(Some(NewOption { option, info }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tr(state: usize, next: usize) -> Transition {
        Transition {
            state,
            action: 0,
            reward: -1.0,
            next,
            done: false,
        }
    }

    /// A path 0 – 1 – … – 7 with goal 7, every state visited 10 times and hit `hits[s]` times.
    fn discovery(settings: LCutSettings, hits: [usize; 8]) -> LCutDiscovery {
        let mut l = LCutDiscovery::new(settings, ReplaySettings::default(), 8, 7);
        let walk: Vec<Transition> = (0..7).map(|s| tr(s, s + 1)).collect();
        l.counts.add_all(&walk);
        l.n_v = vec![10; 8];
        l.n_h = hits.to_vec();
        l
    }

    #[test]
    fn the_test_suppresses_weaker_neighbours_and_never_picks_the_goal() {
        // Passing (ratio ≥ 0.25): 2 (0.5), 3 (0.3), 5 (0.4), 7 (the goal, 0.9).
        let hits = [0, 1, 5, 3, 0, 4, 0, 9];
        let l = discovery(LCutSettings::default(), hits);
        assert_eq!(l.new_subgoals(), [2, 5]);
        let off = LCutSettings {
            neighbour_suppression: false,
            ..LCutSettings::default()
        };
        assert_eq!(discovery(off, hits).new_subgoals(), [2, 3, 5]);
        let strict = LCutSettings {
            t_o: 11,
            ..LCutSettings::default()
        };
        assert!(discovery(strict, hits).new_subgoals().is_empty());
    }

    #[test]
    fn goal_exclusion_hops_keeps_subgoals_away_from_the_goal() {
        let hits = [0, 0, 5, 0, 0, 0, 4, 0];
        let l = discovery(LCutSettings::default(), hits);
        assert_eq!(l.new_subgoals(), [2, 6]);
        // A passing goal with a higher ratio suppresses its neighbour like any passing state.
        assert_eq!(
            discovery(LCutSettings::default(), [0, 0, 5, 0, 0, 0, 4, 9]).new_subgoals(),
            [2]
        );
        let far = LCutSettings {
            goal_exclusion_hops: 1,
            ..LCutSettings::default()
        };
        assert_eq!(discovery(far, hits).new_subgoals(), [2]);
    }
}
