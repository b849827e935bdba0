//! The registry: kind name → factory, one table per trait family.
//!
//! The program owns it. Each built-in crate exposes `register(&mut Registry)`, exactly what a
//! plugin's loader does, so built-ins and plugins take one path. Plugin kinds are namespaced
//! (`name/kind`). A spec names a kind with `"type"`; the factory receives the remaining fields as
//! [`Params`] and its place in the model as a context.
//!
//! Why not `typetag`: its registry is filled per binary at link time and never sees a type from a
//! library opened at run time (typetag issue #94), so plugin kinds would need a second path. One
//! program-owned registry keeps a single path for built-ins and plugins.

use std::collections::BTreeMap;
use std::fmt;
use std::path::PathBuf;
use std::sync::Arc;

use serde::de::DeserializeOwned;
use serde_json::Value;

use crate::component::{
    Activation, ComponentContext, FeatureContext, FeatureMap, SubPolicy, Termination,
};
use crate::env::Environment;
use crate::error::{RegistryError, Result, SpecError};
use crate::settings::{KindSettings, family};
use crate::space::Space;
use crate::weighter::Weighter;

/// The parameters of one spec object (its fields other than `"type"` and the graph link).
#[derive(Debug, Clone, Copy)]
pub struct Params<'a> {
    kind: &'a str,
    place: &'a str,
    value: &'a Value,
}

impl<'a> Params<'a> {
    /// Parameters `value` (a JSON object) of `kind` at `place`.
    pub fn new(kind: &'a str, place: &'a str, value: &'a Value) -> Self {
        Params { kind, place, value }
    }

    /// Deserialises the parameters into a kind's settings struct. Errors name the place, the kind
    /// and the field (`missing field`, `unknown field ... expected one of ...`, wrong types).
    pub fn parse<T: DeserializeOwned>(&self) -> Result<T> {
        let value = if self.value.is_null() {
            Value::Object(Default::default())
        } else {
            self.value.clone()
        };
        crate::io::from_value::<T>(value).map_err(|e| {
            SpecError::InvalidParams {
                place: self.place.to_string(),
                kind: self.kind.to_string(),
                message: e.message_with_field(),
            }
            .into()
        })
    }

    /// The raw JSON object.
    pub fn json(&self) -> &'a Value {
        self.value
    }

    /// The kind.
    pub fn kind(&self) -> &'a str {
        self.kind
    }

    /// The place in the spec.
    pub fn place(&self) -> &'a str {
        self.place
    }
}

/// What an environment factory is told.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EnvironmentContext {
    /// The place in the spec.
    pub place: String,
}

/// What a weighter factory is told.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WeighterContext {
    /// The place in the spec.
    pub place: String,
    /// Number of options K.
    pub options: usize,
    /// The environment's observation space.
    pub observation_space: Space,
    /// The environment's action space.
    pub action_space: Space,
}

