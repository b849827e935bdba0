//! Small helpers shared by the components: input checks and probability-table validation.

use nalgebra::DMatrix;
use optinf_framework::component::ComponentContext;
use optinf_framework::error::{Error, Result, SpecError};
use optinf_framework::space::Space;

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
    phi.iter()
        .enumerate()
        .map(|(t, &v)| {
            if v.is_finite() && v >= 0.0 && v.fract() == 0.0 && v < n as f64 {
                Ok(v as usize)
            } else {
                Err(Error::input(
                    place,
                    format!("row {t}: state {v} is not an integer in 0..{n}"),
                ))
            }
        })
        .collect()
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

/// Checks a pseudo-count setting.
pub fn check_pseudo_count(place: &str, kind: &str, c: f64) -> Result<()> {
    if c.is_finite() && c >= 0.0 {
        Ok(())
    } else {
        Err(SpecError::InvalidParams {
            place: place.to_string(),
            kind: kind.to_string(),
            message: format!("`pseudo_count` {c} must be a finite number ≥ 0"),
        }
        .into())
    }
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
