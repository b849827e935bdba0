//! `fourier`: the full coupled Fourier basis of order n (Konidaris, Osentoski & Thomas 2011;
//! ALGORITHMS §6.1) — the paper's value-function features (Sect. 5.3, fifth order).
//!
//! # Scaling
//! Each input is mapped to [0, 1] by the bounds of the input space (or of the optional `scale`
//! field) and clipped: x̄_j = clip((x_j − low_j) / (high_j − low_j), 0, 1). An unbounded input
//! dimension is refused with a spec error asking to bound the space or add a `scale` field.
//! Angles should enter as (sin θ, cos θ) from a `periodic` node, not as the wrapped angle
//! (ALGORITHMS §6.1 explains the discontinuity at θ = ±π).
//!
//! # Feature order and count
//! φ_c(x̄) = cos(π cᵀx̄) for every coefficient vector c ∈ {0, …, n}^d: (n + 1)^d features,
//! enumerated as a mixed-radix counter with the last dimension fastest — for d = 2:
//! `[0 0], [0 1], …, [0 n], [1 0], [1 1], …, [n n]`. Feature index i has c_j = the j-th digit of i
//! in base n + 1 (most significant first). c = 0 (index 0) is the constant feature 1. The order
//! is fixed because weights are stored by index.
//!
//! Output space: [−1, 1] in every column.
//!
//! Spec: `{"type": "fourier", "input": node, "order": n, "scale": {"low": [...], "high": [...]}}`.

use std::f64::consts::PI;

use nalgebra::DMatrix;
use optinf_framework::component::{FeatureContext, FeatureMap};
use optinf_framework::error::{Result, SpecError};
use optinf_framework::registry::Params;
use optinf_framework::space::Space;
use serde::Deserialize;
use serde_json::{Value, json};

use crate::util::{ScaleSpec, check_input, scaling_bounds};

/// The most features a Fourier node may have.
pub const MAX_FEATURES: usize = 100_000;

/// The full Fourier basis of order n.
#[derive(Debug, Clone, PartialEq)]
pub struct FourierFeatures {
    place: String,
    order: usize,
    scale: Option<ScaleSpec>,
    low: Vec<f64>,
    width: Vec<f64>,
    /// Coefficient vectors, row-major: `count × d`.
    coefficients: Vec<f64>,
    count: usize,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Settings {
    order: usize,
    #[serde(default)]
    scale: Option<ScaleSpec>,
}

impl FourierFeatures {
    /// The registry factory.
    pub fn build(params: &Params<'_>, ctx: &FeatureContext) -> Result<Box<dyn FeatureMap>> {
        let s: Settings = params.parse()?;
        let d = ctx.input_space.dim();
        let count = s.order.checked_add(1).and_then(|radix| {
            (0..d).try_fold(1usize, |c, _| {
                c.checked_mul(radix).filter(|v| *v <= MAX_FEATURES)
            })
        });
        let Some(count) = count else {
            return Err(SpecError::InvalidParams {
                place: ctx.place.clone(),
                kind: params.kind().to_string(),
                message: format!(
                    "order {} on {d} inputs gives (n + 1)^d > {MAX_FEATURES} features; lower the order or the number of inputs",
                    s.order
                ),
            }
            .into());
        };
        let bounds = scaling_bounds(ctx, params.kind(), s.scale.as_ref())?;
        let radix = s.order + 1;
        let mut coefficients = vec![0.0; count * d];
        for i in 0..count {
            let mut rest = i;
            for j in (0..d).rev() {
                coefficients[i * d + j] = (rest % radix) as f64;
                rest /= radix;
            }
        }
        Ok(Box::new(FourierFeatures {
            place: format!("{} (fourier features)", ctx.place),
            order: s.order,
            scale: s.scale,
            low: bounds.iter().map(|b| b.0).collect(),
            width: bounds.iter().map(|b| b.1 - b.0).collect(),
            coefficients,
            count,
        }))
    }

    /// The coefficient vector of feature `i`.
    pub fn coefficients(&self, i: usize) -> &[f64] {
        let d = self.low.len();
        &self.coefficients[i * d..(i + 1) * d]
    }
}

impl FeatureMap for FourierFeatures {
    fn kind(&self) -> &str {
        "fourier"
    }

    fn input_dim(&self) -> usize {
        self.low.len()
    }

    fn output_space(&self) -> Space {
        Space::boxed(vec![-1.0; self.count], vec![1.0; self.count])
    }

    fn transform(&self, input: &DMatrix<f64>) -> Result<DMatrix<f64>> {
        let d = self.input_dim();
        check_input(&self.place, input, d)?;
        let n = input.nrows();
        let mut out = DMatrix::zeros(n, self.count);
        let mut x = vec![0.0; d];
        for t in 0..n {
            for (j, v) in x.iter_mut().enumerate() {
                *v = ((input[(t, j)] - self.low[j]) / self.width[j]).clamp(0.0, 1.0);
            }
            for i in 0..self.count {
                let c = &self.coefficients[i * d..(i + 1) * d];
                let dot: f64 = c.iter().zip(&x).map(|(c, x)| c * x).sum();
                out[(t, i)] = (PI * dot).cos();
            }
        }
        Ok(out)
    }

    fn to_spec(&self) -> Value {
        let mut v = json!({"order": self.order});
        if let (Some(s), Value::Object(o)) = (&self.scale, &mut v) {
            o.insert("scale".into(), json!({"low": s.low, "high": s.high}));
        }
        v
    }
}
