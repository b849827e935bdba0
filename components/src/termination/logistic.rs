//! `logistic` termination: β(s) = π(b = 1 | s, ō) = σ(wᵀφ(s) + b) — the paper's "sigmoidal
//! functions based on the same features as the activation policy" (Sect. 5.1), fitted to the
//! weighted soft targets of Eq. 14 (weighted logistic regression, Bishop 2006).
//!
//! It is the two-class case of [`crate::glm`]: class 0 "terminate" with logit wᵀφ + b against
//! class 1 "continue" (logit 0), targets (y_t, 1 − y_t). The intercept b (on by default,
//! `"intercept": false` drops it) is initialised to logit(`init_prob`) with w = 0, so an unfitted
//! termination has probability `init_prob` everywhere (the termination prior of Fig. 7a as the
//! start of a learned one). The L2 term (λ/2)(‖w‖² + b²), λ = `l2` in samples (default 0.01),
//! acts on every parameter, the intercept included, and is measured against the sample mass.
//! With one-hot features, no intercept and `l2 = 0` the fit is the closed-form weighted
//! frequency Σ w̃ y / Σ w̃ of each state.
//!
//! Parameters (for damping): `[w_1, …, w_d, b]` (without b when there is no intercept); mixing
//! them mixes the log-odds linearly. `perturb(scale)` adds scale · N(0, 1) to each (logit units).
//!
//! Spec: `{"type": "logistic", "features": node, "init_prob": 0.5, "intercept": true,
//! "l2": 0.01, "max_iterations": 100, "tolerance": 1e-12, "gain_tolerance": 0, "weights": [...],
//! "bias": b}`
//! (`weights` and `bias` as saved; they override `init_prob`).

use nalgebra::{DMatrix, DVector};
use optinf_framework::component::{
    ComponentContext, FitReport, Parametric, SampleWeights, Termination,
};
use optinf_framework::error::{Error, Result, SpecError};
use rand::Rng;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use crate::glm::{
    Multinomial, SolverSettings, default_gain_tolerance, default_l2, default_max_iterations,
    default_tolerance, insert_gain_tolerance, is_default_gain_tolerance,
};
use crate::kind_settings::{CheckAs, invalid};
use crate::util::check_input;

const PLACE: &str = "logistic termination";

/// A logistic-regression termination policy.
#[derive(Debug, Clone, PartialEq)]
pub struct LogisticTermination {
    /// Two classes over [φ, 1] (with an intercept) or φ.
    model: Multinomial,
    dim: usize,
    intercept: bool,
    init_prob: f64,
    solver: SolverSettings,
}

/// The settings of a `logistic` termination: `{"type": "logistic", "features": node, ...}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LogisticTerminationSettings {
    /// The termination probability of the unfitted termination in every state (its logit is
    /// the initial intercept, the weights start at 0): strictly between 0 and 1. Default 0.5.
    #[serde(default = "default_init_prob")]
    #[schemars(range(min = 0.0, max = 1.0))]
    pub init_prob: f64,
    /// Whether the logit has an intercept b besides the feature weights. Default true.
    #[serde(default = "yes")]
    pub intercept: bool,
    /// The L2 strength λ on every parameter (the intercept included), in samples: a finite
    /// number ≥ 0. Default 0.01.
    #[serde(default = "default_l2")]
    #[schemars(range(min = 0.0))]
    pub l2: f64,
    /// The most Newton steps per fit, an integer ≥ 0. Default 100.
    #[serde(default = "default_max_iterations")]
    pub max_iterations: usize,
    /// The fit stops when the Newton decrement is at most `tolerance · max(1, mass)`, the mass
    /// being the total sample weight: a finite number ≥ 0. Default 1e-12.
    #[serde(default = "default_tolerance")]
    #[schemars(range(min = 0.0))]
    pub tolerance: f64,
    /// The fit also stops, after at least one Newton step, when half the Newton decrement (the
    /// predicted remaining gain) is at most `gain_tolerance` times the gain this fit has made:
    /// the stopping rule made for EM; 0 turns it off. A finite number ≥ 0. Default 0 (1e-3 is
    /// the measured setting, opt-in until it is checked in RL).
    #[serde(
        default = "default_gain_tolerance",
        skip_serializing_if = "is_default_gain_tolerance"
    )]
    #[schemars(range(min = 0.0))]
    pub gain_tolerance: f64,
    /// The saved feature weights w: d finite numbers, d the width of the feature node, as a
    /// fitted model saves them. Optional: unfitted, w = 0 (with `bias`, they override
    /// `init_prob`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights: Option<Vec<f64>>,
    /// The saved intercept b, a finite number (only with `"intercept": true`). Optional:
    /// unfitted, b = logit(`init_prob`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bias: Option<f64>,
}

