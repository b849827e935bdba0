//! The JSON Schema of spec files (`optinf schema`) accepts every spec checked into the
//! repository and a saved model, and rejects a misspelt field, an unknown kind and a value out
//! of its range — the mistakes an editor should underline.

#![allow(clippy::unwrap_used)]

use std::path::Path;

use serde_json::{Value, json};

fn schema() -> Value {
    optinf::schema::document(&optinf::registry().unwrap())
}

fn errors(validator: &jsonschema::Validator, doc: &Value) -> Vec<String> {
    validator
        .iter_errors(doc)
        .map(|e| format!("{} at {}", e, e.instance_path()))
        .collect()
}

fn validator() -> jsonschema::Validator {
    jsonschema::validator_for(&schema()).unwrap()
}

fn spec_files() -> Vec<std::path::PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    for dir in ["experiments", "examples"] {
        for entry in std::fs::read_dir(root.join(dir)).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "json") {
                let text = std::fs::read_to_string(&path).unwrap();
                let v: Value = serde_json::from_str(&text).unwrap();
                // Demonstrations files are data, not specs.
                if v.get("format") != Some(&json!("optinf-demonstrations")) {
                    files.push(path);
                }
            }
        }
    }
    files.sort();
    files
}

#[test]
fn every_checked_in_spec_is_valid() {
    let v = validator();
    let files = spec_files();
    assert!(files.len() >= 10, "found only {files:?}");
    let mut bad = Vec::new();
    for f in &files {
        let doc: Value = serde_json::from_str(&std::fs::read_to_string(f).unwrap()).unwrap();
        let errs = errors(&v, &doc);
        if !errs.is_empty() {
            bad.push(format!("{}: {}", f.display(), errs.join("; ")));
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

#[test]
fn a_saved_model_is_valid() {
    let spec: optinf::framework::ModelSpec = serde_json::from_value(json!({
        "options": 2,
        "activation": {"type": "tabular"},
        "termination": {"type": "tabular"},
        "sub_policy": {"type": "categorical"},
        "init": {"type": "perturb"},
        "em": {"iterations": 3}
    }))
    .unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let data = optinf::framework::Dataset::read(root.join("examples/tabular-demos.json")).unwrap();
    let fitted = optinf::fit(&spec, &data).unwrap();
    let saved: Value = serde_json::from_str(&fitted.model.to_json_string()).unwrap();
    assert_eq!(saved["format"], "optinf-model");
    let errs = errors(&validator(), &saved);
    assert!(errs.is_empty(), "{}", errs.join("\n"));
}

#[test]
fn mistakes_are_rejected_where_they_are() {
    let v = validator();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/pendulum-imitation.json");
    let good: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    assert!(errors(&v, &good).is_empty());
    let cases: [(&str, &str, Value); 5] = [
        ("a misspelt top-level field", "/sedes", json!(3)),
        (
            "a misspelt component field",
            "/model/termination/init_porb",
            json!(0.5),
        ),
        ("an unknown kind", "/model/activation/type", json!("sofmax")),
        ("a misspelt EM setting", "/model/em/iters", json!(5)),
        ("zero options", "/model/options", json!(0)),
    ];
    for (what, pointer, value) in cases {
        let mut doc = good.clone();
        let (parent, key) = pointer.rsplit_once('/').unwrap();
        doc.pointer_mut(parent)
            .and_then(Value::as_object_mut)
            .unwrap()
            .insert(key.to_string(), value);
        assert!(
            !errors(&v, &doc).is_empty(),
            "{what} ({pointer}) passed the schema"
        );
    }
}
