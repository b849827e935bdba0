//! Every built-in kind passes the framework's conformance kit (issue 3), run through the public
//! macro exactly as a plugin author would.

// Test helpers as well as tests may unwrap: a failed unwrap is a failed test (clippy.toml's
// allow-unwrap-in-tests covers only #[test] functions).
#![allow(clippy::unwrap_used)]

use optinf_framework::Registry;
use optinf_framework::conformance::{component_context, feature_context};
use optinf_framework::space::Space;
use serde_json::json;

fn registry() -> Registry {
    let mut r = Registry::new();
    optinf_components::register(&mut r).expect("built-in kinds register");
    r
}

fn cube(d: usize) -> Space {
    Space::boxed(vec![-1.0; d], vec![1.0; d])
}

fn continuous(d: usize) -> Space {
    Space::unbounded(d)
}

optinf_framework::conformance_tests! {
    registry = registry();

    feature_map tabular_features(
        "tabular", json!({}), feature_context(Space::discrete(5)));
    feature_map polynomial_squared(
        "polynomial", json!({"degree": 2}),
        feature_context(Space::boxed(vec![-1.0, 0.0, -3.0], vec![1.0, 5.0, 3.0])));
    feature_map polynomial_cubic_without_cross_terms(
        "polynomial", json!({"degree": 3, "cross_terms": false, "constant": false}), feature_context(cube(2)));
    feature_map polynomial_with_scale_on_an_unbounded_space(
        "polynomial", json!({"degree": 2, "scale": {"low": [-2.0, -2.0], "high": [2.0, 2.0]}}),
        feature_context(Space::unbounded(2)));
    feature_map fourier_order_three(
        "fourier", json!({"order": 3}), feature_context(Space::boxed(vec![0.0, -16.0], vec![1.0, 16.0])));
    feature_map periodic_angle(
        "periodic", json!({"dims": [0]}),
        feature_context(Space::boxed(vec![-std::f64::consts::PI, -16.0], vec![std::f64::consts::PI, 16.0])));
    feature_map bias_column("bias", json!({}), feature_context(cube(2)));
    feature_map concat_identity("concat", json!({}), feature_context(cube(3)));

    activation tabular_activation(
        "tabular", json!({}), component_context(Space::discrete(5), 3, Space::discrete(4)));
    activation softmax_activation(
        "softmax", json!({}), component_context(cube(3), 3, continuous(1)));
    activation softmax_activation_two_options_no_l2(
        "softmax", json!({"l2": 0.0}), component_context(cube(2), 2, continuous(1)));

    termination tabular_termination(
        "tabular", json!({}), component_context(Space::discrete(5), 2, Space::discrete(4)));
    termination logistic_termination(
        "logistic", json!({"init_prob": 0.2}), component_context(cube(3), 2, continuous(1)));
    termination logistic_termination_without_intercept(
        "logistic", json!({"intercept": false}), component_context(cube(3), 2, continuous(1)));
    termination always_terminates(
        "always", json!({}), component_context(cube(3), 2, continuous(1)));
    termination constant_termination(
        "constant", json!({"p": 0.2}), component_context(cube(3), 2, continuous(1)));

    sub_policy categorical_sub_policy(
        "categorical", json!({}), component_context(Space::discrete(5), 2, Space::discrete(4)));
    sub_policy tabular_sub_policy(
        "tabular", json!({}), component_context(Space::discrete(5), 2, Space::discrete(4)));
    sub_policy softmax_sub_policy(
        "softmax", json!({}), component_context(cube(3), 2, Space::discrete(4)));
    sub_policy linear_gaussian_full(
        "linear_gaussian", json!({}), component_context(cube(3), 2, continuous(2)));
    sub_policy linear_gaussian_diagonal(
        "linear_gaussian", json!({"covariance": "diagonal", "init_std": 0.5}),
        component_context(cube(3), 2, continuous(3)));

    send_sync concrete_types_are_send_sync(
        optinf_components::TabularFeatures,
        optinf_components::TabularSubPolicy,
        optinf_components::PolynomialFeatures,
        optinf_components::FourierFeatures,
        optinf_components::PeriodicFeatures,
        optinf_components::BiasFeatures,
        optinf_components::ConcatFeatures,
        optinf_components::TabularActivation,
        optinf_components::SoftmaxActivation,
        optinf_components::TabularTermination,
        optinf_components::LogisticTermination,
        optinf_components::FixedTermination,
        optinf_components::CategoricalSubPolicy,
        optinf_components::SoftmaxSubPolicy,
        optinf_components::LinearGaussian,
    );
}

/// Every registered kind appears above: a new kind without a conformance entry fails here.
#[test]
fn every_registered_kind_is_covered() {
    let r = registry();
    let listed = [
        ("feature map", "tabular"),
        ("feature map", "polynomial"),
        ("feature map", "fourier"),
        ("feature map", "periodic"),
        ("feature map", "bias"),
        ("feature map", "concat"),
        ("activation", "tabular"),
        ("activation", "softmax"),
        ("termination", "tabular"),
        ("termination", "logistic"),
        ("termination", "always"),
        ("termination", "constant"),
        ("sub_policy", "categorical"),
        ("sub_policy", "softmax"),
        ("sub_policy", "tabular"),
        ("sub_policy", "linear_gaussian"),
    ];
    let registered: Vec<(&str, String)> =
        r.kinds().into_iter().map(|k| (k.family, k.kind)).collect();
    for (family, kind) in &registered {
        assert!(
            listed.iter().any(|(f, k)| f == family && k == kind),
            "{family} `{kind}` is registered but has no conformance test"
        );
    }
    assert_eq!(registered.len(), listed.len());
}
