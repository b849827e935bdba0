//! `polynomial`: every monomial of total degree ≤ n in the scaled inputs (Sect. 2.2.2, "Feature
//! representations"; degree 2 is the paper's "squared expansion" of the activation and
//! termination features, Sect. 5.1; degree 1 is the raw state plus a constant offset of its
//! sub-policies).
//!
//! # Scaling
//! Each input x_j is mapped to [−1, 1] by the bounds of the input space (or of the optional
//! `scale` field): x̃_j = (x_j − (low_j + high_j)/2) / ((high_j − low_j)/2) (`docs/algorithms.md#polynomial-features`).
//! Inputs outside the bounds are not clipped: they extrapolate. An unbounded input dimension is
//! refused with a spec error asking to bound the space or add
//! `"scale": {"low": [...], "high": [...]}`.
//!
//! # Feature order and count
//! With d inputs and `degree` n, the features are, degree by degree (0, 1, …, n), and within a
//! degree k every multi-index i_1 ≤ i_2 ≤ … ≤ i_k in lexicographic order, the monomial
//! x̃_{i_1} x̃_{i_2} ⋯ x̃_{i_k}. The degree-0 term is the constant 1 (dropped with
//! `"constant": false`). There are C(d + n, n) features with the constant. For d = 2, n = 2:
//! `[1, x̃₁, x̃₂, x̃₁², x̃₁x̃₂, x̃₂²]` (6); for d = 2, n = 3 the cubic terms follow as
//! `x̃₁³, x̃₁²x̃₂, x̃₁x̃₂², x̃₂³` (10 in all).
//!
//! With `"cross_terms": false` only pure powers remain, degree-major:
//! `[1, x̃₁…x̃_d, x̃₁²…x̃_d², …, x̃₁ⁿ…x̃_dⁿ]`, 1 + n·d features.
//!
//! # Output space
//! The box that interval arithmetic gives for every monomial when the inputs range over the
//! input space (for inputs inside the bounds and no `scale`: [−1, 1], the constant [1, 1]).
//!
//! Spec: `{"type": "polynomial", "input": node, "degree": n, "constant": true,
//! "cross_terms": true, "scale": {"low": [...], "high": [...]}}` (all but `degree` optional).

use nalgebra::DMatrix;
use optinf_framework::component::{FeatureContext, FeatureMap};
use optinf_framework::error::{Result, SpecError};
use optinf_framework::space::Space;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use crate::kind_settings::{CheckAs, invalid};
use crate::util::{ScaleSpec, check_input, scaling_bounds, space_bounds};

/// The most features a polynomial node may have.
pub const MAX_FEATURES: usize = 100_000;

/// Polynomial features of degree ≤ n.
#[derive(Debug, Clone, PartialEq)]
pub struct PolynomialFeatures {
    place: String,
    degree: usize,
    constant: bool,
    cross_terms: bool,
    scale: Option<ScaleSpec>,
    centre: Vec<f64>,
    half_width: Vec<f64>,
    /// Every term as (index of its prefix term, the input it multiplies by); the constant is
    /// `None`. Terms are in output order, with the constant first even when it is dropped.
    terms: Vec<Option<(usize, usize)>>,
    output_space: Space,
}

/// The settings of a `polynomial` feature node:
/// `{"type": "polynomial", "input": node, "degree": n, ...}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PolynomialSettings {
    /// The largest total degree n of a monomial, an integer ≥ 0 (2: the paper's squared
    /// expansion; 1: the inputs and a constant). Required. With cross terms the node has
    /// C(d + n, n) features (d inputs), at most 100 000.
    pub degree: usize,
    /// Whether the degree-0 term, the constant 1, is the first feature. Default true.
    #[serde(default = "yes")]
    pub constant: bool,
    /// Whether products of different inputs are features too; without them only the pure
    /// powers remain (1 + n·d features). Default true.
    #[serde(default = "yes")]
    pub cross_terms: bool,
    /// The box the inputs are scaled from (to [−1, 1]), one interval per input dimension.
    /// Optional: by default the input space's bounds, which must then be finite.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale: Option<ScaleSpec>,
}

fn yes() -> bool {
    true
}

impl PolynomialSettings {
    /// All monomials of degree ≤ `degree`, the constant and the cross terms included, on inputs
    /// scaled by the input space's bounds.
    pub fn degree(degree: usize) -> Self {
        PolynomialSettings {
            degree,
            constant: true,
            cross_terms: true,
            scale: None,
        }
    }
}

impl CheckAs for PolynomialSettings {
    fn check_as(&self, place: &str, kind: &str) -> Result<(), SpecError> {
        if self.degree == 0 && !self.constant {
            return Err(invalid(
                place,
                kind,
                "degree 0 without the constant gives no features; raise `degree`".into(),
            ));
        }
        match &self.scale {
            Some(scale) => scale.check(place, kind),
            None => Ok(()),
        }
    }
}

crate::kind_settings::kind_settings!(PolynomialSettings, FeatureMap, "polynomial");

/// C(d + n, n), or `None` past `MAX_FEATURES`.
fn full_count(d: usize, n: usize) -> Option<usize> {
    let mut c: usize = 1;
    for i in 1..=n {
        c = c.checked_mul(d + i)? / i;
        if c > MAX_FEATURES {
            return None;
        }
    }
    Some(c)
}

/// The product of two intervals, with 0 · ∞ = 0.
fn interval_mul(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    let m = |x: f64, y: f64| if x == 0.0 || y == 0.0 { 0.0 } else { x * y };
    let c = [m(a.0, b.0), m(a.0, b.1), m(a.1, b.0), m(a.1, b.1)];
    (
        c.iter().copied().fold(f64::INFINITY, f64::min),
        c.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    )
}

