//! The option model's component traits (`docs/algorithms.md#option-model`; writing one as a plugin:
//! `docs/plugins.md`): feature maps φ(s), the activation policy π(o|s), the termination policies
//! π(b|s,ō) and the sub-policies π(a|s,o).
//!
//! All calls are batched over a whole trajectory (a `T × d` matrix, one row per step), so the
//! E-step, the M-step and any plugin boundary cost nothing per step. Every method is fallible and
//! object-safe; randomness comes in as `&mut dyn Rng` so that every run is reproducible from its
//! seed. Each object reports its kind and its parameters as JSON ([`Parametric::to_spec`]); the
//! kind's factory rebuilds an identical object from that JSON.
//!
//! # Sample weights
//! Fits take [`SampleWeights`]: relative weights (the E-step's responsibilities times the RL
//! weights) together with the *mass* they stand for — the unweighted posterior mass, in samples.
//! A fit must not depend on the scale of the relative weights (multiplying all of them by a
//! constant changes nothing); pseudo-counts and L2 terms are measured against the mass. The
//! conformance kit checks both.

use std::fmt::Debug;

use nalgebra::{DMatrix, DVector};
use rand::Rng;
use serde_json::Value;

use crate::data::{Action, Actions};
use crate::error::{Error, Result};
use crate::space::Space;

/// Relative sample weights and the evidence (in samples) they represent.
#[derive(Debug, Clone, Copy)]
pub struct SampleWeights<'a> {
    values: &'a [f64],
    mass: f64,
}

impl<'a> SampleWeights<'a> {
    /// Weights whose mass is their sum.
    pub fn new(values: &'a [f64]) -> Self {
        SampleWeights {
            values,
            mass: values.iter().sum(),
        }
    }

    /// Weights standing for `mass` samples (the E-step's unweighted posterior mass).
    pub fn with_mass(values: &'a [f64], mass: f64) -> Self {
        SampleWeights { values, mass }
    }

    /// The relative weights.
    pub fn values(&self) -> &'a [f64] {
        self.values
    }

    /// The mass.
    pub fn mass(&self) -> f64 {
        self.mass
    }

    /// Number of weights.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// True when there are no weights.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// The weights rescaled to sum to the mass (all zero if they sum to zero): the form in which
    /// pseudo-counts and regularisers are comparable to data.
    pub fn normalized(&self) -> Vec<f64> {
        let total: f64 = self.values.iter().sum();
        if total <= 0.0 || !total.is_finite() {
            return vec![0.0; self.values.len()];
        }
        let scale = self.mass / total;
        self.values.iter().map(|w| w * scale).collect()
    }

    /// Checks length, finiteness and sign; `place` names the caller.
    pub fn check(&self, place: &str, rows: usize) -> Result<()> {
        if self.values.len() != rows {
            return Err(Error::input(
                place,
                format!(
                    "{} weights for {rows} samples; give one weight per row",
                    self.values.len()
                ),
            ));
        }
        if let Some((i, w)) = self
            .values
            .iter()
            .enumerate()
            .find(|(_, w)| !w.is_finite() || **w < 0.0)
        {
            return Err(Error::input(
                place,
                format!("weight {i} is {w}; weights must be finite and non-negative"),
            ));
        }
        if !self.mass.is_finite() || self.mass < 0.0 {
            return Err(Error::input(
                place,
                format!("weight mass {} must be finite and non-negative", self.mass),
            ));
        }
        Ok(())
    }
}

/// What a fit did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FitReport {
    /// Solver iterations (0 for closed-form fits).
    pub iterations: usize,
    /// Whether an iterative solver met its tolerance (true for closed-form fits).
    pub converged: bool,
    /// The final value of the fitted objective, if the fit has one.
    pub objective: Option<f64>,
    /// True when there was no data (zero mass) and the parameters were kept.
    pub kept_parameters: bool,
    /// What the data could not support and how the fit handled it (the EM engine turns these
    /// into the warnings of its outcome, `em::EmWarning`). Carried across the plugin boundary (a host
    /// drops a note kind it does not know).
    pub notes: Vec<FitNote>,
}

/// Something a fit could not take from the data as it is and handled with a documented fallback.
#[derive(Debug, Clone, PartialEq)]
pub enum FitNote {
    /// `raised` of the `dims` variances (eigenvalues of the covariance) came out below the floor
    /// `floor` and were raised to it.
    VarianceAtFloor {
        /// Variances raised.
        raised: usize,
        /// Action dimensions.
        dims: usize,
        /// The variance floor (min_std²).
        floor: f64,
    },
    /// `raised` of the `count` values of the parameter `parameter` came out beyond the bound
    /// `bound` (a scale floor, say) and were held at it: the general form of
    /// [`FitNote::VarianceAtFloor`] for any family and any parameter, e.g. the scale of a
    /// non-Gaussian sub-policy.
    ParameterAtBound {
        /// The parameter's name as the kind's spec or docs call it, e.g. `scale`.
        parameter: String,
        /// Values held at the bound.
        raised: usize,
        /// Values of the parameter.
        count: usize,
        /// The bound.
        bound: f64,
    },
}