/// Builds a feature map.
pub type FeatureFactory =
    Arc<dyn Fn(&Params<'_>, &FeatureContext) -> Result<Box<dyn FeatureMap>> + Send + Sync>;
/// Builds an activation policy.
pub type ActivationFactory =
    Arc<dyn Fn(&Params<'_>, &ComponentContext) -> Result<Box<dyn Activation>> + Send + Sync>;
/// Builds a termination policy.
pub type TerminationFactory =
    Arc<dyn Fn(&Params<'_>, &ComponentContext) -> Result<Box<dyn Termination>> + Send + Sync>;
/// Builds a sub-policy.
pub type SubPolicyFactory =
    Arc<dyn Fn(&Params<'_>, &ComponentContext) -> Result<Box<dyn SubPolicy>> + Send + Sync>;
/// Builds an environment.
pub type EnvironmentFactory =
    Arc<dyn Fn(&Params<'_>, &EnvironmentContext) -> Result<Box<dyn Environment>> + Send + Sync>;
/// Builds a weighter.
pub type WeighterFactory =
    Arc<dyn Fn(&Params<'_>, &WeighterContext) -> Result<Box<dyn Weighter>> + Send + Sync>;

/// Where a kind comes from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Origin {
    /// Compiled into the program by a crate.
    BuiltIn {
        /// The crate, e.g. `optinf-components`.
        crate_name: String,
    },
    /// Loaded from a plugin library.
    Plugin {
        /// The plugin's namespace.
        name: String,
        /// The library file.
        path: PathBuf,
    },
}

impl Origin {
    /// A built-in origin.
    pub fn built_in(crate_name: &str) -> Self {
        Origin::BuiltIn {
            crate_name: crate_name.to_string(),
        }
    }
}

impl fmt::Display for Origin {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Origin::BuiltIn { crate_name } => write!(f, "built-in ({crate_name})"),
            Origin::Plugin { name, path } => write!(f, "plugin `{name}` ({})", path.display()),
        }
    }
}

/// One registered kind.
pub struct Entry<F> {
    /// The factory.
    pub factory: F,
    /// Where it comes from.
    pub origin: Origin,
    /// One line saying what it is.
    pub summary: String,
    /// The JSON Schema of the kind's spec object, when the kind publishes one (every built-in
    /// kind does, from its [`KindSettings`]; a plugin kind may).
    pub schema: Option<Value>,
}

/// The kinds of one trait family.
pub struct Family<F> {
    name: &'static str,
    entries: BTreeMap<String, Entry<F>>,
}

impl<F: Clone> Family<F> {
    fn new(name: &'static str) -> Self {
        Family {
            name,
            entries: BTreeMap::new(),
        }
    }

    fn insert(&mut self, kind: String, entry: Entry<F>) -> Result<(), RegistryError> {
        if let Some(existing) = self.entries.get(&kind) {
            return Err(RegistryError::DuplicateKind {
                family: self.name,
                kind,
                existing: existing.origin.to_string(),
            });
        }
        self.entries.insert(kind, entry);
        Ok(())
    }

    fn get(&self, kind: &str) -> Result<&Entry<F>, RegistryError> {
        self.entries
            .get(kind)
            .ok_or_else(|| RegistryError::UnknownKind {
                place: String::new(),
                family: self.name,
                kind: kind.to_string(),
                known: self.known(),
            })
    }

    /// The registered kind names, sorted.
    pub fn known(&self) -> Vec<String> {
        self.entries.keys().cloned().collect()
    }

    /// The entries, sorted by kind.
    pub fn entries(&self) -> impl Iterator<Item = (&String, &Entry<F>)> {
        self.entries.iter()
    }

    /// The family's name.
    pub fn name(&self) -> &'static str {
        self.name
    }

    fn set_schema(&mut self, kind: &str, schema: Value) -> Result<(), RegistryError> {
        let known = self.known();
        let entry = self
            .entries
            .get_mut(kind)
            .ok_or_else(|| RegistryError::UnknownKind {
                place: "schema".into(),
                family: self.name,
                kind: kind.to_string(),
                known,
            })?;
        entry.schema = Some(schema);
        Ok(())
    }
}

/// A registered kind, for listings.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KindInfo {
    /// The family (`feature map`, `activation`, ...).
    pub family: &'static str,
    /// The kind name.
    pub kind: String,
    /// Where it comes from.
    pub origin: Origin,
    /// One line saying what it is.
    pub summary: String,
}

/// Kind → factory tables for every trait family.
pub struct Registry {
    feature_maps: Family<FeatureFactory>,
    activations: Family<ActivationFactory>,
    terminations: Family<TerminationFactory>,
    sub_policies: Family<SubPolicyFactory>,
    environments: Family<EnvironmentFactory>,
    weighters: Family<WeighterFactory>,
}

impl Default for Registry {
    fn default() -> Self {
        Registry::new()
    }
}

impl fmt::Debug for Registry {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Registry")
            .field("feature_maps", &self.feature_maps.known())
            .field("activations", &self.activations.known())
            .field("terminations", &self.terminations.known())
            .field("sub_policies", &self.sub_policies.known())
            .field("environments", &self.environments.known())
            .field("weighters", &self.weighters.known())
            .finish()
    }
}

fn check_name(kind: &str) -> Result<(), RegistryError> {
    let valid = !kind.is_empty()
        && kind.chars().all(|c| {
            c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_' || c == '-' || c == '/'
        });
    if valid {
        Ok(())
    } else {
        Err(RegistryError::InvalidName {
            kind: kind.to_string(),
            reason:
                "use lower-case letters, digits, `_` and `-` (and `/` after a plugin namespace)"
                    .into(),
        })
    }
}

