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
use optinf_framework::error::{DataError, Error, Result, SpecError};
use optinf_framework::registry::{Params, WeighterContext};
use optinf_framework::settings::{KindSettings, family};
use optinf_framework::weighter::ModelView;
use optinf_framework::weighter::{RlWeights, Weighter};
use rand::Rng;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::dual::{DualOptions, DualSolver, RepsProblem, normalized_feature_differences};
use crate::invalid_params;
use crate::transitions::Transitions;

/// The registered kind.
const KIND: &str = "reps";

/// The settings of a `reps` weighter: `{"type": "reps", "value_features": node, ...}`; its
/// `check` refuses values out of range with what to write instead.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RepsSettings {
    /// The feature node φ of the model's feature graph for the value function V(s) = vᵀφ(s)
    /// (the paper: a Fourier basis). Required.
    #[schemars(length(min = 1))]
    pub value_features: String,
    /// The KL bound ε between the new and the old state–action distribution, in nats: a
    /// finite number > 0. Default 0.5 (try 0.1–1.0).
    #[serde(default = "default_epsilon")]
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub epsilon: f64,
    /// The ridge λ_v on v, in the units of the features scaled to unit variance: a finite
    /// number ≥ 0. Default 1e-6.
    #[serde(default = "default_lambda_v")]
    #[schemars(range(min = 0.0))]
    pub lambda_v: f64,
    /// The dual's solver stops when its gradient is below this (∞-norm): a finite number > 0.
    /// Default 1e-6.
    #[serde(default = "default_tolerance")]
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub tolerance: f64,
    /// The most iterations of the dual's solver: an integer ≥ 1. Default 1000.
    #[serde(default = "default_max_iterations")]
    #[schemars(range(min = 1))]
    pub max_iterations: usize,
    /// The dual's solver: `newton` (damped Newton with the exact Hessian) or `lbfgs`. Default
    /// `newton`.
    #[serde(default)]
    pub solver: DualSolver,
    /// γ of the discounted-with-resets variant (van Hoof et al. 2017; `docs/algorithms.md#reps`):
    /// Δφ_i = γ φ(s'_i) − φ(s_i) + (1 − γ) φ̄_0, φ̄_0 the mean features of the batch's
    /// initial states. It makes episodic data a stationary chain (a reset with probability
    /// 1 − γ per step): in (0, 1]. Optional: absent, the average-reward form
    /// Δφ_i = φ(s'_i) − φ(s_i).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(range(max = 1.0), extend("exclusiveMinimum" = 0.0))]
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
pub(crate) fn check_common(
    place: &str,
    kind: &str,
    value_features: &str,
    epsilon: f64,
    lambda_v: f64,
    tolerance: f64,
    max_iterations: usize,
) -> Result<(), SpecError> {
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

    /// Checks every setting ([`KindSettings::check`]); the message says what to change.
    pub fn validate(&self, place: &str) -> Result<()> {
        Ok(self.check(place)?)
    }
}

impl KindSettings for RepsSettings {
    type Family = family::Weighter;
    const KIND: &'static str = KIND;

    /// A node name, ε > 0, λ_v ≥ 0, `tolerance` > 0, `max_iterations` ≥ 1, `discount` in
    /// (0, 1].
    fn check(&self, place: &str) -> Result<(), SpecError> {
        check_common(
            place,
            KIND,
            &self.value_features,
            self.epsilon,
            self.lambda_v,
            self.tolerance,
            self.max_iterations,
        )?;
        check_discount(place, KIND, self.discount)
    }
}

/// Checks a `discount` setting.
pub(crate) fn check_discount(
    place: &str,
    kind: &str,
    discount: Option<f64>,
) -> Result<(), SpecError> {
    match discount {
        Some(g) if !(g > 0.0 && g <= 1.0) => Err(invalid_params(
            place,
            kind,
            format!("discount = {g} must be in (0, 1] (e.g. 0.99 for 100-step episodes)"),
        )),
        _ => Ok(()),
    }
}

/// Whether row `i` of `a` and row `j` of `b` hold the same bits (matrices of equal width).
fn same_row(a: &DMatrix<f64>, i: usize, b: &DMatrix<f64>, j: usize) -> bool {
    a.ncols() == b.ncols() && (0..a.ncols()).all(|c| a[(i, c)].to_bits() == b[(j, c)].to_bits())
}

