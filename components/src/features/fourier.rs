//! `fourier`: the full coupled Fourier basis of order n (Konidaris, Osentoski & Thomas 2011;
//! `docs/algorithms.md#fourier-features`) — the paper's value-function features (Sect. 5.2.2,
//! fifth order).
//!
//! # Scaling
//! Each input is mapped to [0, 1] by the bounds of the input space (or of the optional `scale`
//! field) and clipped: x̄_j = clip((x_j − low_j) / (high_j − low_j), 0, 1). An unbounded input
//! dimension is refused with a spec error asking to bound the space or add a `scale` field.
//! Angles should enter as (sin θ, cos θ) from a `periodic` node, not as the wrapped angle
//! (the wrapped angle jumps by 2π at θ = ±π, which a Fourier basis of it would have to fit).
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
use optinf_framework::space::Space;
use rayon::prelude::*;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use crate::kind_settings::{CheckAs, invalid};
use crate::util::{ScaleSpec, check_input, scaling_bounds};

/// Rows per block of a parallel [`FourierFeatures::transform`](FeatureMap::transform): a block of
/// 256 states at order 3 in three dimensions is 16 384 cosines, enough to outweigh handing the block
/// to another thread.
const PARALLEL_ROWS: usize = 256;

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

/// The settings of a `fourier` feature node:
/// `{"type": "fourier", "input": node, "order": n, ...}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FourierSettings {
    /// The order n of the basis, an integer ≥ 0 (the paper's value features: 5). Required. The
    /// node has (n + 1)^d features (d inputs), at most 100 000.
    pub order: usize,
    /// The box the inputs are scaled from (to [0, 1], then clipped), one interval per input
    /// dimension. Optional: by default the input space's bounds, which must then be finite.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale: Option<ScaleSpec>,
}

impl FourierSettings {
    /// The full basis of order `order` on inputs scaled by the input space's bounds.
    pub fn order(order: usize) -> Self {
        FourierSettings { order, scale: None }
    }
}

impl CheckAs for FourierSettings {
    fn check_as(&self, place: &str, kind: &str) -> Result<(), SpecError> {
        match &self.scale {
            Some(scale) => scale.check(place, kind),
            None => Ok(()),
        }
    }
}

crate::kind_settings::kind_settings!(FourierSettings, FeatureMap, "fourier");

impl FourierFeatures {
    fn from_settings_as(s: FourierSettings, ctx: &FeatureContext, kind: &str) -> Result<Self> {
        s.check_as(&ctx.place, kind)?;
        let d = ctx.input_space.dim();
        let count = s.order.checked_add(1).and_then(|radix| {
            (0..d).try_fold(1usize, |c, _| {
                c.checked_mul(radix).filter(|v| *v <= MAX_FEATURES)
            })
        });
        let Some(count) = count else {
            return Err(invalid(
                &ctx.place,
                kind,
                format!(
                    "order {} on {d} inputs gives (n + 1)^d > {MAX_FEATURES} features; lower the order or the number of inputs",
                    s.order
                ),
            )
            .into());
        };
        let bounds = scaling_bounds(ctx, kind, s.scale.as_ref())?;
        let radix = s.order + 1;
        let mut coefficients = vec![0.0; count * d];
        for i in 0..count {
            let mut rest = i;
            for j in (0..d).rev() {
                coefficients[i * d + j] = (rest % radix) as f64;
                rest /= radix;
            }
        }
        Ok(FourierFeatures {
            place: format!("{} (fourier features)", ctx.place),
            order: s.order,
            scale: s.scale,
            low: bounds.iter().map(|b| b.0).collect(),
            width: bounds.iter().map(|b| b.1 - b.0).collect(),
            coefficients,
            count,
        })
    }

    /// The coefficient vector of feature `i`.
    pub fn coefficients(&self, i: usize) -> &[f64] {
        let d = self.low.len();
        &self.coefficients[i * d..(i + 1) * d]
    }
}

crate::kind_settings::factories!(FourierFeatures, FourierSettings, FeatureContext, FeatureMap);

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
        // Row by row into a row-major buffer (one row per state), in blocks of rows side by side
        // on the caller's thread pool: a row's features depend on its state alone, so the bits
        // do not depend on the blocks or the threads.
        let mut rows = vec![0.0; n * self.count];
        rows.par_chunks_mut(self.count * PARALLEL_ROWS)
            .enumerate()
            .for_each(|(block, out)| {
                let mut x = vec![0.0; d];
                for (r, row) in out.chunks_exact_mut(self.count).enumerate() {
                    let t = block * PARALLEL_ROWS + r;
                    for (j, v) in x.iter_mut().enumerate() {
                        *v = ((input[(t, j)] - self.low[j]) / self.width[j]).clamp(0.0, 1.0);
                    }
                    for (i, f) in row.iter_mut().enumerate() {
                        let c = &self.coefficients[i * d..(i + 1) * d];
                        let dot: f64 = c.iter().zip(&x).map(|(c, x)| c * x).sum();
                        *f = (PI * dot).cos();
                    }
                }
            });
        Ok(DMatrix::from_row_slice(n, self.count, &rows))
    }

    fn to_spec(&self) -> Value {
        let mut v = json!({"order": self.order});
        if let (Some(s), Value::Object(o)) = (&self.scale, &mut v) {
            o.insert("scale".into(), json!({"low": s.low, "high": s.high}));
        }
        v
    }
}