macro_rules! build_fn {
    ($fn_name:ident, $family:ident, $trait_obj:ty, $ctx:ty) => {
        /// Builds an object of `kind` from its parameters.
        pub fn $fn_name(&self, kind: &str, params: &Value, ctx: &$ctx) -> Result<$trait_obj> {
            let place = ctx.place.clone();
            let entry = self.$family.get(kind).map_err(|e| match e {
                RegistryError::UnknownKind {
                    family,
                    kind,
                    known,
                    ..
                } => RegistryError::UnknownKind {
                    place: place.clone(),
                    family,
                    kind,
                    known,
                },
                other => other,
            })?;
            (entry.factory)(&Params::new(kind, &place, params), ctx)
        }
    };
}

impl Registry {
    /// An empty registry.
    pub fn new() -> Self {
        Registry {
            feature_maps: Family::new("feature map"),
            activations: Family::new("activation"),
            terminations: Family::new("termination"),
            sub_policies: Family::new("sub_policy"),
            environments: Family::new("environment"),
            weighters: Family::new("weighter"),
        }
    }

    /// A registrar that records `origin` for every kind it adds.
    pub fn registrar(&mut self, origin: Origin) -> Registrar<'_> {
        let namespace = match &origin {
            Origin::Plugin { name, .. } => Some(name.clone()),
            Origin::BuiltIn { .. } => None,
        };
        Registrar {
            registry: self,
            origin,
            namespace,
        }
    }

    build_fn!(
        build_feature_map,
        feature_maps,
        Box<dyn FeatureMap>,
        FeatureContext
    );
    build_fn!(
        build_activation,
        activations,
        Box<dyn Activation>,
        ComponentContext
    );
    build_fn!(
        build_termination,
        terminations,
        Box<dyn Termination>,
        ComponentContext
    );
    build_fn!(
        build_sub_policy,
        sub_policies,
        Box<dyn SubPolicy>,
        ComponentContext
    );
    build_fn!(
        build_environment,
        environments,
        Box<dyn Environment>,
        EnvironmentContext
    );
    build_fn!(
        build_weighter,
        weighters,
        Box<dyn Weighter>,
        WeighterContext
    );

    /// The feature-map kinds.
    pub fn feature_maps(&self) -> &Family<FeatureFactory> {
        &self.feature_maps
    }
    /// The activation kinds.
    pub fn activations(&self) -> &Family<ActivationFactory> {
        &self.activations
    }
    /// The termination kinds.
    pub fn terminations(&self) -> &Family<TerminationFactory> {
        &self.terminations
    }
    /// The sub-policy kinds.
    pub fn sub_policies(&self) -> &Family<SubPolicyFactory> {
        &self.sub_policies
    }
    /// The environment kinds.
    pub fn environments(&self) -> &Family<EnvironmentFactory> {
        &self.environments
    }
    /// The weighter kinds.
    pub fn weighters(&self) -> &Family<WeighterFactory> {
        &self.weighters
    }

    /// Every registered kind, family by family.
    pub fn kinds(&self) -> Vec<KindInfo> {
        fn collect<F: Clone>(f: &Family<F>, out: &mut Vec<KindInfo>) {
            for (k, e) in f.entries() {
                out.push(KindInfo {
                    family: f.name(),
                    kind: k.clone(),
                    origin: e.origin.clone(),
                    summary: e.summary.clone(),
                });
            }
        }
        let mut out = Vec::new();
        collect(&self.feature_maps, &mut out);
        collect(&self.activations, &mut out);
        collect(&self.terminations, &mut out);
        collect(&self.sub_policies, &mut out);
        collect(&self.environments, &mut out);
        collect(&self.weighters, &mut out);
        out
    }
}

/// Adds kinds to a registry under one origin (and, for plugins, one namespace).
pub struct Registrar<'r> {
    registry: &'r mut Registry,
    origin: Origin,
    namespace: Option<String>,
}

