//! A fitted model with some of its options removed: the kept options' terminations and
//! sub-policies with their fitted parameters, and a fresh activation over the kept options (the
//! activation's parameters are per option and do not survive a change of K; the next E-step
//! and M-step refit it).

use serde_json::Value;

use crate::component::SampleWeights;
use crate::data::Dataset;
use crate::error::Result;
use crate::model::OptionModel;
use crate::registry::Registry;
use crate::spec::{InitSpec, ModelSpec, OptionCount};

/// The options `keep` (indices of `model`'s, in order) of `model`, with the activation of
/// `spec` (the spec the model was built from) rebuilt for `keep.len()` options.
pub fn keep_options(
    model: &OptionModel,
    spec: &ModelSpec,
    registry: &Registry,
    keep: &[usize],
) -> Result<OptionModel> {
    let mut next = model.to_spec();
    let pick = |list: &Value| match list {
        Value::Array(items) => {
            Value::Array(keep.iter().filter_map(|&o| items.get(o).cloned()).collect())
        }
        other => other.clone(),
    };
    next.termination = pick(&next.termination);
    next.sub_policy = pick(&next.sub_policy);
    next.activation = spec.activation.clone();
    next.options = OptionCount::Fixed(keep.len());
    next.init = InitSpec::None;
    next.fitted = None;
    OptionModel::build(
        &next,
        registry,
        Some(model.observation_space()),
        Some(model.action_space()),
    )
}

/// The options `keep` of `model` as [`keep_options`] gives them, with the activation fitted to
/// the old one conditioned on the kept options, π'(o | s) = π(o | s) / Σ_{o' ∈ keep} π(o' | s)
/// (`docs/algorithms.md#rl-pruning`), over the states of `data`: a learning policy loses its
/// unused options without forgetting when it calls the others. For a tabular activation the fit
/// is the conditional itself on every state that `data` visits.
pub fn restrict_options(
    model: &OptionModel,
    spec: &ModelSpec,
    registry: &Registry,
    keep: &[usize],
    data: &Dataset,
) -> Result<OptionModel> {
    let mut next = keep_options(model, spec, registry, keep)?;
    let (n, width) = (data.total_steps(), model.observation_space().dim());
    if n == 0 {
        return Ok(next);
    }
    let mut states = nalgebra::DMatrix::zeros(n, width);
    let mut row = 0;
    for trajectory in data.trajectories() {
        let s = trajectory.states();
        states.rows_mut(row, s.nrows()).copy_from(s);
        row += s.nrows();
    }
    let states = &states;
    let old = model.features(states)?;
    let log_probs = model
        .activation()
        .component
        .log_probs(old.get(model.activation().node))?;
    let mut targets = nalgebra::DMatrix::zeros(n, keep.len());
    let mut weights = vec![1.0; n];
    for t in 0..n {
        // Shifted by the row's largest kept log-probability, so that tiny probabilities do not
        // underflow before they are normalised.
        let top = keep
            .iter()
            .map(|&o| log_probs[(t, o)])
            .fold(f64::NEG_INFINITY, f64::max);
        if !top.is_finite() {
            weights[t] = 0.0;
            targets.row_mut(t).fill(1.0 / keep.len() as f64);
            continue;
        }
        let total: f64 = keep.iter().map(|&o| (log_probs[(t, o)] - top).exp()).sum();
        for (i, &o) in keep.iter().enumerate() {
            targets[(t, i)] = (log_probs[(t, o)] - top).exp() / total;
        }
    }
    let new = next.features(states)?;
    let node = next.activation().node;
    let mass: f64 = weights.iter().sum();
    next.activation_mut()
        .fit(
            new.get(node),
            &targets,
            SampleWeights::with_mass(&weights, mass),
        )
        .map_err(|e| e.within("activation over the kept options"))?;
    Ok(next)
}
