//! The framework's modules form layers that point one way: a module may use only modules of
//! lower layers (and itself). This test reads every source file, collects the `crate::<module>`
//! paths it names (in code and in doc links alike, so that a doc link cannot hide an upward
//! dependency either), and fails on any use of a module of the same or a higher layer. A cycle
//! between modules is then impossible.
//!
//! The table is the architecture of `docs/design.md`; changing a layer is a design decision, made
//! here and there together.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

/// The layers, lowest first; modules of one layer may not use each other.
const LAYERS: &[&[&str]] = &[
    // Core: what a component, environment, weighter or plugin crate compiles against.
    &["error", "interrupt", "rng"],
    &["io", "space"],
    &["data"],
    &["component", "env", "weighter", "settings"],
    &["registry", "spec"],
    &["schema", "plugin"],
    // The engine (feature `engine`).
    &["tables"],
    &["graph"],
    &["model"],
    &["em"],
    &["policy", "select"],
    // The conformance kit (feature `conformance`).
    &["conformance"],
];

fn layer_of(module: &str) -> Option<usize> {
    LAYERS.iter().position(|l| l.contains(&module))
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in fs::read_dir(dir).expect("the source folder is readable") {
        let path = entry.expect("a directory entry").path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The top-level module a source file belongs to (`src/em/estep.rs` → `em`).
fn module_of(src: &Path, file: &Path) -> String {
    let rel = file.strip_prefix(src).expect("a file below src");
    let first = rel.components().next().expect("a non-empty path");
    first
        .as_os_str()
        .to_string_lossy()
        .trim_end_matches(".rs")
        .to_string()
}

/// The modules named as `crate::<name>` in `text`.
fn used_modules(text: &str) -> Vec<String> {
    let mut found = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find("crate::") {
        rest = &rest[i + "crate::".len()..];
        let name: String = rest
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect();
        if !name.is_empty() {
            found.push(name);
        }
    }
    found
}

#[test]
fn modules_use_only_lower_layers() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files.sort();
    let mut violations = BTreeMap::<String, Vec<String>>::new();
    let mut seen = Vec::new();
    for file in &files {
        let module = module_of(&src, file);
        if module == "lib" {
            continue;
        }
        seen.push(module.clone());
        let Some(own) = layer_of(&module) else {
            violations
                .entry(module.clone())
                .or_default()
                .push("is in no layer of tests/layers.rs: add it".into());
            continue;
        };
        let text = fs::read_to_string(file).expect("a readable source file");
        for used in used_modules(&text) {
            if used == module || layer_of(&used).is_none() {
                // Itself, or an item of the crate root (`crate::Result`, a macro).
                continue;
            }
            let theirs = layer_of(&used).expect("checked above");
            if theirs >= own {
                violations.entry(module.clone()).or_default().push(format!(
                    "{} uses `crate::{used}` (layer {theirs}, not below its own layer {own})",
                    file.strip_prefix(&src).expect("below src").display()
                ));
            }
        }
    }
    for layer in LAYERS {
        for m in *layer {
            assert!(
                seen.iter().any(|s| s == m),
                "tests/layers.rs lists `{m}`, which is no module of src/: remove it"
            );
        }
    }
    let report: Vec<String> = violations
        .iter()
        .flat_map(|(m, v)| v.iter().map(move |line| format!("{m}: {line}")))
        .collect();
    assert!(
        report.is_empty(),
        "modules that use a module of their own or a higher layer:\n{}",
        report.join("\n")
    );
}

#[test]
fn the_check_sees_an_upward_use() {
    // The scanner itself: a use of a higher layer in code or in a doc link is found.
    let text = "use crate::em::e_step;\n/// see [`x`](crate::model::OptionModel)\n";
    assert_eq!(used_modules(text), vec!["em", "model"]);
    assert!(layer_of("em") > layer_of("weighter"));
}
