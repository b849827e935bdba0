//! Exact s–t maximum flow and minimum cut on `f64` capacities (`docs/algorithms.md#max-flow`;
//! **\[SRC\]**: any exact max-flow algorithm will do; the Q-Cut paper used Goldberg–Tarjan
//! preflow-push).
//!
//! Dinic's algorithm: breadth-first level graphs over arcs with residual capacity `> tol`, then a
//! blocking flow found by an iterative depth-first search with current-arc pointers (no
//! recursion, so large maps cannot overflow the stack). Capacities are never rounded.
//! After the flow, the source side `N_s` is the set reachable from the source through residual
//! capacity `> tol` — the smallest source side among all minimum cuts — and the cut value is
//! recomputed from the original capacities of the arcs from `N_s` to `N_t` (directed: arcs back
//! from `N_t` do not count). It equals the flow value up to rounding.
//!
//! Why not petgraph's `algo::dinics`: it compares residual capacities
//! with exactly zero, so on `f64` capacities such as `1/3` rounding leaves residuals of ~1e-17
//! that it keeps augmenting along, and it has no tolerance to pass. Ours takes `tol` (default
//! 1e-12) and is checked against a brute-force minimum cut (`baselines/tests/maxflow.rs`).

use optinf_framework::error::{Error, Result};
use std::collections::VecDeque;

/// The default tolerance: residual capacities at or below it count as saturated.
pub const DEFAULT_TOLERANCE: f64 = 1e-12;

/// The result of [`min_cut`].
#[derive(Debug, Clone, PartialEq)]
pub struct MinCut {
    /// The maximum-flow value.
    pub flow: f64,
    /// `c(N_s, N_t)`: the sum of the capacities of the arcs from the source side to the sink side.
    pub value: f64,
    /// `source_side[v]`: whether vertex `v` is in `N_s`.
    pub source_side: Vec<bool>,
}

/// A flow network with paired arcs: arc `2k` is the `k`-th arc added, `2k + 1` its reverse.
#[derive(Debug, Clone)]
struct Network {
    head: Vec<usize>,
    cap: Vec<f64>,
    flow: Vec<f64>,
    adj: Vec<Vec<usize>>,
}

impl Network {
    fn new(n: usize) -> Self {
        Network {
            head: Vec::new(),
            cap: Vec::new(),
            flow: Vec::new(),
            adj: vec![Vec::new(); n],
        }
    }

    fn add_arc(&mut self, u: usize, v: usize, c: f64) {
        let e = self.head.len();
        self.head.push(v);
        self.cap.push(c);
        self.flow.push(0.0);
        self.adj[u].push(e);
        self.head.push(u);
        self.cap.push(0.0);
        self.flow.push(0.0);
        self.adj[v].push(e + 1);
    }

    fn residual(&self, e: usize) -> f64 {
        self.cap[e] - self.flow[e]
    }

    fn levels(&self, s: usize, tol: f64) -> Vec<usize> {
        let mut level = vec![usize::MAX; self.adj.len()];
        level[s] = 0;
        let mut queue = VecDeque::from([s]);
        while let Some(u) = queue.pop_front() {
            for &e in &self.adj[u] {
                let v = self.head[e];
                if level[v] == usize::MAX && self.residual(e) > tol {
                    level[v] = level[u] + 1;
                    queue.push_back(v);
                }
            }
        }
        level
    }

    /// One blocking flow in the level graph; returns the flow added.
    fn blocking_flow(&mut self, s: usize, t: usize, level: &mut [usize], tol: f64) -> f64 {
        let mut next_arc = vec![0usize; self.adj.len()];
        let mut path: Vec<usize> = Vec::new();
        let mut total = 0.0;
        let mut u = s;
        loop {
            if u == t {
                let push = path
                    .iter()
                    .map(|&e| self.residual(e))
                    .fold(f64::INFINITY, f64::min);
                for &e in &path {
                    self.flow[e] += push;
                    self.flow[e ^ 1] -= push;
                }
                total += push;
                // Retreat to the tail of the first arc that is now saturated.
                let k = path
                    .iter()
                    .position(|&e| self.residual(e) <= tol)
                    .unwrap_or(0);
                path.truncate(k);
                u = path.last().map_or(s, |&e| self.head[e]);
                continue;
            }
            let mut advanced = false;
            while next_arc[u] < self.adj[u].len() {
                let e = self.adj[u][next_arc[u]];
                let v = self.head[e];
                if level[v] != usize::MAX && level[v] == level[u] + 1 && self.residual(e) > tol {
                    path.push(e);
                    u = v;
                    advanced = true;
                    break;
                }
                next_arc[u] += 1;
            }
            if !advanced {
                if u == s {
                    return total;
                }
                // Dead end: no path to t from u in this level graph.
                level[u] = usize::MAX;
                let Some(e) = path.pop() else {
                    return total;
                };
                u = self.head[e ^ 1];
                next_arc[u] += 1;
            }
        }
    }
}

