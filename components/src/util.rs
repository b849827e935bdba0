//! Small helpers shared by the components: input checks and probability-table validation.

use nalgebra::DMatrix;
use optinf_framework::component::ComponentContext;
use optinf_framework::error::{Error, Result, SpecError};
use optinf_framework::space::Space;

/// The most parameters (table entries, weights) one component may have: 10⁷ (80 MB of `f64`).
/// A larger table is refused when the component is built, with a spec error naming the component
/// and the sizes, instead of exhausting memory.
pub const MAX_PARAMETERS: usize = 10_000_000;

/// Checks that a component with `rows × cols` parameters stays within [`MAX_PARAMETERS`];
/// `what` describes the table, e.g. `"states × options"`.
pub fn check_size(place: &str, kind: &str, what: &str, rows: usize, cols: usize) -> Result<()> {
    match rows.checked_mul(cols) {
        Some(c) if c <= MAX_PARAMETERS => Ok(()),
        _ => Err(SpecError::InvalidParams {
            place: place.to_string(),
            kind: kind.to_string(),
            message: format!(
                "a table of {rows} × {cols} ({what}) is too large: it exceeds the limit of {MAX_PARAMETERS} parameters per component; use a smaller space or fewer options, or features (e.g. `fourier`) with a softmax or linear component instead of a table"
            ),
        }
        .into()),
    }
}

/// The size n of a component's `Discrete(n)` input node, or a spec error naming the node.
pub fn discrete_input(ctx: &ComponentContext, what: &str) -> Result<usize> {
    match ctx.input_space {
        Space::Discrete { n } => Ok(n),
        ref other => Err(SpecError::SpaceMismatch {
            place: ctx.place.clone(),
            message: format!(
                "a {what} reads a Discrete state, but node `{}` is {}; read `state` of a discrete observation space",
                ctx.input_node,
                other.describe()
            ),
        }
        .into()),
    }
}

/// The state index of every row of a one-column batch of `Discrete(n)` states.
pub fn state_indices(place: &str, phi: &DMatrix<f64>, n: usize) -> Result<Vec<usize>> {
    check_state_indices(place, phi, n)?;
    // The storage as a slice (one column: the rows in order), whose iterator is vectorised;
    // nalgebra's element iterator is not.
    Ok(phi.as_slice().iter().map(|v| *v as usize).collect())
}

/// Checks that a batch is one column of `Discrete(n)` state indices (integers in 0..n), so that
/// `v as usize` is the state of each entry v; errors name `place` and the first bad row.
pub fn check_state_indices(place: &str, phi: &DMatrix<f64>, n: usize) -> Result<()> {
    if phi.ncols() != 1 {
        return Err(Error::input(
            place,
            format!(
                "expects one column of state indices, got width {}",
                phi.ncols()
            ),
        ));
    }
    if phi.nrows() == 0 {
        return Err(Error::input(place, "empty batch: give at least one row"));
    }
    // One branch-free pass over the column (the E-step checks the batch for every tabular
    // component): NaN fails `v >= 0.0` and +∞ fails `v < n`. For v in [0, 2^52), v + 2^52 lies
    // where f64 are 1 apart, so the sum rounds v to an integer and subtracting 2^52 again gives v
    // exactly when v is an integer: three vector operations per entry, where `v as usize` is a
    // scalar conversion with range fix-ups. (n above 2^52 states takes the conversion.) Only on
    // failure is the offending row searched for, with the same test in its plain form.
    const TWO_52: f64 = 4_503_599_627_370_496.0;
    let bound = n as f64;
    let column = phi.as_slice();
    let ok = if bound <= TWO_52 {
        column.iter().fold(true, |ok, &v| {
            ok & (v >= 0.0) & (v < bound) & ((v + TWO_52) - TWO_52 == v)
        })
    } else {
        column.iter().fold(true, |ok, &v| {
            ok & (v >= 0.0 && v < bound && (v as usize) as f64 == v)
        })
    };
    if ok {
        return Ok(());
    }
    let (t, v) = phi
        .iter()
        .copied()
        .enumerate()
        .find(|(_, v)| !(v.is_finite() && *v >= 0.0 && v.fract() == 0.0 && *v < bound))
        .unwrap_or((0, f64::NAN));
    Err(Error::input(
        place,
        format!("row {t}: state {v} is not an integer in 0..{n}"),
    ))
}

