//! `softmax` activation: multinomial logistic regression over features, π(o | s) ∝ exp(θ_oᵀφ(s))
//! — the paper's "soft-max distribution based on a squared expansion of the state features"
//! (Sect. 5.1), fitted to the weighted soft targets of Eq. 15.
//!
//! The last option is the reference class: θ_{K−1} ≡ 0, so the (K − 1) × d weights are the free
//! parameters (see [`crate::glm`] for the objective, the L2 term and the Newton/IRLS solver). The
//! map has no separate intercept: give it features with a constant column (`polynomial` has one;
//! otherwise add a `bias` node). With one-hot (`tabular`) features and `l2 = 0` the fit is the
//! closed-form weighted frequency n_s(o) / n_s of every state.
//!
//! Fit: maximise Σ_t w̃_t Σ_o target_t(o) log π(o | s_t) − (λ/2)‖θ‖², w̃ the weights rescaled to
//! their mass (λ = `l2` in samples, default 0.01), warm-started from the current weights. Zero
//! total weight keeps the parameters.
//!
//! Parameters (for damping): the (K − 1) × d weights, option-major. Mixing natural parameters,
//! θ̃ = α θ_new + (1 − α) θ_old, mixes the distributions geometrically:
//! π̃(o|s) ∝ π_new(o|s)^α π_old(o|s)^{1−α}.
//!
//! `perturb(scale)` adds scale · N(0, 1) to every weight (logit units).
//!
//! Spec: `{"type": "softmax", "features": node, "l2": 0.01, "max_iterations": 100,
//! "tolerance": 1e-12, "gain_tolerance": 0, "weights": [[...], ...]}` (`weights`: K − 1 rows of d,
//! as saved).

use nalgebra::DMatrix;
use optinf_framework::component::{Activation, ComponentContext, FitReport, SampleWeights};
use optinf_framework::error::Result;
use rand::Rng;

use crate::glm::{Multinomial, SolverSettings, check_targets};
use crate::kind_settings::CheckAs;
use crate::logit::{ClassNames, Logit};
use crate::util::check_input;

const PLACE: &str = "softmax activation";

crate::logit::logit_settings!(
    /// The settings of a `softmax` activation: `{"type": "softmax", "features": node, ...}`.
    /// Give it features with a constant column (e.g. `polynomial`, or a `bias` node).
    SoftmaxActivationSettings,
    Activation,
    "softmax",
    "K − 1 rows (options 0 .. K − 2; the last option is the reference) of d numbers, d the width of the feature node, as a fitted model saves them."
);

/// A multinomial-logit activation policy.
#[derive(Debug, Clone, PartialEq)]
pub struct SoftmaxActivation {
    logit: Logit,
}

impl SoftmaxActivation {
    /// Uniform over `options` options on features of width `dim`.
    pub fn uniform(options: usize, dim: usize, solver: SolverSettings) -> Self {
        SoftmaxActivation {
            logit: Logit::uniform(options, dim, solver),
        }
    }

    /// The underlying multinomial logit (weights, objective and gradient).
    pub fn model(&self) -> &Multinomial {
        &self.logit.model
    }

    /// The solver settings.
    pub fn solver(&self) -> &SolverSettings {
        &self.logit.solver
    }

    fn from_settings_as(
        settings: SoftmaxActivationSettings,
        ctx: &ComponentContext,
        kind: &str,
    ) -> Result<Self> {
        settings.check_as(&ctx.place, kind)?;
        let names = ClassNames {
            singular: "option",
            count: "K",
        };
        let solver = settings.solver();
        let logit = Logit::from_settings(solver, settings.weights, ctx, kind, ctx.options, names)?;
        Ok(SoftmaxActivation { logit })
    }
}

crate::kind_settings::factories!(
    SoftmaxActivation,
    SoftmaxActivationSettings,
    ComponentContext,
    Activation
);

parametric_from_field!(SoftmaxActivation, "softmax", logit, PLACE);

impl Activation for SoftmaxActivation {
    fn options(&self) -> usize {
        self.model().classes()
    }

    fn input_dim(&self) -> usize {
        self.model().dim()
    }

    fn log_probs(&self, phi: &DMatrix<f64>) -> Result<DMatrix<f64>> {
        check_input(PLACE, phi, self.model().dim())?;
        Ok(self.model().log_probs(phi))
    }

    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        targets: &DMatrix<f64>,
        weights: SampleWeights<'_>,
    ) -> Result<FitReport> {
        check_input(PLACE, phi, self.model().dim())?;
        weights.check(PLACE, phi.nrows())?;
        check_targets(
            PLACE,
            targets,
            phi.nrows(),
            self.model().classes(),
            &weights,
        )?;
        let w = weights.normalized();
        Ok(self.logit.fit(phi, targets, &w))
    }

    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        self.logit.perturb(rng, scale);
        Ok(())
    }
}
