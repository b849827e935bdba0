//! What a plugin offers: its name and its kinds, each with a factory, a one-line summary and a
//! sample spec for the conformance kit. A plugin author builds a [`PluginDeclaration`] in an
//! ordinary Rust function and hands it to [`export_plugin!`](crate::export_plugin).

use std::sync::Arc;

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use crate::component::{
    Activation, ComponentContext, FeatureContext, FeatureMap, SubPolicy, Termination,
};
use crate::env::Environment;
use crate::error::{RegistryError, Result};
use crate::registry::{
    ActivationFactory, EnvironmentContext, EnvironmentFactory, FeatureFactory, Origin, Params,
    Registry, SubPolicyFactory, TerminationFactory, WeighterContext, WeighterFactory,
};
use crate::space::Space;
use crate::weighter::Weighter;

use super::abi::family;

/// A kind's factory.
#[derive(Clone)]
pub enum Factory {
    /// A feature map.
    FeatureMap(FeatureFactory),
    /// An activation policy.
    Activation(ActivationFactory),
    /// A termination policy.
    Termination(TerminationFactory),
    /// A sub-policy.
    SubPolicy(SubPolicyFactory),
    /// An environment.
    Environment(EnvironmentFactory),
    /// A weighter.
    Weighter(WeighterFactory),
}

impl Factory {
    /// The family number ([`family`]).
    pub fn family(&self) -> u32 {
        match self {
            Factory::FeatureMap(_) => family::FEATURE_MAP,
            Factory::Activation(_) => family::ACTIVATION,
            Factory::Termination(_) => family::TERMINATION,
            Factory::SubPolicy(_) => family::SUB_POLICY,
            Factory::Environment(_) => family::ENVIRONMENT,
            Factory::Weighter(_) => family::WEIGHTER,
        }
    }
}

/// The name of a family number.
pub fn family_name(f: u32) -> &'static str {
    match f {
        family::FEATURE_MAP => "feature map",
        family::ACTIVATION => "activation",
        family::TERMINATION => "termination",
        family::SUB_POLICY => "sub_policy",
        family::ENVIRONMENT => "environment",
        family::WEIGHTER => "weighter",
        _ => "unknown family",
    }
}

/// Where the conformance kit tries a kind: its parameters and its context.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    /// Parameters of the sample spec.
    pub params: Value,
    /// The context, as JSON of the family's context type ([`FeatureContext`],
    /// [`ComponentContext`], [`EnvironmentContext`], [`WeighterContext`]).
    pub context: Value,
}

/// One declared kind.
#[derive(Clone)]
pub struct DeclaredKind {
    /// The kind, without the plugin's namespace.
    pub kind: String,
    /// One line saying what it is.
    pub summary: String,
    /// The factory.
    pub factory: Factory,
    /// The sample for the conformance kit.
    pub sample: Sample,
    /// The JSON Schema of the kind's spec object (see [`PluginDeclaration::settings`]), if the
    /// plugin publishes one; `optinf schema --plugin` includes it.
    pub schema: Option<Value>,
}

/// What a plugin offers.
#[derive(Clone)]
pub struct PluginDeclaration {
    name: String,
    kinds: Vec<DeclaredKind>,
}

