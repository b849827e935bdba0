//! Experiments: `optinf run SPEC` runs an experiment spec end to end — environment, data source,
//! model, EM, evaluation rollouts — into a new run folder holding the spec, the fitted models,
//! metrics as JSON lines, a summary and plots.
//!
//! The unit of work is a job ([`plan`]): one variant and seed (and, in a comparison, one method).
//! A job runs from the spec and its id alone and gives back a [`JobRecord`], as data; only the
//! [`RunDriver`] writes the run folder, so the same records give the same folder whether the
//! jobs ran here on threads ([`Experiment::run`]) or elsewhere.
//!
//! ```no_run
//! use optinf::experiment::{Experiment, RunOptions};
//! let report = Experiment::from_file("experiments/pendulum-imitation.json")?
//!     .run(&RunOptions { quick: true, ..RunOptions::default() })?;
//! println!("{}", report.folder.display());
//! # Ok::<(), optinf::framework::Error>(())
//! ```

pub mod comparison;
pub mod driver;
pub mod evaluate;
pub mod folder;
pub mod imitation;
#[cfg(feature = "plots")]
pub mod pendulum_plots;
pub mod plan;
pub mod record;
pub mod reinforcement;
pub mod report;
#[cfg(feature = "plots")]
pub mod rl_plots;
#[cfg(feature = "plots")]
pub mod select_plots;
pub mod spec;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use optinf_framework::error::{Error, Result};
use optinf_framework::io::{from_value, read_text};
use optinf_framework::{Dataset, Registry};
use rayon::prelude::*;
use serde_json::{Value, json};

pub use driver::RunDriver;
pub use plan::{Job, Variant};
pub use record::JobRecord;
use spec::{DataSource, ExperimentKind, ExperimentSpec, merge_patch};

/// Hears the progress of a run: the CLI draws a progress bar and prints warnings from it, the
/// Python package reports to its caller. Called from the threads that run the jobs.
pub trait RunObserver: Send + Sync {
    /// The plugin libraries the run loaded (their code runs in this process).
    fn plugins_loaded(&self, plugins: &[optinf_framework::plugin::LoadedPlugin]) {
        let _ = plugins;
    }

    /// The plan: `jobs` in all, of which `pending` have no record yet.
    fn planned(&self, jobs: usize, pending: usize) {
        let _ = (jobs, pending);
    }

    /// Job `id` finished (its record is saved) or failed.
    fn finished(&self, id: &str, outcome: std::result::Result<&JobRecord, &Error>) {
        let _ = (id, outcome);
    }
}

/// Data files given in memory: each file's path as the spec names it, and its text. A job that
/// runs where the files are not (a cluster's worker) reads them from here; see
/// [`Experiment::prepare_with_data`] and [`Prepared::data_paths`].
pub type DataFiles = BTreeMap<PathBuf, String>;

/// How to run an experiment.
#[derive(Clone, Default)]
pub struct RunOptions {
    /// Apply the spec's `quick` patch.
    pub quick: bool,
    /// The run folder (default: `runs/<name>-<timestamp>`).
    pub out: Option<PathBuf>,
    /// Reuse an existing `out` folder, replacing its files.
    pub force: bool,
    /// Plugin libraries to load besides the spec's own `plugins`.
    pub plugins: Vec<PathBuf>,
    /// Continue the interrupted run in `out`: finished jobs are read back, an RL job continues
    /// from its last checkpointed iteration, the rest runs.
    pub resume: bool,
    /// Hears the progress (none: silent).
    pub observer: Option<Arc<dyn RunObserver>>,
}

impl std::fmt::Debug for RunOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunOptions")
            .field("quick", &self.quick)
            .field("out", &self.out)
            .field("force", &self.force)
            .field("plugins", &self.plugins)
            .field("resume", &self.resume)
            .field("observer", &self.observer.is_some())
            .finish()
    }
}

/// What a run produced.
#[derive(Debug, Clone)]
pub struct RunReport {
    /// The run folder.
    pub folder: PathBuf,
    /// The contents of `summary.json`: per-variant aggregates (`variants`) and per-job summaries
    /// (`jobs`).
    pub summary: Value,
    /// Plot files written.
    pub plots: Vec<PathBuf>,
    /// Wall time.
    pub seconds: f64,
}

/// Reads an experiment spec, applying the quick patch if asked.
pub fn read_spec(path: &Path, quick: bool) -> Result<(ExperimentSpec, Value)> {
    let text = read_text(path)?;
    parse_spec_str(&text, &path.display().to_string(), quick)
}

/// Parses and validates an experiment spec from JSON text, applying the quick patch if asked;
/// `place` names the source in errors. Gives the spec and its JSON value (after the patch).
pub fn parse_spec_str(text: &str, place: &str, quick: bool) -> Result<(ExperimentSpec, Value)> {
    let value: Value = optinf_framework::io::parse_json(text, place)?;
    parse_spec_value(value, place, quick)
}

