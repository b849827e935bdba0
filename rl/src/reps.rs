//! `reps`: step-based relative entropy policy search (Peters, Mülling & Altun 2010;
//! `docs/algorithms.md#reps`) as an RL weighter: the M-step weight of step i is d_i ∝ exp(δ_i/η)
//! with the Bellman error δ_i = r_i + vᵀ(φ(s'_i) − φ(s_i)), (η, v) the minimiser of the dual
//! ([`RepsProblem`]).
//!
//! The value features φ are a node of the model's feature graph, named by `"value_features"` (the
//! paper: a Fourier basis). They are scaled to unit variance over the batch
//! ([`normalized_feature_differences`]); λ_v acts in those units. A step without a successor has
//! its own state as s' (see [`crate::transitions`]), so Δφ = 0 in the average-reward form and
//! Δφ = (1 − γ)(φ̄₀ − φ(s)) with a `discount` γ (before the scaling); a terminal step uses the
//! features of its final state. The weighter is stateless.
//!
//! Spec: `{"type": "reps", "value_features": "fourier", "epsilon": 0.5, "lambda_v": 1e-6,
//! "tolerance": 1e-6, "max_iterations": 1000, "solver": "newton"}` (`value_features` required).
//! Diagnostics: `kl` (achieved, ≈ ε), `eta`, `feature_residual`, `iterations`, `converged`.

use std::collections::BTreeMap;

use nalgebra::DMatrix;
use optinf_framework::data::Dataset;
use optinf_framework::error::{DataError, Error, Result};
use optinf_framework::registry::{Params, WeighterContext};
use optinf_framework::weighter::ModelView;
use optinf_framework::weighter::{RlWeights, Weighter};
use rand::Rng;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::dual::{DualOptions, DualSolver, RepsProblem, normalized_feature_differences};
use crate::invalid_params;
use crate::transitions::Transitions;

/// The settings of `reps`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RepsSettings {
    /// The feature node of the value function V(s) = vᵀφ(s).
    pub value_features: String,
    /// KL bound ε > 0.
    #[serde(default = "default_epsilon")]
    pub epsilon: f64,
    /// Ridge λ_v ≥ 0 on v.
    #[serde(default = "default_lambda_v")]
    pub lambda_v: f64,
    /// Stop when the dual's gradient is below this (∞-norm).
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// Iteration cap of the dual's solver.
    #[serde(default = "default_max_iterations")]
    pub max_iterations: usize,
    /// The dual's solver: `"newton"` (default) or `"lbfgs"`.
    #[serde(default)]
    pub solver: DualSolver,
    /// γ of the discounted-with-resets variant (van Hoof et al. 2017; `docs/algorithms.md#reps`):
    /// Δφ_i = γ φ(s'_i) − φ(s_i) + (1 − γ) φ̄_0, φ̄_0 the mean features of the batch's initial
    /// states. It makes episodic data a stationary chain (a reset with probability 1 − γ per
    /// step). Absent: the average-reward form Δφ_i = φ(s'_i) − φ(s_i).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub discount: Option<f64>,
}

pub(crate) fn default_epsilon() -> f64 {
    0.5
}
pub(crate) fn default_lambda_v() -> f64 {
    1e-6
}
pub(crate) fn default_tolerance() -> f64 {
    1e-6
}
pub(crate) fn default_max_iterations() -> usize {
    1000
}

/// Checks the settings shared by REPS and HiREPS.
pub(crate) fn validate_common(
    place: &str,
    kind: &str,
    value_features: &str,
    epsilon: f64,
    lambda_v: f64,
    tolerance: f64,
    max_iterations: usize,
) -> Result<()> {
    let bad = |m: String| Err(invalid_params(place, kind, m));
    if value_features.is_empty() {
        return bad("value_features = \"\" names no node; name a feature node of the model (e.g. a Fourier basis)".into());
    }
    if !(epsilon > 0.0 && epsilon.is_finite()) {
        return bad(format!(
            "epsilon = {epsilon} must be a positive KL bound (default 0.5; try 0.1–1.0)"
        ));
    }
    if !(lambda_v >= 0.0 && lambda_v.is_finite()) {
        return bad(format!("lambda_v = {lambda_v} must be ≥ 0 (default 1e-6)"));
    }
    if !(tolerance > 0.0 && tolerance.is_finite()) {
        return bad(format!(
            "tolerance = {tolerance} must be positive (default 1e-6)"
        ));
    }
    if max_iterations == 0 {
        return bad(
            "max_iterations = 0 cannot solve the dual; give at least 1 (default 1000)".into(),
        );
    }
    Ok(())
}

impl RepsSettings {
    /// Settings with the defaults and the given value-feature node.
    pub fn new(value_features: &str) -> Self {
        RepsSettings {
            value_features: value_features.to_string(),
            epsilon: default_epsilon(),
            lambda_v: default_lambda_v(),
            tolerance: default_tolerance(),
            max_iterations: default_max_iterations(),
            solver: DualSolver::default(),
            discount: None,
        }
    }

