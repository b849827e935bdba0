//! `softmax` sub-policy: a state-dependent categorical over a `Discrete(m)` action space,
//! π(a | s) ∝ exp(θ_aᵀφ(s)), fitted by weighted maximum likelihood (Eq. 16).
//!
//! The same multinomial logit as the `softmax` activation ([`crate::glm`]): the last action is
//! the reference (θ_{m−1} ≡ 0), the (m − 1) × d weights are the parameters, the L2 term
//! (λ/2)‖θ‖² has λ = `l2` samples (default 0.01), and the fit is Newton/IRLS on the one-hot
//! targets of the observed actions, warm-started from the current weights. Give it features with
//! a constant column. Zero total weight keeps the parameters.
//!
//! Parameters (for damping): the weights, action-major; mixing them mixes the action
//! distributions geometrically. `perturb(scale)` adds scale · N(0, 1) to every weight.
//! `mean_action` is the most probable action (the lowest index among ties).
//!
//! Spec: `{"type": "softmax", "features": node, "l2": 0.01, "max_iterations": 100,
//! "tolerance": 1e-12, "gain_tolerance": 0, "weights": [[...], ...]}` (`weights`: m − 1 rows of d,
//! as saved).

use nalgebra::{DMatrix, DVector};
use optinf_framework::component::{ComponentContext, FitReport, SampleWeights, SubPolicy};
use optinf_framework::data::{Action, Actions};
use optinf_framework::error::{Error, Result, SpecError};
use optinf_framework::rng::sample_index;
use optinf_framework::space::Space;
use rand::Rng;

use crate::glm::{Multinomial, SolverSettings};
use crate::kind_settings::CheckAs;
use crate::logit::{ClassNames, Logit};
use crate::util::{check_input, check_row};

const PLACE: &str = "softmax sub-policy";

crate::logit::logit_settings!(
    /// The settings of a `softmax` sub-policy over a `Discrete(m)` action space:
    /// `{"type": "softmax", "features": node, ...}`. Give it features with a constant column.
    SoftmaxSubPolicySettings,
    SubPolicy,
    "softmax",
    "m − 1 rows (actions 0 .. m − 2; the last action is the reference) of d numbers, d the width of the feature node, as a fitted model saves them."
);

/// A multinomial-logit sub-policy over discrete actions.
#[derive(Debug, Clone, PartialEq)]
pub struct SoftmaxSubPolicy {
    logit: Logit,
}

impl SoftmaxSubPolicy {
    /// Uniform over `actions` actions on features of width `dim`.
    pub fn uniform(actions: usize, dim: usize, solver: SolverSettings) -> Self {
        SoftmaxSubPolicy {
            logit: Logit::uniform(actions, dim, solver),
        }
    }

    /// The underlying multinomial logit.
    pub fn model(&self) -> &Multinomial {
        &self.logit.model
    }

    fn from_settings_as(
        settings: SoftmaxSubPolicySettings,
        ctx: &ComponentContext,
        kind: &str,
    ) -> Result<Self> {
        settings.check_as(&ctx.place, kind)?;
        let m = match ctx.action_space {
            Space::Discrete { n } => n,
            ref other => {
                return Err(SpecError::SpaceMismatch {
                    place: ctx.place.clone(),
                    message: format!(
                        "a softmax sub-policy needs a Discrete action space, but the actions are {}; use linear_gaussian for continuous actions",
                        other.describe()
                    ),
                }
                .into());
            }
        };
        let names = ClassNames {
            singular: "action",
            count: "m",
        };
        let solver = settings.solver();
        let logit = Logit::from_settings(solver, settings.weights, ctx, kind, m, names)?;
        Ok(SoftmaxSubPolicy { logit })
    }

    fn discrete<'a>(&self, actions: &'a Actions, rows: usize) -> Result<&'a [usize]> {
        match actions {
            Actions::Discrete(v) => {
                let m = self.model().classes();
                if v.len() != rows {
                    return Err(Error::input(
                        PLACE,
                        format!("{} actions for {rows} feature rows", v.len()),
                    ));
                }
                if let Some(t) = v.iter().position(|a| *a >= m) {
                    return Err(Error::input(
                        PLACE,
                        format!("action {} at row {t} is outside Discrete({m})", v[t]),
                    ));
                }
                Ok(v)
            }
            Actions::Continuous(_) => Err(Error::input(
                PLACE,
                "expects discrete actions, got continuous ones",
            )),
        }
    }

    fn row_probs(&self, phi_row: &[f64]) -> Result<Vec<f64>> {
        check_row(PLACE, phi_row, self.model().dim())?;
        let x = DMatrix::from_row_slice(1, phi_row.len(), phi_row);
        Ok(self.model().log_probs(&x).iter().map(|v| v.exp()).collect())
    }
}

crate::kind_settings::factories!(
    SoftmaxSubPolicy,
    SoftmaxSubPolicySettings,
    ComponentContext,
    SubPolicy
);

parametric_from_field!(SoftmaxSubPolicy, "softmax", logit, PLACE);

impl SubPolicy for SoftmaxSubPolicy {
    fn input_dim(&self) -> usize {
        self.model().dim()
    }

    fn log_prob(&self, phi: &DMatrix<f64>, actions: &Actions) -> Result<DVector<f64>> {
        check_input(PLACE, phi, self.model().dim())?;
        let a = self.discrete(actions, phi.nrows())?;
        let lp = self.model().log_probs(phi);
        Ok(DVector::from_iterator(
            a.len(),
            a.iter().enumerate().map(|(t, a)| lp[(t, *a)]),
        ))
    }

    fn sample(&self, phi_row: &[f64], rng: &mut dyn Rng) -> Result<Action> {
        let p = self.row_probs(phi_row)?;
        Ok(Action::Discrete(sample_index(&p, rng)))
    }

    fn mean_action(&self, phi_row: &[f64]) -> Result<Action> {
        let p = self.row_probs(phi_row)?;
        let best = (0..p.len()).fold(0, |b, i| if p[i] > p[b] { i } else { b });
        Ok(Action::Discrete(best))
    }

    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        actions: &Actions,
        weights: SampleWeights<'_>,
    ) -> Result<FitReport> {
        check_input(PLACE, phi, self.model().dim())?;
        let a = self.discrete(actions, phi.nrows())?;
        weights.check(PLACE, phi.nrows())?;
        let m = self.model().classes();
        let mut y = DMatrix::zeros(a.len(), m);
        for (t, act) in a.iter().enumerate() {
            y[(t, *act)] = 1.0;
        }
        let w = weights.normalized();
        Ok(self.logit.fit(phi, &y, &w))
    }

    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        self.logit.perturb(rng, scale);
        Ok(())
    }
}
