//! The bodies of the fuzz targets (cargo-fuzz, `fuzz_targets/`), as plain functions so that the
//! regression test (`tests/fuzz_regressions.rs`, which includes this file) runs the same code on
//! stable Rust. Included with `#[path]` by both, so the library publishes nothing for fuzzing.
//!
//! Each function takes arbitrary bytes and feeds them through one reader of the library: any
//! [`Error`](optinf::framework::Error) is an acceptable answer to bad input; a panic, a hang or an
//! unbounded allocation is a bug. When the input reads, the function exercises the result a
//! little (E-step on a short trajectory, save → load round trip) and panics when a round trip
//! does not give back what it saved.
//!
//! No function touches the file system or loads a plugin: `plugins` fields are read but never
//! opened, and experiment environments that read a map file are not built.

use std::sync::OnceLock;

use optinf::framework::data::{Actions, Dataset, Trajectory};
use optinf::framework::em::{PreparedData, e_step, most_likely_paths};
use optinf::framework::error::Result;
use optinf::framework::nalgebra::DMatrix;
use optinf::framework::registry::Registry;
use optinf::framework::serde_json::{Value, json};
use optinf::framework::space::Space;
use optinf::framework::{ModelSpec, OptionModel};

/// The built-in registry, built once per process.
fn shared_registry() -> &'static Registry {
    static REGISTRY: OnceLock<Registry> = OnceLock::new();
    REGISTRY.get_or_init(|| match optinf::registry() {
        Ok(r) => r,
        // The built-in kinds register without clashes (tested); an empty registry still fuzzes
        // the parsers.
        Err(_) => Registry::new(),
    })
}

/// The spaces a spec without its own is built against: a small discrete world and a
/// pendulum-like box.
fn default_spaces() -> [(Space, Space); 2] {
    [
        (Space::discrete(4), Space::discrete(3)),
        (
            Space::boxed(vec![-1.0, -1.0, -8.0], vec![1.0, 1.0, 8.0]),
            Space::boxed(vec![-2.0], vec![2.0]),
        ),
    ]
}

/// A value of dimension `j` of `space` near 0 that varies with `t` (inside finite bounds).
fn element(space: &Space, j: usize, t: usize) -> f64 {
    match space {
        Space::Discrete { n } => (t % (*n).max(1)) as f64,
        Space::Box { low, high } => {
            let x = 0.25 * (t as f64) - 0.5;
            let (l, h) = (low[j], high[j]);
            let x = if x < l { l } else { x };
            let x = if x > h { h } else { x };
            if x.is_finite() { x } else { 0.0 }
        }
    }
}

/// A short trajectory of `steps` steps whose states and actions lie in the spaces.
fn trajectory(obs: &Space, act: &Space, steps: usize) -> Result<Trajectory> {
    let states = DMatrix::from_fn(steps, obs.dim(), |t, j| element(obs, j, t));
    let actions = match act {
        Space::Discrete { n } => Actions::Discrete((0..steps).map(|t| t % (*n).max(1)).collect()),
        Space::Box { .. } => Actions::Continuous(DMatrix::from_fn(steps, act.dim(), |t, j| {
            element(act, j, t + 1)
        })),
    };
    Ok(Trajectory::new(states, actions)?)
}

/// Runs the E-step and the Viterbi paths of `model` on `data`; errors are fine.
fn exercise(model: &OptionModel, data: &Dataset) -> Result<()> {
    let prepared = PreparedData::new(model, data)?;
    let estep = e_step(model, &prepared)?;
    let _ = estep.log_likelihood;
    most_likely_paths(model, &prepared)?;
    Ok(())
}

