//! Conformance checks for component kinds (`docs/plugins.md`, "Test it with the conformance kit"):
//! feature maps, activations, terminations and sub-policies, built-in or plugin.
//!
//! Each `check_*` function builds the kind from the registry with a sample spec and a context
//! (the input space the component reads, the number of options, the action space), runs every
//! check and returns a [`ConformanceReport`](crate::conformance::ConformanceReport); nothing panics out of it — a component that panics
//! fails the check that called it. [`conformance_tests!`](crate::conformance_tests) turns a list
//! of kinds into `#[test]` functions.
//!
//! ```
//! use optinf_framework::conformance::{check_termination, component_context};
//! use optinf_framework::registry::{Origin, Registry};
//! use optinf_framework::Space;
//! let registry = Registry::new(); // a real test registers its kinds first
//! let ctx = component_context(Space::boxed(vec![-1.0], vec![1.0]), 2, Space::unbounded(1));
//! let report = check_termination(&registry, "logistic", &serde_json::json!({}), &ctx);
//! assert!(!report.passed()); // unknown kind: the `builds` check fails and says why
//! assert!(report.get("builds").unwrap().message.contains("unknown termination kind"));
//! ```
//!
//! # The checks
//! | check | families | passes when |
//! |---|---|---|
//! | `builds` | all | the factory accepts the sample spec (if not, nothing else runs) |
//! | `kind_name` | all | `kind()` is the registered name (a saved model writes it as `"type"`) |
//! | `dimensions` | all | `input_dim()` is the context's input width (and `options()` is K) |
//! | `shape_and_finite` | all | outputs have the documented shape and no NaN or +∞ (a log-probability may be −∞) |
//! | `rows_sum_to_one` | activation | Σ_o π(o\|s) = 1 within 1e-9 on every row, before and after perturbing and fitting |
//! | `probabilities_in_unit_interval` | termination | every β(s) lies in [0, 1] |
//! | `outputs_in_declared_space` | feature map | for inputs inside the input space, outputs lie in the declared output space |
//! | `sample_shape` | sub-policy | `sample` and `mean_action` give actions of the action space |
//! | `sampling_agrees_with_density` | sub-policy | discrete: Pearson χ² of draws against `exp(log_prob)` below the 1 − 1e-6 quantile, probabilities sum to 1, `mean_action` is the most probable action; continuous: sample mean equals `mean_action`, Stein's identities E[∇ log p] = 0 and E[(a − μ)_j ∂_k log p] = −δ_jk hold, and the density integrates to 1 (importance sampling), each within 5 standard errors |
//! | `batch_consistency` | all | a batch gives the same outputs as its rows one at a time (relative 1e-9) |
//! | `spec_round_trip` | all | build → perturb → fit → `to_spec` → JSON text → build gives bit-identical outputs and parameters |
//! | `parameters_finite` | learned | `parameters()` has no NaN or ±∞ as built from the sample spec, after `perturb` and after `fit` (the message names the stage and the index) |
//! | `parameters_round_trip` | learned | `set_parameters(parameters())` changes no output bit; a vector of the wrong length is an error |
//! | `damping_mixture` | learned | the convex mixture ½ p_fresh + ½ p_fitted is accepted and gives valid outputs |
//! | `zero_weights` | learned | a fit with every weight zero returns `Ok` and changes no parameter and no output bit |
//! | `weight_scale` | learned | multiplying every relative weight by 10³ or 10⁻³ (same mass) changes no output by more than 1e-6 relative |
//! | `one_row_fit` | learned | a fit on a batch of one row returns `Ok` with finite parameters and outputs (no NaN or +∞), or a typed `Err` — never a panic |
//! | `zero_weights_on_some_rows` | learned | a fit with weight exactly 0 on the rows whose first input lies below its median (the hard assignment of a k-means initialisation) returns `Ok` with finite parameters and outputs: a zero weight counts as no row, never as 0/0 |
//! | `generalised_em` | learned | on 10 seeded data sets of m = max(batch, N/10) rows, a fit started from the parameters of a fit to slightly different weights (±10 %, EM's next iteration) and one started from a fit to data of another component do not lower the weighted objective: the objective the fit reports in its `FitReport` (taken as Σ w log-likelihood minus a regulariser of the parameters alone), else Σ w log-likelihood from the component's own log-probabilities; weights of every fit sum to m; tolerance 2mε·Σ\|terms\| over the sums compared (their rounding bound) |
//! | `recovery` | learned | fitting a fresh copy to N samples drawn from a perturbed reference gives E_x KL(ref ‖ fit) ≤ (p + 5√(2p)) / (2N) (p = `parameters().len()`; plus 5 standard errors when the KL is estimated by sampling); when the family's normalisation check (`rows_sum_to_one`, `probabilities_in_unit_interval`, `sampling_agrees_with_density`) failed too, the message names it as the likelier cause |
//! | `deterministic` | all | two seeded runs (perturb, fit, sample) give bit-identical results, after perturb alone and after the fit |
//! | `perturb_breaks_symmetry` | sub-policy | two copies perturbed with different seeds differ (unless there are no parameters) |
//! | `bad_input` | all | each probe of the family's table — NaN features, one column too many or too few, an empty batch (and wrong targets, weights or actions) — gives `Err`, not a panic and not `Ok` |
//! | `send_sync` | all | the object moves to another thread and gives the same outputs there |
//!
//! `Send + Sync` itself is guaranteed statically: every component trait has `Send + Sync` as a
//! supertrait, so no object that is not both can be built. The macro's `send_sync` entry checks a
//! concrete type at compile time as well.
//!
//! # Thresholds
//! Every statistical check uses a fixed seed and a threshold derived from its sample size and a
//! fixed significance (5 standard errors, or the χ² quantile at 1e-6; see [`crate::conformance::stats`]), so a
//! correct component fails with probability of order 1e-6 and a given seed always gives the same
//! verdict. `generalised_em` is exact up to rounding: its tolerance is twice the worst-case
//! rounding of an m-term sum (m ε Σ_t |term_t|, Higham 2002 §4.2) for each objective value it
//! compares. The recovery bound is the asymptotic distribution of a maximum-likelihood fit:
//! 2N · E_x KL(p_true ‖ p_fit) → χ²_p. Inputs are drawn from the context's input space:
//! uniform in a bounded box, standard normal (shifted) on unbounded sides, uniform over a
//! discrete space.
//!
//! # Layout
//! The shared machinery sits in its own files: `kit.rs` (the `FamilyKit` trait over the three
//! learned families, the kit's seeded streams and its training data), `learned.rs` (the checks
//! every learned family shares), `bad_input.rs` (the table-driven bad-input probes) and
//! `compare.rs` (output comparisons); the panic guard is the conformance module's `guard.rs`.
//! Each family has its own file: `activation.rs`, `termination.rs`, `sub_policy.rs` (with the
//! sampling checks in `sampling.rs`) and `feature_map.rs`. The
//! [`conformance_tests!`](crate::conformance_tests) macro is in `macros.rs`.

