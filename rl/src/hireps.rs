//! `hireps`: hierarchical REPS (Daniel, Neumann & Peters 2012; the paper's Sect. 3.1, Eq. 19–20;
//! `docs/algorithms.md#hireps`) as an RL weighter.
//!
//! The responsibilities p̃(o | s_t, a_t) are the option model's E-step posteriors p(o_t = o | τ)
//! (structured forward–backward over the whole trajectory, Sect. 2.2.1), renormalised per step.
//! The dual ([`HiRepsProblem`]) bounds the KL of the new state–action distribution by ε and the
//! expected cross-entropy of the responsibilities by κ. The output is
//!
//! ```text
//! log w_t = δ_t/η + log Σ_o p̃_to^{1+ξ/η}  (− a constant),     posterior_power = 1 + ξ/η
//! ```
//!
//! The M-step raises the posteriors to `posterior_power` and renormalises them, so the weight of
//! (t, o) there is w_t · p̃_to^{1+ξ/η} / Σ_o' p̃_to'^{1+ξ/η} = d_to ∝ exp(δ_t/η) p̃_to^{1+ξ/η}, the
//! HiREPS solution. p̃ = 0 contributes weight 0.
//!
//! κ: `"kappa": x` fixes it; otherwise κ = c_κ · H̄_old with `"kappa_factor": c_κ` (default 0.9) and
//! H̄_old the mean entropy of the E-step responsibilities over the batch's steps.
//!
//! **An infeasible κ.** Sharpening the responsibilities moves p(o|s,a) away from p̃, which the
//! EM-form KL bound charges for; a κ far below H̄_old may be out of reach within ε. The dual is
//! then unbounded in ξ: the solve ends with ξ at its bound ([`crate::dual::XI_MAX`] times [`crate::dual::return_scale`]), the
//! cross-entropy above κ and `converged` = 0 in the diagnostics — raise κ (c_κ closer to 1) or ε.
//!
//! Spec: `{"type": "hireps", "value_features": "fourier", "epsilon": 0.5, "kappa_factor": 0.9,
//! "lambda_v": 1e-6, "tolerance": 1e-6, "max_iterations": 1000, "solver": "newton"}` (`value_features` required;
//! `kappa` and `kappa_factor` exclusive). Diagnostics: `kl`, `entropy` (mean over steps of the
//! entropy of the sharpened responsibilities), `entropy_weighted`, `cross_entropy`, `kappa`,
//! `entropy_old` (H̄_old), `eta`, `xi`, `feature_residual`, `iterations`, `converged`, `binding`,
//! `kl_fallback` (1 when the solve did not converge and broke the KL bound, so η was minimised
//! alone for a fixed v to keep KL ≤ ε: `docs/algorithms.md#kl-fallback`).

use std::collections::BTreeMap;

use nalgebra::DMatrix;
use optinf_framework::data::Dataset;

use optinf_framework::error::{Error, Result, SpecError};
use optinf_framework::registry::{Params, WeighterContext};
use optinf_framework::settings::{KindSettings, family};
use optinf_framework::weighter::ModelView;
use optinf_framework::weighter::{RlWeights, Weighter};
use rand::Rng;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::dual::{DualOptions, DualSolver, HiRepsProblem, HiRepsSolution};
use crate::invalid_params;
use crate::reps::{
    check_common, check_discount, default_epsilon, default_lambda_v, default_max_iterations,
    default_tolerance, value_feature_differences,
};
use crate::transitions::Transitions;

/// The registered kind.
const KIND: &str = "hireps";

/// Default c_κ of κ = c_κ · H̄_old.
pub const DEFAULT_KAPPA_FACTOR: f64 = 0.9;

/// The settings of a `hireps` weighter: `{"type": "hireps", "value_features": node, ...}`;
/// its `check` refuses values out of range with what to write instead.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct HiRepsSettings {
    /// The feature node φ of the model's feature graph for the value function V(s) = vᵀφ(s)
    /// (the paper: a Fourier basis). Required.
    #[schemars(length(min = 1))]
    pub value_features: String,
    /// The KL bound ε (EM form) of the new distribution over samples and options, in nats: a
    /// finite number > 0. Default 0.5 (try 0.1–1.0).
    #[serde(default = "default_epsilon")]
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub epsilon: f64,
    /// A fixed bound κ on the expected cross-entropy of the responsibilities, in nats: a
    /// finite number ≥ 0. Optional (give either `kappa` or `kappa_factor`): absent,
    /// κ = `kappa_factor` · H̄_old.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(range(min = 0.0))]
    pub kappa: Option<f64>,
    /// c_κ of κ = c_κ · H̄_old, H̄_old the mean entropy of the E-step responsibilities: a
    /// finite number > 0. Optional: absent, 0.9 when `kappa` is absent too.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub kappa_factor: Option<f64>,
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
    /// The most iterations of the dual's solver, per solve: an integer ≥ 1. Default 1000.
    #[serde(default = "default_max_iterations")]
    #[schemars(range(min = 1))]
    pub max_iterations: usize,
    /// The dual's solver: `newton` (damped Newton with the exact Hessian) or `lbfgs`. Default
    /// `newton`.
    #[serde(default)]
    pub solver: DualSolver,
    /// γ of the discounted-with-resets value constraint, as the `discount` of `reps`
    /// (`docs/algorithms.md#reps`): in (0, 1]. Optional: absent, the average-reward form.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(range(max = 1.0), extend("exclusiveMinimum" = 0.0))]
    pub discount: Option<f64>,
}

