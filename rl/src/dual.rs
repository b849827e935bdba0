//! The REPS and HiREPS dual problems (ALGORITHMS §4.1–4.2), in stable log-sum-exp form with their
//! analytic gradients, and their solvers (L-BFGS over (log η, v), and log ξ for HiREPS).
//!
//! These work on plain arrays — Bellman-error features Δφ_i, rewards r_i and (for HiREPS) the
//! log-responsibilities λ_io = log p̃(o | s_i, a_i) — so they can be tested and used without an
//! option model; the weighters in [`crate::reps`] and [`crate::hireps`] build those arrays.
//!
//! **REPS** (§4.1; Peters, Mülling & Altun 2010), with δ_i = r_i + vᵀΔφ_i, ℓ_i = δ_i/η,
//! m = max_i ℓ_i, L = m + log((1/N) Σ_i exp(ℓ_i − m)):
//!
//! ```text
//! g(η, v) = η ε + η L + λ_v ‖v‖²
//! ŵ_i = exp(ℓ_i − m) / Σ_j exp(ℓ_j − m)
//! ∂g/∂η = ε + L − Σ_i ŵ_i δ_i / η   (= ε − KL),     ∂g/∂v = Σ_i ŵ_i Δφ_i + 2 λ_v v
//! KL = Σ_i ŵ_i log(N ŵ_i)
//! ```
//!
//! **HiREPS** (§4.2; Daniel, Neumann & Peters 2012; the paper's Eq. 19–20), with
//! ℓ_io = δ_i/η + (1 + ξ/η) λ_io and the sums running over (i, o):
//!
//! ```text
//! g(η, ξ, v) = η ε + ξ κ + η L + λ_v ‖v‖²
//! ∂g/∂η = ε + L − (1/η) Σ ŵ_io (δ_i + ξ λ_io),  ∂g/∂ξ = κ + Σ ŵ_io λ_io,  ∂g/∂v = Σ_i (Σ_o ŵ_io) Δφ_i + 2 λ_v v
//! KL = Σ ŵ_io log(N ŵ_io / p̃_io)  (EM form, = ε at the optimum),   cross-entropy = −Σ ŵ_io λ_io
//! ```
//!
//! A responsibility p̃_io = 0 (λ = −∞) is a term of weight exactly 0: it is skipped, never
//! evaluated as exp(−∞·0).
//!
//! Solving: on the standardised returns (r_i − r̄)/σ, σ = max(1, std_i r_i) (see [`standardized`]),
//! L-BFGS ([`crate::optim`]) over (log η, v) with log η ∈ [log 1e-8, log 1e8], from v = 0
//! and η₀ = max(1e-3, std_i(r_i) / √(2ε)) (exponential tilting of Gaussian advantages of std σ by
//! 1/η gives KL ≈ σ²/(2η²)); stop when the gradient in (η, v) (and ξ) is below `tolerance` in the
//! ∞-norm, or after `max_iterations`. HiREPS uses the active-set rule of §4.2: solve with ξ = 0; if
//! the cross-entropy then exceeds κ, re-solve with ξ = e^ζ free, from the first solution.

use nalgebra::{DMatrix, DVector};

use crate::optim::{LbfgsOptions, minimize};

/// Lower bound of η, in units of [`return_scale`] (see [`standardized`]).
pub const ETA_MIN: f64 = 1e-8;
/// Upper bound of η, in units of [`return_scale`].
pub const ETA_MAX: f64 = 1e8;
/// Lower bound of ξ in the ξ-free solve (ξ = e^ζ never reaches 0), in units of [`return_scale`].
pub const XI_MIN: f64 = 1e-12;
/// Upper bound of ξ, in units of [`return_scale`].
pub const XI_MAX: f64 = 1e8;

