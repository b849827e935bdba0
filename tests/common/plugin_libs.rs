//! The workspace's plugin libraries, built for the tests that load them. Those tests belong to
//! the `optinf` program's package (`cli/`) and include this file on its own, with `#[path]`; it is
//! not part of `common/mod.rs`, which the library's tests include as well.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::process::Command;
use std::sync::OnceLock;

/// The path of plugin library `name` (its crate name, e.g. `optinf_test_plugin_no_entry`), after
/// building `packages` once per test binary with the profile of the running test. Every call in
/// one test binary passes the same list (a `const` of that test); `what` names them in the
/// message if the build fails.
pub fn library(what: &str, packages: &'static [&'static str], name: &str) -> PathBuf {
    static BUILT: OnceLock<(&'static [&'static str], PathBuf)> = OnceLock::new();
    let (built, dir) = BUILT.get_or_init(|| (packages, build(what, packages)));
    assert_eq!(
        *built, packages,
        "one list of plugin packages per test binary"
    );
    dir.join(format!(
        "{}{name}{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    ))
}

/// Builds `packages` with the profile of this test and gives the folder that profile writes
/// libraries to (`target/<profile>`).
fn build(what: &str, packages: &[&str]) -> PathBuf {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .arg("build")
        .arg("--quiet");
    if !cfg!(debug_assertions) {
        cmd.arg("--release");
    }
    for p in packages {
        cmd.args(["-p", p]);
    }
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "building {what} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let exe = std::env::current_exe().unwrap();
    exe.parent().unwrap().parent().unwrap().to_path_buf()
}
