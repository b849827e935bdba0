//! The normalized cut of a local, directed transition graph (`docs/algorithms.md#ncut`), as L-Cut
//! uses it (Şimşek, Wolfe & Barto 2005).
//!
//! * Graph (**\[OURS\]** details): the states of a window of transitions; `w_ij` = the number
//!   of transitions `i → j` in the window, `i ≠ j` (self-transitions dropped). Directed.
//! * Directed NCut (**\[MEM\]**): `NCut(A, B) = cut(A, B)/vol(A) + cut(B, A)/vol(B)` with
//!   `cut(A, B) = Σ_{i∈A, j∈B} w_ij`, `vol(A) = Σ_{i∈A} Σ_j w_ij`.
//! * Spectral approximation (**\[STD\]**, Shi & Malik 2000): `W_s = W + Wᵀ`, `d = W_s 1`,
//!   `L_sym = I − D^{-1/2} W_s D^{-1/2}`, `z₂` its eigenvector of the second smallest eigenvalue
//!   (nalgebra `SymmetricEigen`), `y = D^{-1/2} z₂`; sort the vertices by `y` (ties by state) and
//!   sweep the `|V| − 1` prefix splits, evaluating the directed NCut (splits with a zero volume
//!   skipped) and keeping the smallest. The sign of `z₂` does not matter: NCut is symmetric in
//!   `A` and `B`.
//!
//! States whose only transitions in the window are self-transitions have degree 0 and take no
//! part in the split (they are still vertices of the local graph for the hit counts).

use nalgebra::{DMatrix, SymmetricEigen};

use crate::experience::Transition;

/// A local transition graph (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct LocalGraph {
    vertices: Vec<usize>,
    w: DMatrix<f64>,
}

impl LocalGraph {
    /// The graph of a window of transitions.
    pub fn from_window(window: &[Transition]) -> Self {
        let mut vertices: Vec<usize> = window.iter().flat_map(|t| [t.state, t.next]).collect();
        vertices.sort_unstable();
        vertices.dedup();
        let n = vertices.len();
        let index = |s: usize| vertices.binary_search(&s).unwrap_or(0);
        let mut w = DMatrix::zeros(n, n);
        for t in window {
            if t.state != t.next {
                w[(index(t.state), index(t.next))] += 1.0;
            }
        }
        LocalGraph { vertices, w }
    }

    /// The states of the window, increasing.
    pub fn vertices(&self) -> &[usize] {
        &self.vertices
    }

    /// `w_ij` between the `i`-th and `j`-th vertex.
    pub fn weights(&self) -> &DMatrix<f64> {
        &self.w
    }
}

/// The best split found by [`spectral_ncut`].
#[derive(Debug, Clone, PartialEq)]
pub struct NCutSplit {
    /// The directed NCut of the split.
    pub ncut: f64,
    /// One side (states, increasing).
    pub side_a: Vec<usize>,
    /// The other side (states, increasing).
    pub side_b: Vec<usize>,
    /// Endpoints of the cut edges: `i ∈ A`, `j ∈ B` with `w_ij > 0` or `w_ji > 0`; increasing.
    pub boundary: Vec<usize>,
    /// The second smallest eigenvalue of `L_sym`.
    pub lambda2: f64,
}

/// The directed NCut of the split `in_a` of `w` (`None` if a side has zero volume).
pub fn directed_ncut(w: &DMatrix<f64>, in_a: &[bool]) -> Option<f64> {
    let n = w.nrows();
    let (mut cut_ab, mut cut_ba, mut vol_a, mut vol_b) = (0.0, 0.0, 0.0, 0.0);
    for i in 0..n {
        for j in 0..n {
            let x = w[(i, j)];
            if in_a[i] {
                vol_a += x;
                if !in_a[j] {
                    cut_ab += x;
                }
            } else {
                vol_b += x;
                if in_a[j] {
                    cut_ba += x;
                }
            }
        }
    }
    (vol_a > 0.0 && vol_b > 0.0).then(|| cut_ab / vol_a + cut_ba / vol_b)
}