impl FitReport {
    /// A closed-form fit.
    pub fn closed_form() -> Self {
        FitReport {
            iterations: 0,
            converged: true,
            objective: None,
            kept_parameters: false,
            notes: Vec::new(),
        }
    }

    /// A fit that kept the parameters for want of data.
    pub fn kept() -> Self {
        FitReport {
            iterations: 0,
            converged: true,
            objective: None,
            kept_parameters: true,
            notes: Vec::new(),
        }
    }
}

/// What every learned component shares: its kind, its JSON form and a flat parameter vector.
pub trait Parametric {
    /// The registered kind, e.g. `softmax`; for a plugin's kind the namespaced name it is
    /// registered under, `plugin/kind` (e.g. `laplace/constant`): a saved model writes it as the
    /// component's `"type"`, and the conformance kit's `kind_name` check compares the two.
    fn kind(&self) -> &str;

    /// The parameters as a JSON object (without `"type"` and `"features"`, which the model
    /// adds). The kind's factory builds an object with identical outputs from it.
    fn to_spec(&self) -> Value;

    /// The parameters as a flat vector, in the coordinates where a convex mixture is a valid
    /// component: probabilities for tables, natural or plain parameters otherwise (each kind
    /// documents its choice). Damping mixes these: π̃ = α π_new + (1 − α) π_old (Sect. 5.2.1).
    fn parameters(&self) -> Vec<f64>;

    /// Sets the parameters from a vector of the length [`Parametric::parameters`] gives.
    fn set_parameters(&mut self, parameters: &[f64]) -> Result<()>;

    /// The number of free parameters, the p of the BIC (`docs/algorithms.md#option-selection`):
    /// the length of [`Parametric::parameters`] less the constraints between them (a
    /// probability row of m entries has m − 1 free). The default is the length, right for
    /// unconstrained parameters; a kind with constrained ones says so.
    fn free_parameters(&self) -> usize {
        self.parameters().len()
    }
}

/// A feature map φ: one node of the spec's feature graph.
pub trait FeatureMap: Send + Sync + Debug {
    /// The registered kind, e.g. `polynomial` (a plugin's: its namespaced name, `plugin/kind`).
    fn kind(&self) -> &str;

    /// Width of the input rows.
    fn input_dim(&self) -> usize;

    /// The space of the output rows (its dimension is the output width; bounds let downstream
    /// maps scale their inputs).
    fn output_space(&self) -> Space;

    /// φ of every row: `T × input_dim` in, `T × output_dim` out.
    fn transform(&self, input: &DMatrix<f64>) -> Result<DMatrix<f64>>;

    /// The map's settings (and any sampled parameters) as a JSON object, without `"type"` and
    /// `"input"`.
    fn to_spec(&self) -> Value;

    /// Output width (the output space's dimension).
    fn output_dim(&self) -> usize {
        self.output_space().dim()
    }
}

/// The activation policy π(o|s): one multi-class classifier for all K options (Sect. 2.2.2,
/// Eq. 15).
pub trait Activation: Parametric + Send + Sync + Debug {
    /// Number of options K.
    fn options(&self) -> usize;

    /// Width of the feature rows it reads.
    fn input_dim(&self) -> usize;

    /// log π(o | s_t) for every row: `T × K`, each row a log-distribution.
    fn log_probs(&self, phi: &DMatrix<f64>) -> Result<DMatrix<f64>>;

    /// exp(log π(o | s_t)) for every row, step-major (`[t * K + o]`), when the activation can give
    /// it faster than one exponential per entry of [`Activation::log_probs`] (a table of states
    /// takes one per state and option); it must be those very bits, and fail where `log_probs`
    /// fails. `None` (the default): the caller exponentiates `log_probs` itself.
    fn exp_log_probs(&self, phi: &DMatrix<f64>) -> Result<Option<Vec<f64>>> {
        let _ = phi;
        Ok(None)
    }

    /// Weighted soft-target fit (Eq. 15): maximise Σ_t w_t Σ_o target_t(o) log π(o|s_t). `targets`
    /// is `T × K` with rows on the simplex.
    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        targets: &DMatrix<f64>,
        weights: SampleWeights<'_>,
    ) -> Result<FitReport>;

    /// A seeded random perturbation of the parameters (symmetry breaking at initialisation). The
    /// default keeps them.
    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        let _ = (rng, scale);
        Ok(())
    }
}

/// The termination policy π(b = 1 | s, ō) of one option (Sect. 2.2.2, Eq. 14).
pub trait Termination: Parametric + Send + Sync + Debug {
    /// Width of the feature rows it reads.
    fn input_dim(&self) -> usize;

    /// π(b = 1 | s_t, ō) for every row, in `[0, 1]`.
    fn prob_terminate(&self, phi: &DMatrix<f64>) -> Result<DVector<f64>>;

