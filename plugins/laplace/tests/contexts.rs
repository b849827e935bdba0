//! The kit on the plugin's kind in contexts of the author's choosing, through the
//! `conformance_tests!` macro: more action dimensions, another feature width.

// guide: begin test_macro
use optinf_framework::conformance::component_context;
use optinf_framework::registry::Registry;
use optinf_framework::serde_json::json;
use optinf_framework::space::Space;

/// A registry holding the plugin's kinds under its namespace, as the host would load them.
fn registry() -> Registry {
    let mut registry = Registry::new();
    optinf_plugin_laplace::declare()
        .register(&mut registry)
        .expect("the kinds register");
    registry
}

optinf_framework::conformance_tests! {
    registry = registry();
    sub_policy three_action_dimensions(
        "laplace/constant",
        json!({"init_scale": 2.0, "min_scale": 1e-4}),
        component_context(Space::boxed(vec![-1.0; 4], vec![1.0; 4]), 3, Space::unbounded(3)));
    sub_policy saved_parameters(
        "laplace/constant",
        json!({"location": [0.5], "scale": [0.1]}),
        component_context(Space::discrete(5), 2, Space::boxed(vec![-1.0], vec![1.0])));
    send_sync laplace_is_send_sync(optinf_plugin_laplace::ConstantLaplace);
}
// guide: end test_macro