macro_rules! register_fn {
    ($fn_name:ident, $family:ident, $trait_obj:ty, $ctx:ty) => {
        /// Registers `kind` (prefixed `namespace/` for a plugin) with a one-line summary.
        pub fn $fn_name(
            &mut self,
            kind: &str,
            summary: &str,
            factory: impl Fn(&Params<'_>, &$ctx) -> Result<$trait_obj> + Send + Sync + 'static,
        ) -> Result<(), RegistryError> {
            let name = self.full_name(kind)?;
            self.registry.$family.insert(
                name,
                Entry {
                    factory: Arc::new(factory),
                    origin: self.origin.clone(),
                    summary: summary.to_string(),
                    schema: None,
                },
            )
        }
    };
}

macro_rules! typed_register_fn {
    ($fn_name:ident, $untyped:ident, $family:ident, $marker:ty, $trait_obj:ty, $ctx:ty) => {
        /// Registers the kind `S::KIND` (prefixed `namespace/` for a plugin) with a one-line
        /// summary and the JSON Schema of its settings. The registry parses each spec object
        /// into `S` (errors name the place and the field), runs [`KindSettings::check`], then
        /// calls `factory`.
        pub fn $fn_name<S>(
            &mut self,
            summary: &str,
            factory: impl Fn(S, &$ctx) -> Result<$trait_obj> + Send + Sync + 'static,
        ) -> Result<(), RegistryError>
        where
            S: KindSettings<Family = $marker>,
        {
            self.$untyped(S::KIND, summary, move |params, ctx| {
                let settings: S = params.parse()?;
                settings.check(params.place())?;
                factory(settings, ctx)
            })?;
            let name = self.full_name(S::KIND)?;
            let mut schema = crate::settings::object_schema::<S>();
            crate::settings::with_type_and_link(
                &mut schema,
                &name,
                <$marker as crate::settings::Family>::LINK,
            );
            self.registry.$family.set_schema(&name, schema)
        }
    };
}

impl Registrar<'_> {
    fn full_name(&self, kind: &str) -> Result<String, RegistryError> {
        check_name(kind)?;
        Ok(match &self.namespace {
            Some(ns) => format!("{ns}/{kind}"),
            None => kind.to_string(),
        })
    }

    register_fn!(
        feature_map,
        feature_maps,
        Box<dyn FeatureMap>,
        FeatureContext
    );
    register_fn!(
        activation,
        activations,
        Box<dyn Activation>,
        ComponentContext
    );
    register_fn!(
        termination,
        terminations,
        Box<dyn Termination>,
        ComponentContext
    );
    register_fn!(
        sub_policy,
        sub_policies,
        Box<dyn SubPolicy>,
        ComponentContext
    );
    register_fn!(
        environment,
        environments,
        Box<dyn Environment>,
        EnvironmentContext
    );
    register_fn!(weighter, weighters, Box<dyn Weighter>, WeighterContext);

    typed_register_fn!(
        typed_feature_map,
        feature_map,
        feature_maps,
        family::FeatureMap,
        Box<dyn FeatureMap>,
        FeatureContext
    );
    typed_register_fn!(
        typed_activation,
        activation,
        activations,
        family::Activation,
        Box<dyn Activation>,
        ComponentContext
    );
    typed_register_fn!(
        typed_termination,
        termination,
        terminations,
        family::Termination,
        Box<dyn Termination>,
        ComponentContext
    );
    typed_register_fn!(
        typed_sub_policy,
        sub_policy,
        sub_policies,
        family::SubPolicy,
        Box<dyn SubPolicy>,
        ComponentContext
    );
    typed_register_fn!(
        typed_environment,
        environment,
        environments,
        family::Environment,
        Box<dyn Environment>,
        EnvironmentContext
    );
    typed_register_fn!(
        typed_weighter,
        weighter,
        weighters,
        family::Weighter,
        Box<dyn Weighter>,
        WeighterContext
    );

    /// Attaches a JSON Schema to a kind registered through this registrar (`kind` without the
    /// namespace), e.g. one a plugin declares for its own kind. `family` is a family's name
    /// (`feature map`, `activation`, `termination`, `sub_policy`, `environment`, `weighter`).
    pub fn schema(
        &mut self,
        family: &str,
        kind: &str,
        mut schema: Value,
    ) -> Result<(), RegistryError> {
        let name = self.full_name(kind)?;
        let link = match family {
            "feature map" => Some("input"),
            "activation" | "termination" | "sub_policy" => Some("features"),
            _ => None,
        };
        crate::settings::with_type_and_link(&mut schema, &name, link);
        let r = &mut *self.registry;
        match family {
            "feature map" => r.feature_maps.set_schema(&name, schema),
            "activation" => r.activations.set_schema(&name, schema),
            "termination" => r.terminations.set_schema(&name, schema),
            "sub_policy" => r.sub_policies.set_schema(&name, schema),
            "environment" => r.environments.set_schema(&name, schema),
            "weighter" => r.weighters.set_schema(&name, schema),
            other => Err(RegistryError::UnknownKind {
                place: "schema".into(),
                family: "family",
                kind: other.to_string(),
                known: [
                    "feature map",
                    "activation",
                    "termination",
                    "sub_policy",
                    "environment",
                    "weighter",
                ]
                .map(String::from)
                .to_vec(),
            }),
        }
    }
}

