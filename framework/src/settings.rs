//! Typed settings of a kind: the fields of one spec object besides `"type"` and its link into
//! the feature graph, as a Rust struct that reads and writes exactly that JSON.
//!
//! A kind's crate defines one settings struct per kind (`Serialize`, `Deserialize`, `JsonSchema`,
//! `#[serde(deny_unknown_fields)]`), implements [`KindSettings`] for it and registers the kind
//! with a typed registrar method (`registry::Registrar::typed_activation` and its siblings).
//! One struct then serves three readers:
//! * the registry parses a spec object into it and [`check`](KindSettings::check)s it before the
//!   factory runs (invalid settings fail before any work starts, naming the field);
//! * `optinf schema` publishes its JSON Schema, so that editors check and complete spec files;
//! * a Rust user builds a spec from it with the typed builder (`spec::ModelSpec::builder`),
//!   which serialises to the JSON the command line reads: JSON stays the interchange format,
//!   and Rust code gets types.
//!
//! ```
//! use optinf_framework::settings::{family, KindSettings, KindSettingsExt};
//! use optinf_framework::error::SpecError;
//! use schemars::JsonSchema;
//! use serde::{Deserialize, Serialize};
//!
//! /// A constant termination probability.
//! #[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
//! #[serde(deny_unknown_fields)]
//! struct Constant {
//!     /// π(b = 1 | s, ō) for every state.
//!     p: f64,
//! }
//!
//! impl KindSettings for Constant {
//!     type Family = family::Termination;
//!     const KIND: &'static str = "constant";
//!     fn check(&self, place: &str) -> Result<(), SpecError> {
//!         if (0.0..=1.0).contains(&self.p) {
//!             Ok(())
//!         } else {
//!             Err(SpecError::invalid(format!("{place}.p"), "must lie in [0, 1]"))
//!         }
//!     }
//! }
//!
//! let object = Constant { p: 0.1 }.on("state").to_value().unwrap();
//! assert_eq!(object, serde_json::json!({"type": "constant", "features": "state", "p": 0.1}));
//! assert!(Constant { p: 2.0 }.on("state").to_value().is_err());
//! ```

use schemars::JsonSchema;
use schemars::generate::SchemaSettings;
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::{Map, Value, json};

use crate::error::SpecError;

/// A trait family: which spec objects a kind's settings fill.
pub trait Family {
    /// The family's name in messages (`activation`, `feature map`, ...).
    const NAME: &'static str;
    /// The field linking an object of this family to the feature graph: `"features"` for a
    /// component (the node it reads), `"input"` for a feature map (its input node or nodes),
    /// none for environments and weighters.
    const LINK: Option<&'static str>;
}

/// The marker types of the six families.
pub mod family {
    use super::Family;

