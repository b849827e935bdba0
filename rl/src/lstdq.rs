//! LSTDQ (Lagoudakis & Parr 2003; `docs/algorithms.md#lstdq`): the Q-function of a policy π from a
//! fixed set of samples, as the solution of the regularised system
//!
//! ```text
//! φ'_i = (1 − done_i) φ(s'_i, π(s'_i))
//! A = Σ_i φ(s_i,a_i) (φ(s_i,a_i) − γ φ'_i)ᵀ,   b = Σ_i φ(s_i,a_i) r_i,   (A + δ I) w = b
//! ```
//!
//! Two solvers of the same system:
//!
//! * [`lstdq_dense`]: features φ(s,a) = e_a ⊗ ψ(s) (ψ any state features); A and b are accumulated
//!   block by block (only the non-zeros of ψ are visited) and the k × k system (k = |A|·dim ψ) is
//!   solved by an LU decomposition (nalgebra), with an SVD pseudo-inverse solve when the LU finds it
//!   singular. Never an explicit inverse.
//! * [`lstdq_tabular`]: one-hot φ(s,a) = e_(s,a). Row x = (s,a) of the system reads
//!   `(n_x + δ) w_x − γ Σ_s' c(x,s') w_(s',π(s')) = R_x`, with n_x the number of samples of x,
//!   c(x,s') the number of its non-terminal samples that went to s' and R_x their reward sum. So
//!   the values V(s) = w_(s,π(s)) solve a |S| × |S| system of their own (the empirical
//!   policy-evaluation equations), after which every w_x follows in one pass. The |S| system is
//!   strictly diagonally dominant (Σ_s' γ c(x,s') ≤ γ n_x < n_x + δ), so it is non-singular and
//!   symmetric Gauss–Seidel converges; it is iterated until the a-posteriori bound
//!   ‖V − V*‖∞ ≤ ‖D⁻¹ r‖∞ / (1 − ρ), ρ = max_s Σ_off |m_ss'| / m_ss ≤ γ, is below
//!   1e-12 · max(1, ‖V‖∞), falling back to a dense LU of the |S| system if that takes more than
//!   a cap of sweeps. Unvisited pairs get w_x = 0 exactly, as in the dense system (their row is δ w_x = 0).
//!   Cost per call: O(N) to count once, then O(nnz) per sweep — against O(k³) = O((|S||A|)³) for
//!   the dense LU.

use nalgebra::{DMatrix, DVector};

/// Why a tabular LSTDQ cannot be set up: each variant names the offending input and the table it
/// must fit.
///
/// The LSPI weighter maps it into the framework's error with its place; the message is the
/// variant's text (the `From<LstdqError> for String` below, so that `Error::input(place, e)`
/// takes it directly).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum LstdqError {
    /// A sample's state, action or next state is outside the table.
    #[error("sample {sample} ({s}, {a}, {next:?}) is outside {states} states × {actions} actions")]
    SampleOutside {
        /// The sample's index.
        sample: usize,
        /// Its state.
        s: usize,
        /// Its action.
        a: usize,
        /// Its next state (`None`: terminal).
        next: Option<usize>,
        /// |S| of the table.
        states: usize,
        /// |A| of the table.
        actions: usize,
    },
    /// The policy does not give one action in `0..actions` for each state.
    #[error("the policy must give one action in 0..{actions} for each of {states} states")]
    Policy {
        /// |S| of the table.
        states: usize,
        /// |A| of the table.
        actions: usize,
    },
}

impl From<LstdqError> for String {
    fn from(e: LstdqError) -> String {
        e.to_string()
    }
}

/// Convergence target of the tabular solver: relative error bound on V.
pub const TABULAR_TOLERANCE: f64 = 1e-12;
/// Symmetric Gauss–Seidel sweeps before the tabular solver falls back to a dense LU.
pub const TABULAR_MAX_SWEEPS: usize = 5_000;

/// One tabular sample: (s, a, r, s') with s' = `None` for a terminal transition (no bootstrap).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TabularSample {
    /// State index.
    pub s: usize,
    /// Action index.
    pub a: usize,
    /// Reward.
    pub r: f64,
    /// Next state, `None` when the transition ended in a terminal state.
    pub next: Option<usize>,
}

/// The per-(s,a) sufficient statistics of a set of tabular samples: everything LSTDQ needs.
#[derive(Debug, Clone, PartialEq)]
pub struct TabularStats {
    states: usize,
    actions: usize,
    counts: Vec<f64>,
    reward_sums: Vec<f64>,
    /// CSR over pairs x = s·|A| + a: successors s' and their counts (non-terminal samples only).
    succ_ptr: Vec<usize>,
    succ_state: Vec<usize>,
    succ_count: Vec<f64>,
}