/// φ(s_i) and φ(s'_i) of node `node` for every transition. A feature map works row by row
/// (`FeatureMap::transform`), so the features of a next state that is also a state of the batch
/// (s'_i = s_(i+1) inside a trajectory, or s'_i = s_i without a successor) are copied from φ
/// rather than evaluated again; only the other next states (the final states) are evaluated.
/// The result is the same as evaluating both matrices.
fn state_and_next_features(
    model: &dyn ModelView,
    node: &str,
    tr: &Transitions,
    place: &str,
) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
    let (states, next) = (tr.states(), tr.next_states());
    let n = states.nrows();
    // Where each next state's features come from: Ok(row of φ) or Err(row of the extra batch).
    let mut source: Vec<std::result::Result<usize, usize>> = Vec::with_capacity(n);
    let mut extra_rows = Vec::new();
    for i in 0..n {
        if i + 1 < n && same_row(next, i, states, i + 1) {
            source.push(Ok(i + 1));
        } else if same_row(next, i, states, i) {
            source.push(Ok(i));
        } else {
            source.push(Err(extra_rows.len()));
            extra_rows.push(i);
        }
    }
    let phi = model.node_features(node, states, place)?;
    let extra = if extra_rows.is_empty() {
        DMatrix::zeros(0, phi.ncols())
    } else {
        let rows = DMatrix::from_fn(extra_rows.len(), next.ncols(), |r, c| {
            next[(extra_rows[r], c)]
        });
        model.node_features(node, &rows, place)?
    };
    if extra.ncols() != phi.ncols() {
        return Err(Error::input(
            place,
            format!(
                "node `{node}` gave {} features for some states and {} for others",
                phi.ncols(),
                extra.ncols()
            ),
        ));
    }
    let next_phi = DMatrix::from_fn(n, phi.ncols(), |i, c| match source[i] {
        Ok(r) => phi[(r, c)],
        Err(e) => extra[(e, c)],
    });
    Ok((phi, next_phi))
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
    let (phi, next_phi) = state_and_next_features(model, node, tr, &node_place)?;
    if let Some(v) = phi.iter().chain(next_phi.iter()).find(|v| !v.is_finite()) {
        return Err(Error::input(
            place,
            format!("value features of node `{node}` contain {v}; they must be finite"),
        ));
    }
    let Some(gamma) = discount else {
        return Ok(normalized_feature_differences(&phi, &next_phi));
    };
    // φ̄_0: the mean features of the first state of every trajectory (rows of φ when the
    // transitions stack the batch's trajectories, as they do).
    let d = batch.observation_space().dim();
    let mut starts = DMatrix::zeros(batch.len(), d);
    for (i, t) in batch.trajectories().iter().enumerate() {
        starts.row_mut(i).copy_from(&t.states().row(0));
    }
    let rows: Option<Vec<usize>> = (tr.trajectories() == batch.len())
        .then(|| {
            (0..batch.len())
                .map(|i| {
                    let r = tr.span(i).0;
                    (r < tr.len() && same_row(tr.states(), r, &starts, i)).then_some(r)
                })
                .collect()
        })
        .flatten();
    let phi0 = match rows {
        Some(rows) => DMatrix::from_fn(rows.len(), phi.ncols(), |i, j| phi[(rows[i], j)]),
        None => model.node_features(node, &starts, &node_place)?,
    }
    .row_mean();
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
            place: format!("{place} ({KIND})"),
        })
    }

    /// The weighter that `settings` describe in the context `ctx` (the settings' own checks,
    /// [`RepsSettings`]; REPS reads any spaces); spec errors name the place and the field.
    pub fn from_settings(settings: RepsSettings, ctx: &WeighterContext) -> Result<Self> {
        Reps::new(settings, &ctx.place)
    }

    /// The untyped registry factory: the spec object's fields parsed as [`RepsSettings`], then
    /// [`Reps::from_settings`].
    pub fn build(params: &Params<'_>, ctx: &WeighterContext) -> Result<Box<dyn Weighter>> {
        Ok(Box::new(Reps::from_settings(params.parse()?, ctx)?))
    }

    /// The typed registry factory: [`Reps::from_settings`], boxed.
    pub(crate) fn boxed(
        settings: RepsSettings,
        ctx: &WeighterContext,
    ) -> Result<Box<dyn Weighter>> {
        Ok(Box::new(Reps::from_settings(settings, ctx)?))
    }

    /// The settings.
    pub fn settings(&self) -> &RepsSettings {
        &self.settings
    }
}

impl Weighter for Reps {
    fn kind(&self) -> &str {
        KIND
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
