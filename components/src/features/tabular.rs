//! `tabular`: the one-hot encoding of a `Discrete(n)` state, φ(s) = e_s ∈ {0,1}^n.

use nalgebra::DMatrix;
use optinf_framework::component::{FeatureContext, FeatureMap};
use optinf_framework::error::{Result, SpecError};
use optinf_framework::space::Space;
use serde_json::{Value, json};

use crate::util::state_indices;

/// One-hot features of a discrete state.
#[derive(Debug, Clone, PartialEq)]
pub struct TabularFeatures {
    n: usize,
}

crate::kind_settings::empty_settings!(
    /// The settings of a `tabular` feature node (the one-hot encoding of a `Discrete(n)` input),
    /// which has no fields: `{"type": "tabular", "input": node}`.
    TabularFeaturesSettings,
    FeatureMap,
    "tabular"
);

impl TabularFeatures {
    /// One-hot features of `Discrete(n)`.
    pub fn new(n: usize) -> Self {
        TabularFeatures { n }
    }

    fn from_settings_as(
        _settings: TabularFeaturesSettings,
        ctx: &FeatureContext,
        kind: &str,
    ) -> Result<Self> {
        match ctx.input_space {
            Space::Discrete { n } => {
                crate::util::check_size(&ctx.place, kind, "one-hot columns", 1, n)?;
                Ok(TabularFeatures::new(n))
            }
            ref other => Err(SpecError::SpaceMismatch {
                place: ctx.place.clone(),
                message: format!(
                    "tabular features one-hot encode a Discrete state, but node `{}` is {}",
                    ctx.input_node,
                    other.describe()
                ),
            }
            .into()),
        }
    }
}

crate::kind_settings::factories!(
    TabularFeatures,
    TabularFeaturesSettings,
    FeatureContext,
    FeatureMap
);

impl FeatureMap for TabularFeatures {
    fn kind(&self) -> &str {
        "tabular"
    }

    fn input_dim(&self) -> usize {
        1
    }

    fn output_space(&self) -> Space {
        Space::boxed(vec![0.0; self.n], vec![1.0; self.n])
    }

    fn transform(&self, input: &DMatrix<f64>) -> Result<DMatrix<f64>> {
        let idx = state_indices("tabular features", input, self.n)?;
        let mut out = DMatrix::zeros(idx.len(), self.n);
        for (t, s) in idx.into_iter().enumerate() {
            out[(t, s)] = 1.0;
        }
        Ok(out)
    }

    fn to_spec(&self) -> Value {
        json!({})
    }
}