/// σ = max(1, std_i r_i), the unit in which the solvers measure the returns.
pub fn return_scale(rewards: &[f64]) -> f64 {
    let n = rewards.len().max(1) as f64;
    let mean = rewards.iter().sum::<f64>() / n;
    let var = rewards.iter().map(|r| (r - mean) * (r - mean)).sum::<f64>() / n;
    let sd = var.sqrt();
    if sd.is_finite() { sd.max(1.0) } else { 1.0 }
}

/// The standardised returns (r_i − r̄)/σ ([`return_scale`]), with r̄ and σ.
///
/// Both duals are invariant under these changes of the returns, which is why the solvers work on
/// the standardised returns and map the solution back:
///
/// * **Shift.** Subtracting c from every return changes neither the weights, the KL nor the
///   gradient (ℓ_i and the log-sum-exp L both move by c/η) and lowers g by exactly c. Without
///   it, constant returns of 1e9 at η = 1e-8 give exponents ℓ ≈ 1e17 whose difference
///   L − Σ ŵ δ/η in ∂g/∂η is lost to rounding (≈ 16 against ε = 0.5).
/// * **Scale.** Dividing the returns by σ and multiplying λ_v by σ divides the optimal η, ξ, v
///   and g − c by σ and leaves the weights, the KL and every gradient component unchanged (so
///   `tolerance` means the same). Without it, returns of magnitude 1e9 need η ≈ 1e9 >
///   [`ETA_MAX`]: η stuck at its bound gives a KL of 3.9 instead of ε = 0.5
///   (`tests/stress.rs`). Returns with a standard deviation up to 1 are not rescaled.
pub fn standardized(rewards: &[f64]) -> (Vec<f64>, f64, f64) {
    let n = rewards.len().max(1) as f64;
    let mean = rewards.iter().sum::<f64>() / n;
    let sigma = return_scale(rewards);
    (
        rewards.iter().map(|r| (r - mean) / sigma).collect(),
        mean,
        sigma,
    )
}
/// The entropy bound counts as violated at ξ = 0 when the cross-entropy exceeds κ by more than
/// this (rounding of responsibilities that sum to 1 must not trigger a second solve).
pub const KAPPA_SLACK: f64 = 1e-10;

/// The value and gradient of a dual at one point.
#[derive(Debug, Clone, PartialEq)]
pub struct DualValue {
    /// g.
    pub value: f64,
    /// ∂g/∂η.
    pub d_eta: f64,
    /// ∂g/∂ξ (0 for REPS).
    pub d_xi: f64,
    /// ∂g/∂v.
    pub d_v: DVector<f64>,
}

/// Solver settings shared by REPS and HiREPS.
#[derive(Debug, Clone, PartialEq)]
pub struct DualOptions {
    /// Stop when ‖(∂g/∂η, ∂g/∂ξ, ∂g/∂v)‖∞ < tolerance (projected at the bounds).
    pub tolerance: f64,
    /// L-BFGS iteration cap (per solve).
    pub max_iterations: usize,
}

impl Default for DualOptions {
    fn default() -> Self {
        DualOptions {
            tolerance: 1e-6,
            max_iterations: 1000,
        }
    }
}

fn bellman_errors(rewards: &[f64], dphi: &DMatrix<f64>, v: &[f64]) -> Vec<f64> {
    (0..rewards.len())
        .map(|i| {
            let mut d = rewards[i];
            for (j, vj) in v.iter().enumerate() {
                d += vj * dphi[(i, j)];
            }
            d
        })
        .collect()
}

/// η₀ = max(1e-3, std(r) / √(2ε)) (ALGORITHMS §4.1), at most [`ETA_MAX`].
pub fn initial_eta(rewards: &[f64], epsilon: f64) -> f64 {
    let n = rewards.len() as f64;
    let mean = rewards.iter().sum::<f64>() / n;
    let var = rewards.iter().map(|r| (r - mean) * (r - mean)).sum::<f64>() / n;
    (var.sqrt() / (2.0 * epsilon).sqrt()).clamp(1e-3, ETA_MAX)
}

