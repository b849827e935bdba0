//! The feature graph evaluated in part (`FeatureGraph::needed_by`): what the policy and EM read
//! (the components' nodes and their inputs) and what a weighter's value features read (that node
//! alone) have the bits of the whole graph's evaluation, and the nodes left out are empty.

// The helpers unwrap too (clippy's allow-unwrap-in-tests covers only #[test] functions).
#![allow(clippy::unwrap_used)]

use nalgebra::DMatrix;
use optinf_framework::graph::NodeRef;
use optinf_framework::{OptionModel, Registry, Space};
use serde_json::json;

fn registry() -> Registry {
    let mut r = Registry::new();
    optinf_components::register(&mut r).unwrap();
    r
}

/// The pendulum's graph, with a node that only another node reads (`inner` → `outer`).
fn model(registry: &Registry) -> OptionModel {
    let spec = json!({
        "options": 2,
        "seed": 1,
        "features": {
            "inner": {"type": "polynomial", "input": "state", "degree": 2},
            "outer": {"type": "bias", "input": "inner"},
            "lin": {"type": "bias", "input": "state"},
            "value": {"type": "fourier", "input": "state", "order": 2}
        },
        "activation": {"type": "softmax", "features": "outer"},
        "termination": {"type": "logistic", "features": "outer", "init_prob": 0.5},
        "sub_policy": {"type": "linear_gaussian", "features": "lin", "init_std": 1.0},
        "init": {"type": "none"}
    });
    let spec = OptionModel::parse_spec(&spec.to_string(), "subset spec").unwrap();
    OptionModel::build(
        &spec,
        registry,
        Some(&Space::boxed(vec![-1.0, -2.0], vec![1.0, 2.0])),
        Some(&Space::unbounded(1)),
    )
    .unwrap()
}

fn same_bits(a: &DMatrix<f64>, b: &DMatrix<f64>) -> bool {
    a.shape() == b.shape()
        && a.iter()
            .zip(b.iter())
            .all(|(x, y)| x.to_bits() == y.to_bits())
}

fn node(model: &OptionModel, name: &str) -> NodeRef {
    model.graph().node_ref(name).unwrap()
}

#[test]
fn component_features_are_the_whole_graphs_bits_and_skip_the_value_node() {
    let registry = registry();
    let model = model(&registry);
    let states = DMatrix::from_fn(37, 2, |i, j| {
        ((i * 7 + j * 3) as f64 * 0.61).sin() * (1.0 + j as f64)
    });
    let all = model.features(&states).unwrap();
    let part = model.component_features(&states).unwrap();
    for name in ["inner", "outer", "lin"] {
        let r = node(&model, name);
        assert!(same_bits(all.get(r), part.get(r)), "node {name}");
        assert_eq!(part.get(r).nrows(), 37, "node {name}");
    }
    assert_eq!(part.get(node(&model, "value")).shape(), (0, 0));
    assert!(same_bits(all.get(NodeRef::State), part.get(NodeRef::State)));

    let value = node(&model, "value");
    let only = model.node_features_of(value, &states).unwrap();
    assert!(same_bits(all.get(value), only.get(value)));
    assert_eq!(all.get(value).ncols(), 9);
    for name in ["inner", "outer", "lin"] {
        assert_eq!(only.get(node(&model, name)).shape(), (0, 0), "node {name}");
    }
}

#[test]
fn needed_by_follows_inputs_transitively() {
    let registry = registry();
    let model = model(&registry);
    let graph = model.graph();
    let index = |name: &str| match node(&model, name) {
        NodeRef::Node(i) => i,
        NodeRef::State => unreachable!("a feature node"),
    };
    let needed = graph.needed_by(&[node(&model, "outer")]);
    assert!(needed[index("outer")] && needed[index("inner")]);
    assert!(!needed[index("lin")] && !needed[index("value")]);
    assert!(graph.needed_by(&[NodeRef::State]).iter().all(|n| !n));
}

#[test]
fn a_state_of_the_wrong_width_is_still_refused() {
    let registry = registry();
    let model = model(&registry);
    let states = DMatrix::zeros(3, 3);
    assert!(model.component_features(&states).is_err());
    assert!(
        model
            .node_features_of(node(&model, "value"), &states)
            .is_err()
    );
}
