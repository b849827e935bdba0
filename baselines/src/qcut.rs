//! Q-Cut (Menache, Mannor & Shimkin, ECML 2002; `docs/algorithms.md#q-cut`): cut the global
//! transition graph with an s–t minimum cut, accept cuts that pass the ratio-cut test, and turn
//! each accepted cut into an option "reach the cut from `N_s`" learned by experience replay.
//!
//! * Graph (**\[SRC\]**): the visited states; arcs `i → j` (`i ≠ j`) with capacity
//!   `n(i, j) / n(i)`, `n(i)` counting self-transitions ([`TransitionCounts`]).
//! * Cut (`docs/algorithms.md#max-flow`): exact max-flow ([`min_cut`], tolerance 1e-12); `N_s` =
//!   the states reachable from the source in the residual graph. Source: the start state, or a
//!   super-source over every observed start state (arcs of capacity `1 + Σ c`, larger than any
//!   cut). Sink (**\[OURS\]**): the goal once visited, else the visited state farthest from the
//!   source in BFS hops (ties: the smaller index).
//! * Acceptance (**\[MEM\]** criterion, **\[OURS\]** thresholds): `|N_s||N_t| / c ≥ q_min |V|`
//!   and `min(|N_s|, |N_t|) ≥ n_min = max(n_min_floor, ⌈n_min_fraction · |V|⌉)`, `|V|` the
//!   number of vertices of the graph cut. Optional: `extra_sinks` more sinks (the farthest
//!   states; off by default), keeping the accepted cut of smallest `RC = c / (|N_s||N_t|)`.
//! * Option: `T_o` = heads of the cut arcs, `I_o = N_s \ T_o`, policy by replay
//!   (`docs/algorithms.md#option-replay`) on the stored history. Skipped as a duplicate when `T_o`
//!   equals or touches the target set of an earlier option (**\[OURS\]**: a target equal or
//!   adjacent — an observed arc either way — to an earlier target).
//! * Schedule (**\[OURS\]**): after every `k_cut` episodes once the goal has been reached,
//!   until `n_opt_max` options exist or `max_failed_tries` tries in a row created none.
//! * Segmented Q-Cut (**\[MEM\]**/**\[OURS\]**, flag `segmented`): after an accepted cut of a
//!   segment, cut its sink side (super-source over `T_o`; sink the goal if inside, else the
//!   farthest state) and its source side (the same source; sink the farthest state that is not a
//!   tail of a cut arc), each on the induced subgraph with capacities `n(i, j) / n_Σ(i)` from the
//!   counts inside the segment (self-transitions kept), down to depth `d_max`. Every accepted cut
//!   at any depth proposes one option, sink side first. Segments are recomputed at every try
//!   from the current graph.

use std::collections::{BTreeSet, VecDeque};

use optinf_framework::error::{Result, SpecError};
use rand::Rng;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::DiscoveredOption;
use crate::experience::Transition;
use crate::graph::TransitionCounts;
use crate::maxflow::{DEFAULT_TOLERANCE, min_cut};
use crate::options::GridOption;
use crate::replay::{ReplaySettings, SubTask, learn_option_policy};

/// Q-Cut's settings (`docs/algorithms.md#q-cut`; the defaults, all **\[OURS\]**, are listed in
/// `docs/algorithms.md#constants`): `"cut": {...}` of a `q_cut` baseline, every field optional.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct QCutSettings {
    /// q_min of the ratio test `|N_s||N_t|/c ≥ q_min |V|`: a finite number > 0. Default 10.
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub q_min: f64,
    /// The floor of `n_min = max(n_min_floor, ⌈n_min_fraction · |V|⌉)`, the fewest states on
    /// either side of a cut: an integer ≥ 1. Default 2.
    #[schemars(range(min = 1))]
    pub n_min_floor: usize,
    /// The fraction of the vertices in `n_min`: in [0, 0.5]. Default 0.05.
    #[schemars(range(min = 0.0, max = 0.5))]
    pub n_min_fraction: f64,
    /// Try a cut after every `k_cut` episodes once the goal has been reached, an integer ≥ 1.
    /// Default 5.
    #[schemars(range(min = 1))]
    pub k_cut: usize,
    /// Stop trying once this many options exist, an integer ≥ 0. Default 4.
    pub n_opt_max: usize,
    /// Stop trying after this many tries in a row created no option, an integer ≥ 1. Default 5.
    #[schemars(range(min = 1))]
    pub max_failed_tries: usize,
    /// Segmented Q-Cut (cut the sides of an accepted cut again) on or off. Default true.
    pub segmented: bool,
    /// Segmented Q-Cut: the deepest level of cuts, the whole graph being depth 1, an integer
    /// ≥ 1. Default 3.
    #[schemars(range(min = 1))]
    pub d_max: usize,
    /// Further sinks to try (the states farthest from the source), keeping the accepted cut of
    /// smallest ratio, an integer ≥ 0. Default 0.
    pub extra_sinks: usize,
    /// Residual capacities at or below this count as saturated, in transition probabilities:
    /// in [0, 1e-3). Default 1e-12.
    #[schemars(range(min = 0.0), extend("exclusiveMaximum" = 1e-3))]
    pub tolerance: f64,
    /// The replay memory of the option policies: the last this many episodes, an integer ≥ 1.
    /// Default `null`: the whole history.
    #[schemars(range(min = 1))]
    pub replay_episodes: Option<usize>,
}

