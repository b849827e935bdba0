//! Fixed terminations: `always` (β ≡ 1, the paper's "terminations disabled" of Fig. 7b: a new
//! option is drawn from the activation at every step) and `constant` (β ≡ p, the fixed
//! termination prior of Fig. 7a).
//!
//! Neither learns: `fit` checks its input and changes nothing, there are no parameters
//! (`parameters()` is empty) and `perturb` keeps them. Both read any feature node and check the
//! rows they are given (width, finiteness, at least one row) like every other termination.
//!
//! Specs: `{"type": "always"}`, `{"type": "constant", "p": 0.1}`.

use nalgebra::{DMatrix, DVector};
use optinf_framework::component::{
    ComponentContext, FitReport, Parametric, SampleWeights, Termination,
};
use optinf_framework::error::{Error, Result, SpecError};
use optinf_framework::registry::Params;
use serde::Deserialize;
use serde_json::{Value, json};

use crate::util::check_input;

/// A termination with a fixed probability that no fit changes.
#[derive(Debug, Clone, PartialEq)]
pub struct FixedTermination {
    kind: &'static str,
    place: &'static str,
    p: f64,
    dim: usize,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AlwaysSettings {}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ConstantSettings {
    p: f64,
}

impl FixedTermination {
    /// β ≡ 1 on rows of width `dim`.
    pub fn always(dim: usize) -> Self {
        FixedTermination {
            kind: "always",
            place: "always termination",
            p: 1.0,
            dim,
        }
    }

    /// β ≡ p on rows of width `dim`.
    pub fn constant(dim: usize, p: f64) -> Self {
        FixedTermination {
            kind: "constant",
            place: "constant termination",
            p,
            dim,
        }
    }

    /// The termination probability.
    pub fn probability(&self) -> f64 {
        self.p
    }

    /// The `always` factory.
    pub fn build_always(
        params: &Params<'_>,
        ctx: &ComponentContext,
    ) -> Result<Box<dyn Termination>> {
        let _: AlwaysSettings = params.parse()?;
        Ok(Box::new(FixedTermination::always(ctx.input_space.dim())))
    }

    /// The `constant` factory.
    pub fn build_constant(
        params: &Params<'_>,
        ctx: &ComponentContext,
    ) -> Result<Box<dyn Termination>> {
        let s: ConstantSettings = params.parse()?;
        if !(0.0..=1.0).contains(&s.p) {
            return Err(SpecError::InvalidParams {
                place: ctx.place.clone(),
                kind: params.kind().to_string(),
                message: format!("`p` {} must be a probability in [0, 1]", s.p),
            }
            .into());
        }
        Ok(Box::new(FixedTermination::constant(
            ctx.input_space.dim(),
            s.p,
        )))
    }
}

impl Parametric for FixedTermination {
    fn kind(&self) -> &str {
        self.kind
    }

    fn to_spec(&self) -> Value {
        if self.kind == "always" {
            json!({})
        } else {
            json!({"p": self.p})
        }
    }

    fn parameters(&self) -> Vec<f64> {
        Vec::new()
    }

    fn set_parameters(&mut self, parameters: &[f64]) -> Result<()> {
        if parameters.is_empty() {
            Ok(())
        } else {
            Err(Error::input(
                self.place,
                format!(
                    "{} parameters given; a fixed termination has none",
                    parameters.len()
                ),
            ))
        }
    }
}

impl Termination for FixedTermination {
    fn input_dim(&self) -> usize {
        self.dim
    }

    fn prob_terminate(&self, phi: &DMatrix<f64>) -> Result<DVector<f64>> {
        check_input(self.place, phi, self.dim)?;
        Ok(DVector::from_element(phi.nrows(), self.p))
    }

    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        targets: &[f64],
        weights: SampleWeights<'_>,
    ) -> Result<FitReport> {
        check_input(self.place, phi, self.dim)?;
        weights.check(self.place, phi.nrows())?;
        if targets.len() != phi.nrows() {
            return Err(Error::input(
                self.place,
                format!("{} targets for {} rows", targets.len(), phi.nrows()),
            ));
        }
        if let Some(t) = targets.iter().position(|y| !(0.0..=1.0).contains(y)) {
            return Err(Error::input(
                self.place,
                format!(
                    "target {t} is {}; targets must be probabilities",
                    targets[t]
                ),
            ));
        }
        Ok(FitReport::closed_form())
    }
}
