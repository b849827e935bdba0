//! The feature graph (`docs/algorithms.md#feature-graph`): named feature nodes, each reading the state or other nodes.
//!
//! A node's `"input"` is one node name or a list of names; a list is the concatenation of those
//! nodes' columns. `state` is the raw observation. Building refuses an unknown node, a cycle and an
//! input-width mismatch, each with the node named; evaluation computes every node once per batch,
//! in topological order (or only the nodes some outputs depend on: [`FeatureGraph::needed_by`]).

use std::collections::BTreeMap;

use nalgebra::DMatrix;
use serde_json::Value;

use crate::component::{FeatureContext, FeatureMap};
use crate::error::{Result, SpecError};
use crate::registry::{Registry, split_kind};
use crate::space::Space;

/// The name of the raw-observation node.
pub const STATE: &str = "state";

/// A reference to a node: the state, or a feature node by index in topological order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum NodeRef {
    /// The raw observation.
    State,
    /// A feature node.
    Node(usize),
}

/// One built feature node.
#[derive(Debug)]
pub struct FeatureNode {
    /// Its name.
    pub name: String,
    /// The nodes it reads, concatenated.
    pub inputs: Vec<NodeRef>,
    /// The map.
    pub map: Box<dyn FeatureMap>,
}

/// The built feature graph.
#[derive(Debug)]
pub struct FeatureGraph {
    state_space: Space,
    nodes: Vec<FeatureNode>,
    index: BTreeMap<String, usize>,
}

/// The outputs of every node for one batch of states.
#[derive(Debug, Clone)]
pub struct FeatureSet {
    state: DMatrix<f64>,
    nodes: Vec<DMatrix<f64>>,
}

impl FeatureSet {
    /// The output of a node.
    pub fn get(&self, node: NodeRef) -> &DMatrix<f64> {
        match node {
            NodeRef::State => &self.state,
            NodeRef::Node(i) => &self.nodes[i],
        }
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.state.nrows()
    }
}

fn input_names(spec: &Value, place: &str) -> Result<Vec<String>> {
    match spec.get("input") {
        None => Ok(vec![STATE.to_string()]),
        Some(Value::String(s)) => Ok(vec![s.clone()]),
        Some(Value::Array(a)) if !a.is_empty() => a
            .iter()
            .map(|v| {
                v.as_str().map(str::to_string).ok_or_else(|| {
                    SpecError::invalid(
                        place,
                        format!("\"input\" lists {v}; give node names as strings"),
                    )
                    .into()
                })
            })
            .collect(),
        Some(other) => Err(SpecError::invalid(
            place,
            format!("\"input\" must be a node name or a non-empty list of names, found {other}"),
        )
        .into()),
    }
}

/// The space of a concatenation of inputs: the single input's space, or a box of all columns
/// (a discrete input contributes the bounds `[0, n − 1]`).
pub fn concat_space(spaces: &[Space]) -> Space {
    if spaces.len() == 1 {
        return spaces[0].clone();
    }
    let mut low = Vec::new();
    let mut high = Vec::new();
    for s in spaces {
        for j in 0..s.dim() {
            let (l, h) = s.bounds(j).unwrap_or((f64::NEG_INFINITY, f64::INFINITY));
            low.push(l);
            high.push(h);
        }
    }
    Space::boxed(low, high)
}

