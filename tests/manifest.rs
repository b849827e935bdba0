//! Every end-to-end test target in `tests/` is a test target of exactly one package: the
//! library's (`Cargo.toml`) or the program's (`cli/Cargo.toml`, the tests that run the `optinf`
//! binary). Both manifests list their targets by hand (`autotests = false`), so a new target that
//! neither lists would silently never run; this test fails instead.
//!
//! A target is a file `tests/NAME.rs` or a directory `tests/DIR/` whose crate root is
//! `tests/DIR/main.rs` (its other files are modules of that crate). The folders of
//! [`NOT_TARGETS`] hold no target.

use std::fs;
use std::path::Path;

/// The folders of `tests/` that are not test targets: helper modules the targets include, data
/// files, and the plugin crates the plugin tests build.
const NOT_TARGETS: &[&str] = &["common", "fixtures", "plugins"];

fn listed(manifest: &str, prefix: &str) -> Vec<String> {
    manifest
        .lines()
        .filter_map(|l| l.trim().strip_prefix("path = \""))
        .filter_map(|p| p.strip_suffix('"'))
        .filter_map(|p| p.strip_prefix(prefix))
        .map(str::to_string)
        .collect()
}

/// The targets in the folder `tests` (paths relative to it: `NAME.rs`, `DIR/main.rs`), and the
/// directories that are neither a target nor one of [`NOT_TARGETS`].
fn targets(tests: &Path) -> (Vec<String>, Vec<String>) {
    let (mut targets, mut strays) = (Vec::new(), Vec::new());
    for entry in fs::read_dir(tests).expect("the tests folder") {
        let path = entry.expect("an entry").path();
        let name = path
            .file_name()
            .and_then(|n| n.to_str())
            .expect("a file name")
            .to_string();
        if path.is_dir() {
            if NOT_TARGETS.contains(&name.as_str()) {
                continue;
            }
            if path.join("main.rs").is_file() {
                targets.push(format!("{name}/main.rs"));
            } else {
                strays.push(name);
            }
        } else if path.extension().is_some_and(|e| e == "rs") {
            targets.push(name);
        }
    }
    targets.sort();
    strays.sort();
    (targets, strays)
}

/// What is wrong with how the manifests list the targets of the folder `tests`, given the paths
/// (relative to it) that the library's and the program's manifests list.
fn problems(tests: &Path, library: &[String], program: &[String]) -> Vec<String> {
    let (targets, strays) = targets(tests);
    let mut problems = Vec::new();
    for dir in strays {
        problems.push(format!(
            "tests/{dir}/ has no main.rs: a test directory's crate root is tests/{dir}/main.rs \
             (a folder that holds no test goes in NOT_TARGETS in tests/manifest.rs)"
        ));
    }
    for target in &targets {
        let count = library
            .iter()
            .chain(program)
            .filter(|f| *f == target)
            .count();
        if count != 1 {
            problems.push(format!("tests/{target} is listed {count} times"));
        }
    }
    for path in library.iter().chain(program) {
        if !targets.contains(path) {
            problems.push(format!(
                "tests/{path} is listed but is not a test target (tests/NAME.rs or \
                 tests/DIR/main.rs)"
            ));
        }
    }
    problems
}

#[test]
fn every_test_file_is_listed_in_exactly_one_manifest() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let read = |p: &str| fs::read_to_string(root.join(p)).expect("a readable manifest");
    let library = listed(&read("Cargo.toml"), "tests/");
    let program = listed(&read("cli/Cargo.toml"), "../tests/");
    let missing = problems(&root.join("tests"), &library, &program);
    assert!(
        missing.is_empty(),
        "list each file once as a [[test]] of Cargo.toml or cli/Cargo.toml:\n{}",
        missing.join("\n")
    );
}

/// The check above can fail: on a made-up `tests/` folder it names the file and the directory
/// that no manifest lists, the target listed twice, the directory without a `main.rs`, and the
/// module listed as if it were a target; and it accepts the folder once all is listed right.
#[test]
fn the_manifest_check_names_every_target_that_is_not_listed_once() {
    let tests = std::env::temp_dir().join(format!("optinf-manifest-{}", std::process::id()));
    let _ = fs::remove_dir_all(&tests);
    for file in [
        "a.rs",
        "b.rs",
        "suite/main.rs",
        "suite/part.rs",
        "other/main.rs",
        "loose/part.rs",
        "common/mod.rs",
        "fixtures/data.rs",
        "plugins/p/src/lib.rs",
    ] {
        let path = tests.join(file);
        fs::create_dir_all(path.parent().expect("a parent")).expect("a scratch folder");
        fs::write(&path, "").expect("a scratch file");
    }
    fs::write(tests.join("README.md"), "").expect("a scratch file");
    let list = |paths: &[&str]| paths.iter().map(|p| p.to_string()).collect::<Vec<_>>();

    let found = problems(
        &tests,
        &list(&["a.rs", "suite/main.rs"]),
        &list(&["a.rs", "suite/part.rs"]),
    );
    let expected = [
        "tests/loose/ has no main.rs",
        "tests/a.rs is listed 2 times",
        "tests/b.rs is listed 0 times",
        "tests/other/main.rs is listed 0 times",
        "tests/suite/part.rs is listed but is not a test target",
    ];
    assert_eq!(found.len(), expected.len(), "{found:#?}");
    for (f, e) in found.iter().zip(expected) {
        assert!(f.starts_with(e), "{f:?} does not start with {e:?}");
    }

    fs::remove_dir_all(tests.join("loose")).expect("a scratch folder");
    let fixed = problems(
        &tests,
        &list(&["a.rs", "suite/main.rs"]),
        &list(&["b.rs", "other/main.rs"]),
    );
    assert_eq!(fixed, Vec::<String>::new());
    let _ = fs::remove_dir_all(&tests);
}