impl Default for QCutSettings {
    fn default() -> Self {
        QCutSettings {
            q_min: 10.0,
            n_min_floor: 2,
            n_min_fraction: 0.05,
            k_cut: 5,
            n_opt_max: 4,
            max_failed_tries: 5,
            segmented: true,
            d_max: 3,
            extra_sinks: 0,
            tolerance: DEFAULT_TOLERANCE,
            replay_episodes: None,
        }
    }
}

impl QCutSettings {
    /// Checks every setting; `place` is the spec path.
    pub fn validate(&self, place: &str) -> Result<(), SpecError> {
        let bad = |field: &str, message: String| {
            Err(SpecError::invalid(format!("{place}.{field}"), message))
        };
        if !(self.q_min > 0.0 && self.q_min.is_finite()) {
            return bad(
                "q_min",
                format!("{} must be a positive number (default 10)", self.q_min),
            );
        }
        if self.n_min_floor == 0 {
            return bad(
                "n_min_floor",
                "0 would accept empty sides; give at least 1 (default 2)".into(),
            );
        }
        if !(0.0..=0.5).contains(&self.n_min_fraction) {
            return bad(
                "n_min_fraction",
                format!("{} must be in [0, 0.5] (default 0.05)", self.n_min_fraction),
            );
        }
        if self.k_cut == 0 {
            return bad(
                "k_cut",
                "give at least 1 episode between cuts (default 5)".into(),
            );
        }
        if self.max_failed_tries == 0 {
            return bad("max_failed_tries", "give at least 1 (default 5)".into());
        }
        if self.d_max == 0 {
            return bad(
                "d_max",
                "give at least 1 (1 = the whole graph only; default 3)".into(),
            );
        }
        if !(self.tolerance >= 0.0 && self.tolerance < 1e-3) {
            return bad(
                "tolerance",
                format!("{} must be in [0, 1e-3) (default 1e-12)", self.tolerance),
            );
        }
        if self.replay_episodes == Some(0) {
            return bad("replay_episodes", "0 episodes leave nothing to replay; give at least 1, or null for the whole history".into());
        }
        Ok(())
    }

    /// `n_min` for a graph of `vertices` vertices.
    pub fn n_min(&self, vertices: usize) -> usize {
        self.n_min_floor
            .max((self.n_min_fraction * vertices as f64).ceil() as usize)
    }
}

/// One examined cut (accepted or not).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CutCandidate {
    /// Depth in the segment tree (1 = the whole graph).
    pub depth: usize,
    /// Vertices of the segment cut.
    pub segment_size: usize,
    /// The source states (several: a super-source over them).
    pub sources: Vec<usize>,
    /// The sink.
    pub sink: usize,
    /// `N_s`, increasing.
    pub source_side: Vec<usize>,
    /// `N_t`, increasing.
    pub sink_side: Vec<usize>,
    /// The cut arcs `(i, j, c(i, j))`, `i ∈ N_s`, `j ∈ N_t`.
    pub cut_arcs: Vec<(usize, usize, f64)>,
    /// `T_o`: the heads of the cut arcs, increasing.
    pub targets: Vec<usize>,
    /// `c(N_s, N_t)`.
    pub value: f64,
    /// The max-flow value (equals `value` up to rounding).
    pub flow: f64,
    /// `|N_s||N_t| / c` (∞ for a zero cut).
    pub ratio: f64,
    /// `q_min · |V|`.
    pub ratio_threshold: f64,
    /// `n_min`.
    pub n_min: usize,
    /// Whether the cut passed the test.
    pub accepted: bool,
}