impl FeatureGraph {
    /// Builds the graph from the spec's `features` object.
    pub fn build(
        specs: &BTreeMap<String, Value>,
        state_space: &Space,
        registry: &Registry,
    ) -> Result<Self> {
        let mut known: Vec<String> = vec![STATE.to_string()];
        known.extend(specs.keys().cloned());
        let mut inputs: BTreeMap<&str, Vec<String>> = BTreeMap::new();
        for (name, spec) in specs {
            let place = format!("features.{name}");
            if name == STATE || name.is_empty() {
                return Err(SpecError::invalid(
                    place,
                    format!("`{name}` cannot name a feature node (`state` is the raw observation)"),
                )
                .into());
            }
            let names = input_names(spec, &place)?;
            for n in &names {
                if n != STATE && !specs.contains_key(n) {
                    return Err(SpecError::UnknownNode {
                        place: place.clone(),
                        node: n.clone(),
                        known: known.clone(),
                    }
                    .into());
                }
            }
            inputs.insert(name.as_str(), names);
        }
        // Depth-first topological sort; a grey node met again closes a cycle.
        #[derive(Clone, Copy, PartialEq)]
        enum Mark {
            White,
            Grey,
            Black,
        }
        let mut marks: BTreeMap<&str, Mark> =
            specs.keys().map(|k| (k.as_str(), Mark::White)).collect();
        let mut order: Vec<&str> = Vec::new();
        fn visit<'a>(
            n: &'a str,
            inputs: &BTreeMap<&'a str, Vec<String>>,
            marks: &mut BTreeMap<&'a str, Mark>,
            stack: &mut Vec<&'a str>,
            order: &mut Vec<&'a str>,
        ) -> Result<(), SpecError> {
            match marks[n] {
                Mark::Black => return Ok(()),
                Mark::Grey => {
                    let start = stack.iter().position(|s| *s == n).unwrap_or(0);
                    let mut cycle: Vec<String> =
                        stack[start..].iter().map(|s| s.to_string()).collect();
                    cycle.push(n.to_string());
                    return Err(SpecError::Cycle { cycle });
                }
                Mark::White => {}
            }
            marks.insert(n, Mark::Grey);
            stack.push(n);
            for i in &inputs[n] {
                if i != STATE {
                    let key = inputs
                        .get_key_value(i.as_str())
                        .map(|(k, _)| *k)
                        .unwrap_or(n);
                    visit(key, inputs, marks, stack, order)?;
                }
            }
            stack.pop();
            marks.insert(n, Mark::Black);
            order.push(n);
            Ok(())
        }
        for name in specs.keys() {
            let mut stack = Vec::new();
            visit(name.as_str(), &inputs, &mut marks, &mut stack, &mut order)?;
        }
        let mut graph = FeatureGraph {
            state_space: state_space.clone(),
            nodes: Vec::with_capacity(order.len()),
            index: BTreeMap::new(),
        };
        for name in order {
            let place = format!("features.{name}");
            let refs: Vec<NodeRef> = inputs[name]
                .iter()
                .map(|i| graph.node_ref(i).unwrap_or(NodeRef::State))
                .collect();
            let spaces: Vec<Space> = refs.iter().map(|r| graph.space(*r)).collect();
            let input_space = concat_space(&spaces);
            let input_node = inputs[name].join("+");
            let (kind, params) =
                split_kind(&specs[name], &place, registry.feature_maps(), Some("input"))?;
            let ctx = FeatureContext {
                place: place.clone(),
                input_node: input_node.clone(),
                input_space: input_space.clone(),
            };
            let map = registry.build_feature_map(&kind, &params, &ctx)?;
            if map.input_dim() != input_space.dim() {
                return Err(SpecError::WidthMismatch {
                    place,
                    node: input_node,
                    expected: map.input_dim(),
                    found: input_space.dim(),
                }
                .into());
            }
            graph.index.insert(name.to_string(), graph.nodes.len());
            graph.nodes.push(FeatureNode {
                name: name.to_string(),
                inputs: refs,
                map,
            });
        }
        Ok(graph)
    }

    /// The reference of a node by name (`state` included).
    pub fn node_ref(&self, name: &str) -> Option<NodeRef> {
        if name == STATE {
            Some(NodeRef::State)
        } else {
            self.index.get(name).map(|i| NodeRef::Node(*i))
        }
    }

    /// Resolves a node name for a component at `place`, with the known nodes in the error.
    pub fn resolve(&self, name: &str, place: &str) -> Result<NodeRef, SpecError> {
        self.node_ref(name).ok_or_else(|| SpecError::UnknownNode {
            place: place.to_string(),
            node: name.to_string(),
            known: self.names(),
        })
    }

    /// Every node name, `state` first.
    pub fn names(&self) -> Vec<String> {
        let mut v = vec![STATE.to_string()];
        v.extend(self.index.keys().cloned());
        v
    }

    /// The name of a node.
    pub fn name(&self, node: NodeRef) -> &str {
        match node {
            NodeRef::State => STATE,
            NodeRef::Node(i) => &self.nodes[i].name,
        }
    }

    /// The space of a node's output rows.
    pub fn space(&self, node: NodeRef) -> Space {
        match node {
            NodeRef::State => self.state_space.clone(),
            NodeRef::Node(i) => self.nodes[i].map.output_space(),
        }
    }

    /// The nodes in topological order.
    pub fn nodes(&self) -> &[FeatureNode] {
        &self.nodes
    }

    /// Evaluates every node on a `T × d` batch of states.
    pub fn evaluate(&self, states: &DMatrix<f64>) -> Result<FeatureSet> {
        self.evaluate_needed(states, &vec![true; self.nodes.len()])
    }

    /// Which feature nodes the outputs of `wanted` depend on, indexed like [`FeatureGraph::nodes`]:
    /// each wanted node and, transitively, the nodes it reads (the state is always there).
    pub fn needed_by(&self, wanted: &[NodeRef]) -> Vec<bool> {
        let mut needed = vec![false; self.nodes.len()];
        for r in wanted {
            if let NodeRef::Node(i) = r {
                needed[*i] = true;
            }
        }
        // Inputs come before their readers in topological order: one pass from the back marks
        // every input of a needed node before that input is visited.
        for i in (0..self.nodes.len()).rev() {
            if needed[i] {
                for r in &self.nodes[i].inputs {
                    if let NodeRef::Node(j) = r {
                        needed[*j] = true;
                    }
                }
            }
        }
        needed
    }

    /// Evaluates the nodes marked in `needed` (from [`FeatureGraph::needed_by`]) on a `T × d`
    /// batch of states, in topological order; a node left out holds an empty `0 × 0` matrix.
    /// Each evaluated node gives the same bits as [`FeatureGraph::evaluate`] gives it (a map
    /// reads only its inputs).
    pub fn evaluate_needed(&self, states: &DMatrix<f64>, needed: &[bool]) -> Result<FeatureSet> {
        let mut set = FeatureSet {
            state: states.clone(),
            nodes: Vec::with_capacity(self.nodes.len()),
        };
        for (i, node) in self.nodes.iter().enumerate() {
            if !needed.get(i).copied().unwrap_or(true) {
                set.nodes.push(DMatrix::zeros(0, 0));
                continue;
            }
            let out = if node.inputs.len() == 1 {
                node.map.transform(set.get(node.inputs[0]))?
            } else {
                let width: usize = node.inputs.iter().map(|r| set.get(*r).ncols()).sum();
                let mut input = DMatrix::zeros(states.nrows(), width);
                let mut col = 0;
                for r in &node.inputs {
                    let m = set.get(*r);
                    input.columns_mut(col, m.ncols()).copy_from(m);
                    col += m.ncols();
                }
                node.map.transform(&input)?
            };
            set.nodes.push(out);
        }
        Ok(set)
    }

    /// The spec of every node (with the maps' current settings), as the `features` object.
    pub fn to_specs(&self) -> BTreeMap<String, Value> {
        self.nodes
            .iter()
            .map(|n| {
                let mut obj = match n.map.to_spec() {
                    Value::Object(o) => o,
                    _ => Default::default(),
                };
                obj.insert("type".into(), Value::String(n.map.kind().to_string()));
                let names: Vec<Value> = n
                    .inputs
                    .iter()
                    .map(|r| Value::String(self.name(*r).to_string()))
                    .collect();
                let input = if names.len() == 1 {
                    names[0].clone()
                } else {
                    Value::Array(names)
                };
                obj.insert("input".into(), input);
                (n.name.clone(), Value::Object(obj))
            })
            .collect()
    }
}
