//! The built-in `linear_gaussian` sub-policy compiled as a plugin (`lg/linear_gaussian`): the same
//! code on both sides of the boundary, so that a benchmark measures the boundary alone.
use optinf_framework::plugin::PluginDeclaration;
use optinf_framework::serde_json::json;
use optinf_framework::space::Space;

fn declare() -> PluginDeclaration {
    PluginDeclaration::new("lg").sub_policy(
        "linear_gaussian",
        "the built-in linear-Gaussian sub-policy, through the plugin boundary",
        optinf_components::sub_policy::linear_gaussian::LinearGaussian::build,
        json!({}),
        Space::boxed(vec![-1.0, -1.0], vec![1.0, 1.0]),
        Space::unbounded(1),
    )
}

optinf_framework::export_plugin!(declare);