impl CutCandidate {
    /// The ratio cut `RC = c / (|N_s||N_t|)` (small is good).
    pub fn ratio_cut(&self) -> f64 {
        self.value / (self.source_side.len() * self.sink_side.len()).max(1) as f64
    }
}

/// Cuts `segment` (a mask of visited states) between `sources` and `sink` with capacities from the
/// counts inside the segment (module docs). `None` if a source or the sink is outside the segment
/// or the sink is a source.
pub fn cut_segment(
    counts: &TransitionCounts,
    segment: &[bool],
    sources: &[usize],
    sink: usize,
    depth: usize,
    settings: &QCutSettings,
) -> Result<Option<CutCandidate>> {
    let inside = |s: usize| segment.get(s).copied().unwrap_or(false);
    if sources.is_empty() || !inside(sink) || sources.iter().any(|&s| !inside(s) || s == sink) {
        return Ok(None);
    }
    let states: Vec<usize> = (0..counts.cells()).filter(|&s| inside(s)).collect();
    let mut local = vec![usize::MAX; counts.cells()];
    for (k, &s) in states.iter().enumerate() {
        local[s] = k;
    }
    let mut arcs: Vec<(usize, usize, f64)> = Vec::new();
    for &i in &states {
        let inner: Vec<(usize, u64)> = counts.arcs_from(i).filter(|&(j, _)| inside(j)).collect();
        let n_i = counts.count(i, i) + inner.iter().map(|&(_, n)| n).sum::<u64>();
        if n_i == 0 {
            continue;
        }
        for (j, n) in inner {
            arcs.push((local[i], local[j], n as f64 / n_i as f64));
        }
    }
    let m = states.len();
    let (n, source) = if sources.len() == 1 {
        (m, local[sources[0]])
    } else {
        let big = 1.0 + arcs.iter().map(|a| a.2).sum::<f64>();
        let mut distinct: Vec<usize> = sources.to_vec();
        distinct.sort_unstable();
        distinct.dedup();
        for s in distinct {
            arcs.push((m, local[s], big));
        }
        (m + 1, m)
    };
    let cut = min_cut(n, &arcs, source, local[sink], settings.tolerance)?;
    let side = &cut.source_side[..m];
    let source_side: Vec<usize> = (0..m).filter(|&k| side[k]).map(|k| states[k]).collect();
    let sink_side: Vec<usize> = (0..m).filter(|&k| !side[k]).map(|k| states[k]).collect();
    let cut_arcs: Vec<(usize, usize, f64)> = arcs
        .iter()
        .filter(|&&(u, v, _)| u < m && v < m && side[u] && !side[v])
        .map(|&(u, v, c)| (states[u], states[v], c))
        .collect();
    let targets: Vec<usize> = cut_arcs
        .iter()
        .map(|a| a.1)
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    let value = cut_arcs.iter().map(|a| a.2).sum::<f64>();
    let product = (source_side.len() * sink_side.len()) as f64;
    let ratio = if value > 0.0 {
        product / value
    } else {
        f64::INFINITY
    };
    let ratio_threshold = settings.q_min * m as f64;
    let n_min = settings.n_min(m);
    let accepted = value > settings.tolerance
        && ratio >= ratio_threshold
        && source_side.len().min(sink_side.len()) >= n_min
        && !targets.is_empty();
    Ok(Some(CutCandidate {
        depth,
        segment_size: m,
        sources: sources.to_vec(),
        sink,
        source_side,
        sink_side,
        cut_arcs,
        targets,
        value,
        flow: cut.flow,
        ratio,
        ratio_threshold,
        n_min,
        accepted,
    }))
}