/// How κ is chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum KappaRule {
    /// κ itself.
    Fixed(f64),
    /// κ = factor · H̄_old.
    Relative(f64),
}

impl KappaRule {
    /// κ for a mean old entropy H̄_old.
    pub fn kappa(self, entropy_old: f64) -> f64 {
        match self {
            KappaRule::Fixed(k) => k,
            KappaRule::Relative(c) => c * entropy_old,
        }
    }
}

impl HiRepsSettings {
    /// Settings with the defaults and the given value-feature node.
    pub fn new(value_features: &str) -> Self {
        HiRepsSettings {
            value_features: value_features.to_string(),
            epsilon: default_epsilon(),
            kappa: None,
            kappa_factor: None,
            lambda_v: default_lambda_v(),
            tolerance: default_tolerance(),
            max_iterations: default_max_iterations(),
            solver: DualSolver::default(),
            discount: None,
        }
    }

    /// The κ rule.
    pub fn kappa_rule(&self) -> KappaRule {
        match (self.kappa, self.kappa_factor) {
            (Some(k), _) => KappaRule::Fixed(k),
            (None, c) => KappaRule::Relative(c.unwrap_or(DEFAULT_KAPPA_FACTOR)),
        }
    }

    /// Checks every setting ([`KindSettings::check`]); the message says what to change.
    pub fn validate(&self, place: &str) -> Result<()> {
        Ok(self.check(place)?)
    }
}

impl KindSettings for HiRepsSettings {
    type Family = family::Weighter;
    const KIND: &'static str = KIND;

    /// The settings shared with REPS, and at most one of `kappa` (≥ 0) and `kappa_factor`
    /// (> 0).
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
        check_discount(place, KIND, self.discount)?;
        let bad = |m: String| Err(invalid_params(place, KIND, m));
        match (self.kappa, self.kappa_factor) {
            (Some(_), Some(_)) => bad(
                "give either kappa (a fixed bound) or kappa_factor (κ = c_κ · H̄_old), not both"
                    .into(),
            ),
            (Some(k), None) if !(k >= 0.0 && k.is_finite()) => bad(format!(
                "kappa = {k} must be a finite entropy bound ≥ 0 (nats)"
            )),
            (None, Some(c)) if !(c > 0.0 && c.is_finite()) => {
                bad(format!("kappa_factor = {c} must be positive (default 0.9)"))
            }
            _ => Ok(()),
        }
    }
}

/// The responsibilities p̃(o | s_t, a_t) = p(o_t = o | τ) of every step of `batch`, stacked
/// (`N × K`, rows renormalised to sum to 1), from the model's E-step.
pub fn responsibilities(model: &dyn ModelView, batch: &Dataset) -> Result<DMatrix<f64>> {
    let posteriors = model.option_posteriors(batch)?;
    let k = model.options();
    let total_steps: usize = posteriors.iter().map(|p| p.nrows()).sum();
    let mut out = DMatrix::zeros(total_steps, k);
    let mut row = 0;
    for p in &posteriors {
        if p.ncols() != k {
            return Err(Error::input(
                "hireps",
                format!(
                    "option posteriors have {} columns for {k} options",
                    p.ncols()
                ),
            ));
        }
        for t in 0..p.nrows() {
            let total: f64 = (0..k).map(|o| p[(t, o)]).sum();
            for o in 0..k {
                out[(row, o)] = if total > 0.0 { p[(t, o)] / total } else { 0.0 };
            }
            row += 1;
        }
    }
    Ok(out)
}

/// Mean entropy (nats) of the rows of a responsibility matrix.
pub fn mean_entropy(resp: &DMatrix<f64>) -> f64 {
    let n = resp.nrows().max(1) as f64;
    resp.row_iter()
        .map(|r| {
            r.iter()
                .filter(|p| **p > 0.0)
                .map(|p| -p * p.ln())
                .sum::<f64>()
        })
        .sum::<f64>()
        / n
}

