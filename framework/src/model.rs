//! The option model: a feature graph, one activation policy, K termination policies and K
//! sub-policies (Sect. 1.1, 2.1), built from a [`ModelSpec`] with the registry, and saved back to
//! the same JSON shape with every parameter filled in.

use std::path::Path;

use nalgebra::DMatrix;
use serde_json::{Map, Value};

use crate::component::{Activation, ComponentContext, SubPolicy, Termination};
use crate::data::{Actions, Dataset};
use crate::error::{DataError, Error, Result, SpecError};
use crate::graph::{FeatureGraph, FeatureSet, NodeRef, STATE};
use crate::io::{Overwrite, read_text, write_atomic};
use crate::registry::{Registry, split_kind};
use crate::space::Space;
use crate::spec::{EmSpec, InitSpec, MAX_OPTIONS, MODEL_FORMAT, MODEL_VERSION, ModelSpec};
use crate::tables::OptionTables;

/// A component bound to the feature node it reads.
#[derive(Debug)]
pub struct Bound<C> {
    /// The node.
    pub node: NodeRef,
    /// The component.
    pub component: C,
}

/// The parameters of every component of a model (see [`OptionModel::snapshot`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ModelParameters {
    /// The activation's parameters.
    pub activation: Vec<f64>,
    /// Each option's termination parameters.
    pub terminations: Vec<Vec<f64>>,
    /// Each option's sub-policy parameters.
    pub sub_policies: Vec<Vec<f64>>,
}

/// The option model.
#[derive(Debug)]
pub struct OptionModel {
    observation_space: Space,
    action_space: Space,
    options: usize,
    graph: FeatureGraph,
    activation: Bound<Box<dyn Activation>>,
    terminations: Vec<Bound<Box<dyn Termination>>>,
    sub_policies: Vec<Bound<Box<dyn SubPolicy>>>,
    seed: u64,
    init: InitSpec,
    em: EmSpec,
    plugins: Vec<std::path::PathBuf>,
    fitted: Option<Value>,
    /// The feature nodes the components read, with their inputs ([`FeatureGraph::needed_by`]).
    component_nodes: Vec<bool>,
}

fn node_of(spec: &Value, place: &str) -> Result<String> {
    match spec.get("features") {
        None => Ok(STATE.to_string()),
        Some(Value::String(s)) => Ok(s.clone()),
        Some(other) => Err(SpecError::invalid(
            place,
            format!("\"features\" must name one feature node, found {other}"),
        )
        .into()),
    }
}

/// The per-option spec objects of `termination` or `sub_policy`: a template repeated K times or a
/// list of exactly K objects.
fn per_option(spec: &Value, name: &str, options: usize) -> Result<Vec<Value>> {
    match spec {
        Value::Array(list) if list.len() == options => Ok(list.clone()),
        Value::Array(list) => Err(SpecError::invalid(
            name,
            format!("lists {} objects for {options} options; give one object (a template) or exactly {options}", list.len()),
        )
        .into()),
        Value::Object(_) => Ok(vec![spec.clone(); options]),
        other => Err(SpecError::invalid(name, format!("expected an object or a list of objects, found {other}")).into()),
    }
}

fn with_kind_and_node(kind: &str, node: &str, params: Value) -> Value {
    let mut obj = match params {
        Value::Object(o) => o,
        _ => Map::new(),
    };
    obj.insert("type".into(), Value::String(kind.to_string()));
    obj.insert("features".into(), Value::String(node.to_string()));
    Value::Object(obj)
}

fn check_space_agreement(
    name: &'static str,
    spec: Option<&Space>,
    given: Option<&Space>,
) -> Result<Space> {
    match (spec, given) {
        (Some(s), Some(g)) if s != g => Err(DataError::SpaceMismatch {
            what: "model".into(),
            space_name: name,
            data: g.describe(),
            other_name: "the model spec".into(),
            other: s.describe(),
        }
        .into()),
        (Some(s), _) => Ok(s.clone()),
        (None, Some(g)) => Ok(g.clone()),
        (None, None) => Err(SpecError::invalid(
            format!("{name}_space"),
            "unknown: give it in the spec (a model saved by `optinf fit` has it), or build the model against data or an environment",
        )
        .into()),
    }
}

