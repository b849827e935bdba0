//! Library cases: plugin libraries that do not load, and plugin components that misbehave.

use std::path::Path;

use nalgebra::DMatrix;
use optinf_framework::error::Error;
use optinf_framework::plugin::{PluginError, load_plugin};
use optinf_framework::{Actions, OptionModel, Space};
use serde_json::json;

use super::{continuous, file, parse, registry, with};
use crate::harness::{LibCase, Res, lib};

pub fn cases() -> Vec<LibCase> {
    vec![
        LibCase {
            name: "plugin: missing file",
            run: || load(Path::new("no/such/plugin.so")),
            expect: |e| matches!(plugin_err(e), Some(PluginError::Open { .. })),
            contains: &["no/such/plugin.so", "cannot load the plugin library"],
        },
        LibCase {
            name: "plugin: not a library",
            run: || load(&file("not-a-library.so", "not a library")),
            expect: |e| matches!(plugin_err(e), Some(PluginError::Open { .. })),
            contains: &["not-a-library.so", "cdylib"],
        },
        LibCase {
            name: "plugin: another ABI version",
            run: || load(&lib("optinf_test_plugin_broken_abi")),
            expect: |e| {
                matches!(
                    plugin_err(e),
                    Some(PluginError::AbiMismatch { plugin: 999, .. })
                )
            },
            contains: &[
                "optinf_test_plugin_broken_abi",
                "ABI version 999",
                "rebuild",
            ],
        },
        LibCase {
            name: "plugin: no entry point",
            run: || load(&lib("optinf_test_plugin_no_entry")),
            expect: |e| matches!(plugin_err(e), Some(PluginError::MissingEntryPoint { .. })),
            contains: &["optinf_test_plugin_no_entry", "export_plugin!"],
        },
        LibCase {
            name: "plugin: panics while declaring",
            run: || load(&lib("optinf_test_plugin_panicking_declaration")),
            expect: |e| matches!(plugin_err(e), Some(PluginError::BadPlugin { .. })),
            contains: &[
                "optinf_test_plugin_panicking_declaration",
                "panicked while declaring",
                "this declaration is broken on purpose",
            ],
        },
        LibCase {
            name: "plugin: kinds that clash with built-ins",
            run: || load(&lib("optinf_test_plugin_unnamed")),
            expect: |e| plugin_err(e).is_some(),
            contains: &["optinf_test_plugin_unnamed", "clash with built-in"],
        },
        LibCase {
            name: "plugin: a method that panics",
            run: || {
                let model = misbehaving_model("/sub_policy", "misbehaving/panicky")?;
                let phi = DMatrix::zeros(1, 2);
                model.sub_policies()[0]
                    .component
                    .log_prob(&phi, &Actions::Continuous(DMatrix::zeros(1, 1)))
                    .map(|_| ())
            },
            expect: |e| matches!(plugin_err(e), Some(PluginError::Panic { .. })),
            contains: &[
                "misbehaving/panicky",
                "log_prob panicked",
                "broken on purpose",
            ],
        },
        LibCase {
            name: "plugin: a method that returns NaN",
            run: || {
                let model = misbehaving_model("/activation", "misbehaving/nan")?;
                model
                    .activation()
                    .component
                    .log_probs(&DMatrix::zeros(1, 2))
                    .map(|_| ())
            },
            expect: |e| matches!(plugin_err(e), Some(PluginError::BadOutput { .. })),
            contains: &["misbehaving/nan", "NaN"],
        },
    ]
}

// ---------------------------------------------------------------------------------------------
// Helpers for these cases
// ---------------------------------------------------------------------------------------------

fn load(path: &Path) -> Res {
    load_plugin(path, &mut registry()).map(|_| ())
}

fn plugin_err(e: &Error) -> Option<&PluginError> {
    match e {
        Error::Plugin(p) => Some(p),
        _ => None,
    }
}

/// The [`continuous`] model with the component at `pointer` of the misbehaving plugin's `kind`,
/// built on `Box(2)` states and `Box(1)` actions with that plugin loaded.
fn misbehaving_model(pointer: &str, kind: &str) -> optinf_framework::Result<OptionModel> {
    let mut r = registry();
    load_plugin(&lib("optinf_test_plugin_misbehaving"), &mut r)?;
    let spec = parse(&with(continuous(), pointer, json!({ "type": kind })))?;
    OptionModel::build(
        &spec,
        &r,
        Some(&Space::unbounded(2)),
        Some(&Space::unbounded(1)),
    )
}