/// The REPS dual of N samples.
#[derive(Debug, Clone, Copy)]
pub struct RepsProblem<'a> {
    /// r_i.
    pub rewards: &'a [f64],
    /// Δφ_i, `N × m`.
    pub dphi: &'a DMatrix<f64>,
    /// KL bound ε > 0.
    pub epsilon: f64,
    /// λ_v ≥ 0.
    pub lambda_v: f64,
}

/// The REPS dual at its optimum.
#[derive(Debug, Clone, PartialEq)]
pub struct RepsSolution {
    /// η.
    pub eta: f64,
    /// v.
    pub v: DVector<f64>,
    /// log d_i = ℓ_i − max ℓ (any constant shift is irrelevant).
    pub log_weights: Vec<f64>,
    /// The normalised weights ŵ_i.
    pub normalized: Vec<f64>,
    /// KL achieved, Σ ŵ_i log(N ŵ_i).
    pub kl: f64,
    /// ‖Σ_i ŵ_i Δφ_i‖∞, the feature constraint's residual.
    pub feature_residual: f64,
    /// g at the optimum.
    pub value: f64,
    /// L-BFGS iterations.
    pub iterations: usize,
    /// Whether the gradient test passed.
    pub converged: bool,
}

impl RepsProblem<'_> {
    fn check(&self) -> Result<(), String> {
        if self.rewards.is_empty() {
            return Err("no samples".into());
        }
        if self.dphi.nrows() != self.rewards.len() {
            return Err(format!(
                "{} feature rows for {} rewards",
                self.dphi.nrows(),
                self.rewards.len()
            ));
        }
        if let Some(v) = self
            .rewards
            .iter()
            .chain(self.dphi.iter())
            .find(|v| !v.is_finite())
        {
            return Err(format!("rewards and features must be finite, found {v}"));
        }
        Ok(())
    }

    /// ℓ_i, m and S = Σ exp(ℓ_i − m).
    fn exponents(&self, eta: f64, v: &[f64]) -> (Vec<f64>, Vec<f64>, f64, f64) {
        let delta = bellman_errors(self.rewards, self.dphi, v);
        let ell: Vec<f64> = delta.iter().map(|d| d / eta).collect();
        let m = ell.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let s: f64 = ell.iter().map(|l| (l - m).exp()).sum();
        (delta, ell, m, s)
    }

    /// g(η, v) and its gradient.
    pub fn dual(&self, eta: f64, v: &[f64]) -> DualValue {
        let n = self.rewards.len() as f64;
        let (delta, ell, m, s) = self.exponents(eta, v);
        let l = m + (s / n).ln();
        let mut wd = 0.0;
        let mut d_v = DVector::zeros(v.len());
        for i in 0..ell.len() {
            let w = (ell[i] - m).exp() / s;
            wd += w * delta[i];
            for j in 0..v.len() {
                d_v[j] += w * self.dphi[(i, j)];
            }
        }
        let mut reg = 0.0;
        for j in 0..v.len() {
            d_v[j] += 2.0 * self.lambda_v * v[j];
            reg += v[j] * v[j];
        }
        DualValue {
            value: eta * self.epsilon + eta * l + self.lambda_v * reg,
            d_eta: self.epsilon + l - wd / eta,
            d_xi: 0.0,
            d_v,
        }
    }

    /// The weights and statistics at (η, v).
    pub fn at(&self, eta: f64, v: &[f64]) -> RepsSolution {
        let n = self.rewards.len() as f64;
        let (_, ell, m, s) = self.exponents(eta, v);
        let log_weights: Vec<f64> = ell.iter().map(|l| l - m).collect();
        let normalized: Vec<f64> = log_weights.iter().map(|l| l.exp() / s).collect();
        let kl = normalized
            .iter()
            .filter(|w| **w > 0.0)
            .map(|w| w * (n * w).ln())
            .sum();
        let feature_residual = (0..self.dphi.ncols())
            .map(|j| {
                (0..normalized.len())
                    .map(|i| normalized[i] * self.dphi[(i, j)])
                    .sum::<f64>()
                    .abs()
            })
            .fold(0.0, f64::max);
        RepsSolution {
            eta,
            v: DVector::from_column_slice(v),
            log_weights,
            normalized,
            kl,
            feature_residual,
            value: self.dual(eta, v).value,
            iterations: 0,
            converged: false,
        }
    }

    /// Minimises the dual (on the [`standardized`] returns; the solution is mapped back).
    pub fn solve(&self, options: &DualOptions) -> Result<RepsSolution, String> {
        self.check()?;
        let (rewards, shift, sigma) = standardized(self.rewards);
        let standard = RepsProblem {
            rewards: &rewards,
            lambda_v: self.lambda_v * sigma,
            ..*self
        };
        let p = &standard;
        let k = self.dphi.ncols();
        let mut x0 = vec![initial_eta(&rewards, self.epsilon).ln()];
        x0.extend(std::iter::repeat_n(0.0, k));
        let mut lower = vec![ETA_MIN.ln()];
        lower.extend(std::iter::repeat_n(f64::NEG_INFINITY, k));
        let mut upper = vec![ETA_MAX.ln()];
        upper.extend(std::iter::repeat_n(f64::INFINITY, k));
        let f = |x: &[f64]| {
            let eta = x[0].exp();
            let d = p.dual(eta, &x[1..]);
            let mut g = vec![d.d_eta * eta];
            g.extend(d.d_v.iter());
            (d.value, g)
        };
        let scale = |x: &[f64]| {
            let mut s = vec![x[0].exp()];
            s.extend(std::iter::repeat_n(1.0, k));
            s
        };
        let r = minimize(
            f,
            scale,
            &x0,
            &lower,
            &upper,
            &LbfgsOptions {
                tolerance: options.tolerance,
                max_iterations: options.max_iterations,
                memory: 10,
            },
        );
        let mut sol = p.at(r.x[0].exp(), &r.x[1..]);
        sol.eta *= sigma;
        sol.v *= sigma;
        sol.value = shift + sigma * sol.value;
        sol.iterations = r.iterations;
        sol.converged = r.converged;
        Ok(sol)
    }
}