impl OptionModel {
    /// Builds a model. The spaces come from the spec or, when it has none, from `observation_space`
    /// and `action_space` (the data's or the environment's); when both are given they must agree.
    pub fn build(
        spec: &ModelSpec,
        registry: &Registry,
        observation_space: Option<&Space>,
        action_space: Option<&Space>,
    ) -> Result<Self> {
        if let Some(auto) = spec.options.auto() {
            auto.validate()?;
        }
        if spec.options.max() == 0 {
            return Err(
                SpecError::invalid("options", "0 options: a model needs at least one").into(),
            );
        }
        if spec.options.max() > MAX_OPTIONS {
            return Err(SpecError::invalid(
                "options",
                format!(
                    "{} options exceed the limit of {MAX_OPTIONS} (the paper uses 2 to 8)",
                    spec.options.max()
                ),
            )
            .into());
        }
        if let Some(f) = &spec.format
            && f != MODEL_FORMAT
        {
            return Err(
                SpecError::invalid("format", format!("\"{f}\" is not \"{MODEL_FORMAT}\"")).into(),
            );
        }
        if let Some(v) = spec.version
            && v != MODEL_VERSION
        {
            return Err(SpecError::invalid(
                    "version",
                    format!("saved-model version {v} is not supported by this build (it reads version {MODEL_VERSION})"),
                )
                .into());
        }
        spec.em.validate()?;
        spec.init.validate()?;
        let obs = check_space_agreement(
            "observation",
            spec.observation_space.as_ref(),
            observation_space,
        )?;
        let act = check_space_agreement("action", spec.action_space.as_ref(), action_space)?;
        obs.validate("observation")?;
        act.validate("action")?;
        let graph = FeatureGraph::build(&spec.features, &obs, registry)?;
        let k = spec.options.max();

        let context = |place: &str,
                       node: &str,
                       option: Option<usize>|
         -> Result<(NodeRef, ComponentContext)> {
            let r = graph.resolve(node, place)?;
            Ok((
                r,
                ComponentContext {
                    place: place.to_string(),
                    options: k,
                    option,
                    input_node: node.to_string(),
                    input_space: graph.space(r),
                    action_space: act.clone(),
                },
            ))
        };
        fn checked_dim(place: &str, node: &str, expected: usize, found: usize) -> Result<()> {
            if expected != found {
                return Err(SpecError::WidthMismatch {
                    place: place.to_string(),
                    node: node.to_string(),
                    expected,
                    found,
                }
                .into());
            }
            Ok(())
        }

        let place = "activation";
        let node = node_of(&spec.activation, place)?;
        let (kind, params) = split_kind(
            &spec.activation,
            place,
            registry.activations(),
            Some("features"),
        )?;
        let (r, ctx) = context(place, &node, None)?;
        let activation = registry.build_activation(&kind, &params, &ctx)?;
        checked_dim(place, &node, activation.input_dim(), ctx.input_space.dim())?;
        if activation.options() != k {
            return Err(SpecError::invalid(
                place,
                format!(
                    "gives {} options but the model has {k}",
                    activation.options()
                ),
            )
            .into());
        }
        let activation = Bound {
            node: r,
            component: activation,
        };

        let mut terminations = Vec::with_capacity(k);
        for (o, s) in per_option(&spec.termination, "termination", k)?
            .iter()
            .enumerate()
        {
            let place = format!("termination[{o}]");
            let node = node_of(s, &place)?;
            let (kind, params) = split_kind(s, &place, registry.terminations(), Some("features"))?;
            let (r, ctx) = context(&place, &node, Some(o))?;
            let c = registry.build_termination(&kind, &params, &ctx)?;
            checked_dim(&place, &node, c.input_dim(), ctx.input_space.dim())?;
            terminations.push(Bound {
                node: r,
                component: c,
            });
        }
        let mut sub_policies = Vec::with_capacity(k);
        for (o, s) in per_option(&spec.sub_policy, "sub_policy", k)?
            .iter()
            .enumerate()
        {
            let place = format!("sub_policy[{o}]");
            let node = node_of(s, &place)?;
            let (kind, params) = split_kind(s, &place, registry.sub_policies(), Some("features"))?;
            let (r, ctx) = context(&place, &node, Some(o))?;
            let c = registry.build_sub_policy(&kind, &params, &ctx)?;
            checked_dim(&place, &node, c.input_dim(), ctx.input_space.dim())?;
            sub_policies.push(Bound {
                node: r,
                component: c,
            });
        }
        let mut read: Vec<NodeRef> = vec![activation.node];
        read.extend(terminations.iter().map(|b| b.node));
        read.extend(sub_policies.iter().map(|b| b.node));
        let component_nodes = graph.needed_by(&read);
        Ok(OptionModel {
            component_nodes,
            observation_space: obs,
            action_space: act,
            options: k,
            graph,
            activation,
            terminations,
            sub_policies,
            seed: spec.seed,
            init: spec.init.clone(),
            em: spec.em.clone(),
            plugins: spec.plugins.clone(),
            fitted: spec.fitted.clone(),
        })
    }