impl TabularStats {
    /// Counts the samples. Panics never: indices outside the table are the caller's error and are
    /// reported as [`LstdqError::SampleOutside`] with the sample index.
    pub fn new(
        states: usize,
        actions: usize,
        samples: &[TabularSample],
    ) -> Result<Self, LstdqError> {
        let k = states * actions;
        let mut counts = vec![0.0; k];
        let mut reward_sums = vec![0.0; k];
        let mut edges: Vec<(usize, usize)> = Vec::with_capacity(samples.len());
        for (i, x) in samples.iter().enumerate() {
            if x.s >= states || x.a >= actions || x.next.is_some_and(|n| n >= states) {
                return Err(LstdqError::SampleOutside {
                    sample: i,
                    s: x.s,
                    a: x.a,
                    next: x.next,
                    states,
                    actions,
                });
            }
            let p = x.s * actions + x.a;
            counts[p] += 1.0;
            reward_sums[p] += x.r;
            if let Some(n) = x.next {
                edges.push((p, n));
            }
        }
        edges.sort_unstable();
        let mut succ_ptr = vec![0usize; k + 1];
        let mut succ_state = Vec::new();
        let mut succ_count = Vec::new();
        let mut e = 0;
        for p in 0..k {
            while e < edges.len() && edges[e].0 == p {
                let n = edges[e].1;
                let mut c = 0.0;
                while e < edges.len() && edges[e] == (p, n) {
                    c += 1.0;
                    e += 1;
                }
                succ_state.push(n);
                succ_count.push(c);
            }
            succ_ptr[p + 1] = succ_state.len();
        }
        Ok(TabularStats {
            states,
            actions,
            counts,
            reward_sums,
            succ_ptr,
            succ_state,
            succ_count,
        })
    }

    /// Number of states.
    pub fn states(&self) -> usize {
        self.states
    }

    /// Number of actions.
    pub fn actions(&self) -> usize {
        self.actions
    }

    /// n_x, the number of samples of pair x = s·|A| + a.
    pub fn count(&self, s: usize, a: usize) -> f64 {
        self.counts[s * self.actions + a]
    }

    fn successors(&self, p: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let r = self.succ_ptr[p]..self.succ_ptr[p + 1];
        self.succ_state[r.clone()]
            .iter()
            .copied()
            .zip(self.succ_count[r].iter().copied())
    }
}

/// How the tabular system was solved.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TabularMethod {
    /// Symmetric Gauss–Seidel on the |S| system, this many sweeps.
    GaussSeidel(usize),
    /// Dense LU of the |S| system (after the sweep cap).
    DenseLu,
}

/// The solution of a tabular LSTDQ.
#[derive(Debug, Clone, PartialEq)]
pub struct TabularSolution {
    /// w_x = Q(s,a) for x = s·|A| + a.
    pub w: Vec<f64>,
    /// V(s) = Q(s, π(s)).
    pub v: Vec<f64>,
    /// The solver used.
    pub method: TabularMethod,
}

/// Tabular LSTDQ of the deterministic policy `policy` (one action per state): the exact solution
/// (to [`TABULAR_TOLERANCE`]) of (A + δI) w = b with one-hot features. `warm` is a starting V
/// (e.g. the previous LSPI iteration's).
pub fn lstdq_tabular(
    stats: &TabularStats,
    policy: &[usize],
    gamma: f64,
    delta: f64,
    warm: Option<&[f64]>,
) -> Result<TabularSolution, LstdqError> {
    lstdq_tabular_with(stats, policy, gamma, delta, warm, TABULAR_MAX_SWEEPS)
}

