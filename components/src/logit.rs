//! The state of the two `softmax` kinds (the activation over options and the sub-policy over
//! discrete actions): a multinomial logit ([`Multinomial`]) with its solver settings, its spec
//! fields, its saved form and its parameter vector.
//!
//! Spec: `{"l2": 0.01, "max_iterations": 100, "tolerance": 1e-12, "weights": [[...], ...]}`
//! (`weights`: one row of d per class but the last, the reference). Parameters: the weights,
//! class-major.

use nalgebra::DMatrix;
use optinf_framework::component::{ComponentContext, FitReport};
use optinf_framework::error::{Result, SpecError};
use rand::Rng;
use serde::Deserialize;
use serde_json::{Value, json};

use crate::glm::{
    Multinomial, SolverSettings, default_l2, default_max_iterations, default_tolerance,
};

/// The spec fields of a softmax kind.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct LogitSettings {
    #[serde(default = "default_l2")]
    l2: f64,
    #[serde(default = "default_max_iterations")]
    max_iterations: usize,
    #[serde(default = "default_tolerance")]
    tolerance: f64,
    #[serde(default)]
    weights: Option<Vec<Vec<f64>>>,
}

/// What a softmax kind's classes are, for its spec errors: `"option"` counted by `"K"`, or
/// `"action"` counted by `"m"`.
pub(crate) struct ClassNames {
    /// One class, e.g. `"option"`.
    pub(crate) singular: &'static str,
    /// The symbol of their number, e.g. `"K"`.
    pub(crate) count: &'static str,
}

/// A multinomial logit over features with the settings of its Newton/IRLS fit.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Logit {
    pub(crate) model: Multinomial,
    pub(crate) solver: SolverSettings,
}

impl Logit {
    /// All weights zero (uniform over `classes`) on features of width `dim`.
    pub(crate) fn uniform(classes: usize, dim: usize, solver: SolverSettings) -> Self {
        Logit {
            model: Multinomial::zeros(classes, dim),
            solver,
        }
    }

    /// The logit over `classes` on the width of the context's input node that a spec's settings
    /// describe: the solver settings, the size limit and saved `weights` are checked (spec errors
    /// naming `ctx.place` and `kind`).
    pub(crate) fn from_settings(
        settings: LogitSettings,
        ctx: &ComponentContext,
        kind: &str,
        classes: usize,
        names: ClassNames,
    ) -> Result<Self> {
        let solver = SolverSettings {
            l2: settings.l2,
            max_iterations: settings.max_iterations,
            tolerance: settings.tolerance,
        };
        solver.validate(&ctx.place, kind)?;
        let d = ctx.input_space.dim();
        let ClassNames { singular, count } = names;
        crate::util::check_size(
            &ctx.place,
            kind,
            &format!("{singular}s × features"),
            classes,
            d,
        )?;
        let mut logit = Logit::uniform(classes, d, solver);
        if let Some(rows) = settings.weights {
            logit.model = Multinomial::from_rows(classes, d, &rows)
                .filter(|m| m.weights().iter().all(|v| v.is_finite()))
                .ok_or_else(|| SpecError::InvalidParams {
                    place: ctx.place.clone(),
                    kind: kind.to_string(),
                    message: format!(
                        "`weights` must be {} rows ({singular}s 0..{count}−1; the last {singular} is the reference) of {d} finite numbers (the width of node `{}`)",
                        classes.saturating_sub(1),
                        ctx.input_node
                    ),
                })?;
        }
        Ok(logit)
    }

    /// The saved form: the solver settings and the weights, one row per class but the last.
    pub(crate) fn to_spec(&self) -> Value {
        json!({
            "l2": self.solver.l2,
            "max_iterations": self.solver.max_iterations,
            "tolerance": self.solver.tolerance,
            "weights": self.model.rows(),
        })
    }

    /// The weights, class-major.
    pub(crate) fn parameters(&self) -> Vec<f64> {
        self.model.flat()
    }

    /// Sets the weights from [`Logit::parameters`]' layout (input errors name `place`).
    pub(crate) fn set_parameters(&mut self, place: &str, parameters: &[f64]) -> Result<()> {
        self.model.set_flat(place, parameters)
    }

    /// The weighted fit to the targets `y` (one row per sample, one column per class), warm-started
    /// from the current weights; `w` are the weights rescaled to their mass.
    pub(crate) fn fit(&mut self, phi: &DMatrix<f64>, y: &DMatrix<f64>, w: &[f64]) -> FitReport {
        self.model.fit(phi, y, w, &self.solver)
    }

    /// Adds scale · N(0, 1) to every weight.
    pub(crate) fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) {
        self.model.perturb(rng, scale);
    }
}