    /// Weighted soft-target fit (Eq. 14): maximise Σ_t w_t [y_t log β(s_t) + (1 − y_t) log(1 − β(s_t))]
    /// with targets y_t in `[0, 1]`.
    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        targets: &[f64],
        weights: SampleWeights<'_>,
    ) -> Result<FitReport>;

    /// A seeded random perturbation of the parameters. The default keeps them.
    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        let _ = (rng, scale);
        Ok(())
    }
}

/// The sub-policy π(a|s,o) of one option (Sect. 2.2.2, Eq. 16).
pub trait SubPolicy: Parametric + Send + Sync + Debug {
    /// Width of the feature rows it reads.
    fn input_dim(&self) -> usize;

    /// log π(a_t | s_t) for every row.
    fn log_prob(&self, phi: &DMatrix<f64>, actions: &Actions) -> Result<DVector<f64>>;

    /// Draws an action for one feature row.
    fn sample(&self, phi_row: &[f64], rng: &mut dyn Rng) -> Result<Action>;

    /// The mean action (the most probable one for a discrete sub-policy) for one feature row.
    fn mean_action(&self, phi_row: &[f64]) -> Result<Action>;

    /// Weighted maximum likelihood (Eq. 16): maximise Σ_t w_t log π(a_t | s_t).
    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        actions: &Actions,
        weights: SampleWeights<'_>,
    ) -> Result<FitReport>;

    /// A seeded random perturbation of the parameters, used to break the symmetry between options
    /// at initialisation (identical options stay identical under EM).
    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()>;
}

/// What a component factory is told about its place in the model.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ComponentContext {
    /// Where the component sits in the spec, e.g. `sub_policy[1]` (for error messages).
    pub place: String,
    /// Number of options K.
    pub options: usize,
    /// The option this component belongs to (terminations and sub-policies).
    pub option: Option<usize>,
    /// The feature node it reads.
    pub input_node: String,
    /// The space of that node's rows.
    pub input_space: Space,
    /// The model's action space.
    pub action_space: Space,
}

/// What a feature-map factory is told.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FeatureContext {
    /// The node's place, e.g. `features.quad`.
    pub place: String,
    /// The node it reads.
    pub input_node: String,
    /// The space of that node's rows.
    pub input_space: Space,
}

/// Checks that `phi` has `expected` columns, at least one row and only finite values.
pub fn check_features(place: &str, phi: &DMatrix<f64>, expected: usize) -> Result<()> {
    if phi.ncols() != expected {
        return Err(Error::input(
            place,
            format!(
                "feature rows have width {}, expected {expected}",
                phi.ncols()
            ),
        ));
    }
    if phi.nrows() == 0 {
        return Err(Error::input(place, "empty batch: give at least one row"));
    }
    // 0·v is ±0 for a finite v and NaN for NaN or ±∞, so a sum of them is 0 exactly when every
    // feature is finite: a branch-free pass (this runs at every component call), kept in eight
    // independent sums so that it is not one chain of dependent additions and the compiler can
    // vectorise it; the position is searched only when it fails.
    let values = phi.as_slice();
    let mut sums = [0.0f64; 8];
    let mut chunks = values.chunks_exact(8);
    for c in &mut chunks {
        for (s, v) in sums.iter_mut().zip(c) {
            *s += 0.0 * v;
        }
    }
    for (s, v) in sums.iter_mut().zip(chunks.remainder()) {
        *s += 0.0 * v;
    }
    let all_finite = sums.iter().all(|s| *s == 0.0);
    if let Some(i) = (!all_finite)
        .then(|| values.iter().position(|v| !v.is_finite()))
        .flatten()
    {
        let (r, c) = (i % phi.nrows(), i / phi.nrows());
        return Err(Error::input(
            place,
            format!(
                "feature row {r}, column {c} is {}; features must be finite",
                phi[(r, c)]
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_features_names_the_first_value_that_is_not_finite() {
        let phi = DMatrix::from_row_slice(3, 2, &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        assert!(check_features("f", &phi, 2).is_ok());
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut m = phi.clone();
            m[(2, 0)] = bad;
            m[(1, 1)] = bad;
            let e = check_features("f", &m, 2).unwrap_err().to_string();
            // Column-major order: column 0's row 2 comes before column 1's row 1.
            assert!(e.contains("feature row 2, column 0"), "{e}");
        }
        // Huge finite values pass (0·v is still 0).
        let big = DMatrix::from_element(2, 2, f64::MAX);
        assert!(check_features("f", &big, 2).is_ok());
        // A bad value in the part summed eight at a time, and in the remainder after it.
        let wide = DMatrix::from_fn(7, 3, |i, j| (i + 10 * j) as f64);
        assert!(check_features("f", &wide, 3).is_ok());
        for (r, c) in [(3, 1), (6, 2)] {
            let mut m = wide.clone();
            m[(r, c)] = f64::NAN;
            let e = check_features("f", &m, 3).unwrap_err().to_string();
            assert!(e.contains(&format!("feature row {r}, column {c}")), "{e}");
        }
    }
}
