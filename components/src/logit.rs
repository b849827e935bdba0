//! The state of the two `softmax` kinds (the activation over options and the sub-policy over
//! discrete actions): a multinomial logit ([`Multinomial`]) with its solver settings, its spec
//! fields, its saved form and its parameter vector.
//!
//! Spec: `{"l2": 0.01, "max_iterations": 100, "tolerance": 1e-12, "gain_tolerance": 0,
//! "weights": [[...], ...]}`
//! (`weights`: one row of d per class but the last, the reference). Parameters: the weights,
//! class-major.

use nalgebra::DMatrix;
use optinf_framework::component::{ComponentContext, FitReport};
use optinf_framework::error::{Result, SpecError};
use rand::Rng;
use serde_json::{Value, json};

use crate::glm::{Multinomial, SolverSettings};

/// Defines the public settings struct of a softmax kind (`$name`, registered as `$kind` in the
/// family `$family`), whose saved `weights` are one row per class but the last: `$rows`
/// describes them. The two softmax kinds share the fields, each with its own Rust type.
macro_rules! logit_settings {
    ($(#[$doc:meta])* $name:ident, $family:ident, $kind:literal, $rows:literal) => {
        $(#[$doc])*
        #[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
        #[serde(deny_unknown_fields)]
        pub struct $name {
            /// The L2 strength λ of the Newton/IRLS fit, in samples (it weighs as much as λ
            /// observations): a finite number ≥ 0. Default 0.01.
            #[serde(default = "crate::glm::default_l2")]
            #[schemars(range(min = 0.0))]
            pub l2: f64,
            /// The most Newton steps per fit, an integer ≥ 0. Default 100.
            #[serde(default = "crate::glm::default_max_iterations")]
            pub max_iterations: usize,
            /// The fit stops when the Newton decrement is at most `tolerance · max(1, mass)`,
            /// the mass being the total sample weight: a finite number ≥ 0. Default 1e-12.
            #[serde(default = "crate::glm::default_tolerance")]
            #[schemars(range(min = 0.0))]
            pub tolerance: f64,
            /// The fit also stops, after at least one Newton step, when half the Newton
            /// decrement (the predicted remaining gain) is at most `gain_tolerance` times the
            /// gain this fit has made: the stopping rule made for EM; 0 turns it off. A finite
            /// number ≥ 0. Default 0 (1e-3 is the measured setting, opt-in until it is checked
            /// in RL).
            #[serde(
                default = "crate::glm::default_gain_tolerance",
                skip_serializing_if = "crate::glm::is_default_gain_tolerance"
            )]
            #[schemars(range(min = 0.0))]
            pub gain_tolerance: f64,
            #[doc = concat!("The saved weights, ", $rows, " Optional: unfitted, all weights are 0 (uniform).")]
            #[serde(default, skip_serializing_if = "Option::is_none")]
            pub weights: Option<Vec<Vec<f64>>>,
        }

        impl Default for $name {
            fn default() -> Self {
                let solver = crate::glm::SolverSettings::default();
                $name {
                    l2: solver.l2,
                    max_iterations: solver.max_iterations,
                    tolerance: solver.tolerance,
                    gain_tolerance: solver.gain_tolerance,
                    weights: None,
                }
            }
        }

        impl $name {
            /// The default settings with the L2 strength λ = `l2` samples.
            pub fn l2(l2: f64) -> Self {
                $name { l2, ..Self::default() }
            }

            /// The solver settings (`l2`, `max_iterations`, `tolerance`).
            pub fn solver(&self) -> crate::glm::SolverSettings {
                crate::glm::SolverSettings {
                    l2: self.l2,
                    max_iterations: self.max_iterations,
                    tolerance: self.tolerance,
                    gain_tolerance: self.gain_tolerance,
                }
            }
        }

        impl crate::kind_settings::CheckAs for $name {
            fn check_as(
                &self,
                place: &str,
                kind: &str,
            ) -> Result<(), optinf_framework::error::SpecError> {
                self.solver().check(place, kind)
            }
        }

        crate::kind_settings::kind_settings!($name, $family, $kind);
    };
}

pub(crate) use logit_settings;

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

    /// The logit over `classes` on the width of the context's input node with the solver
    /// settings and saved `weights` of a spec, whose settings the caller has checked: the size
    /// limit and the weights are checked here (spec errors naming `ctx.place` and `kind`).
    pub(crate) fn from_settings(
        solver: SolverSettings,
        weights: Option<Vec<Vec<f64>>>,
        ctx: &ComponentContext,
        kind: &str,
        classes: usize,
        names: ClassNames,
    ) -> Result<Self> {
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
        if let Some(rows) = weights {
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

    /// The saved form: the solver settings and the weights, one row per class but the last
    /// (`gain_tolerance` only when it is not the default, so that saved models keep their form).
    pub(crate) fn to_spec(&self) -> Value {
        let mut v = json!({
            "l2": self.solver.l2,
            "max_iterations": self.solver.max_iterations,
            "tolerance": self.solver.tolerance,
            "weights": self.model.rows(),
        });
        crate::glm::insert_gain_tolerance(&mut v, &self.solver);
        v
    }

    /// The weights, class-major.
    pub(crate) fn parameters(&self) -> Vec<f64> {
        self.model.flat()
    }

    /// Free parameters: all of the (K − 1) × d weights (the first class's are fixed at 0).
    pub(crate) fn free_parameters(&self) -> usize {
        self.parameters().len()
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
