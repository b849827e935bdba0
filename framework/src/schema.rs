//! JSON Schemas of specs, assembled from the registry: the model spec's own fields from its
//! struct, and each component object as one of the kinds registered for its family, each kind's
//! fields from its settings struct (see [`crate::settings`]). A plugin kind brings its own
//! schema, or gets one that fixes only its `"type"`.
//!
//! Editors (VS Code, IntelliJ, any JSON-Schema-aware one) check and complete spec files with it;
//! `optinf schema` prints the model and experiment schemas together.

use serde_json::{Map, Value, json};

use crate::registry::{Family, Registry};
use crate::settings::{link_schema, schema_generator, with_type_and_link};
use crate::spec::ModelSpec;

/// The schema of one object of a family: exactly one of its kinds, or a kind of a plugin that
/// the registry has not loaded (a namespaced name `plugin/kind`, whose fields are free: give
/// the plugin to `optinf schema --plugin` for its own schema).
pub fn family_schema<F: Clone>(family: &Family<F>, link: Option<&str>) -> Value {
    let mut kinds: Vec<Value> = family
        .entries()
        .map(|(kind, entry)| match &entry.schema {
            Some(s) => s.clone(),
            None => {
                // A kind without a published schema: its `type` is fixed, its fields are free.
                let mut s = json!({
                    "description": entry.summary,
                    "type": "object",
                    "properties": {},
                });
                with_type_and_link(&mut s, kind, link);
                s
            }
        })
        .collect();
    let mut unloaded = json!({
        "description": "a kind of a plugin not loaded here",
        "type": "object",
        "properties": {"type": {
            "type": "string",
            "pattern": "^[a-z0-9_-]+/[a-z0-9_/-]+$",
            "not": {"enum": family.known()}
        }},
        "required": ["type"],
    });
    if let (Some(link), Some(props)) = (link, unloaded["properties"].as_object_mut()) {
        props.insert(link.into(), link_schema(link));
    }
    kinds.push(unloaded);
    json!({
        "description": format!("A {} object: {{\"type\": kind, ...}} with kind one of {}", family.name(), family.known().join(", ")),
        "oneOf": kinds,
    })
}

/// One object of a family, or a list of them (the per-option form of `termination` and
/// `sub_policy`).
fn one_or_list(schema: Value) -> Value {
    json!({
        "anyOf": [
            schema.clone(),
            {"type": "array", "items": schema, "minItems": 1}
        ]
    })
}

/// The schema of a model spec (or a saved model) whose kinds are those of `registry`.
pub fn model_spec_schema(registry: &Registry) -> Value {
    let mut schema: Value = schema_generator()
        .into_root_schema_for::<ModelSpec>()
        .to_value();
    if let Some(object) = schema.as_object_mut() {
        object.remove("$schema");
        let properties = object
            .entry("properties")
            .or_insert_with(|| json!({}))
            .as_object_mut();
        if let Some(p) = properties {
            set_description_kept(
                p,
                "features",
                json!({
                    "type": "object",
                    "additionalProperties": family_schema(registry.feature_maps(), Some("input")),
                }),
            );
            set_description_kept(
                p,
                "activation",
                family_schema(registry.activations(), Some("features")),
            );
            set_description_kept(
                p,
                "termination",
                one_or_list(family_schema(registry.terminations(), Some("features"))),
            );
            set_description_kept(
                p,
                "sub_policy",
                one_or_list(family_schema(registry.sub_policies(), Some("features"))),
            );
        }
    }
    schema
}

/// Replaces the schema of property `name`, keeping the struct's doc comment as its description.
fn set_description_kept(properties: &mut Map<String, Value>, name: &str, mut schema: Value) {
    let description = properties
        .get(name)
        .and_then(|p| p.get("description"))
        .cloned();
    if let (Some(d), Some(o)) = (description, schema.as_object_mut()) {
        o.insert("description".into(), d);
    }
    properties.insert(name.into(), schema);
}

/// The schema of an environment object (one of the registered kinds).
pub fn environment_schema(registry: &Registry) -> Value {
    family_schema(registry.environments(), None)
}

/// The schema of a weighter object (one of the registered kinds).
pub fn weighter_schema(registry: &Registry) -> Value {
    family_schema(registry.weighters(), None)
}

/// The schema of a feature node's `input` field, for documents that embed one.
pub fn input_schema() -> Value {
    link_schema("input")
}
