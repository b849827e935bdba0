//! `concat`: the identity map. The feature graph concatenates the columns of a list of inputs
//! (`"input": ["a", "b"]` reads a's columns, then b's), so an identity node names that
//! concatenation; with one input it is a plain alias.
//!
//! Output = input, same width and space (a single discrete input stays discrete).
//!
//! Spec: `{"type": "concat", "input": ["a", "b"]}`.

use nalgebra::DMatrix;
use optinf_framework::component::{FeatureContext, FeatureMap};
use optinf_framework::error::Result;
use optinf_framework::space::Space;
use serde_json::{Value, json};

use crate::util::check_input;

/// The identity feature map.
#[derive(Debug, Clone, PartialEq)]
pub struct ConcatFeatures {
    place: String,
    space: Space,
}

crate::kind_settings::empty_settings!(
    /// The settings of a `concat` feature node, which has no fields:
    /// `{"type": "concat", "input": ["a", "b"]}`.
    ConcatSettings,
    FeatureMap,
    "concat"
);

impl ConcatFeatures {
    fn from_settings_as(
        _settings: ConcatSettings,
        ctx: &FeatureContext,
        _kind: &str,
    ) -> Result<Self> {
        Ok(ConcatFeatures {
            place: format!("{} (concat features)", ctx.place),
            space: ctx.input_space.clone(),
        })
    }
}

crate::kind_settings::factories!(ConcatFeatures, ConcatSettings, FeatureContext, FeatureMap);

impl FeatureMap for ConcatFeatures {
    fn kind(&self) -> &str {
        "concat"
    }

    fn input_dim(&self) -> usize {
        self.space.dim()
    }

    fn output_space(&self) -> Space {
        self.space.clone()
    }

    fn transform(&self, input: &DMatrix<f64>) -> Result<DMatrix<f64>> {
        check_input(&self.place, input, self.input_dim())?;
        if let Space::Discrete { n } = self.space
            && let Some(t) = input
                .iter()
                .position(|v| *v < 0.0 || v.fract() != 0.0 || *v >= n as f64)
        {
            return Err(optinf_framework::Error::input(
                &self.place,
                format!("row {t}: {} is not an element of Discrete({n})", input[t]),
            ));
        }
        Ok(input.clone())
    }

    fn to_spec(&self) -> Value {
        json!({})
    }
}