fn parse_spec_value(mut value: Value, place: &str, quick: bool) -> Result<(ExperimentSpec, Value)> {
    if quick && let Some(patch) = value.get("quick").cloned() {
        merge_patch(&mut value, &patch);
        if let Some(name) = value
            .get("name")
            .and_then(Value::as_str)
            .map(|n| format!("{n}-quick"))
        {
            value["name"] = json!(name);
        }
    }
    let spec = parse_spec(&value, place)?;
    Ok((spec, value))
}

fn parse_spec(value: &Value, place: &str) -> Result<ExperimentSpec> {
    let spec: ExperimentSpec = from_value(value.clone()).map_err(|e| Error::Json {
        place: match &e.path {
            Some(path) => format!("{place}: field `{path}`"),
            None => place.to_string(),
        },
        line: 0,
        column: 0,
        message: e.message,
    })?;
    spec.validate().map_err(|e| e.within(place))?;
    Ok(spec)
}

/// Checks an experiment spec without running anything: expands the sweep variants and, for each,
/// builds the environment and the model (or checks the comparison's methods). Gives the number
/// of variants. `value` is the spec's JSON value as [`parse_spec_str`] gives it.
pub fn check_spec(registry: &Registry, spec: &ExperimentSpec, value: &Value) -> Result<usize> {
    let variants = plan::variants(spec, value, parse_spec)?;
    check_variants(registry, &variants)?;
    Ok(variants.len())
}

fn check_variants(registry: &Registry, variants: &[Variant]) -> Result<()> {
    for v in variants {
        let name = &v.name;
        if v.spec.kind == ExperimentKind::Comparison {
            comparison::check(registry, &v.spec)?;
            continue;
        }
        let env = imitation::build_environment(registry, &v.spec.environment)?;
        let model_spec = optinf_framework::OptionModel::spec_from_value(
            v.spec.model.clone(),
            &format!("variant {name}: model"),
        )?;
        optinf_framework::OptionModel::build(
            &model_spec,
            registry,
            Some(&env.observation_space()),
            Some(&env.action_space()),
        )
        .map_err(|e| e.within(format!("variant {name}: model")))?;
    }
    Ok(())
}

/// An experiment spec, read but not yet prepared (see [`Experiment::prepare`]).
#[derive(Debug, Clone)]
pub struct Experiment {
    value: Value,
    place: String,
    base: PathBuf,
}

