//! An experiment as jobs for a distributed engine (the Ray runner, python/optinf/ray.py): the
//! driver's side, [`RawDriver`] — the plan, a self-contained payload for the workers, and the
//! run folder, written only here — and the worker's side, [`run_job`], which runs one job of a
//! payload and gives back its record as JSON text, writing nothing.
//!
//! The payload carries everything a job needs except the plugin libraries: the spec's JSON (the
//! quick patch applied, plugin paths absolute) and the text of every data file the jobs read,
//! so that workers need no file system shared with the driver. Plugins are code, loaded from
//! the same path on each worker.

use std::path::PathBuf;
use std::time::Instant;

use optinf::experiment::{DataFiles, Experiment, JobRecord, Prepared, RunDriver, RunOptions};
use optinf_framework::Error;
use pyo3::prelude::*;
use serde_json::{Value, json};

use crate::errors::{About, PluginError, guard, interruptible, to_py};

/// What tells a payload apart from other JSON, and its format's version.
const PAYLOAD_FORMAT: &str = "optinf job payload 1";

/// The driver of a distributed run: the experiment prepared (spec checked, plugins loaded,
/// plan made) and its run folder started (created, or reopened with `resume`). Only this
/// object writes the folder: each record a worker gives back is checked and saved, and
/// `finish` derives the summary, metrics and plots, as `optinf run` does.
#[pyclass(module = "optinf._optinf", frozen)]
pub struct RawDriver {
    prepared: Prepared,
    folder: PathBuf,
    force: bool,
    started: Instant,
    payload: String,
}

impl RawDriver {
    fn driver(&self) -> Result<RunDriver<'_>, Error> {
        RunDriver::reopen(&self.prepared, &self.folder, self.force)
    }
}

#[pymethods]
impl RawDriver {
    /// Prepares the spec at `spec` and starts its run folder (`out`, default
    /// `runs/<name>-<timestamp>`; `force` reuses an existing folder, `resume` continues one).
    #[new]
    #[pyo3(signature = (spec, out=None, quick=false, force=false, resume=false, plugins=Vec::new()))]
    fn new(
        py: Python<'_>,
        spec: PathBuf,
        out: Option<PathBuf>,
        quick: bool,
        force: bool,
        resume: bool,
        plugins: Vec<PathBuf>,
    ) -> PyResult<Self> {
        guard(|| {
            let started = Instant::now();
            let options = RunOptions {
                quick,
                out,
                force,
                plugins: plugins.clone(),
                resume,
                observer: None,
            };
            let made = py.detach(|| -> Result<RawDriver, Error> {
                let experiment = Experiment::from_file(&spec)?;
                let prepared = experiment.prepare(quick, &plugins)?;
                let payload = payload(&prepared, &spec.display().to_string())?;
                let folder = RunDriver::start(&prepared, &options)?.root().to_path_buf();
                Ok(RawDriver {
                    prepared,
                    folder,
                    force,
                    started,
                    payload,
                })
            });
            made.map_err(|e| to_py(&e, About::Spec))
        })
    }

    /// The run folder.
    #[getter]
    fn folder(&self) -> String {
        self.folder.display().to_string()
    }

    /// The experiment's name (after the quick patch).
    #[getter]
    fn name(&self) -> String {
        self.prepared.spec.name.clone()
    }

    /// Every job id of the plan, in plan order.
    fn job_ids(&self) -> Vec<String> {
        self.prepared.jobs.iter().map(|j| j.id.clone()).collect()
    }

    /// The ids of the jobs that have no record in the run folder yet, in plan order.
    fn pending(&self) -> PyResult<Vec<String>> {
        guard(|| {
            let driver = self.driver().map_err(|e| to_py(&e, About::Spec))?;
            Ok(driver.pending().iter().map(|j| j.id.clone()).collect())
        })
    }

    /// The plugin libraries loaded: `(name, path, sha256)` each.
    fn plugins(&self) -> Vec<(String, String, String)> {
        self.prepared
            .plugins
            .iter()
            .map(|p| {
                (
                    p.name.clone(),
                    p.path.display().to_string(),
                    p.sha256.clone(),
                )
            })
            .collect()
    }

    /// The payload of every job: JSON text for [`run_job`].
    fn payload(&self) -> String {
        self.payload.clone()
    }

    /// Checks the record (JSON text, as [`run_job`] gives it) of job `job_id` and saves it
    /// into the run folder with its model; gives the job's warnings.
    fn save(&self, py: Python<'_>, job_id: &str, record: &str) -> PyResult<Vec<String>> {
        guard(|| {
            let saved = py.detach(|| -> Result<Vec<String>, Error> {
                let record =
                    JobRecord::from_json_str(record, &format!("the record of job {job_id}"))?;
                self.driver()?.save(job_id, &record)?;
                Ok(record.warnings().to_vec())
            });
            saved.map_err(|e| to_py(&e, About::Spec))
        })
    }

