//! How values cross the boundary, written by one side and read by the other: fit reports (with
//! their notes) and RL weights as JSON, actions as numbers and a flag. Host and plugin both link
//! this module, so the two ends of each encoding stand side by side (what only the host reads is
//! compiled with the `host` feature).

use nalgebra::DMatrix;
use serde_json::{Value, json};

use crate::component::{FitNote, FitReport};
use crate::data::{Action, Actions};
use crate::weighter::RlWeights;

/// A fit report as JSON (what a plugin returns from a `fit` call).
pub(super) fn report_to_json(r: &FitReport) -> Value {
    json!({
        "iterations": r.iterations,
        "converged": r.converged,
        "objective": r.objective,
        "kept_parameters": r.kept_parameters,
        "notes": r.notes.iter().map(note_to_json).collect::<Vec<_>>(),
    })
}

/// The fit report of [`report_to_json`]; a missing field takes its default, and a note this
/// host does not know is dropped.
#[cfg(feature = "host")]
pub(super) fn report_from_json(v: &Value) -> FitReport {
    FitReport {
        iterations: v["iterations"].as_u64().unwrap_or(0) as usize,
        converged: v["converged"].as_bool().unwrap_or(false),
        objective: v["objective"].as_f64(),
        kept_parameters: v["kept_parameters"].as_bool().unwrap_or(false),
        notes: v["notes"]
            .as_array()
            .map(|notes| notes.iter().filter_map(note_from_json).collect())
            .unwrap_or_default(),
    }
}

/// A fit note as it crosses the boundary in a fit report's JSON.
fn note_to_json(note: &FitNote) -> Value {
    match note {
        FitNote::VarianceAtFloor {
            raised,
            dims,
            floor,
        } => json!({
            "kind": "variance_at_floor", "raised": raised, "dims": dims, "floor": floor,
        }),
        FitNote::ParameterAtBound {
            parameter,
            raised,
            count,
            bound,
        } => json!({
            "kind": "parameter_at_bound", "parameter": parameter, "raised": raised,
            "count": count, "bound": bound,
        }),
    }
}

/// The fit note of [`note_to_json`]; `None` for a kind this host does not know (a plugin built
/// against a later framework may send more).
#[cfg(feature = "host")]
fn note_from_json(v: &Value) -> Option<FitNote> {
    match v["kind"].as_str()? {
        "variance_at_floor" => Some(FitNote::VarianceAtFloor {
            raised: usize::try_from(v["raised"].as_u64()?).ok()?,
            dims: usize::try_from(v["dims"].as_u64()?).ok()?,
            floor: v["floor"].as_f64()?,
        }),
        "parameter_at_bound" => Some(FitNote::ParameterAtBound {
            parameter: v["parameter"].as_str()?.to_string(),
            raised: usize::try_from(v["raised"].as_u64()?).ok()?,
            count: usize::try_from(v["count"].as_u64()?).ok()?,
            bound: v["bound"].as_f64()?,
        }),
        _ => None,
    }
}

/// RL weights as JSON (log-weights of −∞, a weight of 0, are written `null`).
pub fn weights_to_json(w: &RlWeights) -> Value {
    json!({
        "log_weights": w.log_weights.iter().map(|v| v.iter().map(|x| if x.is_finite() { json!(x) } else { Value::Null }).collect::<Vec<_>>()).collect::<Vec<_>>(),
        "posterior_power": w.posterior_power,
        "diagnostics": w.diagnostics,
    })
}

/// The weights of [`weights_to_json`] (`null` is a log-weight of −∞); `None` for JSON of another
/// shape.
#[cfg(feature = "host")]
pub(super) fn weights_from_json(v: &Value) -> Option<RlWeights> {
    let log_weights = v["log_weights"]
        .as_array()?
        .iter()
        .map(|t| {
            t.as_array().map(|xs| {
                nalgebra::DVector::from_iterator(
                    xs.len(),
                    xs.iter().map(|x| x.as_f64().unwrap_or(f64::NEG_INFINITY)),
                )
            })
        })
        .collect::<Option<Vec<_>>>()?;
    let diagnostics = v["diagnostics"]
        .as_object()
        .map(|o| {
            o.iter()
                .filter_map(|(k, x)| x.as_f64().map(|x| (k.clone(), x)))
                .collect()
        })
        .unwrap_or_default();
    Some(RlWeights {
        log_weights,
        posterior_power: v["posterior_power"].as_f64().unwrap_or(1.0),
        diagnostics,
    })
}

/// An action as numbers and a flag: flag 0 with one value, the index, for a discrete action;
/// flag 1 with the values of a continuous one.
pub(super) fn action_to_wire(action: &Action) -> (Vec<f64>, u32) {
    match action {
        Action::Discrete(a) => (vec![*a as f64], 0),
        Action::Continuous(v) => (v.clone(), 1),
    }
}

/// The action of [`action_to_wire`], refusing a discrete value that is not a whole number ≥ 0.
pub(super) fn action_from_wire(values: &[f64], flag: u32) -> Result<Action, String> {
    if flag == 0 {
        match values {
            [v] if *v >= 0.0 && v.fract() == 0.0 => Ok(Action::Discrete(*v as usize)),
            _ => Err(format!(
                "a discrete action must be one whole number ≥ 0, got {values:?}"
            )),
        }
    } else {
        Ok(Action::Continuous(values.to_vec()))
    }
}

/// Actions as an argument matrix and flag (0 discrete: one column of indices; 1 continuous).
#[cfg(feature = "host")]
pub(super) fn actions_to_wire(actions: &Actions) -> (DMatrix<f64>, u32) {
    match actions {
        Actions::Discrete(v) => (
            DMatrix::from_iterator(v.len(), 1, v.iter().map(|a| *a as f64)),
            0,
        ),
        Actions::Continuous(m) => (m.clone(), 1),
    }
}

/// The actions of [`actions_to_wire`], refusing a discrete value that is not a whole number ≥ 0.
pub(super) fn actions_from_wire(m: DMatrix<f64>, flag: u32) -> Result<Actions, String> {
    if flag == 0 {
        m.iter()
            .map(|v| {
                if *v >= 0.0 && v.fract() == 0.0 && v.is_finite() {
                    Ok(*v as usize)
                } else {
                    Err(format!("discrete action {v} is not a whole number ≥ 0"))
                }
            })
            .collect::<Result<Vec<_>, _>>()
            .map(Actions::Discrete)
    } else {
        Ok(Actions::Continuous(m))
    }
}
