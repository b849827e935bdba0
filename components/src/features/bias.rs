//! `bias`: the input columns followed by a constant 1 — "the state observations, using only an
//! additional constant offset" of the paper's sub-policies (Sect. 5.2.2).
//!
//! Output order `[x_1, …, x_d, 1]`, width d + 1; output space: the input's bounds and [1, 1].
//!
//! Spec: `{"type": "bias", "input": node}`.

use nalgebra::DMatrix;
use optinf_framework::component::{FeatureContext, FeatureMap};
use optinf_framework::error::Result;
use optinf_framework::space::Space;
use serde_json::{Value, json};

use crate::util::{check_input, space_bounds};

/// The input with a constant column appended.
#[derive(Debug, Clone, PartialEq)]
pub struct BiasFeatures {
    place: String,
    input_dim: usize,
    output_space: Space,
}

crate::kind_settings::empty_settings!(
    /// The settings of a `bias` feature node, which has no fields:
    /// `{"type": "bias", "input": node}`.
    BiasSettings,
    FeatureMap,
    "bias"
);

impl BiasFeatures {
    fn from_settings_as(
        _settings: BiasSettings,
        ctx: &FeatureContext,
        _kind: &str,
    ) -> Result<Self> {
        let mut bounds = space_bounds(&ctx.input_space);
        bounds.push((1.0, 1.0));
        Ok(BiasFeatures {
            place: format!("{} (bias features)", ctx.place),
            input_dim: ctx.input_space.dim(),
            output_space: Space::boxed(
                bounds.iter().map(|b| b.0).collect(),
                bounds.iter().map(|b| b.1).collect(),
            ),
        })
    }
}

crate::kind_settings::factories!(BiasFeatures, BiasSettings, FeatureContext, FeatureMap);

impl FeatureMap for BiasFeatures {
    fn kind(&self) -> &str {
        "bias"
    }

    fn input_dim(&self) -> usize {
        self.input_dim
    }

    fn output_space(&self) -> Space {
        self.output_space.clone()
    }

    fn transform(&self, input: &DMatrix<f64>) -> Result<DMatrix<f64>> {
        check_input(&self.place, input, self.input_dim)?;
        let d = self.input_dim;
        let mut out = DMatrix::from_element(input.nrows(), d + 1, 1.0);
        out.columns_mut(0, d).copy_from(input);
        Ok(out)
    }

    fn to_spec(&self) -> Value {
        json!({})
    }
}
