//! What both catalogues share: the case structs, the loops that run them, and the fixtures
//! (the broken plugin libraries, the examples folder, scratch folders).

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::process::Command;

use optinf_framework::error::Error;

use crate::plugin_libs;

/// What a library case's `run` gives: it must be an error.
pub type Res = optinf_framework::Result<()>;

// ---------------------------------------------------------------------------------------------
// The cases
// ---------------------------------------------------------------------------------------------

/// A library case: `run` must fail with an error whose root satisfies `expect` and whose message
/// (with its places) contains every string of `contains`.
pub struct LibCase {
    pub name: &'static str,
    pub run: fn() -> Res,
    pub expect: fn(&Error) -> bool,
    pub contains: &'static [&'static str],
}

/// A command-line case: the files to write into a fresh folder (the working directory), the
/// arguments, and what the one-line message must contain. In files and arguments, `{ex}` is the
/// examples folder and `{lib:NAME}` the path of plugin library NAME.
pub struct CliCase {
    pub name: &'static str,
    pub files: &'static [(&'static str, &'static str)],
    pub args: &'static [&'static str],
    pub contains: &'static [&'static str],
}

// ---------------------------------------------------------------------------------------------
// Running them
// ---------------------------------------------------------------------------------------------

/// Runs every library case and fails with the list of those that did not fail as they should.
pub fn check_library(cases: &[LibCase]) {
    let mut failures = Vec::new();
    for case in cases {
        let outcome = catch_unwind(AssertUnwindSafe(case.run));
        let problem = match outcome {
            Err(_) => Some("panicked".to_string()),
            Ok(Ok(())) => Some("did not fail".to_string()),
            Ok(Err(e)) => {
                let message = e.to_string();
                println!("{} → {message}", case.name);
                let mut problems = Vec::new();
                if !(case.expect)(e.root()) {
                    problems.push(format!("unexpected variant {:?}", e.root()));
                }
                for s in case.contains {
                    if !message.contains(s) {
                        problems.push(format!("lacks {s:?}"));
                    }
                }
                if message.contains('\n') {
                    problems.push("is more than one line".into());
                }
                (!problems.is_empty())
                    .then(|| format!("{}; message: {message}", problems.join(", ")))
            }
        };
        if let Some(p) = problem {
            failures.push(format!("  {}: {p}", case.name));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} library cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

/// `text` with `{ex}` and `{lib:NAME}` filled in (see [`CliCase`]).
fn expand(text: &str) -> String {
    let mut out = text.replace("{ex}", &examples().display().to_string());
    while let Some(i) = out.find("{lib:") {
        let end = i + out[i..].find('}').unwrap();
        let path = lib(&out[i + 5..end]);
        out.replace_range(i..=end, &path.display().to_string());
    }
    out
}

/// Runs every command-line case in a fresh folder and fails with the list of those that did not
/// fail as they should.
pub fn check_command_line(cases: &[CliCase]) {
    let mut failures = Vec::new();
    for (i, case) in cases.iter().enumerate() {
        let dir = scratch(&format!("cli-{i}"));
        for (name, text) in case.files {
            let p = dir.join(name);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(&p, expand(text)).unwrap();
        }
        let out = Command::new(env!("CARGO_BIN_EXE_optinf"))
            .current_dir(&dir)
            .env("RUST_BACKTRACE", "0")
            .args(case.args.iter().map(|a| expand(a)))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
        println!("{} → {}", case.name, stderr.trim_end());
        let mut problems = Vec::new();
        match out.status.code() {
            Some(0) => problems.push("exited 0".to_string()),
            Some(101) => problems.push("panicked (exit 101)".to_string()),
            None => problems.push("killed by a signal".to_string()),
            Some(_) => {}
        }
        let lines: Vec<&str> = stderr.lines().collect();
        if lines.len() != 1 {
            problems.push(format!("{} lines on stderr", lines.len()));
        }
        if !stderr.starts_with("error: ") {
            problems.push("stderr does not start with `error: `".into());
        }
        for s in case.contains {
            let s = expand(s);
            if !stderr.contains(&s) {
                problems.push(format!("lacks {s:?}"));
            }
        }
        if case.args[0] == "fit"
            && dir.join("model.json").exists()
            && !case.files.iter().any(|(n, _)| *n == "model.json")
        {
            problems.push("wrote model.json".into());
        }
        if !problems.is_empty() {
            failures.push(format!(
                "  {}: {}; stderr: {}",
                case.name,
                problems.join(", "),
                stderr.trim_end()
            ));
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
    assert!(
        failures.is_empty(),
        "{} of {} command-line cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

// ---------------------------------------------------------------------------------------------
// Fixtures
// ---------------------------------------------------------------------------------------------

/// The broken plugin libraries that the cases load.
const PLUGIN_FIXTURES: &[&str] = &[
    "optinf-test-plugin-broken-abi",
    "optinf-test-plugin-no-entry",
    "optinf-test-plugin-misbehaving",
    "optinf-test-plugin-unnamed",
    "optinf-test-plugin-panicking-declaration",
];

/// The path of plugin library `name`, one of [`PLUGIN_FIXTURES`] (built on first use, with the
/// profile of this test).
pub fn lib(name: &str) -> PathBuf {
    plugin_libs::library("the plugin fixtures", PLUGIN_FIXTURES, name)
}

pub fn examples() -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).join("examples")
}

pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("optinf-bad-input-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
