//! A fitted model with some of its options removed: the kept options' terminations and
//! sub-policies with their fitted parameters, and a fresh activation over the kept options (the
//! activation's parameters are per option and do not survive a change of K; the next E-step
//! and M-step refit it).

use serde_json::Value;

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
