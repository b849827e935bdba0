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
use optinf_framework::settings::KindSettings;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use crate::kind_settings::{CheckAs, check_probability};
use crate::util::check_input;

/// A termination with a fixed probability that no fit changes.
#[derive(Debug, Clone, PartialEq)]
pub struct FixedTermination {
    kind: &'static str,
    place: &'static str,
    p: f64,
    dim: usize,
}

crate::kind_settings::empty_settings!(
    /// The settings of an `always` termination, which has no fields: `{"type": "always"}`.
    AlwaysTerminationSettings,
    Termination,
    "always"
);

/// The settings of a `constant` termination: `{"type": "constant", "p": 0.1}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ConstantTerminationSettings {
    /// The termination probability β in every state: a probability in [0, 1]. Required.
    #[schemars(range(min = 0.0, max = 1.0))]
    pub p: f64,
}

impl ConstantTerminationSettings {
    /// β ≡ `p`.
    pub fn new(p: f64) -> Self {
        ConstantTerminationSettings { p }
    }
}

impl CheckAs for ConstantTerminationSettings {
    fn check_as(&self, place: &str, kind: &str) -> Result<(), SpecError> {
        check_probability(place, kind, "p", self.p)
    }
}

crate::kind_settings::kind_settings!(ConstantTerminationSettings, Termination, "constant");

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

    /// The `always` termination on the context's feature node.
    pub fn from_always(
        _settings: AlwaysTerminationSettings,
        ctx: &ComponentContext,
    ) -> Result<Self> {
        Ok(FixedTermination::always(ctx.input_space.dim()))
    }

    /// The `constant` termination that `settings` describe on the context's feature node, after
    /// checking `p`.
    pub fn from_constant(
        settings: ConstantTerminationSettings,
        ctx: &ComponentContext,
    ) -> Result<Self> {
        Self::constant_as(settings, ctx, ConstantTerminationSettings::KIND)
    }

    fn constant_as(
        settings: ConstantTerminationSettings,
        ctx: &ComponentContext,
        kind: &str,
    ) -> Result<Self> {
        settings.check_as(&ctx.place, kind)?;
        Ok(FixedTermination::constant(
            ctx.input_space.dim(),
            settings.p,
        ))
    }

    /// The untyped `always` factory: the spec object's fields parsed as
    /// [`AlwaysTerminationSettings`].
    pub fn build_always(
        params: &Params<'_>,
        ctx: &ComponentContext,
    ) -> Result<Box<dyn Termination>> {
        Ok(Box::new(Self::from_always(params.parse()?, ctx)?))
    }

    /// The untyped `constant` factory: the spec object's fields parsed as
    /// [`ConstantTerminationSettings`].
    pub fn build_constant(
        params: &Params<'_>,
        ctx: &ComponentContext,
    ) -> Result<Box<dyn Termination>> {
        Ok(Box::new(Self::constant_as(
            params.parse()?,
            ctx,
            params.kind(),
        )?))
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
