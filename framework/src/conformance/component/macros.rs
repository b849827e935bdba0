//! The [`conformance_tests!`](crate::conformance_tests) macro: one `#[test]` per listed kind.

/// Generates one `#[test]` per listed kind, each running the conformance kit and failing with the
/// whole report when a check fails. Plugin authors invoke it in a test file of their crate, with
/// the kinds under their namespaced names (`plugins/laplace/tests/contexts.rs` is this example,
/// compiled and run in CI for the guide's plugin):
///
/// ```ignore
/// use optinf_framework::conformance::{component_context, feature_context};
/// use optinf_framework::registry::Registry;
/// use optinf_framework::serde_json::json;
/// use optinf_framework::space::Space;
///
/// fn registry() -> Registry {
///     let mut r = Registry::new();
///     my_plugin::declare().register(&mut r).expect("the kinds register"); // as `mine/...`
///     r
/// }
///
/// optinf_framework::conformance_tests! {
///     registry = registry();
///     feature_map rbf_conforms("mine/rbf", json!({"centres": 9}), feature_context(Space::boxed(vec![-1.0], vec![1.0])));
///     activation gating_conforms("mine/gating", json!({}), component_context(Space::boxed(vec![-1.0; 3], vec![1.0; 3]), 3, Space::unbounded(1)));
///     termination hazard_conforms("mine/hazard", json!({}), component_context(Space::boxed(vec![-1.0; 3], vec![1.0; 3]), 3, Space::unbounded(1)));
///     sub_policy vonmises_conforms("mine/vonmises", json!({}), component_context(Space::boxed(vec![-1.0; 3], vec![1.0; 3]), 3, Space::unbounded(1)));
///     send_sync types_are_send_sync(my_plugin::Rbf, my_plugin::VonMises);
/// }
/// ```
///
/// Each entry is `family test_name(kind, sample_params_json, context);` with `family` one of
/// `feature_map` (a [`FeatureContext`](crate::component::FeatureContext)), `activation`, `termination`, `sub_policy` (a
/// [`ComponentContext`](crate::component::ComponentContext)), or `send_sync test_name(Type, ...);`, a compile-time check that the
/// concrete types are `Send + Sync`. An optional `options = expr;` after the registry sets the
/// [`KitOptions`](crate::conformance::KitOptions) of every entry.
#[macro_export]
macro_rules! conformance_tests {
    (registry = $reg:expr; options = $opts:expr; $($rest:tt)*) => {
        $crate::conformance_tests!(@item [$reg] [$opts] $($rest)*);
    };
    (registry = $reg:expr; $($rest:tt)*) => {
        $crate::conformance_tests!(@item [$reg] [$crate::conformance::KitOptions::default()] $($rest)*);
    };
    (@item [$reg:expr] [$opts:expr]) => {};
    (@item [$reg:expr] [$opts:expr] feature_map $name:ident ($kind:expr, $params:expr, $ctx:expr $(,)?); $($rest:tt)*) => {
        #[test]
        fn $name() {
            let registry = $reg;
            $crate::conformance::check_feature_map_with(&registry, $kind, &$params, &$ctx, &$opts).assert_passed();
        }
        $crate::conformance_tests!(@item [$reg] [$opts] $($rest)*);
    };
    (@item [$reg:expr] [$opts:expr] activation $name:ident ($kind:expr, $params:expr, $ctx:expr $(,)?); $($rest:tt)*) => {
        #[test]
        fn $name() {
            let registry = $reg;
            $crate::conformance::check_activation_with(&registry, $kind, &$params, &$ctx, &$opts).assert_passed();
        }
        $crate::conformance_tests!(@item [$reg] [$opts] $($rest)*);
    };
    (@item [$reg:expr] [$opts:expr] termination $name:ident ($kind:expr, $params:expr, $ctx:expr $(,)?); $($rest:tt)*) => {
        #[test]
        fn $name() {
            let registry = $reg;
            $crate::conformance::check_termination_with(&registry, $kind, &$params, &$ctx, &$opts).assert_passed();
        }
        $crate::conformance_tests!(@item [$reg] [$opts] $($rest)*);
    };
    (@item [$reg:expr] [$opts:expr] sub_policy $name:ident ($kind:expr, $params:expr, $ctx:expr $(,)?); $($rest:tt)*) => {
        #[test]
        fn $name() {
            let registry = $reg;
            $crate::conformance::check_sub_policy_with(&registry, $kind, &$params, &$ctx, &$opts).assert_passed();
        }
        $crate::conformance_tests!(@item [$reg] [$opts] $($rest)*);
    };
    (@item [$reg:expr] [$opts:expr] send_sync $name:ident ($($ty:ty),+ $(,)?); $($rest:tt)*) => {
        #[test]
        fn $name() {
            // Compiles only if every type is Send + Sync.
            $( $crate::conformance::assert_send_sync::<$ty>(); )+
        }
        $crate::conformance_tests!(@item [$reg] [$opts] $($rest)*);
    };
}