/// Fuzz target `model_spec`: bytes → UTF-8 → model spec JSON → [`OptionModel`] through the
/// built-in registry (against the spec's spaces or, without them, small default spaces). A built
/// model is saved and loaded back, which must give the same saved text, and its E-step runs on a
/// short generated trajectory.
///
/// # Panics
/// When a saved model does not load back to the same text (a bug); never on bad input.
pub fn model_spec(bytes: &[u8]) -> Result<()> {
    let Ok(text) = std::str::from_utf8(bytes) else {
        return Ok(());
    };
    let spec = OptionModel::parse_spec(text, "fuzz")?;
    let registry = shared_registry();
    let mut first_error = None;
    let spaces: Vec<(Option<Space>, Option<Space>)> =
        if spec.observation_space.is_some() && spec.action_space.is_some() {
            vec![(None, None)]
        } else {
            default_spaces()
                .into_iter()
                .map(|(o, a)| (Some(o), Some(a)))
                .collect()
        };
    for (obs, act) in spaces {
        let result = (|| {
            let model = OptionModel::build(&spec, registry, obs.as_ref(), act.as_ref())?;
            round_trip(&model, registry)?;
            let data = Dataset::new(
                model.observation_space().clone(),
                model.action_space().clone(),
                vec![trajectory(
                    model.observation_space(),
                    model.action_space(),
                    6,
                )?],
            )?;
            exercise(&model, &data)
        })();
        match result {
            Ok(()) => return Ok(()),
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    first_error.map_or(Ok(()), Err)
}

/// Saves `model`, loads the text back and checks that saving again gives the same text.
fn round_trip(model: &OptionModel, registry: &Registry) -> Result<()> {
    let saved = model.to_json_string();
    let spec: ModelSpec = OptionModel::parse_spec(&saved, "saved model")
        .unwrap_or_else(|e| panic!("a saved model does not parse: {e}\n{saved}"));
    let back = OptionModel::build(&spec, registry, None, None)
        .unwrap_or_else(|e| panic!("a saved model does not build: {e}\n{saved}"));
    let again = back.to_json_string();
    assert_eq!(saved, again, "save → load → save changed the model");
    Ok(())
}

/// A small two-option model for a data set's spaces, to run the E-step on fuzzed data.
fn model_for(data: &Dataset) -> Result<OptionModel> {
    let obs = data.observation_space();
    let act = data.action_space();
    let spec = if obs.is_discrete() {
        json!({
            "options": 2,
            "activation": {"type": "tabular"},
            "termination": {"type": "tabular", "init_prob": 0.3},
            "sub_policy": if act.is_discrete() {
                json!({"type": "tabular"})
            } else {
                json!({"type": "linear_gaussian"})
            },
            "init": {"type": "none"},
        })
    } else {
        json!({
            "options": 2,
            "features": {"b": {"type": "bias", "input": "state"}},
            "activation": {"type": "softmax", "features": "b"},
            "termination": {"type": "constant", "p": 0.2, "features": "b"},
            "sub_policy": if act.is_discrete() {
                json!({"type": "softmax", "features": "b"})
            } else {
                json!({"type": "linear_gaussian", "features": "b"})
            },
            "init": {"type": "none"},
        })
    };
    let spec: ModelSpec = optinf::framework::serde_json::from_value(spec).map_err(|e| {
        optinf::framework::Error::input("fuzz model", format!("the built-in test spec: {e}"))
    })?;
    OptionModel::for_data(&spec, shared_registry(), data)
}

/// Fuzz target `demonstrations`: bytes → UTF-8 → demonstrations file JSON → validated
/// [`Dataset`]. A data set that reads is written and read back (it must be equal), and the
/// E-step of a small two-option model runs on it.
///
/// # Panics
/// When a data set does not read back equal after writing (a bug); never on bad input.
pub fn demonstrations(bytes: &[u8]) -> Result<()> {
    let Ok(text) = std::str::from_utf8(bytes) else {
        return Ok(());
    };
    let data = Dataset::from_json_str(text, "fuzz")?;
    let written = data.to_json_string();
    let back = Dataset::from_json_str(&written, "written data set")
        .unwrap_or_else(|e| panic!("a written data set does not read: {e}\n{written}"));
    assert_eq!(back, data, "write → read changed the data set");
    let model = model_for(&data)?;
    exercise(&model, &data)
}

/// Fuzz target `experiment_spec`: bytes → UTF-8 → experiment spec JSON (as given and with its
/// quick patch) → validated [`ExperimentSpec`](optinf::experiment::spec::ExperimentSpec) →
/// [`check_spec`](optinf::experiment::check_spec), which expands the sweep variants and builds each
/// variant's environment and model. Specs whose environments (at any depth) name a map file are
/// parsed and validated but not checked, so that the target never reads a file.
pub fn experiment_spec(bytes: &[u8]) -> Result<()> {
    let Ok(text) = std::str::from_utf8(bytes) else {
        return Ok(());
    };
    let mut first_error = None;
    for quick in [false, true] {
        let result = (|| {
            let (spec, value) = optinf::experiment::parse_spec_str(text, "fuzz", quick)?;
            if !mentions_key(&value, "map") {
                optinf::experiment::check_spec(shared_registry(), &spec, &value)?;
            }
            Ok(())
        })();
        if let Err(e) = result {
            first_error.get_or_insert(e);
        }
    }
    first_error.map_or(Ok(()), Err)
}

/// True when `key` is a key of any object inside `value`.
fn mentions_key(value: &Value, key: &str) -> bool {
    match value {
        Value::Object(o) => o.contains_key(key) || o.values().any(|v| mentions_key(v, key)),
        Value::Array(a) => a.iter().any(|v| mentions_key(v, key)),
        _ => false,
    }
}