/// [`lstdq_tabular`] with an explicit sweep cap (0: straight to the dense LU of the |S| system).
pub fn lstdq_tabular_with(
    stats: &TabularStats,
    policy: &[usize],
    gamma: f64,
    delta: f64,
    warm: Option<&[f64]>,
    max_sweeps: usize,
) -> Result<TabularSolution, LstdqError> {
    let ns = stats.states;
    let na = stats.actions;
    if policy.len() != ns || policy.iter().any(|&a| a >= na) {
        return Err(LstdqError::Policy {
            states: ns,
            actions: na,
        });
    }
    // Reduced system over the states whose policy pair was visited (the others have V = 0).
    let pair = |s: usize| s * na + policy[s];
    let mut diag = vec![0.0; ns];
    let mut rhs = vec![0.0; ns];
    let mut off_ptr = vec![0usize; ns + 1];
    let mut off_col: Vec<usize> = Vec::new();
    let mut off_val: Vec<f64> = Vec::new();
    let active: Vec<bool> = (0..ns).map(|s| stats.counts[pair(s)] > 0.0).collect();
    let mut rho: f64 = 0.0;
    for s in 0..ns {
        if active[s] {
            let p = pair(s);
            let mut d = stats.counts[p] + delta;
            let mut off_sum = 0.0;
            for (n, c) in stats.successors(p) {
                if n == s {
                    d -= gamma * c;
                } else if active[n] {
                    off_col.push(n);
                    off_val.push(gamma * c);
                    off_sum += gamma * c;
                }
            }
            diag[s] = d;
            rhs[s] = stats.reward_sums[p];
            rho = rho.max(off_sum / d);
        }
        off_ptr[s + 1] = off_col.len();
    }
    let mut v: Vec<f64> = match warm {
        Some(w) if w.len() == ns => (0..ns)
            .map(|s| if active[s] { w[s] } else { 0.0 })
            .collect(),
        _ => vec![0.0; ns],
    };
    let update = |s: usize, v: &[f64]| -> f64 {
        let (a, b) = (off_ptr[s], off_ptr[s + 1]);
        let mut acc = rhs[s];
        for (val, col) in off_val[a..b].iter().zip(&off_col[a..b]) {
            acc += val * v[*col];
        }
        acc / diag[s]
    };
    // The active states in order, listed once for the sweeps.
    let active_states: Vec<usize> = (0..ns).filter(|&s| active[s]).collect();
    let mut method = None;
    if rho < 1.0 {
        for sweep in 1..=max_sweeps {
            for &s in &active_states {
                v[s] = update(s, &v);
            }
            for &s in active_states.iter().rev() {
                v[s] = update(s, &v);
            }
            // A-posteriori bound: ‖V − V*‖∞ ≤ ‖D⁻¹ r‖∞ / (1 − ρ).
            let mut scaled = 0.0f64;
            let mut vmax = 0.0f64;
            for &s in &active_states {
                scaled = scaled.max((update(s, &v) - v[s]).abs());
                vmax = vmax.max(v[s].abs());
            }
            if scaled / (1.0 - rho) <= TABULAR_TOLERANCE * vmax.max(1.0) {
                method = Some(TabularMethod::GaussSeidel(sweep));
                break;
            }
        }
    }
    if method.is_none() {
        // Dense LU of the reduced system.
        let idx: Vec<usize> = (0..ns).filter(|&s| active[s]).collect();
        let mut pos = vec![usize::MAX; ns];
        for (i, &s) in idx.iter().enumerate() {
            pos[s] = i;
        }
        let m = idx.len();
        let mut mat = DMatrix::zeros(m, m);
        let mut b = DVector::zeros(m);
        for (i, &s) in idx.iter().enumerate() {
            mat[(i, i)] = diag[s];
            b[i] = rhs[s];
            for j in off_ptr[s]..off_ptr[s + 1] {
                mat[(i, pos[off_col[j]])] -= off_val[j];
            }
        }
        let x = solve_dense(mat, &b);
        for (i, &s) in idx.iter().enumerate() {
            v[s] = x[i];
        }
        method = Some(TabularMethod::DenseLu);
    }
    let mut w = vec![0.0; ns * na];
    for (p, wp) in w.iter_mut().enumerate() {
        let n = stats.counts[p];
        if n > 0.0 {
            let mut acc = stats.reward_sums[p];
            for (s2, c) in stats.successors(p) {
                acc += gamma * c * v[s2];
            }
            *wp = acc / (n + delta);
        }
    }
    Ok(TabularSolution {
        w,
        v,
        method: method.unwrap_or(TabularMethod::DenseLu),
    })
}

/// The greedy tabular policy of w (ties to the lowest action index).
pub fn greedy_tabular(w: &[f64], states: usize, actions: usize) -> Vec<usize> {
    (0..states)
        .map(|s| argmax(&w[s * actions..(s + 1) * actions]))
        .collect()
}

/// The index of the largest value; ties to the lowest index.
pub fn argmax(values: &[f64]) -> usize {
    let mut best = 0;
    for (i, v) in values.iter().enumerate() {
        if *v > values[best] {
            best = i;
        }
    }
    best
}

/// Solves a square system by LU, with an SVD (pseudo-inverse) solve when LU finds it singular.
pub fn solve_dense(a: DMatrix<f64>, b: &DVector<f64>) -> DVector<f64> {
    if b.is_empty() || a.nrows() != b.len() || a.ncols() != b.len() {
        return DVector::zeros(a.ncols());
    }
    let lu = a.clone().lu();
    if let Some(x) = lu.solve(b)
        && x.iter().all(|v| v.is_finite())
    {
        return x;
    }
    let svd = a.svd(true, true);
    let tol = f64::EPSILON * svd.singular_values.max() * b.len() as f64;
    svd.solve(b, tol)
        .unwrap_or_else(|_| DVector::zeros(b.len()))
}

