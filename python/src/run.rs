//! Experiments and kinds: `run` (an experiment spec into a run folder, as `optinf run` does),
//! `list_kinds` (as `optinf list`) and `load_plugin`.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use optinf::experiment::{Experiment, JobRecord, RunObserver, RunOptions};
use optinf_framework::Error;
use pyo3::prelude::*;
use serde_json::json;

use crate::errors::{About, guard, interruptible, to_py};

/// Prints a run's plugins, plan and finished jobs on stderr, as the CLI's progress does.
struct Progress {
    done: AtomicUsize,
    jobs: AtomicUsize,
}

impl RunObserver for Progress {
    fn plugins_loaded(&self, plugins: &[optinf_framework::plugin::LoadedPlugin]) {
        for p in plugins {
            eprintln!(
                "loaded plugin `{}` from {} (sha256 {}); its code runs in this process",
                p.name,
                p.path.display(),
                p.sha256
            );
        }
    }

    fn planned(&self, jobs: usize, pending: usize) {
        self.jobs.store(jobs, Ordering::SeqCst);
        self.done.store(jobs - pending, Ordering::SeqCst);
    }

    fn finished(&self, id: &str, outcome: Result<&JobRecord, &Error>) {
        let n = self.done.fetch_add(1, Ordering::SeqCst) + 1;
        let total = self.jobs.load(Ordering::SeqCst);
        match outcome {
            Ok(record) => {
                eprintln!("job {id} done ({n}/{total})");
                for w in record.warnings() {
                    eprintln!("warning (job {id}): {w}");
                }
            }
            Err(_) => eprintln!("job {id} failed ({n}/{total})"),
        }
    }
}

/// Runs the experiment spec at `spec` into a run folder (`out`, default
/// `runs/<name>-<timestamp>`); gives `(folder, summary JSON)`.
#[pyfunction]
#[pyo3(signature = (spec, out=None, quick=false, force=false, resume=false, plugins=Vec::new(), progress=true))]
#[allow(clippy::too_many_arguments)]
pub fn run(
    py: Python<'_>,
    spec: PathBuf,
    out: Option<PathBuf>,
    quick: bool,
    force: bool,
    resume: bool,
    plugins: Vec<PathBuf>,
    progress: bool,
) -> PyResult<(String, String)> {
    guard(|| {
        let observer: Option<Arc<dyn RunObserver>> = progress.then(|| {
            Arc::new(Progress {
                done: AtomicUsize::new(0),
                jobs: AtomicUsize::new(0),
            }) as Arc<dyn RunObserver>
        });
        let options = RunOptions {
            quick,
            out,
            force,
            plugins,
            resume,
            observer,
        };
        let report = interruptible(py, || Experiment::from_file(&spec)?.run(&options))?
            .map_err(|e| to_py(&e, About::Spec))?;
        Ok((
            report.folder.display().to_string(),
            report.summary.to_string(),
        ))
    })
}

/// Every registered kind (built-in and of `plugins`): JSON list of `{family, kind, origin,
/// summary}`.
#[pyfunction]
#[pyo3(signature = (plugins=Vec::new()))]
pub fn list_kinds(plugins: Vec<PathBuf>) -> PyResult<String> {
    guard(|| {
        let registry = crate::model::registry(&plugins)?;
        let kinds: Vec<_> = registry
            .kinds()
            .iter()
            .map(|k| {
                json!({"family": k.family, "kind": k.kind, "origin": k.origin.to_string(), "summary": k.summary})
            })
            .collect();
        Ok(json!(kinds).to_string())
    })
}

/// Loads the plugin library at `path` (its code runs in this process) and gives what it
/// holds: JSON `{name, path, sha256, framework_version, kinds: [{family, kind, summary}]}`.
#[pyfunction]
pub fn load_plugin(path: PathBuf) -> PyResult<String> {
    guard(|| {
        let (_, loaded) =
            optinf::registry_and_plugins(&[&path]).map_err(|e| to_py(&e, About::Spec))?;
        let p = loaded.first().ok_or_else(|| {
            to_py(
                &Error::input("load_plugin", "no plugin loaded"),
                About::Spec,
            )
        })?;
        let kinds: Vec<_> = p
            .kinds
            .iter()
            .map(|k| json!({"family": k.family, "kind": k.kind, "summary": k.summary}))
            .collect();
        Ok(json!({
            "name": p.name,
            "path": p.path,
            "sha256": p.sha256,
            "framework_version": p.framework_version,
            "kinds": kinds,
        })
        .to_string())
    })
}
