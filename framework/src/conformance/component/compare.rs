//! Comparing and validating outputs: bit equality, relative closeness, finiteness, rows of a
//! log-probability table that sum to one, and the discrete Kullback–Leibler divergence.

use nalgebra::DMatrix;
use serde_json::Value;

pub(super) fn bits_equal(what: &str, a: &[f64], b: &[f64]) -> Result<(), String> {
    if a.len() != b.len() {
        return Err(format!("{what}: {} values vs {}", a.len(), b.len()));
    }
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        if x.to_bits() != y.to_bits() {
            return Err(format!(
                "{what}: value {i} is {x:e} vs {y:e}; expected identical bits"
            ));
        }
    }
    Ok(())
}

pub(super) fn close(what: &str, a: &[f64], b: &[f64], rel: f64) -> Result<f64, String> {
    if a.len() != b.len() {
        return Err(format!("{what}: {} values vs {}", a.len(), b.len()));
    }
    let mut worst: f64 = 0.0;
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        if x == y {
            continue;
        }
        let diff = (x - y).abs();
        let scale = x.abs().max(y.abs()).max(1.0);
        if diff.is_nan() || diff > rel * scale {
            return Err(format!(
                "{what}: value {i} is {x:e} vs {y:e} (difference {diff:e}); expected them within {rel:e} relative"
            ));
        }
        worst = worst.max(diff / scale);
    }
    Ok(worst)
}

pub(super) fn row_of(x: &DMatrix<f64>, t: usize) -> DMatrix<f64> {
    x.rows(t, 1).into_owned()
}

pub(super) fn rows_vec(x: &DMatrix<f64>, t: usize) -> Vec<f64> {
    x.row(t).iter().copied().collect()
}

/// The spec the factory receives when a saved model is read back: `to_spec` through JSON text,
/// without the `type` and graph-link fields the model adds and strips.
pub(super) fn reloaded_spec(spec: &Value, link: &str) -> Result<Value, String> {
    let Value::Object(_) = spec else {
        return Err(format!(
            "to_spec gave {spec}; it must be a JSON object (the model adds \"type\" and \"{link}\" to it)"
        ));
    };
    let text =
        serde_json::to_string(spec).map_err(|e| format!("to_spec is not serialisable: {e}"))?;
    let mut value: Value = serde_json::from_str(&text)
        .map_err(|e| format!("to_spec's JSON text does not parse: {e}"))?;
    if let Value::Object(o) = &mut value {
        o.remove("type");
        o.remove(link);
    }
    Ok(value)
}

/// True when `x` is a number no farther than `tol` from zero.
pub(super) fn within(x: f64, tol: f64) -> bool {
    x.abs() <= tol
}

pub(super) fn check_output_values(what: &str, v: &[f64]) -> Result<(), String> {
    if let Some(i) = v.iter().position(|x| x.is_nan() || *x == f64::INFINITY) {
        return Err(format!(
            "{what}: value {i} is {}; expected a finite number (or −∞ for a log of 0)",
            v[i]
        ));
    }
    Ok(())
}

/// Mean over rows of Σ_o p_o (log p_o − log q_o), from log-probability tables.
pub(super) fn discrete_kl(log_p: &DMatrix<f64>, log_q: &DMatrix<f64>) -> f64 {
    let mut total = 0.0;
    for t in 0..log_p.nrows() {
        for o in 0..log_p.ncols() {
            let lp = log_p[(t, o)];
            let p = lp.exp();
            if p > 0.0 {
                total += p * (lp - log_q[(t, o)]);
            }
        }
    }
    total / log_p.nrows().max(1) as f64
}

pub(super) fn rows_sum_to_one(lp: &DMatrix<f64>) -> Result<String, String> {
    let mut worst: f64 = 0.0;
    for t in 0..lp.nrows() {
        let s: f64 = lp.row(t).iter().map(|v| v.exp()).sum();
        let e = (s - 1.0).abs();
        if e.is_nan() || e > 1e-9 {
            return Err(format!(
                "row {t} of exp(log_probs) sums to {s}; expected 1 (within 1e-9)"
            ));
        }
        worst = worst.max(e);
    }
    Ok(format!("every row sums to 1 (largest error {worst:.1e})"))
}