/// The `k` visited states of `segment` farthest (BFS hops inside the segment) from `from`, not
/// in `from` and not `excluded`; farthest first, ties by the smaller index.
pub fn farthest_states(
    counts: &TransitionCounts,
    from: &[usize],
    segment: &[bool],
    excluded: &dyn Fn(usize) -> bool,
    k: usize,
) -> Vec<usize> {
    let dist = counts.hops_from(from, Some(segment));
    let mut reach: Vec<(usize, usize)> = dist
        .iter()
        .enumerate()
        .filter_map(|(s, d)| d.map(|d| (s, d)))
        .filter(|&(s, d)| d > 0 && !from.contains(&s) && !excluded(s))
        .collect();
    reach.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    reach.into_iter().take(k).map(|(s, _)| s).collect()
}

/// The best cut of a segment with the primary `sink` and `extra_sinks` more (module docs).
fn best_cut(
    counts: &TransitionCounts,
    segment: &[bool],
    sources: &[usize],
    sink: usize,
    depth: usize,
    settings: &QCutSettings,
) -> Result<Option<CutCandidate>> {
    let Some(primary) = cut_segment(counts, segment, sources, sink, depth, settings)? else {
        return Ok(None);
    };
    if settings.extra_sinks == 0 {
        return Ok(Some(primary));
    }
    let mut best: Option<CutCandidate> = primary.accepted.then(|| primary.clone());
    for extra in farthest_states(
        counts,
        sources,
        segment,
        &|s| s == sink,
        settings.extra_sinks,
    ) {
        if let Some(c) = cut_segment(counts, segment, sources, extra, depth, settings)?
            && c.accepted
            && best.as_ref().is_none_or(|b| c.ratio_cut() < b.ratio_cut())
        {
            best = Some(c);
        }
    }
    Ok(Some(best.unwrap_or(primary)))
}

/// The cut procedure on the whole visited graph: the cut of the whole graph, then (if
/// `segmented`) the recursive cuts of the segments. Returns every examined cut, in the order the
/// options are proposed (depth first, sink side before source side).
pub fn cut_procedure(
    counts: &TransitionCounts,
    sources: &[usize],
    goal: usize,
    settings: &QCutSettings,
) -> Result<Vec<CutCandidate>> {
    let segment: Vec<bool> = (0..counts.cells()).map(|s| counts.is_visited(s)).collect();
    let sources: Vec<usize> = sources
        .iter()
        .copied()
        .filter(|&s| counts.is_visited(s))
        .collect();
    let mut out = Vec::new();
    if sources.is_empty() {
        return Ok(out);
    }
    let sink = if counts.is_visited(goal) && !sources.contains(&goal) {
        Some(goal)
    } else {
        farthest_states(counts, &sources, &segment, &|_| false, 1)
            .first()
            .copied()
    };
    if let Some(sink) = sink {
        refine(
            counts, &segment, &sources, sink, goal, 1, settings, &mut out,
        )?;
    }
    Ok(out)
}

#[allow(clippy::too_many_arguments)]
fn refine(
    counts: &TransitionCounts,
    segment: &[bool],
    sources: &[usize],
    sink: usize,
    goal: usize,
    depth: usize,
    settings: &QCutSettings,
    out: &mut Vec<CutCandidate>,
) -> Result<()> {
    let Some(cand) = best_cut(counts, segment, sources, sink, depth, settings)? else {
        return Ok(());
    };
    let go_on = cand.accepted && settings.segmented && depth < settings.d_max;
    out.push(cand.clone());
    if !go_on {
        return Ok(());
    }
    let mask = |states: &[usize]| {
        let mut m = vec![false; counts.cells()];
        for &s in states {
            m[s] = true;
        }
        m
    };
    // The sink side, entered through the targets.
    let sink_mask = mask(&cand.sink_side);
    let entry = &cand.targets;
    let sub_sink = if sink_mask[goal] && !entry.contains(&goal) {
        Some(goal)
    } else {
        farthest_states(counts, entry, &sink_mask, &|_| false, 1)
            .first()
            .copied()
    };
    if let Some(t) = sub_sink {
        refine(counts, &sink_mask, entry, t, goal, depth + 1, settings, out)?;
    }
    // The source side, from the same source, towards its farthest non-tail state.
    let source_mask = mask(&cand.source_side);
    let tails: BTreeSet<usize> = cand.cut_arcs.iter().map(|a| a.0).collect();
    if let Some(&t) =
        farthest_states(counts, sources, &source_mask, &|s| tails.contains(&s), 1).first()
    {
        refine(
            counts,
            &source_mask,
            sources,
            t,
            goal,
            depth + 1,
            settings,
            out,
        )?;
    }
    Ok(())
}