use nalgebra::DMatrix;
use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};

use crate::component::{ComponentContext, FeatureContext};
use crate::space::Space;

mod activation;
mod bad_input;
mod compare;
mod em_inputs;
mod feature_map;
mod kit;
mod learned;
mod macros;
mod sampling;
mod sub_policy;
mod termination;

pub use activation::{check_activation, check_activation_with};
pub use feature_map::{check_feature_map, check_feature_map_with};
pub use sub_policy::{check_sub_policy, check_sub_policy_with};
pub use termination::{check_termination, check_termination_with};

/// Settings of a conformance run.
#[derive(Debug, Clone, PartialEq)]
pub struct KitOptions {
    /// Seed of every random draw of the kit.
    pub seed: u64,
    /// Training samples N for the fits (recovery, weight checks).
    pub samples: usize,
    /// Evaluation rows for the recovery divergence.
    pub eval_samples: usize,
    /// Draws per feature row for the sampling checks.
    pub draws: usize,
    /// Rows of the small batches used by the shape, round-trip and bad-input checks.
    pub batch: usize,
    /// Scale passed to `perturb` to make the reference component non-trivial.
    pub perturb_scale: f64,
}

impl Default for KitOptions {
    fn default() -> Self {
        KitOptions {
            seed: 2016,
            samples: 4000,
            eval_samples: 20_000,
            draws: 20_000,
            batch: 32,
            perturb_scale: 1.0,
        }
    }
}

/// A component context for the kit: the component reads rows of `input_space`, the model has
/// `options` options and actions in `action_space`.
pub fn component_context(
    input_space: Space,
    options: usize,
    action_space: Space,
) -> ComponentContext {
    ComponentContext {
        place: "conformance".into(),
        options,
        option: Some(0),
        input_node: "input".into(),
        input_space,
        action_space,
    }
}

/// A feature-map context for the kit: the node reads rows of `input_space`.
pub fn feature_context(input_space: Space) -> FeatureContext {
    FeatureContext {
        place: "features.conformance".into(),
        input_node: "input".into(),
        input_space,
    }
}

/// Compiles only for `Send + Sync` types (the macro's static check).
pub fn assert_send_sync<T: Send + Sync + ?Sized>() {}

/// Rows drawn from a space: uniform in a bounded box, N(0,1) (shifted) on unbounded sides,
/// uniform over a discrete space.
pub fn random_rows(space: &Space, n: usize, rng: &mut dyn Rng) -> DMatrix<f64> {
    let d = space.dim();
    let mut m = DMatrix::zeros(n, d);
    for t in 0..n {
        for j in 0..d {
            m[(t, j)] = match space {
                Space::Discrete { n } => rng.random_range(0..(*n).max(1)) as f64,
                Space::Box { low, high } => {
                    let (l, h) = (low[j], high[j]);
                    let z: f64 = StandardNormal.sample(rng);
                    match (l.is_finite(), h.is_finite()) {
                        (true, true) => l + rng.random::<f64>() * (h - l),
                        (true, false) => l + z.abs(),
                        (false, true) => h - z.abs(),
                        (false, false) => z,
                    }
                }
            };
        }
    }
    m
}