/// The HiREPS dual of N samples and K options.
#[derive(Debug, Clone, Copy)]
pub struct HiRepsProblem<'a> {
    /// r_i.
    pub rewards: &'a [f64],
    /// Δφ_i, `N × m`.
    pub dphi: &'a DMatrix<f64>,
    /// λ_io = log p̃(o | s_i, a_i), `N × K` (−∞ for p̃ = 0).
    pub log_resp: &'a DMatrix<f64>,
    /// KL bound ε > 0.
    pub epsilon: f64,
    /// Entropy bound κ ≥ 0 (on the expected cross-entropy −Σ ŵ_io λ_io).
    pub kappa: f64,
    /// λ_v ≥ 0.
    pub lambda_v: f64,
}

/// The HiREPS dual at its optimum.
#[derive(Debug, Clone, PartialEq)]
pub struct HiRepsSolution {
    /// η.
    pub eta: f64,
    /// ξ (0 when the entropy bound is not binding).
    pub xi: f64,
    /// v.
    pub v: DVector<f64>,
    /// log d_i = log Σ_o exp(ℓ_io − max ℓ) = δ_i/η + log Σ_o p̃_io^{1+ξ/η} − const.
    pub log_weights: Vec<f64>,
    /// The joint normalised weights ŵ_io, `N × K`.
    pub normalized: DMatrix<f64>,
    /// 1 + ξ/η, the power of the sharpened responsibilities p̃^{1+ξ/η} / Σ_o p̃^{1+ξ/η}.
    pub posterior_power: f64,
    /// KL achieved (EM form), Σ ŵ_io log(N ŵ_io / p̃_io).
    pub kl: f64,
    /// −Σ ŵ_io λ_io (bounded by κ).
    pub cross_entropy: f64,
    /// Mean over samples (unweighted) of the entropy of the sharpened responsibilities.
    pub entropy: f64,
    /// The same mean weighted by ŵ_i = Σ_o ŵ_io.
    pub entropy_weighted: f64,
    /// ‖Σ_i ŵ_i Δφ_i‖∞.
    pub feature_residual: f64,
    /// g at the optimum.
    pub value: f64,
    /// L-BFGS iterations over both solves.
    pub iterations: usize,
    /// Whether the gradient test of the last solve passed.
    pub converged: bool,
    /// True when the entropy bound was binding at ξ = 0 (so ξ was solved for).
    pub binding: bool,
}