/// A new option with its report.
#[derive(Debug, Clone, PartialEq)]
pub struct NewOption {
    /// The option.
    pub option: GridOption,
    /// What the run reports about it.
    pub info: DiscoveredOption,
}

/// Q-Cut's state across episodes: the history, the schedule and the options made (module docs).
#[derive(Debug, Clone)]
pub struct QCutDiscovery {
    settings: QCutSettings,
    replay: ReplaySettings,
    goal: usize,
    counts: TransitionCounts,
    history: VecDeque<Vec<Transition>>,
    starts: BTreeSet<usize>,
    goal_reached: bool,
    failed_in_a_row: usize,
    target_sets: Vec<Vec<usize>>,
    /// Tries of the cut procedure.
    pub tries: usize,
    /// Cuts examined (every depth).
    pub cuts_examined: usize,
    /// Cuts accepted by the ratio test.
    pub cuts_accepted: usize,
    /// Accepted cuts skipped as duplicates of an earlier option.
    pub duplicates: usize,
}

impl QCutDiscovery {
    /// Q-Cut over `cells` states with goal `goal`; the settings must have been validated.
    pub fn new(settings: QCutSettings, replay: ReplaySettings, cells: usize, goal: usize) -> Self {
        QCutDiscovery {
            settings,
            replay,
            goal,
            counts: TransitionCounts::new(cells),
            history: VecDeque::new(),
            starts: BTreeSet::new(),
            goal_reached: false,
            failed_in_a_row: 0,
            target_sets: Vec::new(),
            tries: 0,
            cuts_examined: 0,
            cuts_accepted: 0,
            duplicates: 0,
        }
    }

    /// The global transition counts.
    pub fn counts(&self) -> &TransitionCounts {
        &self.counts
    }

    /// Whether the schedule has stopped for good.
    pub fn stopped(&self) -> bool {
        self.target_sets.len() >= self.settings.n_opt_max
            || self.failed_in_a_row >= self.settings.max_failed_tries
    }

    /// Records episode `episode` (0-based) that started in `start` and, when the schedule says so,
    /// runs the cut procedure; returns the options it created.
    pub fn after_episode(
        &mut self,
        episode: usize,
        start: usize,
        transitions: &[Transition],
        rng: &mut dyn Rng,
    ) -> Result<Vec<NewOption>> {
        self.counts.add_all(transitions);
        self.starts.insert(start);
        if transitions.iter().any(|t| t.done) {
            self.goal_reached = true;
        }
        self.history.push_back(transitions.to_vec());
        if let Some(limit) = self.settings.replay_episodes {
            while self.history.len() > limit {
                self.history.pop_front();
            }
        }
        if !self.goal_reached
            || !(episode + 1).is_multiple_of(self.settings.k_cut)
            || self.stopped()
        {
            return Ok(Vec::new());
        }
        self.tries += 1;
        let sources: Vec<usize> = self.starts.iter().copied().collect();
        let candidates = cut_procedure(&self.counts, &sources, self.goal, &self.settings)?;
        self.cuts_examined += candidates.len();
        let mut made = Vec::new();
        for cand in candidates.into_iter().filter(|c| c.accepted) {
            self.cuts_accepted += 1;
            if self.target_sets.len() >= self.settings.n_opt_max {
                break;
            }
            if self.is_duplicate(&cand.targets) {
                self.duplicates += 1;
                continue;
            }
            made.push(self.make_option(episode, &cand, rng)?);
            self.target_sets.push(cand.targets.clone());
        }
        if made.is_empty() {
            self.failed_in_a_row += 1;
        } else {
            self.failed_in_a_row = 0;
        }
        Ok(made)
    }

    fn is_duplicate(&self, targets: &[usize]) -> bool {
        self.target_sets.iter().any(|old| {
            old.as_slice() == targets
                || targets.iter().any(|&t| {
                    old.contains(&t) || self.counts.neighbours(t).iter().any(|n| old.contains(n))
                })
        })
    }