/// Splits a spec object into its kind and its remaining fields, dropping the graph link field
/// (`link`, e.g. `"features"` or `"input"`). Errors name `place` and list the family's kinds.
pub fn split_kind<F: Clone>(
    spec: &Value,
    place: &str,
    family: &Family<F>,
    link: Option<&str>,
) -> Result<(String, Value)> {
    let obj = spec.as_object().ok_or_else(|| SpecError::Invalid {
        place: place.to_string(),
        message: format!(
            "expected an object like {{\"type\": \"{}\", ...}}, found {}",
            family.known().first().map(String::as_str).unwrap_or("kind"),
            spec
        ),
    })?;
    let kind = match obj.get("type") {
        Some(Value::String(s)) => s.clone(),
        Some(other) => {
            return Err(SpecError::Invalid {
                place: place.to_string(),
                message: format!(
                    "\"type\" must be a string naming a {} kind, found {other}",
                    family.name()
                ),
            }
            .into());
        }
        None => {
            return Err(RegistryError::MissingType {
                place: place.to_string(),
                family: family.name(),
                known: family.known(),
            }
            .into());
        }
    };
    let mut rest = obj.clone();
    rest.remove("type");
    if let Some(link) = link {
        rest.remove(link);
    }
    Ok((kind, Value::Object(rest)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::Error;

    #[test]
    fn unknown_and_duplicate_kinds_are_typed_errors_listing_the_known_ones() {
        let mut reg = Registry::new();
        let mut r = reg.registrar(Origin::built_in("test"));
        r.environment("grid", "a grid", |p, _| {
            Err(crate::error::Error::input(p.place(), "not built"))
        })
        .unwrap();
        let dup = r
            .environment("grid", "again", |p, _| {
                Err(crate::error::Error::input(p.place(), "x"))
            })
            .unwrap_err();
        assert!(matches!(dup, RegistryError::DuplicateKind { .. }));
        assert!(dup.to_string().contains("built-in (test)"), "{dup}");
        let ctx = EnvironmentContext {
            place: "env".into(),
        };
        let err = reg
            .build_environment("gird", &Value::Null, &ctx)
            .unwrap_err();
        match err {
            Error::Registry(RegistryError::UnknownKind { kind, known, .. }) => {
                assert_eq!(kind, "gird");
                assert_eq!(known, vec!["grid".to_string()]);
            }
            other => panic!("unexpected {other}"),
        }
    }

    #[test]
    fn plugin_kinds_are_namespaced() {
        let mut reg = Registry::new();
        let mut r = reg.registrar(Origin::Plugin {
            name: "cartpole".into(),
            path: "libcartpole.so".into(),
        });
        r.environment("swingup", "s", |p, _| {
            Err(crate::error::Error::input(p.place(), "x"))
        })
        .unwrap();
        assert_eq!(
            reg.environments().known(),
            vec!["cartpole/swingup".to_string()]
        );
        assert!(matches!(
            reg.registrar(Origin::built_in("x"))
                .environment("Bad Name", "", |p, _| Err(crate::error::Error::input(
                    p.place(),
                    "x"
                ))),
            Err(RegistryError::InvalidName { .. })
        ));
    }

    #[test]
    fn params_errors_name_the_field() {
        #[derive(serde::Deserialize, Debug)]
        #[serde(deny_unknown_fields)]
        #[allow(dead_code)]
        struct P {
            degree: usize,
        }
        let v: Value = serde_json::json!({"degre": 2});
        let e = Params::new("polynomial", "features.quad", &v)
            .parse::<P>()
            .unwrap_err();
        let s = e.to_string();
        assert!(
            s.contains("features.quad")
                && s.contains("unknown field `degre`")
                && s.contains("degree"),
            "{s}"
        );
        let v: Value = serde_json::json!({"degree": "two"});
        let s = Params::new("polynomial", "features.quad", &v)
            .parse::<P>()
            .unwrap_err()
            .to_string();
        assert!(
            s.contains("field `degree`") && s.contains("invalid type"),
            "{s}"
        );
    }
}