/// The spectral NCut split of `graph` (module docs); `None` when fewer than two vertices have
/// an edge or no split has two non-zero volumes.
pub fn spectral_ncut(graph: &LocalGraph) -> Option<NCutSplit> {
    let w_all = &graph.w;
    let active: Vec<usize> = (0..w_all.nrows())
        .filter(|&i| w_all.row(i).sum() + w_all.column(i).sum() > 0.0)
        .collect();
    let n = active.len();
    if n < 2 {
        return None;
    }
    let w = DMatrix::from_fn(n, n, |i, j| w_all[(active[i], active[j])]);
    let ws = &w + w.transpose();
    let d: Vec<f64> = (0..n).map(|i| ws.row(i).sum()).collect();
    let inv_sqrt: Vec<f64> = d.iter().map(|&x| 1.0 / x.sqrt()).collect();
    let l = DMatrix::from_fn(n, n, |i, j| {
        let id = if i == j { 1.0 } else { 0.0 };
        id - inv_sqrt[i] * ws[(i, j)] * inv_sqrt[j]
    });
    let eig = SymmetricEigen::new(l);
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| {
        eig.eigenvalues[a]
            .total_cmp(&eig.eigenvalues[b])
            .then(a.cmp(&b))
    });
    let k2 = order[1];
    let lambda2 = eig.eigenvalues[k2];
    let y: Vec<f64> = (0..n)
        .map(|i| eig.eigenvectors[(i, k2)] * inv_sqrt[i])
        .collect();
    let state = |i: usize| graph.vertices[active[i]];
    let mut sorted: Vec<usize> = (0..n).collect();
    sorted.sort_by(|&a, &b| y[a].total_cmp(&y[b]).then(state(a).cmp(&state(b))));

    // Sweep: move sorted[k] from B to A, updating cut(A,B), cut(B,A) and vol(A) in O(n).
    let out_w: Vec<f64> = (0..n).map(|i| w.row(i).sum()).collect();
    let total: f64 = out_w.iter().sum();
    let mut in_a = vec![false; n];
    let (mut cut_ab, mut cut_ba, mut vol_a) = (0.0, 0.0, 0.0);
    let mut best: Option<(f64, usize)> = None;
    for (k, &v) in sorted.iter().enumerate().take(n - 1) {
        for u in 0..n {
            if u == v {
                continue;
            }
            if in_a[u] {
                cut_ab -= w[(u, v)];
                cut_ba -= w[(v, u)];
            } else {
                cut_ab += w[(v, u)];
                cut_ba += w[(u, v)];
            }
        }
        in_a[v] = true;
        vol_a += out_w[v];
        let vol_b = total - vol_a;
        if vol_a > 0.0 && vol_b > 0.0 {
            let ncut = cut_ab / vol_a + cut_ba / vol_b;
            if best.is_none_or(|(b, _)| ncut < b) {
                best = Some((ncut, k));
            }
        }
    }
    let (ncut, k) = best?;
    let mut a_mask = vec![false; n];
    for &v in &sorted[..=k] {
        a_mask[v] = true;
    }
    let mut side_a: Vec<usize> = (0..n).filter(|&i| a_mask[i]).map(state).collect();
    let mut side_b: Vec<usize> = (0..n).filter(|&i| !a_mask[i]).map(state).collect();
    side_a.sort_unstable();
    side_b.sort_unstable();
    let mut boundary: Vec<usize> = Vec::new();
    for i in 0..n {
        for j in 0..n {
            if a_mask[i] && !a_mask[j] && (w[(i, j)] > 0.0 || w[(j, i)] > 0.0) {
                boundary.push(state(i));
                boundary.push(state(j));
            }
        }
    }
    boundary.sort_unstable();
    boundary.dedup();
    Some(NCutSplit {
        ncut,
        side_a,
        side_b,
        boundary,
        lambda2,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tr(state: usize, next: usize) -> Transition {
        Transition {
            state,
            action: 0,
            reward: 0.0,
            next,
            done: false,
        }
    }

    #[test]
    fn two_cliques_joined_by_one_edge_split_at_the_bridge() {
        // Clique {0,1,2} and clique {3,4,5}, walked many times; one crossing 2 → 3 and back.
        let mut window = Vec::new();
        for _ in 0..10 {
            for (a, b) in [
                (0, 1),
                (1, 2),
                (2, 0),
                (0, 2),
                (3, 4),
                (4, 5),
                (5, 3),
                (3, 5),
            ] {
                window.push(tr(a, b));
            }
        }
        window.push(tr(2, 3));
        window.push(tr(3, 2));
        let g = LocalGraph::from_window(&window);
        let split = spectral_ncut(&g).unwrap();
        let (a, b) = if split.side_a.contains(&0) {
            (&split.side_a, &split.side_b)
        } else {
            (&split.side_b, &split.side_a)
        };
        assert_eq!(a, &[0, 1, 2]);
        assert_eq!(b, &[3, 4, 5]);
        assert_eq!(split.boundary, [2, 3]);
        // cut = 1 each way, vol = 41 on each side.
        assert!((split.ncut - 2.0 / 41.0).abs() < 1e-12);
        let mut mask = vec![false; 6];
        for &s in &split.side_a {
            mask[s] = true;
        }
        assert!((directed_ncut(g.weights(), &mask).unwrap() - split.ncut).abs() < 1e-12);
    }

    #[test]
    fn the_sweep_equals_a_direct_evaluation_of_every_prefix() {
        // A path 0-1-2-3-4 with uneven traffic.
        let mut window = Vec::new();
        for (k, (a, b)) in [(0, 1), (1, 2), (2, 3), (3, 4)].into_iter().enumerate() {
            for _ in 0..(k + 1) {
                window.push(tr(a, b));
                window.push(tr(b, a));
            }
        }
        let g = LocalGraph::from_window(&window);
        let split = spectral_ncut(&g).unwrap();
        let mut mask = vec![false; 5];
        for &s in &split.side_a {
            mask[s] = true;
        }
        let direct = directed_ncut(g.weights(), &mask).unwrap();
        assert!((direct - split.ncut).abs() < 1e-12);
        assert!(spectral_ncut(&LocalGraph::from_window(&[tr(1, 1)])).is_none());
    }
}
