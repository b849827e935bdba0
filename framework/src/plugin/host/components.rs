//! The host-side wrappers of a plugin's components (feature map, activation, termination,
//! sub-policy): each implements the ordinary trait by calling the foreign object, and checks the
//! reply's shape and values before the EM engine sees them.

use nalgebra::{DMatrix, DVector};
use rand::{Rng, RngExt};
use serde_json::Value;

use crate::component::{
    Activation, FeatureMap, FitReport, Parametric, SampleWeights, SubPolicy, Termination,
};
use crate::data::{Action, Actions};
use crate::error::Result;
use crate::plugin::abi::{Args, Floats, Mat, method};
use crate::plugin::buffers::Reply;
use crate::plugin::wire::actions_to_wire;
use crate::space::Space;

use super::foreign::Foreign;

/// A plugin's feature map.
#[derive(Debug)]
pub struct ForeignFeatureMap(pub(super) Foreign);
/// A plugin's activation policy.
#[derive(Debug)]
pub struct ForeignActivation(pub(super) Foreign);
/// A plugin's termination policy.
#[derive(Debug)]
pub struct ForeignTermination(pub(super) Foreign);
/// A plugin's sub-policy.
#[derive(Debug)]
pub struct ForeignSubPolicy(pub(super) Foreign);

impl FeatureMap for ForeignFeatureMap {
    fn kind(&self) -> &str {
        &self.0.kind
    }
    fn input_dim(&self) -> usize {
        self.0.scalar(method::INPUT_DIM, "input_dim")
    }
    fn output_space(&self) -> Space {
        self.0.space(method::OUTPUT_SPACE, "output_space")
    }
    fn transform(&self, input: &DMatrix<f64>) -> Result<DMatrix<f64>> {
        let args = Args {
            mat: Mat::of(input),
            ..Args::empty()
        };
        let r = self.0.call(method::TRANSFORM, &args, "transform")?;
        self.0.matrix(r, input.nrows(), None, "transform", false)
    }
    fn to_spec(&self) -> Value {
        self.0.to_spec()
    }
}

macro_rules! parametric_impl {
    ($t:ty) => {
        impl Parametric for $t {
            fn kind(&self) -> &str {
                &self.0.kind
            }
            fn to_spec(&self) -> Value {
                self.0.to_spec()
            }
            fn parameters(&self) -> Vec<f64> {
                self.0.parameters()
            }
            fn set_parameters(&mut self, parameters: &[f64]) -> Result<()> {
                self.0.set_parameters(parameters)
            }
        }
    };
}

parametric_impl!(ForeignActivation);
parametric_impl!(ForeignTermination);
parametric_impl!(ForeignSubPolicy);

impl Activation for ForeignActivation {
    fn options(&self) -> usize {
        self.0.scalar(method::OPTIONS, "options")
    }
    fn input_dim(&self) -> usize {
        self.0.scalar(method::INPUT_DIM, "input_dim")
    }
    fn log_probs(&self, phi: &DMatrix<f64>) -> Result<DMatrix<f64>> {
        let args = Args {
            mat: Mat::of(phi),
            ..Args::empty()
        };
        let r = self.0.call(method::LOG_PROBS, &args, "log_probs")?;
        self.0
            .matrix(r, phi.nrows(), Some(self.options()), "log_probs", true)
    }
    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        targets: &DMatrix<f64>,
        weights: SampleWeights<'_>,
    ) -> Result<FitReport> {
        let args = Args {
            mat: Mat::of(phi),
            mat2: Mat::of(targets),
            floats: Floats::of(weights.values()),
            scalar: weights.mass(),
            ..Args::empty()
        };
        self.0.fit(method::FIT_ACTIVATION, &args)
    }
    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        self.0.perturb(rng, scale)
    }
}

impl Termination for ForeignTermination {
    fn input_dim(&self) -> usize {
        self.0.scalar(method::INPUT_DIM, "input_dim")
    }
    fn prob_terminate(&self, phi: &DMatrix<f64>) -> Result<DVector<f64>> {
        let args = Args {
            mat: Mat::of(phi),
            ..Args::empty()
        };
        let r = self
            .0
            .call(method::PROB_TERMINATE, &args, "prob_terminate")?;
        let m = self
            .0
            .matrix(r, phi.nrows(), Some(1), "prob_terminate", false)?;
        if let Some(i) = m.iter().position(|p| !(0.0..=1.0).contains(p)) {
            return Err(self.0.bad(
                "prob_terminate",
                format!("{} at row {i}, not a probability", m[i]),
            ));
        }
        Ok(DVector::from_column_slice(m.as_slice()))
    }
    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        targets: &[f64],
        weights: SampleWeights<'_>,
    ) -> Result<FitReport> {
        let args = Args {
            mat: Mat::of(phi),
            floats: Floats::of(weights.values()),
            floats2: Floats::of(targets),
            scalar: weights.mass(),
            ..Args::empty()
        };
        self.0.fit(method::FIT_TERMINATION, &args)
    }
    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        self.0.perturb(rng, scale)
    }
}

impl SubPolicy for ForeignSubPolicy {
    fn input_dim(&self) -> usize {
        self.0.scalar(method::INPUT_DIM, "input_dim")
    }
    fn log_prob(&self, phi: &DMatrix<f64>, actions: &Actions) -> Result<DVector<f64>> {
        let (a, flag) = actions_to_wire(actions);
        let args = Args {
            mat: Mat::of(phi),
            mat2: Mat::of(&a),
            flag,
            ..Args::empty()
        };
        let r = self.0.call(method::LOG_PROB, &args, "log_prob")?;
        let m = self.0.matrix(r, phi.nrows(), Some(1), "log_prob", true)?;
        Ok(DVector::from_column_slice(m.as_slice()))
    }
    fn sample(&self, phi_row: &[f64], rng: &mut dyn Rng) -> Result<Action> {
        let args = Args {
            floats: Floats::of(phi_row),
            seed: rng.random(),
            ..Args::empty()
        };
        let r = self.0.call(method::SAMPLE, &args, "sample")?;
        if r.floats.iter().any(|v| !v.is_finite()) {
            return Err(self.0.bad(
                "sample",
                format!("an action with a non-finite value: {:?}", r.floats),
            ));
        }
        Ok(action_of(&r))
    }
    fn mean_action(&self, phi_row: &[f64]) -> Result<Action> {
        let args = Args {
            floats: Floats::of(phi_row),
            ..Args::empty()
        };
        let r = self.0.call(method::MEAN_ACTION, &args, "mean_action")?;
        if r.floats.iter().any(|v| !v.is_finite()) {
            return Err(self.0.bad(
                "mean_action",
                format!("an action with a non-finite value: {:?}", r.floats),
            ));
        }
        Ok(action_of(&r))
    }
    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        actions: &Actions,
        weights: SampleWeights<'_>,
    ) -> Result<FitReport> {
        let (a, flag) = actions_to_wire(actions);
        let args = Args {
            mat: Mat::of(phi),
            mat2: Mat::of(&a),
            floats: Floats::of(weights.values()),
            scalar: weights.mass(),
            flag,
            ..Args::empty()
        };
        self.0.fit(method::FIT_SUB_POLICY, &args)
    }
    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        self.0.perturb(rng, scale)
    }
}

/// The action in a `sample` or `mean_action` reply.
fn action_of(r: &Reply) -> Action {
    if r.flag == 0 {
        Action::Discrete(r.floats.first().copied().unwrap_or(0.0).max(0.0) as usize)
    } else {
        Action::Continuous(r.floats.clone())
    }
}
