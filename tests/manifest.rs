//! Every end-to-end test file in `tests/` is a test target of exactly one package: the library's
//! (`Cargo.toml`) or the program's (`cli/Cargo.toml`, the tests that run the `optinf` binary).
//! Both manifests list their targets by hand (`autotests = false`), so a new file that neither
//! lists would silently never run; this test fails instead.

use std::fs;
use std::path::Path;

fn listed(manifest: &str, prefix: &str) -> Vec<String> {
    manifest
        .lines()
        .filter_map(|l| l.trim().strip_prefix("path = \""))
        .filter_map(|p| p.strip_suffix('"'))
        .filter_map(|p| p.strip_prefix(prefix))
        .map(str::to_string)
        .collect()
}

#[test]
fn every_test_file_is_listed_in_exactly_one_manifest() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let read = |p: &str| fs::read_to_string(root.join(p)).expect("a readable manifest");
    let library = listed(&read("Cargo.toml"), "tests/");
    let program = listed(&read("cli/Cargo.toml"), "../tests/");
    let mut missing = Vec::new();
    for entry in fs::read_dir(root.join("tests")).expect("the tests folder") {
        let path = entry.expect("an entry").path();
        if path.extension().is_none_or(|e| e != "rs") {
            continue;
        }
        let name = path
            .file_name()
            .and_then(|n| n.to_str())
            .expect("a file name")
            .to_string();
        let count = library.iter().filter(|f| **f == name).count()
            + program.iter().filter(|f| **f == name).count();
        if count != 1 {
            missing.push(format!("tests/{name} is listed {count} times"));
        }
    }
    assert!(
        missing.is_empty(),
        "list each file once as a [[test]] of Cargo.toml or cli/Cargo.toml:\n{}",
        missing.join("\n")
    );
}
