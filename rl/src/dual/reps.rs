//! The REPS dual (`docs/algorithms.md#reps`; Peters, Mülling & Altun 2010), with
//! δ_i = r_i + vᵀΔφ_i, ℓ_i = δ_i/η, m = max_i ℓ_i, L = m + log((1/N) Σ_i exp(ℓ_i − m)):
//!
//! ```text
//! g(η, v) = η ε + η L + λ_v ‖v‖²
//! ŵ_i = exp(ℓ_i − m) / Σ_j exp(ℓ_j − m)
//! ∂g/∂η = ε + L − Σ_i ŵ_i δ_i / η   (= ε − KL),     ∂g/∂v = Σ_i ŵ_i Δφ_i + 2 λ_v v
//! KL = Σ_i ŵ_i log(N ŵ_i)
//! ```
//!
//! The Newton solver treats REPS as HiREPS with one option of responsibility 1 and ξ = 0
//! ([`super::hireps`]); the L-BFGS solver minimises this dual directly.

use nalgebra::{DMatrix, DVector};

use super::exp::exp_neg;
use super::hireps::HiRepsProblem;
use super::shared::{
    bellman_errors, check_samples, initial_eta, standardized, weighted_feature_sum,
};
use super::{DualError, DualOptions, DualSolver, DualValue, ETA_MAX, ETA_MIN};
use crate::optim::{LbfgsOptions, minimize};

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
    /// Iterations of the solver: Newton steps (the default solver) or L-BFGS iterations.
    pub iterations: usize,
    /// Whether the gradient test passed.
    pub converged: bool,
}

impl RepsProblem<'_> {
    fn check(&self) -> Result<(), DualError> {
        check_samples(self.rewards, self.dphi)
    }

    /// ℓ_i, m and S = Σ exp(ℓ_i − m).
    fn exponents(&self, eta: f64, v: &[f64]) -> (Vec<f64>, Vec<f64>, f64, f64) {
        let delta = bellman_errors(self.rewards, self.dphi, v);
        let ell: Vec<f64> = delta.iter().map(|d| d / eta).collect();
        let m = ell.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let s: f64 = ell.iter().map(|l| exp_neg(l - m)).sum();
        (delta, ell, m, s)
    }

    /// g(η, v) and its gradient.
    pub fn dual(&self, eta: f64, v: &[f64]) -> DualValue {
        let n = self.rewards.len() as f64;
        let (delta, ell, m, s) = self.exponents(eta, v);
        let l = m + (s / n).ln();
        let w: Vec<f64> = ell.iter().map(|l| exp_neg(l - m) / s).collect();
        let wd: f64 = w.iter().zip(&delta).map(|(w, d)| w * d).sum();
        let mut d_v = weighted_feature_sum(self.dphi, &w, true);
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
        let normalized: Vec<f64> = log_weights.iter().map(|l| exp_neg(*l) / s).collect();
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
    pub fn solve(&self, options: &DualOptions) -> Result<RepsSolution, DualError> {
        self.check()?;
        let (rewards, shift, sigma) = standardized(self.rewards);
        let standard = RepsProblem {
            rewards: &rewards,
            lambda_v: self.lambda_v * sigma,
            ..*self
        };
        let p = &standard;
        let k = self.dphi.ncols();
        if options.solver == DualSolver::Newton {
            // REPS is HiREPS with one option of responsibility 1 and ξ = 0.
            let zero = DMatrix::zeros(rewards.len(), 1);
            let hi = HiRepsProblem {
                rewards: &rewards,
                dphi: self.dphi,
                log_resp: &zero,
                epsilon: self.epsilon,
                kappa: 0.0,
                lambda_v: p.lambda_v,
            };
            let mut x0 = vec![initial_eta(&rewards, self.epsilon)];
            x0.extend(std::iter::repeat_n(0.0, k));
            let r = hi.newton_solve(&x0, false, options);
            let mut sol = p.at(r.x[0], &r.x[1..]);
            sol.eta *= sigma;
            sol.v *= sigma;
            sol.value = shift + sigma * sol.value;
            sol.iterations = r.iterations;
            sol.converged = r.converged;
            return Ok(sol);
        }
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