    /// Checks every setting; the message says what to change.
    pub fn validate(&self, place: &str) -> Result<()> {
        validate_common(
            place,
            "reps",
            &self.value_features,
            self.epsilon,
            self.lambda_v,
            self.tolerance,
            self.max_iterations,
        )?;
        validate_discount(place, "reps", self.discount)
    }
}

/// Checks a `discount` setting.
pub(crate) fn validate_discount(place: &str, kind: &str, discount: Option<f64>) -> Result<()> {
    match discount {
        Some(g) if !(g > 0.0 && g <= 1.0) => Err(invalid_params(
            place,
            kind,
            format!("discount = {g} must be in (0, 1] (e.g. 0.99 for 100-step episodes)"),
        )),
        _ => Ok(()),
    }
}

/// The normalised value-feature differences Δφ_i of a batch, from the model's node `node`;
/// with a `discount` γ, the discounted-with-resets form γ φ(s') − φ(s) + (1 − γ) φ̄_0.
pub fn value_feature_differences(
    model: &dyn ModelView,
    batch: &Dataset,
    tr: &Transitions,
    node: &str,
    place: &str,
    discount: Option<f64>,
) -> Result<DMatrix<f64>> {
    if model.observation_space() != batch.observation_space() {
        return Err(DataError::SpaceMismatch {
            what: place.to_string(),
            space_name: "observation",
            data: batch.observation_space().describe(),
            other_name: "the model".into(),
            other: model.observation_space().describe(),
        }
        .into());
    }
    let node_place = format!("{place}: value_features");
    let phi = model.node_features(node, tr.states(), &node_place)?;
    let next_phi = model.node_features(node, tr.next_states(), &node_place)?;
    if let Some(v) = phi.iter().chain(next_phi.iter()).find(|v| !v.is_finite()) {
        return Err(Error::input(
            place,
            format!("value features of node `{node}` contain {v}; they must be finite"),
        ));
    }
    let Some(gamma) = discount else {
        return Ok(normalized_feature_differences(&phi, &next_phi));
    };
    // φ̄_0: the mean features of the first state of every trajectory.
    let d = batch.observation_space().dim();
    let mut starts = DMatrix::zeros(batch.len(), d);
    for (i, t) in batch.trajectories().iter().enumerate() {
        starts.row_mut(i).copy_from(&t.states().row(0));
    }
    let phi0 = model.node_features(node, &starts, &node_place)?.row_mean();
    let mut target = next_phi * gamma;
    for mut row in target.row_iter_mut() {
        row += &phi0 * (1.0 - gamma);
    }
    Ok(normalized_feature_differences(&phi, &target))
}

/// The REPS weighter.
#[derive(Debug, Clone)]
pub struct Reps {
    settings: RepsSettings,
    place: String,
}

impl Reps {
    /// A REPS weighter.
    pub fn new(settings: RepsSettings, place: &str) -> Result<Self> {
        settings.validate(place)?;
        Ok(Reps {
            settings,
            place: format!("{place} (reps)"),
        })
    }

    /// The registry factory.
    pub fn build(params: &Params<'_>, ctx: &WeighterContext) -> Result<Box<dyn Weighter>> {
        let settings: RepsSettings = params.parse()?;
        Ok(Box::new(Reps::new(settings, &ctx.place)?))
    }

    /// The settings.
    pub fn settings(&self) -> &RepsSettings {
        &self.settings
    }
}

impl Weighter for Reps {
    fn kind(&self) -> &str {
        "reps"
    }

    fn weights(
        &mut self,
        batch: &Dataset,
        model: &dyn ModelView,
        _rng: &mut dyn Rng,
    ) -> Result<RlWeights> {
        let tr = Transitions::from_dataset(batch, &self.place)?;
        let dphi = value_feature_differences(
            model,
            batch,
            &tr,
            &self.settings.value_features,
            &self.place,
            self.settings.discount,
        )?;
        let problem = RepsProblem {
            rewards: tr.rewards(),
            dphi: &dphi,
            epsilon: self.settings.epsilon,
            lambda_v: self.settings.lambda_v,
        };
        let sol = problem
            .solve(&DualOptions {
                tolerance: self.settings.tolerance,
                max_iterations: self.settings.max_iterations,
                solver: self.settings.solver,
            })
            .map_err(|e| Error::numerical(&self.place, e))?;
        let mut diagnostics = BTreeMap::new();
        diagnostics.insert("kl".into(), sol.kl);
        diagnostics.insert("eta".into(), sol.eta);
        diagnostics.insert("feature_residual".into(), sol.feature_residual);
        diagnostics.insert("iterations".into(), sol.iterations as f64);
        diagnostics.insert("converged".into(), f64::from(u8::from(sol.converged)));
        Ok(RlWeights {
            log_weights: tr.split(&sol.log_weights),
            posterior_power: 1.0,
            diagnostics,
        })
    }

    fn to_spec(&self) -> Value {
        serde_json::to_value(&self.settings).unwrap_or(Value::Null)
    }
}