    /// Builds a model for a data set (its spaces).
    pub fn for_data(spec: &ModelSpec, registry: &Registry, data: &Dataset) -> Result<Self> {
        OptionModel::build(
            spec,
            registry,
            Some(data.observation_space()),
            Some(data.action_space()),
        )
    }

    /// Parses a spec (or a saved model) from JSON text; `place` names the source in errors.
    pub fn parse_spec(text: &str, place: &str) -> Result<ModelSpec> {
        let value: Value = crate::io::parse_json(text, place)?;
        OptionModel::spec_from_value(value, place)
    }

    /// Reads a spec (or a saved model) from a JSON value; `place` names the source in errors,
    /// which name the field.
    pub fn spec_from_value(value: Value, place: &str) -> Result<ModelSpec> {
        crate::io::from_value::<ModelSpec>(value).map_err(|e| Error::Json {
            place: match &e.path {
                Some(path) => format!("{place}: field `{path}`"),
                None => place.to_string(),
            },
            line: 0,
            column: 0,
            message: e.message,
        })
    }

    /// Reads a spec file.
    pub fn read_spec(path: impl AsRef<Path>) -> Result<ModelSpec> {
        let path = path.as_ref();
        OptionModel::parse_spec(&read_text(path)?, &path.display().to_string())
    }

    /// Loads a saved model (or builds a spec that carries its spaces).
    pub fn load(path: impl AsRef<Path>, registry: &Registry) -> Result<Self> {
        let path = path.as_ref();
        let spec = OptionModel::read_spec(path)?;
        OptionModel::build(&spec, registry, None, None).map_err(|e| e.within(path.display()))
    }

    /// The model as a saved-model spec: spaces, feature graph and every component with its
    /// parameters. `init` becomes `none`, so that building it again continues from the parameters.
    pub fn to_spec(&self) -> ModelSpec {
        let activation = with_kind_and_node(
            self.activation.component.kind(),
            self.graph.name(self.activation.node),
            self.activation.component.to_spec(),
        );
        let termination = Value::Array(
            self.terminations
                .iter()
                .map(|b| {
                    with_kind_and_node(
                        b.component.kind(),
                        self.graph.name(b.node),
                        b.component.to_spec(),
                    )
                })
                .collect(),
        );
        let sub_policy = Value::Array(
            self.sub_policies
                .iter()
                .map(|b| {
                    with_kind_and_node(
                        b.component.kind(),
                        self.graph.name(b.node),
                        b.component.to_spec(),
                    )
                })
                .collect(),
        );
        ModelSpec {
            format: Some(MODEL_FORMAT.into()),
            version: Some(MODEL_VERSION),
            options: self.options.into(),
            seed: self.seed,
            observation_space: Some(self.observation_space.clone()),
            action_space: Some(self.action_space.clone()),
            plugins: self.plugins.clone(),
            features: self.graph.to_specs(),
            activation,
            termination,
            sub_policy,
            init: InitSpec::None,
            em: self.em.clone(),
            fitted: self.fitted.clone(),
        }
    }

    /// The saved-model JSON text.
    pub fn to_json_string(&self) -> String {
        serde_json::to_string_pretty(&self.to_spec()).unwrap_or_default()
    }

    /// Saves the model atomically.
    pub fn save(&self, path: impl AsRef<Path>, overwrite: Overwrite) -> Result<()> {
        write_atomic(path.as_ref(), self.to_json_string().as_bytes(), overwrite)
    }

    /// Records how the model was fitted (kept in the saved file).
    pub fn set_fitted(&mut self, summary: Value) {
        self.fitted = Some(summary);
    }

    /// Number of options K.
    pub fn options(&self) -> usize {
        self.options
    }

