//! The REPS and HiREPS dual problems, in stable log-sum-exp form with their analytic gradients
//! (and, for the Newton solver, their Hessians), and their solvers.
//!
//! These work on plain arrays — Bellman-error features Δφ_i, rewards r_i and (for HiREPS) the
//! log-responsibilities λ_io = log p̃(o | s_i, a_i) — so they can be tested and used without an
//! option model; the weighters in [`crate::reps`] and [`crate::hireps`] build those arrays.
//!
//! | module | what |
//! |---|---|
//! | [`reps`] | the REPS dual g(η, v) under a KL bound ε ([`RepsProblem`]) |
//! | [`hireps`] | the HiREPS dual g(η, ξ, v), adding the entropy bound κ ([`HiRepsProblem`]) |
//! | [`shared`] | what both use: the standardised returns, η₀, the Bellman errors, the feature scaling |
//! | [`error`] | [`DualError`], what was wrong with a problem's arrays |
//! | [`exp`] | the vectorisable exp(x) for x ≤ 0 of the log-sum-exp terms |
//! | [`gram`] | the Hessian's Gram matrix XᵀX as a symmetric rank-k update of GEMM blocks |
//! | [`trust_region`] | the KL bound kept when the HiREPS solver fails: η minimised alone |
//!
//! Solving (`docs/algorithms.md#dual-solvers`): on the standardised returns (r_i − r̄)/σ,
//! σ = max(1, std_i r_i) (see [`standardized`]), from v = 0 and η₀ = max(1e-3, std_i(r_i) / √(2ε))
//! (exponential tilting of Gaussian advantages of std σ by 1/η gives KL ≈ σ²/(2η²)), by one of
//! two solvers:
//! * [`DualSolver::Newton`], the default: damped Newton ([`crate::optim::newton`]) with the exact
//!   Hessian on the natural variables (η, \[ξ,\] v), in the box η ∈ [[`ETA_MIN`], [`ETA_MAX`]],
//!   ξ ∈ [[`XI_MIN`], [`XI_MAX`]];
//! * [`DualSolver::Lbfgs`]: bound-constrained L-BFGS ([`crate::optim::minimize`]) over
//!   (log η, \[ζ,\] v) with ξ = e^ζ, the same bounds taken on log η and ζ.
//!
//! Either stops when the (projected) gradient in (η, \[ξ,\] v) is below `tolerance` in the ∞-norm,
//! after `max_iterations` iterations (Newton steps or L-BFGS iterations, per solve), or when no
//! step decreases the dual any more (then not converged). HiREPS uses an active-set rule for ξ:
//! solve with ξ = 0; if the cross-entropy then exceeds κ, re-solve with ξ free, from the first
//! solution (ξ₀ = η₁).

pub mod error;
pub mod exp;
pub mod gram;
pub mod hireps;
pub mod reps;
pub mod shared;
pub mod trust_region;

use nalgebra::DVector;
use serde::{Deserialize, Serialize};

pub use error::DualError;
pub use hireps::{HiRepsProblem, HiRepsSolution, KAPPA_SLACK};
pub use reps::{RepsProblem, RepsSolution};
pub use shared::{initial_eta, normalized_feature_differences, return_scale, standardized};

/// Lower bound of η, in units of [`return_scale`] (see [`standardized`]).
pub const ETA_MIN: f64 = 1e-8;
/// Upper bound of η, in units of [`return_scale`].
pub const ETA_MAX: f64 = 1e8;
/// Lower bound of ξ in the ξ-free solve, in units of [`return_scale`]: a bound of Newton's box, and
/// for L-BFGS, which works on ζ = log ξ, the bound log [`XI_MIN`] on ζ (ξ = e^ζ never reaches 0).
pub const XI_MIN: f64 = 1e-12;
/// Upper bound of ξ, in units of [`return_scale`].
pub const XI_MAX: f64 = 1e8;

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

/// The minimiser of a dual.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum DualSolver {
    /// Damped Newton over (η, \[ξ,\] v) with the exact Hessian (`optim::newton`); the default:
    /// it converges in a few dozen steps where L-BFGS stalls on ill-conditioned features.
    #[default]
    Newton,
    /// L-BFGS over (log η, \[ζ = log ξ,\] v) ([`crate::optim::minimize`]).
    Lbfgs,
}

/// Solver settings shared by REPS and HiREPS.
#[derive(Debug, Clone, PartialEq)]
pub struct DualOptions {
    /// Stop when ‖(∂g/∂η, ∂g/∂ξ, ∂g/∂v)‖∞ < tolerance (projected at the bounds).
    pub tolerance: f64,
    /// Iteration cap per solve: Newton steps or L-BFGS iterations.
    pub max_iterations: usize,
    /// The minimiser.
    pub solver: DualSolver,
}

impl Default for DualOptions {
    fn default() -> Self {
        DualOptions {
            tolerance: 1e-6,
            max_iterations: 1000,
            solver: DualSolver::Newton,
        }
    }
}