/// The minimum `source`–`sink` cut of the directed graph on vertices `0..n` with `arcs`
/// `(from, to, capacity)` (module docs). Parallel arcs add up; self-loops are ignored.
///
/// Errors: `source == sink`, a vertex `≥ n`, a capacity that is negative or not finite, or a
/// tolerance that is negative or not finite.
pub fn min_cut(
    n: usize,
    arcs: &[(usize, usize, f64)],
    source: usize,
    sink: usize,
    tol: f64,
) -> Result<MinCut> {
    const PLACE: &str = "min_cut";
    if source >= n || sink >= n {
        return Err(Error::input(
            PLACE,
            format!("source {source} and sink {sink} must be vertices of the graph (0..{n})"),
        ));
    }
    if source == sink {
        return Err(Error::input(
            PLACE,
            format!("source and sink are both vertex {source}; they must differ"),
        ));
    }
    if !(tol >= 0.0 && tol.is_finite()) {
        return Err(Error::input(
            PLACE,
            format!("tolerance {tol} must be a finite number ≥ 0 (default 1e-12)"),
        ));
    }
    let mut net = Network::new(n);
    for (k, &(u, v, c)) in arcs.iter().enumerate() {
        if u >= n || v >= n {
            return Err(Error::input(
                PLACE,
                format!("arc {k} ({u} → {v}) names a vertex outside 0..{n}"),
            ));
        }
        if !(c >= 0.0 && c.is_finite()) {
            return Err(Error::input(
                PLACE,
                format!("arc {k} ({u} → {v}) has capacity {c}; capacities must be finite and ≥ 0"),
            ));
        }
        if u != v {
            net.add_arc(u, v, c);
        }
    }
    let mut flow = 0.0;
    loop {
        let mut level = net.levels(source, tol);
        if level[sink] == usize::MAX {
            break;
        }
        let added = net.blocking_flow(source, sink, &mut level, tol);
        if added <= 0.0 {
            break;
        }
        flow += added;
    }
    let level = net.levels(source, tol);
    let source_side: Vec<bool> = level.iter().map(|&l| l != usize::MAX).collect();
    let value = arcs
        .iter()
        .filter(|&&(u, v, _)| u != v && source_side[u] && !source_side[v])
        .map(|&(_, _, c)| c)
        .sum();
    Ok(MinCut {
        flow,
        value,
        source_side,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn textbook_example() {
        // CLRS Fig. 26.6: max flow 23.
        let arcs = [
            (0, 1, 16.0),
            (0, 2, 13.0),
            (1, 2, 10.0),
            (1, 3, 12.0),
            (2, 1, 4.0),
            (2, 4, 14.0),
            (3, 2, 9.0),
            (3, 5, 20.0),
            (4, 3, 7.0),
            (4, 5, 4.0),
        ];
        let cut = min_cut(6, &arcs, 0, 5, DEFAULT_TOLERANCE).unwrap();
        assert!((cut.flow - 23.0).abs() < 1e-12);
        assert!((cut.value - 23.0).abs() < 1e-12);
        assert_eq!(cut.source_side, [true, true, true, false, true, false]);
    }

    #[test]
    fn bad_input_is_an_error() {
        assert!(min_cut(2, &[(0, 1, 1.0)], 0, 0, 1e-12).is_err());
        assert!(min_cut(2, &[(0, 1, 1.0)], 0, 2, 1e-12).is_err());
        assert!(min_cut(2, &[(0, 1, f64::NAN)], 0, 1, 1e-12).is_err());
        assert!(min_cut(2, &[(0, 1, -1.0)], 0, 1, 1e-12).is_err());
        assert!(min_cut(2, &[(0, 5, 1.0)], 0, 1, 1e-12).is_err());
        assert!(min_cut(2, &[(0, 1, 1.0)], 0, 1, f64::NAN).is_err());
    }

    #[test]
    fn disconnected_sink_gives_a_zero_cut() {
        let cut = min_cut(3, &[(0, 1, 0.5), (2, 1, 1.0)], 0, 2, 1e-12).unwrap();
        assert_eq!(cut.flow, 0.0);
        assert_eq!(cut.value, 0.0);
        assert_eq!(cut.source_side, [true, true, false]);
    }
}