    /// Derives the run folder's files from the records of all jobs (fails, naming them, when
    /// some have none yet): gives `(summary JSON, plot files)`.
    fn finish(&self, py: Python<'_>) -> PyResult<(String, Vec<String>)> {
        guard(|| {
            let report = py.detach(|| self.driver()?.finish(self.started));
            let report = report.map_err(|e| to_py(&e, About::Spec))?;
            Ok((
                report.summary.to_string(),
                report
                    .plots
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect(),
            ))
        })
    }
}

/// The payload of a prepared experiment: its spec's JSON, the name of its file (`place`, as
/// errors name it) and the text of its data files (those the driver can read; a job of a file it
/// could not read reads it on the worker, and fails there with the same message as on one
/// machine).
fn payload(prepared: &Prepared, place: &str) -> Result<String, Error> {
    let mut data = serde_json::Map::new();
    for path in prepared.data_paths() {
        if let Ok(text) = std::fs::read_to_string(&path) {
            data.insert(path.display().to_string(), json!(text));
        }
    }
    Ok(json!({
        "format": PAYLOAD_FORMAT,
        "version": env!("CARGO_PKG_VERSION"),
        "spec": prepared.value,
        "place": place,
        "data": data,
    })
    .to_string())
}

/// A payload read back on a worker.
struct Payload {
    spec: Value,
    place: String,
    data: DataFiles,
    plugins: Vec<PathBuf>,
}

fn read_payload(text: &str) -> Result<Payload, Error> {
    let bad = |why: &str| {
        Error::input(
            "job payload",
            format!("{why}; give the text of RawDriver.payload() unchanged"),
        )
    };
    let value: Value =
        serde_json::from_str(text).map_err(|_| bad("not JSON (or not a job payload)"))?;
    if value["format"] != PAYLOAD_FORMAT {
        return Err(bad("not an optinf job payload of this format"));
    }
    let version = value["version"].as_str().unwrap_or("?");
    if version != env!("CARGO_PKG_VERSION") {
        return Err(Error::input(
            "job payload",
            format!(
                "made by optinf {version}, but this worker runs optinf {}: install the same version of optinf on the driver and every worker",
                env!("CARGO_PKG_VERSION")
            ),
        ));
    }
    let data = value["data"]
        .as_object()
        .map(|o| {
            o.iter()
                .filter_map(|(k, v)| Some((PathBuf::from(k), v.as_str()?.to_string())))
                .collect()
        })
        .unwrap_or_default();
    let plugins = serde_json::from_value(value["spec"]["plugins"].clone()).unwrap_or_default();
    Ok(Payload {
        place: value["place"].as_str().unwrap_or("experiment").to_string(),
        spec: value["spec"].clone(),
        data,
        plugins,
    })
}

/// This machine's name, as workers name themselves in errors.
fn host(py: Python<'_>) -> String {
    py.import("socket")
        .and_then(|s| s.call_method0("gethostname"))
        .and_then(|h| h.extract::<String>())
        .unwrap_or_else(|_| "(unknown host)".to_string())
}

/// The first plugin library of `payload` that this machine lacks, as the error that names the
/// worker and the path.
fn missing_here(py: Python<'_>, payload: &Payload) -> Option<PyErr> {
    if let Some(p) = payload.plugins.iter().find(|p| !p.is_file()) {
        return Some(PluginError::new_err(format!(
            "plugin library {} is missing on worker {}: the spec loads it, so install it at that path on every worker of the cluster",
            p.display(),
            host(py)
        )));
    }
    None
}

/// Runs job `job_id` of `payload` (the text of `RawDriver.payload()`) on this machine and gives
/// its record as JSON text; writes nothing. An RL job runs without a checkpoint: retried, it
/// starts again from its first iteration (and gives the same record). The work runs without
/// the GIL and stops on Ctrl-C (or Ray's `cancel`) with `KeyboardInterrupt`; errors are
/// optinf's typed exceptions, and a plugin library missing here names this worker and the path.
#[pyfunction]
pub fn run_job(py: Python<'_>, payload: &str, job_id: &str) -> PyResult<String> {
    guard(|| {
        let payload = read_payload(payload).map_err(|e| to_py(&e, About::Spec))?;
        if let Some(err) = missing_here(py, &payload) {
            return Err(err);
        }
        let Payload {
            spec, place, data, ..
        } = payload;
        let outcome = interruptible(py, move || -> Result<String, Error> {
            // The spec is the driver's after its quick patch, its plugin paths absolute.
            let prepared =
                Experiment::from_value(spec, &place, ".").prepare_with_data(false, &[], data)?;
            let job = prepared.job(job_id)?;
            Ok(prepared.run_job(job, None)?.to_json_string())
        })?;
        outcome.map_err(|e| to_py(&e, About::Spec))
    })
}
