//! The KL bound kept when the HiREPS dual solver fails (`docs/algorithms.md#kl-fallback`).
//!
//! For fixed (ξ, v) the dual g(η, ξ, v) is convex in η, and its derivative is exactly the
//! slack of the KL bound in its EM form:
//!
//! ```text
//! ∂g/∂η = ε + L − (1/η) Σ ŵ_io (δ_i + ξ λ_io) = ε − KL(η),   KL = Σ ŵ_io log(N ŵ_io / p̃_io)
//! ```
//!
//! so KL(η) falls as η grows, from at most log N (all weight on one term) towards the KL of the
//! responsibilities alone, and the η with KL(η) = ε is the minimiser of g over η. When the joint
//! solve stops without converging and its weights break the bound (KL > ε: seen on the pendulum
//! with Fourier value features, where η ran to its lower bound with KL ≈ 8 against ε = 0.5 and
//! the update collapsed every sub-policy's variance), this module gives instead the minimiser of
//! g over η for two fixed (ξ, v): the solver's last v, and v = 0 (no value baseline). Of the
//! two the one with the smaller dual value is kept: each dual value bounds the primal optimum
//! from above, so the smaller is the tighter. Either satisfies the KL bound, so the update
//! stays inside its trust region.

use super::hireps::{HiRepsProblem, HiRepsSolution};
use super::{ETA_MAX, ETA_MIN};

/// Bisection steps on log η over [η_lo, [`ETA_MAX`]]: 200 halvings of an interval at most 37
/// wide in log η end at adjacent floating-point numbers.
const BISECTION_STEPS: usize = 200;

impl HiRepsProblem<'_> {
    /// The smallest η ≥ `eta_lo` (in the problem's units) whose weights at (η, ξ, v) satisfy
    /// KL ≤ ε, found by bisection on log η (KL falls as η grows; see the module comment): the
    /// minimiser of g(·, ξ, v) when the bound can bind, else `eta_lo` itself. At [`ETA_MAX`]
    /// the weights are those of the responsibilities alone; if even they break the bound
    /// (KL(p̃‖q) > ε, possible only with ξ > 0), η stays at [`ETA_MAX`].
    pub fn eta_for_kl(&self, eta_lo: f64, xi: f64, v: &[f64]) -> f64 {
        let kl = |eta: f64| self.at(eta, xi, v).kl;
        let lo = eta_lo.clamp(ETA_MIN, ETA_MAX);
        if kl(lo) <= self.epsilon {
            return lo;
        }
        let (mut lo, mut hi) = (lo.ln(), ETA_MAX.ln());
        for _ in 0..BISECTION_STEPS {
            let mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi {
                break;
            }
            if kl(mid.exp()) <= self.epsilon {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        hi.exp()
    }

    /// `sol` if it converged or keeps the KL bound; otherwise the better (smaller dual value)
    /// of η minimised for the solver's (ξ, v) and for (ξ, v = 0), with `converged` false and
    /// `kl_fallback` true. Both candidates keep KL ≤ ε.
    pub fn within_kl_bound(&self, sol: HiRepsSolution) -> HiRepsSolution {
        if sol.converged || sol.kl <= self.epsilon {
            return sol;
        }
        let zero = vec![0.0; sol.v.len()];
        let candidates = [sol.v.as_slice(), zero.as_slice()].map(|v| {
            let eta = self.eta_for_kl(sol.eta, sol.xi, v);
            self.at(eta, sol.xi, v)
        });
        let [last_v, no_v] = candidates;
        let best = if no_v.value < last_v.value {
            no_v
        } else {
            last_v
        };
        HiRepsSolution {
            iterations: sol.iterations,
            converged: false,
            binding: sol.binding,
            kl_fallback: true,
            ..best
        }
    }
}
