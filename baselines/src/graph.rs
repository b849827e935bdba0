//! The global transition graph of everything observed so far (`docs/algorithms.md#q-cut`): counts
//! `n(i, j)` of observed transitions `i → j`, self-transitions included in `n(i) = Σ_j n(i, j)`
//! (**\[OURS\]** for the self-transition detail), arcs `i → j` for `i ≠ j`. Q-Cut cuts it; L-Cut uses
//! its adjacency for neighbour suppression (`docs/algorithms.md#l-cut`).
//!
//! Everything iterates in increasing state order (`BTreeMap`), so results never depend on a hash
//! seed.

use std::collections::{BTreeMap, BTreeSet, VecDeque};

use crate::experience::Transition;

/// Transition counts over `cells` states (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct TransitionCounts {
    out: Vec<BTreeMap<usize, u64>>,
    into: Vec<BTreeSet<usize>>,
    total: Vec<u64>,
    visited: Vec<bool>,
}

impl TransitionCounts {
    /// No transitions over `cells` states.
    pub fn new(cells: usize) -> Self {
        TransitionCounts {
            out: vec![BTreeMap::new(); cells],
            into: vec![BTreeSet::new(); cells],
            total: vec![0; cells],
            visited: vec![false; cells],
        }
    }

    /// The counts of `episodes`.
    pub fn from_episodes<'a>(
        cells: usize,
        episodes: impl IntoIterator<Item = &'a [Transition]>,
    ) -> Self {
        let mut counts = TransitionCounts::new(cells);
        for episode in episodes {
            counts.add_all(episode);
        }
        counts
    }

    /// Number of states (cells) the counts are over.
    pub fn cells(&self) -> usize {
        self.out.len()
    }

    /// Adds one observed transition `i → j` (ignored if either is outside `0..cells`).
    pub fn add(&mut self, i: usize, j: usize) {
        if i >= self.cells() || j >= self.cells() {
            return;
        }
        *self.out[i].entry(j).or_insert(0) += 1;
        self.total[i] += 1;
        if i != j {
            self.into[j].insert(i);
        }
        self.visited[i] = true;
        self.visited[j] = true;
    }

    /// Adds every transition of `transitions`.
    pub fn add_all(&mut self, transitions: &[Transition]) {
        for t in transitions {
            self.add(t.state, t.next);
        }
    }

    /// `n(i, j)`.
    pub fn count(&self, i: usize, j: usize) -> u64 {
        self.out
            .get(i)
            .and_then(|m| m.get(&j))
            .copied()
            .unwrap_or(0)
    }

    /// `n(i)`: every transition out of `i`, self-transitions included.
    pub fn total(&self, i: usize) -> u64 {
        self.total.get(i).copied().unwrap_or(0)
    }

    /// Whether `i` occurred in an observed transition (as its start or its end).
    pub fn is_visited(&self, i: usize) -> bool {
        self.visited.get(i).copied().unwrap_or(false)
    }

    /// The visited states, increasing: the vertices of the graph.
    pub fn visited(&self) -> Vec<usize> {
        (0..self.cells()).filter(|&i| self.visited[i]).collect()
    }

    /// The arcs out of `i` with their counts, `j ≠ i`, increasing in `j`.
    pub fn arcs_from(&self, i: usize) -> impl Iterator<Item = (usize, u64)> + '_ {
        self.out[i]
            .iter()
            .filter(move |&(&j, _)| j != i)
            .map(|(&j, &n)| (j, n))
    }

    /// The states joined to `i` by an observed arc in either direction, increasing.
    pub fn neighbours(&self, i: usize) -> Vec<usize> {
        let mut out: BTreeSet<usize> = self.arcs_from(i).map(|(j, _)| j).collect();
        out.extend(self.into[i].iter().copied());
        out.into_iter().collect()
    }

    /// Breadth-first hop distances along arcs (`i → j`, `i ≠ j`) from the set `from`, moving
    /// only through states with `inside[state]` (all visited states when `inside` is `None`).
    pub fn hops_from(&self, from: &[usize], inside: Option<&[bool]>) -> Vec<Option<usize>> {
        let ok =
            |s: usize| inside.map_or(self.is_visited(s), |m| m.get(s).copied().unwrap_or(false));
        let mut dist = vec![None; self.cells()];
        let mut queue = VecDeque::new();
        for &s in from {
            if s < self.cells() && ok(s) && dist[s].is_none() {
                dist[s] = Some(0);
                queue.push_back(s);
            }
        }
        while let Some(u) = queue.pop_front() {
            let d = dist[u].unwrap_or(0);
            for (v, _) in self.arcs_from(u) {
                if ok(v) && dist[v].is_none() {
                    dist[v] = Some(d + 1);
                    queue.push_back(v);
                }
            }
        }
        dist
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_self_transitions_in_the_total_but_not_as_arcs() {
        let mut c = TransitionCounts::new(4);
        c.add(0, 0);
        c.add(0, 1);
        c.add(0, 1);
        c.add(1, 2);
        assert_eq!(c.total(0), 3);
        assert_eq!(c.count(0, 1), 2);
        assert_eq!(c.arcs_from(0).collect::<Vec<_>>(), [(1, 2)]);
        assert_eq!(c.neighbours(1), [0, 2]);
        assert_eq!(c.visited(), [0, 1, 2]);
        assert_eq!(c.hops_from(&[0], None), [Some(0), Some(1), Some(2), None]);
    }
}
