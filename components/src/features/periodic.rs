//! `periodic`: chosen angle dimensions become (sin θ, cos θ); the other dimensions pass through.
//!
//! # Output order
//! The input columns in order; angle column j is replaced in place by the two columns
//! `sin x_j, cos x_j`. For the pendulum state (θ, θ̇) with `"dims": [0]` the output is
//! `[sin θ, cos θ, θ̇]`. Width: d + |dims|.
//!
//! Output space: [−1, 1] for the sine and cosine columns, the input's bounds for the others.
//!
//! Spec: `{"type": "periodic", "input": node, "dims": [0]}` (`dims` non-empty, distinct, each
//! below the input width).

use nalgebra::DMatrix;
use optinf_framework::component::{FeatureContext, FeatureMap};
use optinf_framework::error::{Result, SpecError};
use optinf_framework::space::Space;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use crate::kind_settings::{CheckAs, invalid};
use crate::util::{check_input, space_bounds};

/// Sine and cosine of chosen angle dimensions.
#[derive(Debug, Clone, PartialEq)]
pub struct PeriodicFeatures {
    place: String,
    dims: Vec<usize>,
    angle: Vec<bool>,
    output_space: Space,
}

/// The settings of a `periodic` feature node:
/// `{"type": "periodic", "input": node, "dims": [0]}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PeriodicSettings {
    /// The angle dimensions of the input (0-based column indices, angles in radians), each
    /// replaced by its (sin, cos): non-empty, distinct, each below the input width. Required.
    pub dims: Vec<usize>,
}

impl PeriodicSettings {
    /// The angle dimensions `dims`.
    pub fn dims(dims: &[usize]) -> Self {
        PeriodicSettings {
            dims: dims.to_vec(),
        }
    }
}

impl CheckAs for PeriodicSettings {
    fn check_as(&self, place: &str, kind: &str) -> Result<(), SpecError> {
        if self.dims.is_empty() {
            return Err(invalid(
                place,
                kind,
                "`dims` is empty; list the angle dimensions (with no angle use `concat`)".into(),
            ));
        }
        match (1..self.dims.len()).find(|&i| self.dims[..i].contains(&self.dims[i])) {
            Some(i) => Err(invalid(
                place,
                kind,
                format!("`dims` lists {} twice", self.dims[i]),
            )),
            None => Ok(()),
        }
    }
}

crate::kind_settings::kind_settings!(PeriodicSettings, FeatureMap, "periodic");

impl PeriodicFeatures {
    fn from_settings_as(s: PeriodicSettings, ctx: &FeatureContext, kind: &str) -> Result<Self> {
        s.check_as(&ctx.place, kind)?;
        let d = ctx.input_space.dim();
        let mut angle = vec![false; d];
        for &j in &s.dims {
            if j >= d {
                return Err(invalid(
                    &ctx.place,
                    kind,
                    format!(
                        "`dims` lists {j}, but node `{}` has width {d} (dimensions 0..{d})",
                        ctx.input_node
                    ),
                )
                .into());
            }
            angle[j] = true;
        }
        let bounds = space_bounds(&ctx.input_space);
        let (mut low, mut high) = (Vec::new(), Vec::new());
        for (j, (l, h)) in bounds.into_iter().enumerate() {
            if angle[j] {
                low.extend([-1.0, -1.0]);
                high.extend([1.0, 1.0]);
            } else {
                low.push(l);
                high.push(h);
            }
        }
        Ok(PeriodicFeatures {
            place: format!("{} (periodic features)", ctx.place),
            dims: s.dims,
            angle,
            output_space: Space::boxed(low, high),
        })
    }
}

crate::kind_settings::factories!(
    PeriodicFeatures,
    PeriodicSettings,
    FeatureContext,
    FeatureMap
);

impl FeatureMap for PeriodicFeatures {
    fn kind(&self) -> &str {
        "periodic"
    }

    fn input_dim(&self) -> usize {
        self.angle.len()
    }

    fn output_space(&self) -> Space {
        self.output_space.clone()
    }

    fn transform(&self, input: &DMatrix<f64>) -> Result<DMatrix<f64>> {
        check_input(&self.place, input, self.input_dim())?;
        let mut out = DMatrix::zeros(input.nrows(), self.output_space.dim());
        for t in 0..input.nrows() {
            let mut c = 0;
            for (j, is_angle) in self.angle.iter().enumerate() {
                let x = input[(t, j)];
                if *is_angle {
                    out[(t, c)] = x.sin();
                    out[(t, c + 1)] = x.cos();
                    c += 2;
                } else {
                    out[(t, c)] = x;
                    c += 1;
                }
            }
        }
        Ok(out)
    }

    fn to_spec(&self) -> Value {
        json!({"dims": self.dims})
    }
}
