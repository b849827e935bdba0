//! The typed builder of a [`ModelSpec`]: kinds' settings structs in, the spec that the command
//! line reads out.
//!
//! Unchecked settings become a checked spec in one place, [`ModelSpecBuilder::build`]: every
//! component's [`KindSettings::check`], the number of options, the EM and initialisation
//! settings, and every link to a feature node are checked there, before anything is built or
//! fitted. The result serialises to the same JSON as a hand-written spec file, so JSON stays the
//! interchange format.
//!
//! ```
//! use optinf_framework::spec::{EmSpec, InitSpec, ModelSpec};
//! # use optinf_framework::settings::{family, KindSettings, KindSettingsExt};
//! # #[derive(serde::Serialize, serde::Deserialize, schemars::JsonSchema, Default)]
//! # struct Uniform {}
//! # impl KindSettings for Uniform { type Family = family::Activation; const KIND: &'static str = "uniform"; }
//! # #[derive(serde::Serialize, serde::Deserialize, schemars::JsonSchema, Default)]
//! # struct Always {}
//! # impl KindSettings for Always { type Family = family::Termination; const KIND: &'static str = "always"; }
//! # #[derive(serde::Serialize, serde::Deserialize, schemars::JsonSchema, Default)]
//! # struct Categorical {}
//! # impl KindSettings for Categorical { type Family = family::SubPolicy; const KIND: &'static str = "categorical"; }
//! let spec = ModelSpec::builder()
//!     .options(2)
//!     .activation(Uniform::default())
//!     .termination(Always::default())
//!     .sub_policy(Categorical::default().on("state"))
//!     .init(InitSpec::Perturb { scale: 0.5 })
//!     .em(EmSpec { iterations: 20, ..EmSpec::default() })
//!     .build()
//!     .unwrap();
//! assert_eq!(spec.sub_policy["type"], "categorical");
//! assert!(ModelSpec::builder().options(0).build().is_err());
//! ```

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde_json::Value;

use super::{AutoOptions, EmSpec, InitSpec, MAX_OPTIONS, ModelSpec, OptionCount};
use crate::error::SpecError;
use crate::settings::{KindSettings, Linked, family};
use crate::space::Space;

/// The node every model has: the raw state.
const STATE: &str = "state";

/// Builds a [`ModelSpec`] from typed settings (see the module docs).
#[derive(Debug, Clone, Default)]
#[must_use]
pub struct ModelSpecBuilder {
    options: Option<OptionCount>,
    seed: u64,
    observation_space: Option<Space>,
    action_space: Option<Space>,
    plugins: Vec<PathBuf>,
    features: BTreeMap<String, Value>,
    activation: Option<Value>,
    termination: Option<Value>,
    sub_policy: Option<Value>,
    init: InitSpec,
    em: EmSpec,
    /// The first error met while adding settings, reported by `build`.
    error: Option<SpecError>,
}

impl ModelSpec {
    /// A typed builder of a model spec.
    pub fn builder() -> ModelSpecBuilder {
        ModelSpecBuilder::default()
    }
}

impl ModelSpecBuilder {
    /// The object, or `None` after keeping its error (the first one) for `build`.
    fn record(&mut self, object: Result<Value, SpecError>) -> Option<Value> {
        match object {
            Ok(v) => Some(v),
            Err(e) => {
                self.error.get_or_insert(e);
                None
            }
        }
    }

    /// The number of options K.
    pub fn options(mut self, options: usize) -> Self {
        self.options = Some(OptionCount::Fixed(options));
        self
    }

    /// A number of options chosen from the data (`"options": {"auto": {...}}`).
    pub fn auto_options(mut self, auto: AutoOptions) -> Self {
        self.options = Some(OptionCount::Auto { auto });
        self
    }

    /// The seed of the initialisation (and of anything else random in fitting).
    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    /// The observation and action spaces (otherwise taken from the data or the environment).
    pub fn spaces(mut self, observation: Space, action: Space) -> Self {
        self.observation_space = Some(observation);
        self.action_space = Some(action);
        self
    }

    /// A plugin library to load before building (it runs the library's code).
    pub fn plugin(mut self, path: impl Into<PathBuf>) -> Self {
        self.plugins.push(path.into());
        self
    }

    /// A named feature node φ, e.g. `.feature("quad", Polynomial { degree: 2 }.on("state"))`.
    pub fn feature<S: KindSettings<Family = family::FeatureMap>>(
        mut self,
        name: &str,
        map: Linked<S>,
    ) -> Self {
        let place = format!("features.{name}");
        if let Some(v) = self.record(map.to_value_at(&place)) {
            self.features.insert(name.to_string(), v);
        }
        self
    }

    /// A named feature node given as a JSON object (a plugin kind without typed settings).
    pub fn feature_json(mut self, name: &str, object: Value) -> Self {
        self.features.insert(name.to_string(), object);
        self
    }