    fn make_option(
        &self,
        episode: usize,
        cand: &CutCandidate,
        rng: &mut dyn Rng,
    ) -> Result<NewOption> {
        let cells = self.counts.cells();
        let mut init = vec![false; cells];
        let mut targets = vec![false; cells];
        for &s in &cand.source_side {
            init[s] = true;
        }
        for &t in &cand.targets {
            targets[t] = true;
            init[t] = false;
        }
        let learned = learn_option_policy(
            cells,
            SubTask {
                initiation: &init,
                targets: &targets,
            },
            self.history.iter().map(Vec::as_slice),
            &self.replay,
            rng,
        );
        let initiation: Vec<usize> = (0..cells).filter(|&s| init[s]).collect();
        let option = GridOption::new(cells, &initiation, &cand.targets, learned.policy.clone())?;
        let info = DiscoveredOption {
            episode,
            initiation,
            targets: cand.targets.clone(),
            kind: "q_cut".into(),
            detail: json!({
                "cut_value": cand.value,
                "flow": cand.flow,
                "ratio": cand.ratio,
                "ratio_threshold": cand.ratio_threshold,
                "ratio_cut": cand.ratio_cut(),
                "n_min": cand.n_min,
                "source_side_size": cand.source_side.len(),
                "sink_side_size": cand.sink_side.len(),
                "segment_size": cand.segment_size,
                "depth": cand.depth,
                "sources": cand.sources,
                "sink": cand.sink,
                "cut_arcs": cand.cut_arcs,
                "replay_sweeps": learned.sweeps,
                "unseen_states": learned.unseen_states,
                "policy": option.policy_pairs(),
            }),
        };
        Ok(NewOption { option, info })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two "rooms" {0, 1, 2} and {4, 5, 6} (dense traffic inside) joined through state 3.
    fn dumbbell() -> TransitionCounts {
        let mut c = TransitionCounts::new(7);
        for _ in 0..20 {
            for (a, b) in [
                (0, 1),
                (1, 0),
                (1, 2),
                (2, 1),
                (0, 2),
                (2, 0),
                (4, 5),
                (5, 4),
                (5, 6),
                (6, 5),
                (4, 6),
                (6, 4),
            ] {
                c.add(a, b);
            }
        }
        for (a, b) in [(2, 3), (3, 2), (3, 3), (3, 4), (4, 3)] {
            c.add(a, b);
        }
        c
    }

    #[test]
    fn a_super_source_keeps_every_start_on_the_source_side() {
        let counts = dumbbell();
        let settings = QCutSettings {
            q_min: 0.1,
            ..QCutSettings::default()
        };
        let mask = vec![true; 7];
        let one = cut_segment(&counts, &mask, &[0], 6, 1, &settings)
            .unwrap()
            .unwrap();
        let two = cut_segment(&counts, &mask, &[0, 2], 6, 1, &settings)
            .unwrap()
            .unwrap();
        for c in [&one, &two] {
            assert!(c.source_side.contains(&0) && c.source_side.contains(&2));
            assert!(c.sink_side.contains(&6));
            assert!((c.value - c.flow).abs() < 1e-12);
            // The bottleneck is around state 3: c(2→3) = 1/41, c(3→4) = 1/3.
            assert!(c.value <= 1.0 / 41.0 + 1e-12, "{c:?}");
        }
        assert_eq!(two.targets, [3]);
        // A sink that is a source, or outside the segment, gives no cut.
        assert!(
            cut_segment(&counts, &mask, &[0, 6], 6, 1, &settings)
                .unwrap()
                .is_none()
        );
        let mut left = vec![false; 7];
        left[..3].fill(true);
        assert!(
            cut_segment(&counts, &left, &[0], 6, 1, &settings)
                .unwrap()
                .is_none()
        );
    }

    #[test]
    fn the_ratio_test_and_n_min() {
        let s = QCutSettings::default();
        assert_eq!(s.n_min(51), 3);
        assert_eq!(s.n_min(381), 20);
        assert_eq!(s.n_min(10), 2);
        let counts = dumbbell();
        let cut = cut_segment(&counts, &[true; 7], &[0], 6, 1, &s)
            .unwrap()
            .unwrap();
        // |N_s| = 3, |N_t| = 4, c = 1/41: ratio 492 ≥ q_min |V| = 70, min side 3 ≥ n_min 2.
        assert!(cut.accepted, "{cut:?}");
        assert!((cut.ratio - 12.0 * 41.0).abs() < 1e-9);
        let strict = QCutSettings { q_min: 100.0, ..s };
        assert!(
            !cut_segment(&counts, &[true; 7], &[0], 6, 1, &strict)
                .unwrap()
                .unwrap()
                .accepted
        );
    }
}