/// The HiREPS weighter.
#[derive(Debug, Clone)]
pub struct HiReps {
    settings: HiRepsSettings,
    place: String,
}

impl HiReps {
    /// A HiREPS weighter.
    pub fn new(settings: HiRepsSettings, place: &str) -> Result<Self> {
        settings.validate(place)?;
        Ok(HiReps {
            settings,
            place: format!("{place} ({KIND})"),
        })
    }

    /// The weighter that `settings` describe in the context `ctx` (the settings' own checks,
    /// [`HiRepsSettings`]; HiREPS reads any spaces and any number of options); spec errors name
    /// the place and the field.
    pub fn from_settings(settings: HiRepsSettings, ctx: &WeighterContext) -> Result<Self> {
        HiReps::new(settings, &ctx.place)
    }

    /// The untyped registry factory: the spec object's fields parsed as [`HiRepsSettings`],
    /// then [`HiReps::from_settings`].
    pub fn build(params: &Params<'_>, ctx: &WeighterContext) -> Result<Box<dyn Weighter>> {
        Ok(Box::new(HiReps::from_settings(params.parse()?, ctx)?))
    }

    /// The typed registry factory: [`HiReps::from_settings`], boxed.
    pub(crate) fn boxed(
        settings: HiRepsSettings,
        ctx: &WeighterContext,
    ) -> Result<Box<dyn Weighter>> {
        Ok(Box::new(HiReps::from_settings(settings, ctx)?))
    }

    /// The settings.
    pub fn settings(&self) -> &HiRepsSettings {
        &self.settings
    }

    /// Solves the HiREPS dual for a batch and a model.
    pub fn solve(
        &self,
        batch: &Dataset,
        model: &dyn ModelView,
    ) -> Result<(Transitions, HiRepsSolution, f64, f64)> {
        let tr = Transitions::from_dataset(batch, &self.place)?;
        let dphi = value_feature_differences(
            model,
            batch,
            &tr,
            &self.settings.value_features,
            &self.place,
            self.settings.discount,
        )?;
        let resp = responsibilities(model, batch)?;
        let entropy_old = mean_entropy(&resp);
        let kappa = self.settings.kappa_rule().kappa(entropy_old);
        let log_resp = resp.map(|p| if p > 0.0 { p.ln() } else { f64::NEG_INFINITY });
        let problem = HiRepsProblem {
            rewards: tr.rewards(),
            dphi: &dphi,
            log_resp: &log_resp,
            epsilon: self.settings.epsilon,
            kappa,
            lambda_v: self.settings.lambda_v,
        };
        let sol = problem
            .solve(&DualOptions {
                tolerance: self.settings.tolerance,
                max_iterations: self.settings.max_iterations,
                solver: self.settings.solver,
            })
            .map_err(|e| Error::numerical(&self.place, e))?;
        Ok((tr, sol, kappa, entropy_old))
    }
}

impl Weighter for HiReps {
    fn kind(&self) -> &str {
        KIND
    }

    fn weights(
        &mut self,
        batch: &Dataset,
        model: &dyn ModelView,
        _rng: &mut dyn Rng,
    ) -> Result<RlWeights> {
        let (tr, sol, kappa, entropy_old) = self.solve(batch, model)?;
        let mut diagnostics = BTreeMap::new();
        diagnostics.insert("kl".into(), sol.kl);
        diagnostics.insert("entropy".into(), sol.entropy);
        diagnostics.insert("entropy_weighted".into(), sol.entropy_weighted);
        diagnostics.insert("cross_entropy".into(), sol.cross_entropy);
        diagnostics.insert("kappa".into(), kappa);
        diagnostics.insert("entropy_old".into(), entropy_old);
        diagnostics.insert("eta".into(), sol.eta);
        diagnostics.insert("xi".into(), sol.xi);
        diagnostics.insert("feature_residual".into(), sol.feature_residual);
        diagnostics.insert("iterations".into(), sol.iterations as f64);
        diagnostics.insert("converged".into(), f64::from(u8::from(sol.converged)));
        diagnostics.insert("binding".into(), f64::from(u8::from(sol.binding)));
        diagnostics.insert("kl_fallback".into(), f64::from(u8::from(sol.kl_fallback)));
        Ok(RlWeights {
            log_weights: tr.split(&sol.log_weights),
            posterior_power: sol.posterior_power,
            diagnostics,
        })
    }

    fn to_spec(&self) -> Value {
        serde_json::to_value(&self.settings).unwrap_or(Value::Null)
    }
}