    /// The observation space.
    pub fn observation_space(&self) -> &Space {
        &self.observation_space
    }

    /// The action space.
    pub fn action_space(&self) -> &Space {
        &self.action_space
    }

    /// The seed of the spec.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The initialisation of the spec.
    pub fn init_spec(&self) -> &InitSpec {
        &self.init
    }

    /// The EM settings of the spec.
    pub fn em_spec(&self) -> &EmSpec {
        &self.em
    }

    /// The feature graph.
    pub fn graph(&self) -> &FeatureGraph {
        &self.graph
    }

    /// The activation policy and its node.
    pub fn activation(&self) -> &Bound<Box<dyn Activation>> {
        &self.activation
    }

    /// The termination policies, one per option.
    pub fn terminations(&self) -> &[Bound<Box<dyn Termination>>] {
        &self.terminations
    }

    /// The sub-policies, one per option.
    pub fn sub_policies(&self) -> &[Bound<Box<dyn SubPolicy>>] {
        &self.sub_policies
    }

    /// Mutable activation policy.
    pub fn activation_mut(&mut self) -> &mut dyn Activation {
        self.activation.component.as_mut()
    }

    /// Mutable termination policy of option `o`.
    pub fn termination_mut(&mut self, o: usize) -> &mut dyn Termination {
        self.terminations[o].component.as_mut()
    }

    /// Mutable sub-policy of option `o`.
    pub fn sub_policy_mut(&mut self, o: usize) -> &mut dyn SubPolicy {
        self.sub_policies[o].component.as_mut()
    }

    /// Every component at once, mutably, for fits that run side by side (the M-step): the
    /// activation, the terminations and the sub-policies (in option order), each with its node.
    #[allow(clippy::type_complexity)]
    pub fn components_mut(
        &mut self,
    ) -> (
        &mut Bound<Box<dyn Activation>>,
        &mut [Bound<Box<dyn Termination>>],
        &mut [Bound<Box<dyn SubPolicy>>],
    ) {
        (
            &mut self.activation,
            &mut self.terminations,
            &mut self.sub_policies,
        )
    }

    /// Every component's parameters ([`crate::component::Parametric::parameters`]): activation,
    /// then each option's termination and sub-policy.
    pub fn snapshot(&self) -> ModelParameters {
        ModelParameters {
            activation: self.activation.component.parameters(),
            terminations: self
                .terminations
                .iter()
                .map(|b| b.component.parameters())
                .collect(),
            sub_policies: self
                .sub_policies
                .iter()
                .map(|b| b.component.parameters())
                .collect(),
        }
    }

    /// Sets every component's parameters from a [`OptionModel::snapshot`] of this model.
    pub fn restore(&mut self, p: &ModelParameters) -> Result<()> {
        if p.terminations.len() != self.options || p.sub_policies.len() != self.options {
            return Err(Error::input(
                "restore",
                "the snapshot is of a model with another number of options",
            ));
        }
        self.activation.component.set_parameters(&p.activation)?;
        for (b, v) in self.terminations.iter_mut().zip(&p.terminations) {
            b.component.set_parameters(v)?;
        }
        for (b, v) in self.sub_policies.iter_mut().zip(&p.sub_policies) {
            b.component.set_parameters(v)?;
        }
        Ok(())
    }

    /// Evaluates the feature graph on a batch of states.
    pub fn features(&self, states: &DMatrix<f64>) -> Result<FeatureSet> {
        self.check_state_width(states)?;
        self.graph.evaluate(states)
    }

    /// Evaluates the nodes the components read (and their inputs) on a batch of states: what
    /// the policy, the E-step and the M-step read. The other nodes (a weighter's value features,
    /// say) hold empty matrices; every evaluated node has the bits [`OptionModel::features`]
    /// gives it.
    pub fn component_features(&self, states: &DMatrix<f64>) -> Result<FeatureSet> {
        self.check_state_width(states)?;
        self.graph.evaluate_needed(states, &self.component_nodes)
    }

    /// Evaluates `node` (and its inputs) on a batch of states; the other nodes hold empty
    /// matrices, and `node` has the bits [`OptionModel::features`] gives it.
    pub fn node_features_of(&self, node: NodeRef, states: &DMatrix<f64>) -> Result<FeatureSet> {
        self.check_state_width(states)?;
        self.graph
            .evaluate_needed(states, &self.graph.needed_by(&[node]))
    }