/// Checks a saved probability table: `rows` rows of `cols` non-negative entries summing to 1.
pub fn check_table(
    place: &str,
    kind: &str,
    table: &[Vec<f64>],
    rows: usize,
    cols: usize,
) -> Result<()> {
    let bad = |message: String| -> Error {
        SpecError::InvalidParams {
            place: place.to_string(),
            kind: kind.to_string(),
            message,
        }
        .into()
    };
    if table.len() != rows {
        return Err(bad(format!(
            "`probs` has {} rows, expected {rows}",
            table.len()
        )));
    }
    for (i, row) in table.iter().enumerate() {
        if row.len() != cols {
            return Err(bad(format!(
                "`probs` row {i} has {} entries, expected {cols}",
                row.len()
            )));
        }
        if row.iter().any(|p| !(p.is_finite() && *p >= 0.0)) {
            return Err(bad(format!(
                "`probs` row {i} has an entry that is not a probability"
            )));
        }
        let s: f64 = row.iter().sum();
        if (s - 1.0).abs() > 1e-9 {
            return Err(bad(format!("`probs` row {i} sums to {s}, not 1")));
        }
    }
    Ok(())
}

/// The natural log, with log 0 = −∞.
pub fn ln(p: f64) -> f64 {
    if p > 0.0 { p.ln() } else { f64::NEG_INFINITY }
}

/// Sets a flat parameter vector into rows of a table after checking its length and entries.
pub fn set_table(place: &str, table: &mut [Vec<f64>], parameters: &[f64]) -> Result<()> {
    let total: usize = table.iter().map(Vec::len).sum();
    if parameters.len() != total {
        return Err(Error::input(
            place,
            format!("{} parameters given, expected {total}", parameters.len()),
        ));
    }
    if parameters.iter().any(|p| !(p.is_finite() && *p >= 0.0)) {
        return Err(Error::input(
            place,
            "parameters must be finite probabilities",
        ));
    }
    let mut it = parameters.iter();
    for row in table.iter_mut() {
        for v in row.iter_mut() {
            *v = *it.next().unwrap_or(&0.0);
        }
    }
    Ok(())
}

/// A `"scale": {"low": [...], "high": [...]}` field: the box a feature map scales its inputs by,
/// in place of the input space's bounds.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ScaleSpec {
    /// The lower bound of every input dimension, in the input's units: one finite number per
    /// dimension of the input node, each below its `high`.
    pub low: Vec<f64>,
    /// The upper bound of every input dimension, in the input's units: one finite number per
    /// dimension of the input node, each above its `low`.
    pub high: Vec<f64>,
}

impl ScaleSpec {
    /// The box `[low, high]`, one interval per input dimension.
    pub fn new(low: Vec<f64>, high: Vec<f64>) -> Self {
        ScaleSpec { low, high }
    }

