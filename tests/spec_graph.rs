//! The spec graph refuses what cannot be built, naming the place; a fitted model saves and loads
//! back to bit-identical predictions.

#![allow(clippy::unwrap_used)]

mod common;

use nalgebra::DMatrix;
use optinf_framework::component::{FeatureContext, FeatureMap};
use optinf_framework::em::{PreparedData, Silent, initialize, run_em};
use optinf_framework::error::{Error, RegistryError, SpecError};
use optinf_framework::registry::{Origin, Registry};
use optinf_framework::{Dataset, OptionModel, Result, Space};
use serde_json::{Value, json};

fn registry() -> Registry {
    let mut r = optinf::registry().unwrap();
    // A test-only feature map with a fixed input width of 3, to provoke a width mismatch.
    #[derive(Debug)]
    struct Fixed3;
    impl FeatureMap for Fixed3 {
        fn kind(&self) -> &str {
            "fixed3"
        }
        fn input_dim(&self) -> usize {
            3
        }
        fn output_space(&self) -> Space {
            Space::unbounded(3)
        }
        fn transform(&self, input: &DMatrix<f64>) -> Result<DMatrix<f64>> {
            Ok(input.clone())
        }
        fn to_spec(&self) -> Value {
            json!({})
        }
    }
    r.registrar(Origin::built_in("test"))
        .feature_map("fixed3", "test", |_, _: &FeatureContext| {
            Ok(Box::new(Fixed3))
        })
        .unwrap();
    r
}

fn build_err(spec: Value, obs: Space, act: Space) -> Error {
    let spec = OptionModel::parse_spec(&spec.to_string(), "spec").unwrap();
    OptionModel::build(&spec, &registry(), Some(&obs), Some(&act)).unwrap_err()
}

fn base() -> Value {
    json!({
        "options": 2,
        "activation": {"type": "tabular"},
        "termination": {"type": "tabular"},
        "sub_policy": {"type": "categorical"}
    })
}

#[test]
fn unknown_node_is_named() {
    let mut s = base();
    s["activation"]["features"] = json!("quad");
    let e = build_err(s, Space::discrete(3), Space::discrete(2));
    assert!(
        matches!(&e, Error::Spec(SpecError::UnknownNode { place, node, .. }) if place == "activation" && node == "quad"),
        "{e}"
    );
    let mut s = base();
    s["features"] = json!({"a": {"type": "tabular", "input": "b"}});
    let e = build_err(s, Space::discrete(3), Space::discrete(2));
    assert!(
        e.to_string().contains("features.a") && e.to_string().contains("`b`"),
        "{e}"
    );
}

#[test]
fn cycle_is_named() {
    let mut s = base();
    s["features"] = json!({
        "a": {"type": "tabular", "input": "b"},
        "b": {"type": "tabular", "input": "c"},
        "c": {"type": "tabular", "input": "a"}
    });
    let e = build_err(s, Space::discrete(3), Space::discrete(2));
    match &e {
        Error::Spec(SpecError::Cycle { cycle }) => assert_eq!(cycle, &["a", "b", "c", "a"]),
        other => panic!("{other}"),
    }
}

#[test]
fn width_mismatch_is_named() {
    let mut s = base();
    s["features"] = json!({"f": {"type": "fixed3"}});
    let e = build_err(s, Space::unbounded(2), Space::discrete(2));
    assert!(
        matches!(&e, Error::Spec(SpecError::WidthMismatch { place, expected: 3, found: 2, .. }) if place == "features.f"),
        "{e}"
    );
}

#[test]
fn component_and_space_mismatch_is_named() {
    // A categorical sub-policy on a continuous action space.
    let e = build_err(base(), Space::discrete(3), Space::unbounded(1));
    assert!(
        matches!(&e, Error::Spec(SpecError::SpaceMismatch { place, .. }) if place == "sub_policy[0]"),
        "{e}"
    );
    assert!(
        e.to_string().contains("linear_gaussian"),
        "the message suggests the fix: {e}"
    );
    // A tabular activation on a continuous state.
    let e = build_err(base(), Space::unbounded(2), Space::discrete(2));
    assert!(
        matches!(&e, Error::Spec(SpecError::SpaceMismatch { place, .. }) if place == "activation"),
        "{e}"
    );
}

#[test]
fn unknown_kind_lists_the_known_ones() {
    let mut s = base();
    s["termination"]["type"] = json!("logisitc");
    let e = build_err(s, Space::discrete(3), Space::discrete(2));
    match &e {
        Error::Registry(RegistryError::UnknownKind { kind, known, .. }) => {
            assert_eq!(kind, "logisitc");
            assert!(known.contains(&"tabular".to_string()));
        }
        other => panic!("{other}"),
    }
    let mut s = base();
    s["sub_policy"] = json!({"probs": [0.5, 0.5]});
    let e = build_err(s, Space::discrete(3), Space::discrete(2));
    assert!(e.to_string().contains("missing \"type\""), "{e}");
}

#[test]
fn bad_settings_are_refused() {
    let mut s = base();
    s["options"] = json!(0);
    assert!(
        build_err(s, Space::discrete(3), Space::discrete(2))
            .to_string()
            .contains("at least one")
    );
    let mut s = base();
    s["termination"] = json!([{"type": "tabular"}]);
    let e = build_err(s, Space::discrete(3), Space::discrete(2));
    assert!(
        e.to_string().contains("lists 1 objects for 2 options"),
        "{e}"
    );
    let mut s = base();
    s["sub_policy"]["pseudo_cont"] = json!(1);
    let e = build_err(s, Space::discrete(3), Space::discrete(2));
    assert!(e.to_string().contains("unknown field `pseudo_cont`"), "{e}");
    let mut s = base();
    s["em"] = json!({"damping": 0.0});
    assert!(
        build_err(s, Space::discrete(3), Space::discrete(2))
            .to_string()
            .contains("em.damping")
    );
    let e = OptionModel::parse_spec(
        r#"{"options": 2, "activation": {}, "termination": {}, "sub_policy": {}, "extra": 1}"#,
        "s.json",
    )
    .unwrap_err();
    assert!(e.to_string().contains("unknown field `extra`"), "{e}");
    let e = OptionModel::parse_spec(r#"{"options": 2,"#, "s.json").unwrap_err();
    assert!(e.to_string().contains("s.json: line 1"), "{e}");
}

#[test]
fn saved_model_loads_back_to_bit_identical_predictions() {
    let data = Dataset::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/tabular-demos.json"
    ))
    .unwrap();
    let registry = registry();
    let spec = OptionModel::read_spec(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/tabular-spec.json"
    ))
    .unwrap();
    let mut model = OptionModel::for_data(&spec, &registry, &data).unwrap();
    initialize(&mut model, Some(&data), &spec.init, 1).unwrap();
    run_em(&mut model, &data, None, &spec.em, &mut Silent).unwrap();
    let text = model.to_json_string();
    let again = OptionModel::build(
        &OptionModel::parse_spec(&text, "saved").unwrap(),
        &registry,
        None,
        None,
    )
    .unwrap();
    let p1 = PreparedData::new(&model, &data).unwrap();
    let p2 = PreparedData::new(&again, &data).unwrap();
    let t1 = model.tables(p1.features(), p1.actions()).unwrap();
    let t2 = again.tables(p2.features(), p2.actions()).unwrap();
    assert_eq!(t1, t2, "tables differ after a save/load round trip");
    assert_eq!(
        again.to_json_string(),
        text,
        "saving again changes the file"
    );
}
