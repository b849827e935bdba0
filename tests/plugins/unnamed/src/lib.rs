//! A plugin without a name: its kinds would land in the built-in namespace and clash with
//! built-in kinds (`tabular`), so the host must refuse it.
use optinf_framework::plugin::PluginDeclaration;
use optinf_framework::serde_json::json;

fn declare() -> PluginDeclaration {
    PluginDeclaration::new("").environment(
        "tabular",
        "clashes",
        |p, _| Err(optinf_framework::Error::input(p.place(), "never built")),
        json!({}),
    )
}

optinf_framework::export_plugin!(declare);