    /// The activation policy π(o|s).
    pub fn activation<S: KindSettings<Family = family::Activation>>(
        mut self,
        activation: impl Into<Linked<S>>,
    ) -> Self {
        self.activation = self.record(activation.into().to_value_at("activation"));
        self
    }

    /// The activation policy as a JSON object.
    pub fn activation_json(mut self, object: Value) -> Self {
        self.activation = Some(object);
        self
    }

    /// The termination policy π(b|s,ō), the same kind and settings for every option.
    pub fn termination<S: KindSettings<Family = family::Termination>>(
        mut self,
        termination: impl Into<Linked<S>>,
    ) -> Self {
        self.termination = self.record(termination.into().to_value_at("termination"));
        self
    }

    /// The termination policy as a JSON object (a template) or a list of K objects.
    pub fn termination_json(mut self, object: Value) -> Self {
        self.termination = Some(object);
        self
    }

    /// The sub-policy π(a|s,o), the same kind and settings for every option.
    pub fn sub_policy<S: KindSettings<Family = family::SubPolicy>>(
        mut self,
        sub_policy: impl Into<Linked<S>>,
    ) -> Self {
        self.sub_policy = self.record(sub_policy.into().to_value_at("sub_policy"));
        self
    }

    /// The sub-policy as a JSON object (a template) or a list of K objects.
    pub fn sub_policy_json(mut self, object: Value) -> Self {
        self.sub_policy = Some(object);
        self
    }

    /// How options are initialised before the first E-step.
    pub fn init(mut self, init: InitSpec) -> Self {
        self.init = init;
        self
    }

    /// The EM settings.
    pub fn em(mut self, em: EmSpec) -> Self {
        self.em = em;
        self
    }

    /// Checks everything and gives the spec: the first invalid setting, a missing component, a
    /// number of options outside 1 ..= [`MAX_OPTIONS`], or a link to a feature node that is
    /// not defined is an error naming the place.
    pub fn build(self) -> Result<ModelSpec, SpecError> {
        if let Some(e) = self.error {
            return Err(e);
        }
        let options = self
            .options
            .ok_or_else(|| SpecError::invalid("options", "not set: call .options(K) with K ≥ 1"))?;
        if let Some(auto) = options.auto() {
            auto.validate()?;
        }
        let k = options.max();
        if k == 0 || k > MAX_OPTIONS {
            return Err(SpecError::invalid(
                "options",
                format!("{k} is outside 1 ..= {MAX_OPTIONS}"),
            ));
        }
        let missing = |what: &str| {
            SpecError::invalid(
                what,
                format!("not set: call .{what}(...) with the settings of a {what} kind"),
            )
        };
        let activation = self.activation.ok_or_else(|| missing("activation"))?;
        let termination = self.termination.ok_or_else(|| missing("termination"))?;
        let sub_policy = self.sub_policy.ok_or_else(|| missing("sub_policy"))?;
        self.em.validate()?;
        self.init.validate()?;
        let spec = ModelSpec {
            format: None,
            version: None,
            options,
            seed: self.seed,
            observation_space: self.observation_space,
            action_space: self.action_space,
            plugins: self.plugins,
            features: self.features,
            activation,
            termination,
            sub_policy,
            init: self.init,
            em: self.em,
            fitted: None,
        };
        check_links(&spec)?;
        Ok(spec)
    }
}

/// Every `"features"` and `"input"` link names `state` or a defined feature node.
fn check_links(spec: &ModelSpec) -> Result<(), SpecError> {
    let defined = |node: &str| node == STATE || spec.features.contains_key(node);
    let check = |place: &str, link: Option<&Value>| -> Result<(), SpecError> {
        let nodes: Vec<&str> = match link {
            None => Vec::new(),
            Some(Value::String(s)) => vec![s.as_str()],
            Some(Value::Array(list)) => list.iter().filter_map(Value::as_str).collect(),
            Some(_) => Vec::new(),
        };
        match nodes.into_iter().find(|n| !defined(n)) {
            Some(n) => Err(SpecError::invalid(
                place,
                format!(
                    "reads feature node \"{n}\", which is not defined; define it with .feature(\"{n}\", ...) or read \"state\""
                ),
            )),
            None => Ok(()),
        }
    };
    for (name, map) in &spec.features {
        check(&format!("features.{name}"), map.get("input"))?;
    }
    check("activation", spec.activation.get("features"))?;
    for (slot, value) in [
        ("termination", &spec.termination),
        ("sub_policy", &spec.sub_policy),
    ] {
        match value {
            Value::Array(list) => {
                for (o, v) in list.iter().enumerate() {
                    check(&format!("{slot}[{o}]"), v.get("features"))?;
                }
            }
            v => check(slot, v.get("features"))?,
        }
    }
    Ok(())
}

impl<S: KindSettings> From<S> for Linked<S> {
    /// Settings that read the default node (the raw state for a component).
    fn from(settings: S) -> Self {
        Linked::unlinked(settings)
    }
}