fn default_init_prob() -> f64 {
    0.5
}

fn yes() -> bool {
    true
}

impl Default for LogisticTerminationSettings {
    fn default() -> Self {
        LogisticTerminationSettings::init_prob(default_init_prob())
    }
}

impl LogisticTerminationSettings {
    /// The default settings with the initial termination probability `init_prob`.
    pub fn init_prob(init_prob: f64) -> Self {
        let solver = SolverSettings::default();
        LogisticTerminationSettings {
            init_prob,
            intercept: true,
            l2: solver.l2,
            max_iterations: solver.max_iterations,
            tolerance: solver.tolerance,
            gain_tolerance: solver.gain_tolerance,
            weights: None,
            bias: None,
        }
    }

    /// The solver settings (`l2`, `max_iterations`, `tolerance`).
    pub fn solver(&self) -> SolverSettings {
        SolverSettings {
            l2: self.l2,
            max_iterations: self.max_iterations,
            tolerance: self.tolerance,
            gain_tolerance: self.gain_tolerance,
        }
    }
}

impl CheckAs for LogisticTerminationSettings {
    fn check_as(&self, place: &str, kind: &str) -> Result<(), SpecError> {
        self.solver().check(place, kind)?;
        let bad = |message: String| invalid(place, kind, message);
        if !(self.init_prob > 0.0 && self.init_prob < 1.0) {
            return Err(bad(format!(
                "`init_prob` {} must lie strictly between 0 and 1 (its logit is the initial bias); for a fixed 0 or 1 use the `constant` or `always` termination",
                self.init_prob
            )));
        }
        match (self.intercept, self.bias) {
            (true, Some(b)) if !b.is_finite() => Err(bad(format!("`bias` {b} must be finite"))),
            (false, Some(_)) => Err(bad(
                "`bias` given with \"intercept\": false; drop one of them".into(),
            )),
            _ => Ok(()),
        }
    }
}

crate::kind_settings::kind_settings!(LogisticTerminationSettings, Termination, "logistic");

impl LogisticTermination {
    /// w = 0 and b = logit(`init_prob`) on features of width `dim`.
    pub fn new(dim: usize, init_prob: f64, intercept: bool, solver: SolverSettings) -> Self {
        let width = dim + usize::from(intercept);
        let mut model = Multinomial::zeros(2, width);
        if intercept {
            let b = (init_prob / (1.0 - init_prob)).ln();
            let mut flat = vec![0.0; width];
            flat[dim] = b;
            // Finite by the factory's check that init_prob lies in (0, 1).
            let _ = model.set_flat(PLACE, &flat);
        }
        LogisticTermination {
            model,
            dim,
            intercept,
            init_prob,
            solver,
        }
    }

    /// The feature weights w.
    pub fn weights(&self) -> Vec<f64> {
        self.model.flat()[..self.dim].to_vec()
    }

    /// The intercept b (0 without one).
    pub fn bias(&self) -> f64 {
        if self.intercept {
            self.model.flat()[self.dim]
        } else {
            0.0
        }
    }

    /// The underlying two-class logit over the (augmented) features.
    pub fn model(&self) -> &Multinomial {
        &self.model
    }