impl PolynomialFeatures {
    fn from_settings_as(s: PolynomialSettings, ctx: &FeatureContext, kind: &str) -> Result<Self> {
        s.check_as(&ctx.place, kind)?;
        let d = ctx.input_space.dim();
        let bad = |message: String| invalid(&ctx.place, kind, message);
        let count = if s.cross_terms {
            full_count(d, s.degree)
        } else {
            s.degree.checked_mul(d).and_then(|v| v.checked_add(1))
        };
        let count = match count {
            Some(c) if c <= MAX_FEATURES => c,
            _ => {
                return Err(bad(format!(
                    "degree {} on {d} inputs gives more than {MAX_FEATURES} features; lower the degree or set \"cross_terms\": false",
                    s.degree
                ))
                .into());
            }
        };
        if count - usize::from(!s.constant) == 0 {
            return Err(bad(
                "degree 0 without the constant gives no features; raise `degree`".into(),
            )
            .into());
        }
        let bounds = scaling_bounds(ctx, kind, s.scale.as_ref())?;
        let centre: Vec<f64> = bounds.iter().map(|(l, h)| (l + h) / 2.0).collect();
        let half_width: Vec<f64> = bounds.iter().map(|(l, h)| (h - l) / 2.0).collect();

        // Enumerate the terms degree by degree, each as a prefix term times one input.
        let mut terms: Vec<Option<(usize, usize)>> = vec![None];
        let mut keys: Vec<Vec<usize>> = vec![Vec::new()];
        let mut previous: Vec<usize> = vec![0]; // terms of the previous degree
        for _ in 1..=s.degree {
            let mut current = Vec::new();
            if s.cross_terms {
                for &p in &previous {
                    let last = keys[p].last().copied().unwrap_or(0);
                    for j in last..d {
                        let mut key = keys[p].clone();
                        key.push(j);
                        current.push(terms.len());
                        terms.push(Some((p, j)));
                        keys.push(key);
                    }
                }
            } else {
                for j in 0..d {
                    let p = if keys[previous[0]].is_empty() {
                        0
                    } else {
                        previous[j]
                    };
                    let mut key = keys[p].clone();
                    key.push(j);
                    current.push(terms.len());
                    terms.push(Some((p, j)));
                    keys.push(key);
                }
            }
            previous = current;
        }
        debug_assert_eq!(terms.len(), count);

        // Output bounds by interval arithmetic over the scaled input space.
        let input_bounds = space_bounds(&ctx.input_space);
        let scaled: Vec<(f64, f64)> = input_bounds
            .iter()
            .enumerate()
            .map(|(j, (l, h))| {
                let a = (l - centre[j]) / half_width[j];
                let b = (h - centre[j]) / half_width[j];
                (a.min(b), a.max(b))
            })
            .collect();
        let mut ranges: Vec<(f64, f64)> = Vec::with_capacity(terms.len());
        for t in &terms {
            ranges.push(match t {
                None => (1.0, 1.0),
                Some((p, j)) => interval_mul(ranges[*p], scaled[*j]),
            });
        }
        let skip = usize::from(!s.constant);
        let output_space = Space::boxed(
            ranges[skip..].iter().map(|r| r.0).collect(),
            ranges[skip..].iter().map(|r| r.1).collect(),
        );
        Ok(PolynomialFeatures {
            place: format!("{} (polynomial features)", ctx.place),
            degree: s.degree,
            constant: s.constant,
            cross_terms: s.cross_terms,
            scale: s.scale,
            centre,
            half_width,
            terms,
            output_space,
        })
    }

    /// The number of features.
    pub fn count(&self) -> usize {
        self.terms.len() - usize::from(!self.constant)
    }
}

crate::kind_settings::factories!(
    PolynomialFeatures,
    PolynomialSettings,
    FeatureContext,
    FeatureMap
);

impl FeatureMap for PolynomialFeatures {
    fn kind(&self) -> &str {
        "polynomial"
    }

    fn input_dim(&self) -> usize {
        self.centre.len()
    }

    fn output_space(&self) -> Space {
        self.output_space.clone()
    }

    fn transform(&self, input: &DMatrix<f64>) -> Result<DMatrix<f64>> {
        check_input(&self.place, input, self.input_dim())?;
        let n = input.nrows();
        let skip = usize::from(!self.constant);
        let mut out = DMatrix::zeros(n, self.count());
        let mut x = vec![0.0; self.input_dim()];
        let mut values = vec![0.0; self.terms.len()];
        for t in 0..n {
            for (j, v) in x.iter_mut().enumerate() {
                *v = (input[(t, j)] - self.centre[j]) / self.half_width[j];
            }
            for (i, term) in self.terms.iter().enumerate() {
                values[i] = match term {
                    None => 1.0,
                    Some((p, j)) => values[*p] * x[*j],
                };
            }
            for (c, v) in values[skip..].iter().enumerate() {
                out[(t, c)] = *v;
            }
        }
        Ok(out)
    }

    fn to_spec(&self) -> Value {
        let mut v = json!({
            "degree": self.degree,
            "constant": self.constant,
            "cross_terms": self.cross_terms,
        });
        if let (Some(s), Value::Object(o)) = (&self.scale, &mut v) {
            o.insert("scale".into(), json!({"low": s.low, "high": s.high}));
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_are_binomial() {
        assert_eq!(full_count(2, 2), Some(6));
        assert_eq!(full_count(3, 2), Some(10));
        assert_eq!(full_count(2, 3), Some(10));
        assert_eq!(full_count(1, 5), Some(6));
        assert_eq!(full_count(4, 0), Some(1));
        assert_eq!(full_count(50, 50), None);
    }
}
