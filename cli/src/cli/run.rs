//! `optinf run` and `optinf plot`: experiments into run folders.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use indicatif::{ProgressBar, ProgressStyle};
use optinf::experiment::{JobRecord, RunObserver, RunOptions, plot, run as run_experiment};
use optinf_framework::Error;

/// The progress bar of a run (hidden when stderr is not a terminal) and its warnings, printed
/// as each job finishes.
struct Progress {
    bar: ProgressBar,
}

impl Progress {
    fn new(name: &str) -> Self {
        let bar = if std::io::stderr().is_terminal() {
            let b = ProgressBar::new(0);
            b.set_style(
                ProgressStyle::with_template(
                    "{spinner} {elapsed_precise} [{bar:30}] {pos}/{len} jobs {msg}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            b.set_message(name.to_string());
            b
        } else {
            ProgressBar::hidden()
        };
        Progress { bar }
    }
}

/// The line `optinf` prints for each plugin library it loads (on stderr).
pub fn print_loaded(plugins: &[optinf_framework::plugin::LoadedPlugin]) {
    for p in plugins {
        eprintln!(
            "loaded plugin `{}` from {} (sha256 {}); its code runs in this process",
            p.name,
            p.path.display(),
            p.sha256
        );
    }
}

impl RunObserver for Progress {
    fn plugins_loaded(&self, plugins: &[optinf_framework::plugin::LoadedPlugin]) {
        self.bar.suspend(|| print_loaded(plugins));
    }

    fn planned(&self, jobs: usize, pending: usize) {
        self.bar.set_length(jobs as u64);
        self.bar.set_position((jobs - pending) as u64);
    }

    fn finished(&self, id: &str, outcome: Result<&JobRecord, &Error>) {
        // A failed job is not printed here: the run's error names every failed job, on one
        // line at the end.
        if let Ok(record) = outcome {
            for w in record.warnings() {
                self.bar.suspend(|| eprintln!("warning (job {id}): {w}"));
            }
        }
        self.bar.inc(1);
    }
}

pub fn run(
    spec: &Path,
    quick: bool,
    out: Option<PathBuf>,
    force: bool,
    resume: bool,
    plugins: &[PathBuf],
) -> Result<(), Error> {
    let progress = Arc::new(Progress::new(&spec.display().to_string()));
    let options = RunOptions {
        quick,
        out,
        force,
        plugins: plugins.to_vec(),
        resume,
        observer: Some(progress.clone()),
    };
    let report = run_experiment(spec, &options);
    progress.bar.finish_and_clear();
    let report = report?;
    let md = std::fs::read_to_string(report.folder.join("summary.md")).unwrap_or_default();
    println!("{md}");
    println!("run folder: {}", report.folder.display());
    for p in &report.plots {
        println!("plot: {}", p.display());
    }
    Ok(())
}

/// `optinf plugin check PATH`: the conformance kit on every kind of a plugin, each kind in a
/// child process of this program (unless `in_process`); an error (exit 1) when any check fails.
pub fn check_plugin(path: &Path, timeout: f64, in_process: bool) -> Result<(), Error> {
    if !(timeout.is_finite() && timeout > 0.0) {
        return Err(Error::input(
            "--timeout",
            format!("{timeout} is not a number of seconds > 0"),
        ));
    }
    let check = if in_process {
        optinf::plugin_check::check_plugin(path)?
    } else {
        let program = std::env::current_exe()
            .map_err(|e| Error::input("plugin check", format!("cannot find this program: {e}")))?;
        let child = |kind: Option<&str>| {
            let mut cmd = std::process::Command::new(&program);
            cmd.args(["plugin", "child"]).arg(path);
            if let Some(k) = kind {
                cmd.args(["--kind", k]);
            }
            cmd
        };
        optinf::plugin_check::check_plugin_isolated(
            path,
            &optinf::plugin_check::Isolation {
                child: &child,
                timeout: std::time::Duration::from_secs_f64(timeout),
            },
        )?
    };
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

/// `optinf plugin child PATH [--kind KIND]`: the child side of `plugin check` (hidden).
pub fn plugin_child(path: &Path, kind: Option<&str>) -> Result<(), Error> {
    let text = match kind {
        None => optinf::plugin_check::child_listing(path)?,
        Some(k) => optinf::plugin_check::child_check(path, k)?,
    };
    println!("{text}");
    Ok(())
}