    /// The features the two-class logit reads: φ, with a constant column appended when there is
    /// an intercept.
    pub fn augmented(&self, phi: &DMatrix<f64>) -> DMatrix<f64> {
        if !self.intercept {
            return phi.clone();
        }
        let mut x = DMatrix::from_element(phi.nrows(), self.dim + 1, 1.0);
        x.columns_mut(0, self.dim).copy_from(phi);
        x
    }

    fn from_settings_as(
        s: LogisticTerminationSettings,
        ctx: &ComponentContext,
        kind: &str,
    ) -> Result<Self> {
        s.check_as(&ctx.place, kind)?;
        let d = ctx.input_space.dim();
        let mut t = LogisticTermination::new(d, s.init_prob, s.intercept, s.solver());
        if s.weights.is_some() || s.bias.is_some() {
            let w = s.weights.unwrap_or_else(|| vec![0.0; d]);
            if w.len() != d || w.iter().any(|v| !v.is_finite()) {
                return Err(invalid(
                    &ctx.place,
                    kind,
                    format!(
                        "`weights` must hold {d} finite numbers (the width of node `{}`), found {}",
                        ctx.input_node,
                        w.len()
                    ),
                )
                .into());
            }
            let mut flat = w;
            if s.intercept {
                flat.push(s.bias.unwrap_or_else(|| t.bias()));
            }
            t.model.set_flat(&ctx.place, &flat)?;
        }
        Ok(t)
    }
}

crate::kind_settings::factories!(
    LogisticTermination,
    LogisticTerminationSettings,
    ComponentContext,
    Termination
);

impl Parametric for LogisticTermination {
    fn kind(&self) -> &str {
        "logistic"
    }

    fn to_spec(&self) -> Value {
        let mut v = json!({
            "init_prob": self.init_prob,
            "intercept": self.intercept,
            "l2": self.solver.l2,
            "max_iterations": self.solver.max_iterations,
            "tolerance": self.solver.tolerance,
            "weights": self.weights(),
        });
        if let (true, Value::Object(o)) = (self.intercept, &mut v) {
            o.insert("bias".into(), json!(self.bias()));
        }
        insert_gain_tolerance(&mut v, &self.solver);
        v
    }

    fn parameters(&self) -> Vec<f64> {
        self.model.flat()
    }

    fn set_parameters(&mut self, parameters: &[f64]) -> Result<()> {
        self.model.set_flat(PLACE, parameters)
    }
}

impl Termination for LogisticTermination {
    fn input_dim(&self) -> usize {
        self.dim
    }

    fn prob_terminate(&self, phi: &DMatrix<f64>) -> Result<DVector<f64>> {
        check_input(PLACE, phi, self.dim)?;
        let lp = self.model.log_probs(&self.augmented(phi));
        Ok(DVector::from_iterator(
            phi.nrows(),
            (0..phi.nrows()).map(|t| lp[(t, 0)].exp()),
        ))
    }

    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        targets: &[f64],
        weights: SampleWeights<'_>,
    ) -> Result<FitReport> {
        check_input(PLACE, phi, self.dim)?;
        weights.check(PLACE, phi.nrows())?;
        if targets.len() != phi.nrows() {
            return Err(Error::input(
                PLACE,
                format!("{} targets for {} rows", targets.len(), phi.nrows()),
            ));
        }
        if let Some(t) = targets.iter().position(|y| !(0.0..=1.0).contains(y)) {
            return Err(Error::input(
                PLACE,
                format!(
                    "target {t} is {}; targets must be probabilities in [0, 1]",
                    targets[t]
                ),
            ));
        }
        let y = DMatrix::from_fn(phi.nrows(), 2, |t, c| {
            if c == 0 { targets[t] } else { 1.0 - targets[t] }
        });
        let w = weights.normalized();
        let x = self.augmented(phi);
        Ok(self.model.fit(&x, &y, &w, &self.solver))
    }

    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        self.model.perturb(rng, scale);
        Ok(())
    }
}