impl Experiment {
    /// Reads an experiment spec file. Relative plugin paths in it are resolved against the
    /// file's folder.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = read_text(path)?;
        let place = path.display().to_string();
        let value: Value = optinf_framework::io::parse_json(&text, &place)?;
        Ok(Experiment {
            value,
            place,
            base: path
                .parent()
                .map(Path::to_path_buf)
                .unwrap_or_else(|| PathBuf::from(".")),
        })
    }

    /// An experiment from its JSON value; `place` names it in errors, relative plugin paths are
    /// resolved against `base`.
    pub fn from_value(value: Value, place: &str, base: impl Into<PathBuf>) -> Self {
        Experiment {
            value,
            place: place.to_string(),
            base: base.into(),
        }
    }

    /// The spec's JSON value as read.
    pub fn value(&self) -> &Value {
        &self.value
    }

    /// Parses and checks the spec (with the quick patch if asked), loads its plugins and those
    /// of `plugins`, reads its data file, expands its variants and plans its jobs. Every
    /// variant's environment and model is built once here, so a bad spec fails before any job
    /// starts.
    pub fn prepare(&self, quick: bool, plugins: &[PathBuf]) -> Result<Prepared> {
        self.prepare_with_data(quick, plugins, DataFiles::new())
    }

    /// [`Experiment::prepare`], but a data file of the spec or of a variant that `data` holds is
    /// parsed from there instead of being read from the disk (its errors name the file's path
    /// all the same): a worker of a cluster runs jobs whose data lives on the driver.
    pub fn prepare_with_data(
        &self,
        quick: bool,
        plugins: &[PathBuf],
        data: DataFiles,
    ) -> Result<Prepared> {
        let in_spec = |e: Error| e.within(&self.place);
        let (spec, mut value) =
            parse_spec_value(self.value.clone(), &self.place, quick).map_err(in_spec)?;
        // Plugins: the caller's, then the spec's (relative to the spec's folder), recorded as
        // absolute paths in the run folder's spec so that `optinf plot` finds them again.
        let mut all: Vec<PathBuf> = plugins.to_vec();
        all.extend(crate::resolve_plugins_in(&self.base, &spec.plugins));
        let all: Vec<PathBuf> = all
            .iter()
            .map(|p| std::fs::canonicalize(p).unwrap_or_else(|_| p.clone()))
            .collect();
        let (registry, plugins) = crate::registry_and_plugins(&all)?;
        value["plugins"] = json!(all);
        let variants = plan::variants(&spec, &value, parse_spec).map_err(in_spec)?;
        check_variants(&registry, &variants).map_err(in_spec)?;
        let file_data = match &spec.data {
            Some(DataSource::File { path }) => Some(read_data(&data, path)?),
            _ => None,
        };
        let jobs = plan::jobs(spec.kind, &spec.seeds.list(), &variants);
        Ok(Prepared {
            spec,
            value,
            variants,
            jobs,
            registry,
            plugins,
            file_data,
            data,
        })
    }

    /// Runs every job that has no record in the run folder yet, on this machine's cores, and
    /// writes the folder. A job that fails does not stop the others: their records are saved,
    /// and the error names every failed job (resume the run to retry them).
    pub fn run(&self, options: &RunOptions) -> Result<RunReport> {
        let started = Instant::now();
        let prepared = self.prepare(options.quick, &options.plugins)?;
        let driver = RunDriver::start(&prepared, options)?;
        let pending = driver.pending();
        if let Some(o) = &options.observer {
            o.plugins_loaded(&prepared.plugins);
            o.planned(prepared.jobs.len(), pending.len());
        }
        // The jobs run inside the thread pool, not on the calling thread: the parallel work of a
        // job (its rollouts, E-step, M-step fits, dual passes) is then shared with the pool's
        // other threads by work stealing, with the job's own thread taking part, instead of
        // being handed over to the pool and back (a blocked caller woken for every parallel
        // step) when a job runs on the caller's thread, as a lone job does.
        let failures: Vec<(String, Error)> = rayon::scope(|_| {
            pending
                .par_iter()
                .filter_map(|job| {
                    let checkpoint = driver.checkpoint_path(&job.id);
                    // After a stop request no job starts: the finished ones are saved, the rest
                    // run on resume.
                    let outcome = optinf_framework::interrupt::check(|| {
                        format!("job {} not started", job.id)
                    })
                    .and_then(|()| prepared.run_job(job, Some(&checkpoint)))
                    .and_then(|record| driver.save(&job.id, &record).map(|()| record));
                    if let Some(o) = &options.observer {
                        o.finished(&job.id, outcome.as_ref());
                    }
                    outcome.err().map(|e| (job.id.clone(), e))
                })
                .collect()
        });
        if !failures.is_empty() {
            return Err(jobs_failed(
                failures,
                prepared.jobs.len(),
                driver.root(),
                &self.place,
            ));
        }
        driver.finish(started)
    }
}

/// The error of a run whose jobs failed: an interruption if that is what stopped them (the
/// program then exits as interrupted), otherwise every failed job with its message.
fn jobs_failed(
    mut failures: Vec<(String, Error)>,
    total: usize,
    folder: &Path,
    spec: &str,
) -> Error {
    if let Some(i) = failures
        .iter()
        .position(|(_, e)| matches!(e.root(), Error::Interrupted { .. }))
    {
        return failures.swap_remove(i).1;
    }
    failures.sort_by(|a, b| a.0.cmp(&b.0));
    let list: Vec<String> = failures
        .iter()
        .map(|(id, e)| format!("job {id}: {e}"))
        .collect();
    Error::input(
        format!("{spec}: run {}", folder.display()),
        format!(
            "{} of {total} jobs failed ({}); the records of the others are saved — fix the cause and resume with `optinf run {spec} --out {} --resume`",
            failures.len(),
            list.join("; "),
            folder.display()
        ),
    )
}

/// An experiment ready to run: the parsed spec, its variants and jobs, the registry with its
/// plugins, and its data.
pub struct Prepared {
    /// The spec (the quick patch applied if asked).
    pub spec: ExperimentSpec,
    /// Its JSON value as the run folder records it (`spec.json`).
    pub value: Value,
    /// The variants.
    pub variants: Vec<Variant>,
    /// The jobs, in plan order.
    pub jobs: Vec<Job>,
    /// The built-in kinds and the plugins' kinds.
    pub registry: Registry,
    /// The plugin libraries loaded (path and SHA-256 each); the run folder records them in
    /// `plugins.json`.
    pub plugins: Vec<optinf_framework::plugin::LoadedPlugin>,
    file_data: Option<Dataset>,
    data: DataFiles,
}

/// The data set at `path`: parsed from `data` when it holds the file, else read from the disk.
fn read_data(data: &DataFiles, path: &Path) -> Result<Dataset> {
    match data.get(path) {
        Some(text) => Dataset::from_json_str(text, &path.display().to_string()),
        None => Dataset::read(path),
    }
}

