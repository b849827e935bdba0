//! A plugin whose declaration panics: the host must refuse it and keep running.
use optinf_framework::plugin::PluginDeclaration;

fn declare() -> PluginDeclaration {
    panic!("this declaration is broken on purpose")
}

optinf_framework::export_plugin!(declare);
