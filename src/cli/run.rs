//! `optinf run` and `optinf plot`: experiments into run folders.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use optinf::experiment::{RunOptions, plot, run as run_experiment};
use optinf_framework::Error;

pub fn run(
    spec: &Path,
    quick: bool,
    out: Option<PathBuf>,
    force: bool,
    resume: bool,
    plugins: &[PathBuf],
) -> Result<(), Error> {
    let options = RunOptions {
        quick,
        out,
        force,
        progress: std::io::stderr().is_terminal(),
        plugins: plugins.to_vec(),
        resume,
    };
    let report = run_experiment(spec, &options)?;
    let md = std::fs::read_to_string(report.folder.join("summary.md")).unwrap_or_default();
    println!("{md}");
    println!("run folder: {}", report.folder.display());
    for p in &report.plots {
        println!("plot: {}", p.display());
    }
    Ok(())
}

/// `optinf plugin check PATH`: the conformance kit on every kind of a plugin; an error (exit 1)
/// when any check fails.
pub fn check_plugin(path: &Path) -> Result<(), Error> {
    let check = optinf::plugin_check::check_plugin(path)?;
    print!("{}", check.table());
    if check.passed() {
        Ok(())
    } else {
        let failed = check.failures();
        Err(Error::input(
            format!("plugin check {}", path.display()),
            format!("{failed} conformance checks failed (see the table above)"),
        ))
    }
}

pub fn redraw(folder: &Path) -> Result<(), Error> {
    for p in plot(folder)? {
        println!("plot: {}", p.display());
    }
    Ok(())
}