impl std::fmt::Debug for Prepared {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Prepared")
            .field("name", &self.spec.name)
            .field("jobs", &self.jobs.len())
            .finish()
    }
}

impl Prepared {
    /// The data files the jobs read, each once, in plan order: the spec's own and those its
    /// variants name (a variant that sweeps `/data`). A driver that sends jobs elsewhere reads
    /// them and gives them to the workers' [`Experiment::prepare_with_data`].
    pub fn data_paths(&self) -> Vec<PathBuf> {
        let mut paths: Vec<PathBuf> = Vec::new();
        let specs = std::iter::once(&self.spec).chain(self.variants.iter().map(|v| &v.spec));
        for spec in specs {
            if let Some(DataSource::File { path }) = &spec.data
                && !paths.contains(path)
            {
                paths.push(path.clone());
            }
        }
        paths
    }

    /// The job of the plan with this id.
    pub fn job(&self, id: &str) -> Result<&Job> {
        self.jobs.iter().find(|j| j.id == id).ok_or_else(|| {
            Error::input(
                format!("job {id}"),
                format!(
                    "the plan of {} has no such job (its ids look like {})",
                    self.spec.name,
                    self.jobs.first().map_or("none", |j| j.id.as_str())
                ),
            )
        })
    }

    /// Runs one job and gives its record; writes nothing but the RL checkpoint file named by
    /// `checkpoint` (after every RL iteration, resumed from when it exists). Errors name the
    /// job.
    pub fn run_job(&self, job: &Job, checkpoint: Option<&Path>) -> Result<JobRecord> {
        let variant = &self.variants[job.variant];
        let (name, spec) = (&variant.name, &variant.spec);
        let record = match spec.kind {
            ExperimentKind::Imitation => {
                // The spec's data file serves every variant; without one, a variant's own data
                // file is read by the job (from memory when given, else from the disk).
                let own = match (&self.file_data, &spec.data) {
                    (None, Some(DataSource::File { path })) if self.data.contains_key(path) => {
                        Some(
                            read_data(&self.data, path)
                                .map_err(|e| e.within(format!("job {}", job.id)))?,
                        )
                    }
                    _ => None,
                };
                imitation::run_job(
                    &self.registry,
                    spec,
                    name,
                    job.seed,
                    self.file_data.as_ref().or(own.as_ref()),
                )
                .map(JobRecord::Imitation)
            }
            ExperimentKind::Reinforcement => reinforcement::run_job_checkpointed(
                &self.registry,
                spec,
                name,
                job.seed,
                checkpoint,
            )
            .map(JobRecord::Reinforcement),
            ExperimentKind::Comparison => {
                let methods = spec.methods.as_deref().unwrap_or_default();
                let method = job.method.and_then(|m| methods.get(m)).ok_or_else(|| {
                    Error::input(format!("job {}", job.id), "names no method of the spec")
                })?;
                comparison::run_job(&self.registry, spec, name, method, job.seed)
                    .map(JobRecord::Comparison)
            }
        };
        record.map_err(|e| e.within(format!("job {}", job.id)))
    }
}

/// Runs an experiment spec file (see [`Experiment::run`]).
pub fn run(path: &Path, options: &RunOptions) -> Result<RunReport> {
    Experiment::from_file(path)?.run(options)
}

/// Draws (or redraws) the plots of a run folder.
#[cfg(feature = "plots")]
pub fn plot(run: &Path) -> Result<Vec<PathBuf>> {
    let folder = folder::RunFolder::open(run)?;
    let value: Value = serde_json::from_str(&read_text(&folder.path("spec.json"))?)
        .map_err(|e| Error::json(folder.path("spec.json").display().to_string(), &e))?;
    let kind = value["environment"]["type"]
        .as_str()
        .unwrap_or_default()
        .to_string();
    let plugins: Vec<PathBuf> =
        serde_json::from_value(value["plugins"].clone()).unwrap_or_default();
    let registry = crate::registry_with_plugins(&plugins)?;
    let mut files = if value["kind"] == "comparison" {
        rl_plots::comparison_curves(&folder)?
    } else if value["kind"] == "reinforcement" {
        let mut f = rl_plots::learning_curves(&folder)?;
        f.extend(rl_plots::grid_options(
            &folder,
            &value["environment"],
            &registry,
        )?);
        f
    } else {
        let mut f = pendulum_plots::loglik(&folder)?;
        f.extend(select_plots::criterion(&folder)?);
        f
    };
    if kind == "pendulum" {
        files.extend(pendulum_plots::pendulum(&folder, &registry)?);
    }
    Ok(files)
}

/// Without the `plots` feature a run folder gets no plots.
#[cfg(not(feature = "plots"))]
pub fn plot(run: &Path) -> Result<Vec<PathBuf>> {
    folder::RunFolder::open(run)?;
    Ok(Vec::new())
}