/// ℓ_io and m; entries with λ = −∞ are −∞ (weight 0).
struct HiExponents {
    delta: Vec<f64>,
    ell: DMatrix<f64>,
    m: f64,
    s: f64,
}

impl HiRepsProblem<'_> {
    fn check(&self) -> Result<(), String> {
        RepsProblem {
            rewards: self.rewards,
            dphi: self.dphi,
            epsilon: self.epsilon,
            lambda_v: self.lambda_v,
        }
        .check()?;
        if self.log_resp.nrows() != self.rewards.len() || self.log_resp.ncols() == 0 {
            return Err(format!(
                "responsibilities are {}×{}, expected {}×K with K ≥ 1",
                self.log_resp.nrows(),
                self.log_resp.ncols(),
                self.rewards.len()
            ));
        }
        if let Some(v) = self
            .log_resp
            .iter()
            .find(|v| v.is_nan() || **v == f64::INFINITY || **v > 1e-9)
        {
            return Err(format!(
                "log-responsibilities must be ≤ 0 (probabilities ≤ 1; −∞ for 0), found {v}"
            ));
        }
        for i in 0..self.log_resp.nrows() {
            if self.log_resp.row(i).iter().all(|v| *v == f64::NEG_INFINITY) {
                return Err(format!(
                    "sample {i} has zero responsibility for every option"
                ));
            }
        }
        Ok(())
    }

    fn exponents(&self, eta: f64, xi: f64, v: &[f64]) -> HiExponents {
        let delta = bellman_errors(self.rewards, self.dphi, v);
        let k = self.log_resp.ncols();
        let power = 1.0 + xi / eta;
        let ell = DMatrix::from_fn(delta.len(), k, |i, o| {
            let lam = self.log_resp[(i, o)];
            if lam == f64::NEG_INFINITY {
                f64::NEG_INFINITY
            } else {
                delta[i] / eta + power * lam
            }
        });
        let m = ell.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mut s = 0.0;
        for i in 0..delta.len() {
            for o in 0..k {
                let l = ell[(i, o)];
                if l > f64::NEG_INFINITY {
                    s += (l - m).exp();
                }
            }
        }
        HiExponents { delta, ell, m, s }
    }

    /// g(η, ξ, v) and its gradient.
    pub fn dual(&self, eta: f64, xi: f64, v: &[f64]) -> DualValue {
        let n = self.rewards.len() as f64;
        let k = self.log_resp.ncols();
        let e = self.exponents(eta, xi, v);
        let l = e.m + (e.s / n).ln();
        let mut wd = 0.0;
        let mut wl = 0.0;
        let mut d_v = DVector::zeros(v.len());
        for i in 0..e.delta.len() {
            let mut wi = 0.0;
            for o in 0..k {
                let lo = e.ell[(i, o)];
                if lo > f64::NEG_INFINITY {
                    let w = (lo - e.m).exp() / e.s;
                    let lam = self.log_resp[(i, o)];
                    wd += w * (e.delta[i] + xi * lam);
                    wl += w * lam;
                    wi += w;
                }
            }
            for j in 0..v.len() {
                d_v[j] += wi * self.dphi[(i, j)];
            }
        }
        let mut reg = 0.0;
        for j in 0..v.len() {
            d_v[j] += 2.0 * self.lambda_v * v[j];
            reg += v[j] * v[j];
        }
        DualValue {
            value: eta * self.epsilon + xi * self.kappa + eta * l + self.lambda_v * reg,
            d_eta: self.epsilon + l - wd / eta,
            d_xi: self.kappa + wl,
            d_v,
        }
    }

    /// The weights and statistics at (η, ξ, v).
    pub fn at(&self, eta: f64, xi: f64, v: &[f64]) -> HiRepsSolution {
        let n_s = self.rewards.len();
        let n = n_s as f64;
        let k = self.log_resp.ncols();
        let e = self.exponents(eta, xi, v);
        let mut normalized = DMatrix::zeros(n_s, k);
        let mut log_weights = Vec::with_capacity(n_s);
        let (mut kl, mut ce, mut h_mean, mut h_weighted) = (0.0, 0.0, 0.0, 0.0);
        let mut wi_all = vec![0.0; n_s];
        for i in 0..n_s {
            // log Σ_o exp(ℓ_io − m), itself shifted by the row maximum.
            let rm = e.ell.row(i).max();
            let rs: f64 = (0..k)
                .map(|o| e.ell[(i, o)])
                .filter(|l| *l > f64::NEG_INFINITY)
                .map(|l| (l - rm).exp())
                .sum();
            log_weights.push(rm - e.m + rs.ln());
            let mut h = 0.0;
            let mut wi = 0.0;
            for o in 0..k {
                let lo = e.ell[(i, o)];
                if lo > f64::NEG_INFINITY {
                    let w = (lo - e.m).exp() / e.s;
                    normalized[(i, o)] = w;
                    let lam = self.log_resp[(i, o)];
                    wi += w;
                    if w > 0.0 {
                        kl += w * (w.ln() + n.ln() - lam);
                    }
                    ce -= w * lam;
                    // Sharpened responsibility p_new(o|i) = exp(ℓ_io − ℓ_i·max) / rs.
                    let p = (lo - rm).exp() / rs;
                    if p > 0.0 {
                        h -= p * p.ln();
                    }
                }
            }
            wi_all[i] = wi;
            h_mean += h / n;
            h_weighted += wi * h;
        }
        let feature_residual = (0..self.dphi.ncols())
            .map(|j| {
                (0..n_s)
                    .map(|i| wi_all[i] * self.dphi[(i, j)])
                    .sum::<f64>()
                    .abs()
            })
            .fold(0.0, f64::max);
        HiRepsSolution {
            eta,
            xi,
            v: DVector::from_column_slice(v),
            log_weights,
            normalized,
            posterior_power: 1.0 + xi / eta,
            kl,
            cross_entropy: ce,
            entropy: h_mean,
            entropy_weighted: h_weighted,
            feature_residual,
            value: self.dual(eta, xi, v).value,
            iterations: 0,
            converged: false,
            binding: false,
        }
    }

    /// Minimises the dual with the active-set rule for ξ (on the [`standardized`] returns; the
    /// solution is mapped back).
    pub fn solve(&self, options: &DualOptions) -> Result<HiRepsSolution, String> {
        self.check()?;
        let (rewards, shift, sigma) = standardized(self.rewards);
        let standard = HiRepsProblem {
            rewards: &rewards,
            lambda_v: self.lambda_v * sigma,
            ..*self
        };
        let mut sol = standard.solve_standardized(options)?;
        sol.eta *= sigma;
        sol.xi *= sigma;
        sol.v *= sigma;
        sol.value = shift + sigma * sol.value;
        Ok(sol)
    }

    fn solve_standardized(&self, options: &DualOptions) -> Result<HiRepsSolution, String> {
        let (eta_min, eta_max) = (ETA_MIN, ETA_MAX);
        let (xi_min, xi_max) = (XI_MIN, XI_MAX);
        let m = self.dphi.ncols();
        let lbfgs = LbfgsOptions {
            tolerance: options.tolerance,
            max_iterations: options.max_iterations,
            memory: 10,
        };
        // Stage 1: ξ = 0, variables (log η, v).
        let mut x0 = vec![initial_eta(self.rewards, self.epsilon).ln()];
        x0.extend(std::iter::repeat_n(0.0, m));
        let mut lower = vec![eta_min.ln()];
        lower.extend(std::iter::repeat_n(f64::NEG_INFINITY, m));
        let mut upper = vec![eta_max.ln()];
        upper.extend(std::iter::repeat_n(f64::INFINITY, m));
        let r1 = minimize(
            |x: &[f64]| {
                let eta = x[0].exp();
                let d = self.dual(eta, 0.0, &x[1..]);
                let mut g = vec![d.d_eta * eta];
                g.extend(d.d_v.iter());
                (d.value, g)
            },
            |x: &[f64]| {
                let mut s = vec![x[0].exp()];
                s.extend(std::iter::repeat_n(1.0, m));
                s
            },
            &x0,
            &lower,
            &upper,
            &lbfgs,
        );
        let first = self.at(r1.x[0].exp(), 0.0, &r1.x[1..]);
        if first.cross_entropy <= self.kappa + KAPPA_SLACK {
            return Ok(HiRepsSolution {
                iterations: r1.iterations,
                converged: r1.converged,
                ..first
            });
        }
        // Stage 2: ξ = e^ζ free, variables (log η, ζ, v), from the first solution with ξ₀ = η.
        let eta1 = r1.x[0].exp();
        let mut x0 = vec![r1.x[0], eta1.clamp(xi_min, xi_max).ln()];
        x0.extend_from_slice(&r1.x[1..]);
        let mut lower = vec![eta_min.ln(), xi_min.ln()];
        lower.extend(std::iter::repeat_n(f64::NEG_INFINITY, m));
        let mut upper = vec![eta_max.ln(), xi_max.ln()];
        upper.extend(std::iter::repeat_n(f64::INFINITY, m));
        let r2 = minimize(
            |x: &[f64]| {
                let (eta, xi) = (x[0].exp(), x[1].exp());
                let d = self.dual(eta, xi, &x[2..]);
                let mut g = vec![d.d_eta * eta, d.d_xi * xi];
                g.extend(d.d_v.iter());
                (d.value, g)
            },
            |x: &[f64]| {
                let mut s = vec![x[0].exp(), x[1].exp()];
                s.extend(std::iter::repeat_n(1.0, m));
                s
            },
            &x0,
            &lower,
            &upper,
            &lbfgs,
        );
        let sol = self.at(r2.x[0].exp(), r2.x[1].exp(), &r2.x[2..]);
        Ok(HiRepsSolution {
            iterations: r1.iterations + r2.iterations,
            converged: r2.converged,
            binding: true,
            ..sol
        })
    }
}

/// Scales value-feature differences column by column: Δφ_j / σ_j, σ_j the standard deviation of
/// feature j over the batch's states and next states pooled (the mean cancels in Δφ = φ(s') −
/// φ(s), so centring is implicit). A constant column (σ_j ≤ 1e-12 · max(1, |φ_j|)) keeps its
/// scale; its Δφ is 0 anyway. Returns Δφ in normalised units.
pub fn normalized_feature_differences(phi: &DMatrix<f64>, next_phi: &DMatrix<f64>) -> DMatrix<f64> {
    let n = phi.nrows();
    let m = phi.ncols();
    let mut out = next_phi - phi;
    for j in 0..m {
        let col = phi
            .column(j)
            .iter()
            .chain(next_phi.column(j).iter())
            .copied()
            .collect::<Vec<_>>();
        let len = col.len() as f64;
        let mean = col.iter().sum::<f64>() / len;
        let var = col.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / len;
        let sd = var.sqrt();
        let size = col.iter().fold(1.0f64, |a, x| a.max(x.abs()));
        if sd > 1e-12 * size {
            for i in 0..n {
                out[(i, j)] /= sd;
            }
        }
    }
    out
}
