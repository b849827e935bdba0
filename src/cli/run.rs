//! `optinf run` and `optinf plot`: experiments into run folders.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use optinf::experiment::{RunOptions, plot, run as run_experiment};
use optinf_framework::Error;

pub fn run(spec: &Path, quick: bool, out: Option<PathBuf>, force: bool) -> Result<(), Error> {
    let options = RunOptions {
        quick,
        out,
        force,
        progress: std::io::stderr().is_terminal(),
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

pub fn redraw(folder: &Path) -> Result<(), Error> {
    for p in plot(folder)? {
        println!("plot: {}", p.display());
    }
    Ok(())
}