/// A factory of the registry's kind: what every variant of [`Factory`] holds.
type SharedFactory<C, O> = Arc<dyn Fn(&Params<'_>, &C) -> Result<O> + Send + Sync>;

/// A factory that calls the shared factory `f` (what a [`Registrar`](crate::registry::Registrar)
/// takes).
fn forward<C: 'static, O: 'static>(
    f: &SharedFactory<C, O>,
) -> impl Fn(&Params<'_>, &C) -> Result<O> + Send + Sync + 'static {
    let f = f.clone();
    move |p, c| f(p, c)
}

fn ctx_json<T: Serialize>(ctx: &T) -> Value {
    serde_json::to_value(ctx).unwrap_or(Value::Null)
}

impl PluginDeclaration {
    /// A plugin named `name`: its kinds are registered as `name/kind`.
    pub fn new(name: &str) -> Self {
        PluginDeclaration {
            name: name.to_string(),
            kinds: Vec::new(),
        }
    }

    /// The plugin's name (its namespace).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The declared kinds.
    pub fn kinds(&self) -> &[DeclaredKind] {
        &self.kinds
    }

    fn push(
        mut self,
        kind: &str,
        summary: &str,
        factory: Factory,
        params: Value,
        context: Value,
    ) -> Self {
        self.kinds.push(DeclaredKind {
            kind: kind.to_string(),
            summary: summary.to_string(),
            factory,
            sample: Sample { params, context },
            schema: None,
        });
        self
    }

    /// Publishes the JSON Schema of the kind declared last, from its settings struct (the same
    /// struct its factory parses with `Params::parse`), so that editors check its spec objects.
    /// The schema's `"type"` is set to the namespaced kind when the host registers it.
    pub fn settings<S: crate::settings::KindSettings>(mut self) -> Self {
        if let Some(k) = self.kinds.last_mut() {
            k.schema = Some(crate::settings::object_schema::<S>());
        }
        self
    }

    /// Declares a feature map; the kit tries it with `params` on rows of `input_space`.
    pub fn feature_map(
        self,
        kind: &str,
        summary: &str,
        factory: impl Fn(&Params<'_>, &FeatureContext) -> Result<Box<dyn FeatureMap>>
        + Send
        + Sync
        + 'static,
        params: Value,
        input_space: Space,
    ) -> Self {
        let ctx = FeatureContext {
            place: format!("features.{kind}"),
            input_node: "state".into(),
            input_space,
        };
        self.push(
            kind,
            summary,
            Factory::FeatureMap(Arc::new(factory)),
            params,
            ctx_json(&ctx),
        )
    }

    /// Declares an activation policy; the kit tries it with `options` options on rows of
    /// `input_space`.
    pub fn activation(
        self,
        kind: &str,
        summary: &str,
        factory: impl Fn(&Params<'_>, &ComponentContext) -> Result<Box<dyn Activation>>
        + Send
        + Sync
        + 'static,
        params: Value,
        input_space: Space,
        options: usize,
    ) -> Self {
        let ctx = component_context(
            "activation",
            None,
            input_space,
            options,
            Space::unbounded(1),
        );
        self.push(
            kind,
            summary,
            Factory::Activation(Arc::new(factory)),
            params,
            ctx_json(&ctx),
        )
    }

    /// Declares a termination policy.
    pub fn termination(
        self,
        kind: &str,
        summary: &str,
        factory: impl Fn(&Params<'_>, &ComponentContext) -> Result<Box<dyn Termination>>
        + Send
        + Sync
        + 'static,
        params: Value,
        input_space: Space,
        options: usize,
    ) -> Self {
        let ctx = component_context(
            "termination[0]",
            Some(0),
            input_space,
            options,
            Space::unbounded(1),
        );
        self.push(
            kind,
            summary,
            Factory::Termination(Arc::new(factory)),
            params,
            ctx_json(&ctx),
        )
    }

    /// Declares a sub-policy; the kit tries it on rows of `input_space` with actions of
    /// `action_space`.
    pub fn sub_policy(
        self,
        kind: &str,
        summary: &str,
        factory: impl Fn(&Params<'_>, &ComponentContext) -> Result<Box<dyn SubPolicy>>
        + Send
        + Sync
        + 'static,
        params: Value,
        input_space: Space,
        action_space: Space,
    ) -> Self {
        let ctx = component_context("sub_policy[0]", Some(0), input_space, 2, action_space);
        self.push(
            kind,
            summary,
            Factory::SubPolicy(Arc::new(factory)),
            params,
            ctx_json(&ctx),
        )
    }

    /// Declares an environment; the kit builds it with `params`.
    pub fn environment(
        self,
        kind: &str,
        summary: &str,
        factory: impl Fn(&Params<'_>, &EnvironmentContext) -> Result<Box<dyn Environment>>
        + Send
        + Sync
        + 'static,
        params: Value,
    ) -> Self {
        let ctx = EnvironmentContext {
            place: "environment".into(),
        };
        self.push(
            kind,
            summary,
            Factory::Environment(Arc::new(factory)),
            params,
            ctx_json(&ctx),
        )
    }

    /// Declares a weighter; the kit tries it on a batch of the given spaces with a model of
    /// `options` options.
    #[allow(clippy::too_many_arguments)]
    pub fn weighter(
        self,
        kind: &str,
        summary: &str,
        factory: impl Fn(&Params<'_>, &WeighterContext) -> Result<Box<dyn Weighter>>
        + Send
        + Sync
        + 'static,
        params: Value,
        options: usize,
        observation_space: Space,
        action_space: Space,
    ) -> Self {
        let ctx = WeighterContext {
            place: "weighter".into(),
            options,
            observation_space,
            action_space,
        };
        self.push(
            kind,
            summary,
            Factory::Weighter(Arc::new(factory)),
            params,
            ctx_json(&ctx),
        )
    }

    /// Registers every kind in-process under the plugin's namespace (`name/kind`): what a
    /// plugin's own tests do to run the conformance kit without loading the library.
    pub fn register(&self, registry: &mut Registry) -> Result<(), RegistryError> {
        let mut r = registry.registrar(Origin::Plugin {
            name: self.name.clone(),
            path: "(in-process)".into(),
        });
        for k in &self.kinds {
            let family = family_name(k.factory.family());
            match &k.factory {
                Factory::FeatureMap(f) => r.feature_map(&k.kind, &k.summary, forward(f))?,
                Factory::Activation(f) => r.activation(&k.kind, &k.summary, forward(f))?,
                Factory::Termination(f) => r.termination(&k.kind, &k.summary, forward(f))?,
                Factory::SubPolicy(f) => r.sub_policy(&k.kind, &k.summary, forward(f))?,
                Factory::Environment(f) => r.environment(&k.kind, &k.summary, forward(f))?,
                Factory::Weighter(f) => r.weighter(&k.kind, &k.summary, forward(f))?,
            }
            if let Some(schema) = &k.schema {
                r.schema(family, &k.kind, schema.clone())?;
            }
        }
        Ok(())
    }

    /// The description a host reads through the boundary.
    pub fn describe(&self) -> Value {
        json!({
            "name": self.name,
            "framework_version": crate::VERSION,
            "abi_version": super::abi::ABI_VERSION,
            "kinds": self.kinds.iter().map(|k| json!({
                "family": k.factory.family(),
                "kind": k.kind,
                "summary": k.summary,
                "sample": k.sample,
                "schema": k.schema,
            })).collect::<Vec<_>>(),
        })
    }
}

fn component_context(
    place: &str,
    option: Option<usize>,
    input_space: Space,
    options: usize,
    action_space: Space,
) -> ComponentContext {
    ComponentContext {
        place: place.to_string(),
        options,
        option,
        input_node: "state".into(),
        input_space,
        action_space,
    }
}
