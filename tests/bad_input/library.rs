//! The library catalogue: cases that call the library and check the typed error and its message.
//! Each file of `library/` holds the cases of one kind of input; this file holds the builders
//! that several of them use.

use std::path::PathBuf;

use optinf_framework::{OptionModel, Registry, Space};
use serde_json::{Value, json};

use crate::harness::{LibCase, Res};

mod data;
mod environments;
mod experiments;
mod model_spec;
mod plugins;

/// Every library case, kind by kind.
pub fn cases() -> Vec<LibCase> {
    [
        model_spec::cases(),
        data::cases(),
        environments::cases(),
        plugins::cases(),
        experiments::cases(),
    ]
    .into_iter()
    .flatten()
    .collect()
}

pub fn registry() -> Registry {
    optinf::registry().unwrap()
}

/// A small tabular spec: 2 options on Discrete states and actions.
pub fn base() -> Value {
    json!({
        "options": 2,
        "activation": {"type": "tabular"},
        "termination": {"type": "tabular"},
        "sub_policy": {"type": "categorical"}
    })
}

/// A continuous spec on `Box(2)` states and a `Box(1)` action.
pub fn continuous() -> Value {
    json!({
        "options": 2,
        "activation": {"type": "softmax"},
        "termination": {"type": "logistic"},
        "sub_policy": {"type": "linear_gaussian"}
    })
}

pub fn parse(spec: &Value) -> optinf_framework::Result<optinf_framework::ModelSpec> {
    OptionModel::parse_spec(&spec.to_string(), "spec.json")
}

/// Builds `spec` for Discrete(3) states and Discrete(2) actions.
pub fn build_discrete(spec: Value) -> Res {
    build(spec, Space::discrete(3), Space::discrete(2))
}

pub fn build(spec: Value, obs: Space, act: Space) -> Res {
    let spec = parse(&spec)?;
    OptionModel::build(&spec, &registry(), Some(&obs), Some(&act)).map(|_| ())
}

/// Writes `text` to a fresh file `name` and gives its path.
pub fn file(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("optinf-bad-input-{}-files", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// `v` with the setting at `pointer` set to `value` (its parent must exist).
pub fn with(mut v: Value, pointer: &str, value: Value) -> Value {
    let (parent, key) = pointer.rsplit_once('/').unwrap();
    v.pointer_mut(parent).unwrap()[key] = value;
    v
}

pub fn without(mut v: Value, key: &str) -> Value {
    v.as_object_mut().unwrap().remove(key);
    v
}