    macro_rules! family {
        ($(#[$doc:meta])* $name:ident, $label:literal, $link:expr) => {
            $(#[$doc])*
            #[derive(Debug, Clone, Copy)]
            pub struct $name;
            impl Family for $name {
                const NAME: &'static str = $label;
                const LINK: Option<&'static str> = $link;
            }
        };
    }

    family!(
        /// Feature maps φ(s), nodes of the feature graph.
        FeatureMap,
        "feature map",
        Some("input")
    );
    family!(
        /// Activation policies π(o|s).
        Activation,
        "activation",
        Some("features")
    );
    family!(
        /// Termination policies π(b|s,ō).
        Termination,
        "termination",
        Some("features")
    );
    family!(
        /// Sub-policies π(a|s,o).
        SubPolicy,
        "sub_policy",
        Some("features")
    );
    family!(
        /// Environments.
        Environment,
        "environment",
        None
    );
    family!(
        /// RL weighters.
        Weighter,
        "weighter",
        None
    );
}

/// The typed settings of one kind.
pub trait KindSettings: Serialize + DeserializeOwned + JsonSchema {
    /// The family the kind belongs to.
    type Family: Family;
    /// The registered kind name, e.g. `"softmax"`: the spec object's `"type"`.
    const KIND: &'static str;

    /// Checks what serde cannot (ranges, consistency between fields) before anything is built.
    /// `place` names the spec object (`termination[2]`, `features.quad`); an error names the
    /// field and what to write instead.
    fn check(&self, place: &str) -> Result<(), SpecError> {
        let _ = place;
        Ok(())
    }
}

/// The spec object of kind `S`: `{"type": S::KIND, <link>: link, ...settings}`, after
/// [`KindSettings::check`]. `place` names the object in errors.
pub fn spec_object<S: KindSettings>(
    settings: &S,
    link: Option<Value>,
    place: &str,
) -> Result<Value, SpecError> {
    settings.check(place)?;
    let value = serde_json::to_value(settings).map_err(|e| {
        SpecError::invalid(
            place,
            format!("the settings of `{}` do not serialise: {e}", S::KIND),
        )
    })?;
    let mut object = match value {
        Value::Object(o) => o,
        Value::Null => Map::new(),
        other => {
            return Err(SpecError::invalid(
                place,
                format!(
                    "the settings of `{}` serialise to {other}, not to an object of fields",
                    S::KIND
                ),
            ));
        }
    };
    let mut out = Map::new();
    out.insert("type".into(), Value::String(S::KIND.to_string()));
    if let (Some(field), Some(link)) = (S::Family::LINK, link) {
        out.insert(field.to_string(), link);
    }
    out.append(&mut object);
    Ok(Value::Object(out))
}

/// A kind's settings bound to the feature node(s) it reads: one spec object of a model spec.
#[derive(Debug, Clone)]
pub struct Linked<S> {
    settings: S,
    link: Option<Value>,
}

impl<S: KindSettings> Linked<S> {
    /// Settings with no graph link (environments, weighters; or a component reading the raw
    /// state, the default node).
    pub fn unlinked(settings: S) -> Self {
        Linked {
            settings,
            link: None,
        }
    }

    /// The settings.
    pub fn settings(&self) -> &S {
        &self.settings
    }

    /// The spec object, checked; errors name the kind.
    pub fn to_value(&self) -> Result<Value, SpecError> {
        spec_object(&self.settings, self.link.clone(), S::KIND)
    }

    /// The spec object, checked; errors name `place`.
    pub fn to_value_at(&self, place: &str) -> Result<Value, SpecError> {
        spec_object(&self.settings, self.link.clone(), place)
    }
}

/// `.on(node)`: binds settings to the feature node they read.
pub trait KindSettingsExt: KindSettings + Sized {
    /// Reads node `node` (`"state"` is the raw state): `"features"` of a component, `"input"`
    /// of a feature map.
    fn on(self, node: impl Into<String>) -> Linked<Self> {
        Linked {
            settings: self,
            link: Some(Value::String(node.into())),
        }
    }

    /// A feature map reading several nodes, concatenated in this order.
    fn on_nodes(self, nodes: &[&str]) -> Linked<Self> {
        Linked {
            settings: self,
            link: Some(json!(nodes)),
        }
    }
}

impl<S: KindSettings> KindSettingsExt for S {}

/// The generator every schema of the project is made with: draft 2020-12, describing what
/// deserialisation accepts (a field with a default is optional), subschemas inlined so that a
/// kind's schema can be placed anywhere in a larger document.
pub fn schema_generator() -> schemars::SchemaGenerator {
    SchemaSettings::draft2020_12()
        .for_deserialize()
        .with(|s| s.inline_subschemas = true)
        .into_generator()
}

/// The JSON Schema of a spec object of kind `S`: its settings' fields, `"type"` fixed to
/// `S::KIND` and required, and the family's link field.
pub fn object_schema<S: KindSettings>() -> Value {
    let mut schema: Value = schema_generator().into_root_schema_for::<S>().to_value();
    with_type_and_link(&mut schema, S::KIND, S::Family::LINK);
    schema
}

/// Adds `"type": {"const": kind}` (required) and the link field to an object schema, and drops
/// the root-only keywords (`$schema`, `title`) so that it can be embedded.
pub fn with_type_and_link(schema: &mut Value, kind: &str, link: Option<&str>) {
    let Value::Object(object) = schema else {
        return;
    };
    object.remove("$schema");
    object.insert("type".into(), json!("object"));
    let properties = object
        .entry("properties")
        .or_insert_with(|| json!({}))
        .as_object_mut()
        .map(std::mem::take)
        .unwrap_or_default();
    // The kind's own fields, then its `type` and link (replacing any earlier ones: a plugin's
    // schema is made before the host adds the namespace).
    let mut with_type = properties;
    with_type.insert("type".into(), json!({"const": kind}));
    if let Some(link) = link {
        with_type.insert(link.into(), link_schema(link));
    }
    object.insert("properties".into(), Value::Object(with_type));
    let required = object.entry("required").or_insert_with(|| json!([]));
    if let Value::Array(list) = required
        && !list.iter().any(|v| v == "type")
    {
        list.insert(0, json!("type"));
    }
}

/// The schema of a link field: a node name, or (for feature maps) a list of node names.
pub fn link_schema(link: &str) -> Value {
    if link == "input" {
        json!({
            "description": "The input node (\"state\" is the raw state), or a list of nodes concatenated in order.",
            "anyOf": [{"type": "string"}, {"type": "array", "items": {"type": "string"}, "minItems": 1}]
        })
    } else {
        json!({
            "description": "The feature node this component reads (default \"state\", the raw state).",
            "type": "string"
        })
    }
}
