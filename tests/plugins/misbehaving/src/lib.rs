//! A plugin whose kinds misbehave on purpose: a sub-policy that panics, an activation that
//! returns NaN, and an activation whose rows do not sum to one (it must fail the conformance
//! kit with the right messages).

use optinf_framework::component::{
    Activation, ComponentContext, FitReport, Parametric, SampleWeights, SubPolicy,
};
use optinf_framework::data::{Action, Actions};
use optinf_framework::nalgebra::{DMatrix, DVector};
use optinf_framework::plugin::PluginDeclaration;
use optinf_framework::rand::Rng;
use optinf_framework::registry::Params;
use optinf_framework::serde_json::{Value, json};
use optinf_framework::space::Space;
use optinf_framework::{Error, Result};

/// A sub-policy that panics in every method that computes something.
#[derive(Debug)]
struct Panicky {
    d: usize,
}

impl Parametric for Panicky {
    fn kind(&self) -> &str {
        "misbehaving/panicky"
    }
    fn to_spec(&self) -> Value {
        json!({})
    }
    fn parameters(&self) -> Vec<f64> {
        vec![]
    }
    fn set_parameters(&mut self, _: &[f64]) -> Result<()> {
        Ok(())
    }
}

impl SubPolicy for Panicky {
    fn input_dim(&self) -> usize {
        self.d
    }
    fn log_prob(&self, _: &DMatrix<f64>, _: &Actions) -> Result<DVector<f64>> {
        panic!("log_prob is broken on purpose")
    }
    fn sample(&self, _: &[f64], _: &mut dyn Rng) -> Result<Action> {
        panic!("sample is broken on purpose")
    }
    fn mean_action(&self, _: &[f64]) -> Result<Action> {
        panic!("mean_action is broken on purpose")
    }
    fn fit(&mut self, _: &DMatrix<f64>, _: &Actions, _: SampleWeights<'_>) -> Result<FitReport> {
        panic!("fit is broken on purpose")
    }
    fn perturb(&mut self, _: &mut dyn Rng, _: f64) -> Result<()> {
        Ok(())
    }
}

/// An activation with a fixed output: NaN, or rows that sum to e^0.3 (`shift`).
#[derive(Debug)]
struct Fixed {
    k: usize,
    d: usize,
    value: f64,
    kind: &'static str,
}

impl Parametric for Fixed {
    fn kind(&self) -> &str {
        self.kind
    }
    fn to_spec(&self) -> Value {
        json!({})
    }
    fn parameters(&self) -> Vec<f64> {
        vec![]
    }
    fn set_parameters(&mut self, _: &[f64]) -> Result<()> {
        Ok(())
    }
}

impl Activation for Fixed {
    fn options(&self) -> usize {
        self.k
    }
    fn input_dim(&self) -> usize {
        self.d
    }
    fn log_probs(&self, phi: &DMatrix<f64>) -> Result<DMatrix<f64>> {
        if phi.nrows() == 0 || phi.ncols() != self.d || phi.iter().any(|v| !v.is_finite()) {
            return Err(Error::input(self.kind, "bad input"));
        }
        Ok(DMatrix::from_element(phi.nrows(), self.k, self.value))
    }
    fn fit(
        &mut self,
        _: &DMatrix<f64>,
        _: &DMatrix<f64>,
        _: SampleWeights<'_>,
    ) -> Result<FitReport> {
        Ok(FitReport::closed_form())
    }
}

fn panicky(_: &Params<'_>, ctx: &ComponentContext) -> Result<Box<dyn SubPolicy>> {
    Ok(Box::new(Panicky {
        d: ctx.input_space.dim(),
    }))
}

fn nan(_: &Params<'_>, ctx: &ComponentContext) -> Result<Box<dyn Activation>> {
    Ok(Box::new(Fixed {
        k: ctx.options,
        d: ctx.input_space.dim(),
        value: f64::NAN,
        kind: "misbehaving/nan",
    }))
}

fn unnormalised(_: &Params<'_>, ctx: &ComponentContext) -> Result<Box<dyn Activation>> {
    let k = ctx.options as f64;
    Ok(Box::new(Fixed {
        k: ctx.options,
        d: ctx.input_space.dim(),
        value: (1.0 / k).ln() + 0.3,
        kind: "misbehaving/unnormalised",
    }))
}

fn declare() -> PluginDeclaration {
    let cube = Space::boxed(vec![-1.0, -1.0], vec![1.0, 1.0]);
    PluginDeclaration::new("misbehaving")
        .sub_policy(
            "panicky",
            "panics on purpose",
            panicky,
            json!({}),
            cube.clone(),
            Space::boxed(vec![-1.0], vec![1.0]),
        )
        .activation(
            "nan",
            "returns NaN on purpose",
            nan,
            json!({}),
            cube.clone(),
            2,
        )
        .activation(
            "unnormalised",
            "rows sum to e^0.3 on purpose",
            unnormalised,
            json!({}),
            cube,
            2,
        )
}

optinf_framework::export_plugin!(declare);