    /// Every dimension is a finite interval with low < high (the number of dimensions is
    /// checked against the input node when the feature map is built).
    pub(crate) fn check(&self, place: &str, kind: &str) -> Result<(), SpecError> {
        for (j, (l, h)) in self.low.iter().zip(&self.high).enumerate() {
            if !(l.is_finite() && h.is_finite() && l < h) {
                return Err(crate::kind_settings::invalid(
                    place,
                    kind,
                    format!(
                        "`scale` dimension {j}: [{l}, {h}] must be a finite interval with low < high"
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// The finite `(low, high)` of every input dimension that a scaling feature map uses: the
/// `scale` field if given, the input space's bounds otherwise. Refuses infinite or empty
/// intervals with a spec error that names the node and says how to fix it.
pub fn scaling_bounds(
    ctx: &optinf_framework::component::FeatureContext,
    kind: &str,
    scale: Option<&ScaleSpec>,
) -> Result<Vec<(f64, f64)>> {
    let d = ctx.input_space.dim();
    let invalid = |message: String| -> Error {
        SpecError::InvalidParams {
            place: ctx.place.clone(),
            kind: kind.to_string(),
            message,
        }
        .into()
    };
    match scale {
        Some(s) => {
            if s.low.len() != d || s.high.len() != d {
                return Err(invalid(format!(
                    "`scale` has {} low and {} high bounds, but node `{}` has width {d}",
                    s.low.len(),
                    s.high.len(),
                    ctx.input_node
                )));
            }
            s.check(&ctx.place, kind)?;
            Ok(s.low.iter().copied().zip(s.high.iter().copied()).collect())
        }
        None => {
            let mut out = Vec::with_capacity(d);
            for j in 0..d {
                let (l, h) = ctx
                    .input_space
                    .bounds(j)
                    .unwrap_or((f64::NEG_INFINITY, f64::INFINITY));
                if !(l.is_finite() && h.is_finite()) {
                    return Err(SpecError::invalid(
                        ctx.place.clone(),
                        format!(
                            "{kind} features scale their inputs by the input space's bounds, but dimension {j} of node `{}` is unbounded ([{l}, {h}]); bound the space (e.g. the observation_space's low/high) or add a \"scale\": {{\"low\": [...], \"high\": [...]}} field to this node",
                            ctx.input_node
                        ),
                    )
                    .into());
                }
                if l >= h {
                    return Err(SpecError::invalid(
                        ctx.place.clone(),
                        format!(
                            "{kind} features scale their inputs by the input space's bounds, but dimension {j} of node `{}` has zero width ([{l}, {h}]); add a \"scale\": {{\"low\": [...], \"high\": [...]}} field to this node",
                            ctx.input_node
                        ),
                    )
                    .into());
                }
                out.push((l, h));
            }
            Ok(out)
        }
    }
}

/// The `(low, high)` of every dimension of a space (infinite where unbounded).
pub fn space_bounds(space: &Space) -> Vec<(f64, f64)> {
    (0..space.dim())
        .map(|j| {
            space
                .bounds(j)
                .unwrap_or((f64::NEG_INFINITY, f64::INFINITY))
        })
        .collect()
}

/// Checks a feature batch (width, at least one row, finite), naming `place`.
pub fn check_input(place: &str, input: &DMatrix<f64>, width: usize) -> Result<()> {
    optinf_framework::component::check_features(place, input, width)
}

/// Checks one feature row (width and finiteness), naming `place`.
pub fn check_row(place: &str, row: &[f64], width: usize) -> Result<()> {
    if row.len() != width {
        return Err(Error::input(
            place,
            format!("feature row has width {}, expected {width}", row.len()),
        ));
    }
    if let Some(j) = row.iter().position(|v| !v.is_finite()) {
        return Err(Error::input(
            place,
            format!("feature column {j} is {}; features must be finite", row[j]),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::check_state_indices;
    use nalgebra::DMatrix;

    fn column(values: &[f64]) -> DMatrix<f64> {
        DMatrix::from_column_slice(values.len(), 1, values)
    }

    /// Integers in 0..n (−0 is state 0) pass; every other value fails, and the error names the
    /// first bad row. n above 2^52 takes the conversion path, with the same answers.
    #[test]
    fn state_indices_are_integers_below_n() {
        for n in [7usize, 1 << 53] {
            let bound = n as f64;
            let good = [0.0, -0.0, 1.0, 6.0, 3.0];
            assert!(
                check_state_indices("t", &column(&good), n).is_ok(),
                "n = {n}"
            );
            for bad in [
                -1.0,
                0.5,
                1e-300,
                6.5,
                1.0 + f64::EPSILON,
                f64::NAN,
                f64::INFINITY,
                f64::NEG_INFINITY,
                bound,
                bound + 1.0e3,
            ] {
                let err = check_state_indices("t", &column(&[2.0, bad, 0.5]), n).unwrap_err();
                assert!(err.to_string().contains("row 1"), "n = {n}, {bad}: {err}");
            }
        }
        let big = 4_503_599_627_370_497.0; // 2^52 + 1, an integer
        assert!(check_state_indices("t", &column(&[big]), 1 << 53).is_ok());
    }
}
