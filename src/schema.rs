//! The JSON Schema of optinf's spec files: model specs (and saved models) and experiment specs,
//! made from the same structs that read them and from the kinds of a registry (built-in and
//! plugin). `optinf schema` prints [`document`]; point an editor at it to check and complete
//! spec files.

use optinf_framework::registry::Registry;
use optinf_framework::schema::{environment_schema, model_spec_schema, weighter_schema};
use optinf_framework::settings::schema_generator;
use serde_json::{Value, json};

use crate::experiment::spec::ExperimentSpec;

/// Where the model schema sits in [`document`], for references to it.
const MODEL_REF: &str = "#/$defs/model_spec";

/// The schema of an experiment spec over the kinds of `registry`; its model objects refer to
/// the model schema at `#/$defs/model_spec` of the enclosing document.
pub fn experiment(registry: &Registry) -> Value {
    let mut schema: Value = schema_generator()
        .into_root_schema_for::<ExperimentSpec>()
        .to_value();
    if let Some(o) = schema.as_object_mut() {
        o.remove("$schema");
    }
    let model = json!({"$ref": MODEL_REF});
    let environment = environment_schema(registry);
    let weighter = weighter_schema(registry);
    replace(&mut schema, "/properties/model", model.clone());
    replace(&mut schema, "/properties/environment", environment);
    replace(&mut schema, "/properties/weighter", weighter.clone());
    // The methods of a comparison: the proposed method holds a model and a weighter.
    if let Some(variants) = one_of_pointer(&schema, "/properties/methods")
        .and_then(|p| schema.pointer_mut(&p))
        .and_then(Value::as_array_mut)
    {
        for v in variants {
            if v.pointer("/properties/model").is_some() {
                replace(v, "/properties/model", model.clone());
                replace(v, "/properties/weighter", weighter.clone());
            }
        }
    }
    schema
}

/// The JSON pointer of the `oneOf` list inside the schema at `at` (through `anyOf` and
/// `items` wrappers).
fn one_of_pointer(schema: &Value, at: &str) -> Option<String> {
    let here = schema.pointer(at)?;
    if here.get("oneOf").is_some() {
        return Some(format!("{at}/oneOf"));
    }
    if here.get("items").is_some()
        && let Some(p) = one_of_pointer(schema, &format!("{at}/items"))
    {
        return Some(p);
    }
    let n = here
        .get("anyOf")
        .and_then(Value::as_array)
        .map_or(0, Vec::len);
    (0..n).find_map(|i| one_of_pointer(schema, &format!("{at}/anyOf/{i}")))
}

/// Replaces the schema at `pointer`, keeping its description; the optional form (`null`
/// allowed) of a field that has a default is kept optional.
fn replace(schema: &mut Value, pointer: &str, new: Value) {
    if let Some(slot) = schema.pointer_mut(pointer) {
        let description = slot.get("description").cloned();
        let nullable = slot
            .get("type")
            .and_then(Value::as_array)
            .is_some_and(|t| t.iter().any(|x| x == "null"))
            || slot
                .get("anyOf")
                .and_then(Value::as_array)
                .is_some_and(|l| l.iter().any(|x| x.get("type") == Some(&json!("null"))));
        let mut new = if nullable {
            json!({"anyOf": [new, {"type": "null"}]})
        } else {
            new
        };
        if let (Some(d), Some(o)) = (description, new.as_object_mut()) {
            o.insert("description".into(), d);
        }
        *slot = new;
    }
}

/// One document for both kinds of spec file: a file is valid when it is a model spec (or a
/// saved model) or an experiment spec.
pub fn document(registry: &Registry) -> Value {
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "optinf spec",
        "description": "A model spec or saved model (`optinf fit --spec`, `optinf score --model`), or an experiment spec (`optinf run`).",
        "anyOf": [
            {"$ref": MODEL_REF},
            {"$ref": "#/$defs/experiment_spec"}
        ],
        "$defs": {
            "model_spec": model_spec_schema(registry),
            "experiment_spec": experiment(registry),
        }
    })
}

/// The model spec schema alone, as a document.
pub fn model_document(registry: &Registry) -> Value {
    let mut schema = model_spec_schema(registry);
    if let Some(o) = schema.as_object_mut() {
        o.insert(
            "$schema".into(),
            json!("https://json-schema.org/draft/2020-12/schema"),
        );
    }
    schema
}