/// The samples of a dense LSTDQ with φ(s,a) = e_a ⊗ ψ(s).
#[derive(Debug, Clone, Copy)]
pub struct DenseSamples<'a> {
    /// ψ(s_i), `N × d`.
    pub psi: &'a DMatrix<f64>,
    /// ψ(s'_i), `N × d`.
    pub next_psi: &'a DMatrix<f64>,
    /// a_i.
    pub actions: &'a [usize],
    /// r_i.
    pub rewards: &'a [f64],
    /// Whether sample i enters the system at all (it has a TD target).
    pub include: &'a [bool],
    /// Whether sample i bootstraps from s'_i (not terminal, successor known).
    pub bootstrap: &'a [bool],
    /// |A|.
    pub n_actions: usize,
}

/// Dense LSTDQ: w ∈ R^{|A|·d} with Q(s,a) = Σ_j w[a·d + j] ψ_j(s), for the policy that takes
/// `next_actions[i]` in s'_i.
#[allow(clippy::needless_range_loop)] // one index into six parallel arrays
pub fn lstdq_dense(
    x: &DenseSamples<'_>,
    next_actions: &[usize],
    gamma: f64,
    delta: f64,
) -> DVector<f64> {
    let d = x.psi.ncols();
    let k = x.n_actions * d;
    let mut a = DMatrix::zeros(k, k);
    let mut b = DVector::zeros(k);
    let mut nz: Vec<(usize, f64)> = Vec::with_capacity(d);
    let mut nz2: Vec<(usize, f64)> = Vec::with_capacity(d);
    for i in 0..x.psi.nrows() {
        if !x.include[i] {
            continue;
        }
        nz.clear();
        nz.extend(
            (0..d)
                .map(|j| (j, x.psi[(i, j)]))
                .filter(|(_, v)| *v != 0.0),
        );
        let row0 = x.actions[i] * d;
        for &(j, pj) in &nz {
            b[row0 + j] += pj * x.rewards[i];
            for &(l, pl) in &nz {
                a[(row0 + j, row0 + l)] += pj * pl;
            }
        }
        if x.bootstrap[i] {
            nz2.clear();
            nz2.extend(
                (0..d)
                    .map(|j| (j, x.next_psi[(i, j)]))
                    .filter(|(_, v)| *v != 0.0),
            );
            let col0 = next_actions[i] * d;
            for &(j, pj) in &nz {
                for &(l, pl) in &nz2 {
                    a[(row0 + j, col0 + l)] -= gamma * pj * pl;
                }
            }
        }
    }
    for j in 0..k {
        a[(j, j)] += delta;
    }
    solve_dense(a, &b)
}

/// Q(s, ·) rows of a dense w at the states of `psi` (`N × |A|`).
pub fn dense_q_rows(w: &DVector<f64>, psi: &DMatrix<f64>, n_actions: usize) -> DMatrix<f64> {
    let d = psi.ncols();
    let wm = DMatrix::from_fn(d, n_actions, |j, a| w[a * d + j]);
    psi * wm
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn argmax_ties_to_lowest() {
        assert_eq!(argmax(&[1.0, 3.0, 3.0]), 1);
        assert_eq!(argmax(&[0.0, 0.0]), 0);
    }

    #[test]
    fn stats_reject_out_of_range() {
        let e = TabularStats::new(
            2,
            2,
            &[TabularSample {
                s: 0,
                a: 2,
                r: 0.0,
                next: None,
            }],
        )
        .unwrap_err();
        assert_eq!(
            e,
            LstdqError::SampleOutside {
                sample: 0,
                s: 0,
                a: 2,
                next: None,
                states: 2,
                actions: 2
            }
        );
        assert_eq!(
            e.to_string(),
            "sample 0 (0, 2, None) is outside 2 states × 2 actions"
        );
    }

    #[test]
    fn a_policy_of_the_wrong_shape_is_refused() {
        let stats = TabularStats::new(2, 2, &[]).unwrap();
        for policy in [vec![0], vec![0, 2]] {
            let e = lstdq_tabular(&stats, &policy, 0.9, 1e-6, None).unwrap_err();
            assert_eq!(
                e,
                LstdqError::Policy {
                    states: 2,
                    actions: 2
                }
            );
            assert_eq!(
                e.to_string(),
                "the policy must give one action in 0..2 for each of 2 states"
            );
        }
    }
}