    fn check_state_width(&self, states: &DMatrix<f64>) -> Result<()> {
        if states.ncols() != self.observation_space.dim() {
            return Err(Error::input(
                "model features",
                format!(
                    "states have width {}, the observation space {} has width {}",
                    states.ncols(),
                    self.observation_space.describe(),
                    self.observation_space.dim()
                ),
            ));
        }
        Ok(())
    }

    /// The component tables of a batch of steps (`docs/algorithms.md#component-tables`). The
    /// termination row of a step is evaluated at that step's state for the option active before
    /// it; for a stacked batch of several trajectories, the first row of each trajectory is not a
    /// decision and the E-step never reads it (it still holds the termination's probabilities).
    pub fn tables(&self, features: &FeatureSet, actions: &Actions) -> Result<OptionTables> {
        let t_len = features.rows();
        let k = self.options;
        if actions.len() != t_len {
            return Err(Error::input(
                "model tables",
                format!("{} actions for {t_len} states", actions.len()),
            ));
        }
        let mut activation = Vec::new();
        // Each component's column, then the step-major table in one pass (no zero-filled table
        // written column by column).
        let mut columns = Vec::with_capacity(k);
        for (o, b) in self.sub_policies.iter().enumerate() {
            let l = b.component.log_prob(features.get(b.node), actions)?;
            if l.len() != t_len {
                return Err(Error::input(
                    format!("sub_policy[{o}] ({})", b.component.kind()),
                    format!("log_prob gave {} values for {t_len} rows", l.len()),
                ));
            }
            columns.push(l);
        }
        let log_lik = step_major(&columns, t_len);
        let phi_a = features.get(self.activation.node);
        if let Some(p) = self.activation.component.exp_log_probs(phi_a)? {
            if p.len() != t_len * k {
                return Err(Error::input(
                    format!("activation ({})", self.activation.component.kind()),
                    format!(
                        "exp_log_probs gave {} values, expected {t_len}×{k}",
                        p.len()
                    ),
                ));
            }
            activation = p;
        } else {
            let la = self.activation.component.log_probs(phi_a)?;
            if la.nrows() != t_len || la.ncols() != k {
                return Err(Error::input(
                    format!("activation ({})", self.activation.component.kind()),
                    format!(
                        "log_probs gave a {}×{} table, expected {t_len}×{k}",
                        la.nrows(),
                        la.ncols()
                    ),
                ));
            }
            activation.resize(t_len * k, 0.0);
            for t in 0..t_len {
                for o in 0..k {
                    activation[t * k + o] = la[(t, o)].exp();
                }
            }
        }
        columns.clear();
        for (o, b) in self.terminations.iter().enumerate() {
            let p = b.component.prob_terminate(features.get(b.node))?;
            if p.len() != t_len {
                return Err(Error::input(
                    format!("termination[{o}] ({})", b.component.kind()),
                    format!("prob_terminate gave {} values for {t_len} rows", p.len()),
                ));
            }
            columns.push(p);
        }
        let termination = step_major(&columns, t_len);
        Ok(OptionTables::new(
            t_len,
            k,
            log_lik,
            activation,
            termination,
        )?)
    }
}

/// Rows per tile of [`step_major`]: a tile of the table (K · 64 values) stays in the L1 cache
/// while each column's 64 values are written into it.
const STEP_MAJOR_TILE: usize = 64;

/// The step-major table `[t * K + o]` of K columns of `t_len` values each, tile by tile of
/// [`STEP_MAJOR_TILE`] rows: each column's part of the tile is read in order and written with
/// stride K (a copy; the values are not changed).
fn step_major(columns: &[nalgebra::DVector<f64>], t_len: usize) -> Vec<f64> {
    let k = columns.len();
    let mut out = vec![0.0; t_len * k];
    if k == 0 {
        return out;
    }
    for (tile, chunk) in out.chunks_mut(STEP_MAJOR_TILE * k).enumerate() {
        let t0 = tile * STEP_MAJOR_TILE;
        let rows = chunk.len() / k;
        for (o, c) in columns.iter().enumerate() {
            let src = &c.as_slice()[t0..t0 + rows];
            for (dst, v) in chunk[o..].iter_mut().step_by(k).zip(src) {
                *dst = *v;
            }
        }
    }
    out
}
