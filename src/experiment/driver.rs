//! The driver: the only writer of a run folder. It creates (or reopens) the folder, tells which
//! jobs of the plan have no record yet, saves each record as it arrives, and at the end derives
//! the folder's files from the records: the models, data and rollouts, `metrics.jsonl`, the
//! summary and the plots. The local runner ([`super::Experiment::run`]) and a distributed one
//! (the Python package's Ray runner) drive the same [`RunDriver`], so a run folder is the same
//! bytes whoever ran its jobs (wall-clock fields aside).

use std::path::{Path, PathBuf};

use optinf_framework::error::{Error, Result};
use optinf_framework::io::read_text;
use serde_json::{Value, json};

use super::comparison;
use super::folder::RunFolder;
use super::imitation::{ImitationRecord, JobSummary};
use super::plan::Job;
use super::record::JobRecord;
use super::reinforcement::{self, RlJobSummary, RlRecord};
use super::report::{self, VariantSummary};
use super::spec::ExperimentKind;
use super::{Prepared, RunOptions, RunReport};

/// A run folder being written.
#[derive(Debug)]
pub struct RunDriver<'p> {
    prepared: &'p Prepared,
    folder: RunFolder,
    force: bool,
}

impl<'p> RunDriver<'p> {
    /// Creates the run folder (`options.out`, or `runs/<name>-<timestamp>`) and writes its
    /// `spec.json`; with `options.resume`, reopens `options.out` after checking that it was
    /// started with the same spec.
    pub fn start(prepared: &'p Prepared, options: &RunOptions) -> Result<Self> {
        let folder = if options.resume {
            let out = options.out.as_ref().ok_or_else(|| {
                Error::input("--resume", "name the run folder to resume with --out DIR")
            })?;
            let folder = RunFolder::open(out)?;
            let path = folder.path("spec.json");
            let recorded: Value = serde_json::from_str(&read_text(&path)?)
                .map_err(|e| Error::json(path.display().to_string(), &e))?;
            if recorded != prepared.value {
                return Err(Error::input(
                    out.display().to_string(),
                    "the run folder was started with another spec (or another --quick or --plugin); resume with the same ones, or start a new run",
                ));
            }
            folder
        } else {
            let folder = match &options.out {
                Some(p) => RunFolder::create(p, options.force)?,
                None => RunFolder::fresh(Path::new("runs"), &prepared.spec.name)?,
            };
            folder.write_json("spec.json", &prepared.value)?;
            folder
        };
        if !prepared.plugins.is_empty() {
            // What ran: each library's path and SHA-256 (a resume records what it loaded).
            let plugins: Vec<Value> = prepared
                .plugins
                .iter()
                .map(|p| {
                    json!({
                        "name": p.name,
                        "path": p.path,
                        "sha256": p.sha256,
                        "framework_version": p.framework_version,
                        "kinds": p.kinds.iter().map(|k| &k.kind).collect::<Vec<_>>(),
                    })
                })
                .collect();
            folder.write_json("plugins.json", &plugins)?;
        }
        Ok(RunDriver {
            prepared,
            folder,
            force: options.force,
        })
    }

    /// The driver of a run folder that [`RunDriver::start`] made for the same `prepared`
    /// (and `force`), for a caller that keeps the folder between calls rather than the driver
    /// (the Python package's Ray runner): checks only that `folder` is a run folder, and writes
    /// nothing.
    pub fn reopen(prepared: &'p Prepared, folder: &Path, force: bool) -> Result<Self> {
        Ok(RunDriver {
            prepared,
            folder: RunFolder::open(folder)?,
            force,
        })
    }

    /// The run folder.
    pub fn root(&self) -> &Path {
        self.folder.root()
    }

    fn record_path(&self, id: &str) -> PathBuf {
        self.folder.path(&format!("jobs/{id}.json"))
    }

    /// Where the local runner checkpoints an unfinished RL job.
    pub fn checkpoint_path(&self, id: &str) -> PathBuf {
        self.folder.path(&format!("checkpoints/{id}.json"))
    }

    /// The jobs of the plan that have no record yet, in plan order.
    pub fn pending(&self) -> Vec<&'p Job> {
        self.prepared
            .jobs
            .iter()
            .filter(|j| !self.record_path(&j.id).exists())
            .collect()
    }

    /// Saves the record of job `id` (atomically) and its model and rollouts, and drops the job's
    /// checkpoint. A record of a
    /// job the plan does not hold, or whose variant and seed are not the job's, is refused.
    pub fn save(&self, id: &str, record: &JobRecord) -> Result<()> {
        let job = self.prepared.job(id)?;
        let variant = &self.prepared.variants[job.variant].name;
        if record.variant() != variant || record.seed() != job.seed {
            return Err(Error::input(
                format!("job {id}"),
                format!(
                    "the record is of variant {} and seed {}, not of this job",
                    record.variant(),
                    record.seed()
                ),
            ));
        }
        self.folder
            .write_text(&format!("jobs/{id}.json"), &record.to_json_string())?;
        // The model of a finished job is kept at once, so that a run whose other jobs fail
        // still holds it (finish writes the same bytes again).
        match record {
            JobRecord::Imitation(r) => {
                self.write_model_and_rollouts(&r.variant, r.seed, &r.model, r.rollouts.as_ref())?
            }
            JobRecord::Reinforcement(r) => {
                self.write_model_and_rollouts(&r.variant, r.seed, &r.model, r.rollouts.as_ref())?
            }
            JobRecord::Comparison(_) => {}
        }
        let _ = std::fs::remove_file(self.checkpoint_path(id));
        Ok(())
    }

    /// Derives every file of the run folder from the records of all jobs and gives the
    /// report. Fails (naming them) when some jobs have no record yet.
    pub fn finish(self, started: std::time::Instant) -> Result<RunReport> {
        let missing: Vec<&str> = self.pending().iter().map(|j| j.id.as_str()).collect();
        if !missing.is_empty() {
            return Err(Error::input(
                self.folder.root().display().to_string(),
                format!(
                    "{} of {} jobs have no record yet ({}); run them first (resume the run)",
                    missing.len(),
                    self.prepared.jobs.len(),
                    missing.join(", ")
                ),
            ));
        }
        let records = self
            .prepared
            .jobs
            .iter()
            .map(|j| JobRecord::read(&self.record_path(&j.id)))
            .collect::<Result<Vec<_>>>()?;
        let (lines, mut summary, md) = match self.prepared.spec.kind {
            ExperimentKind::Imitation => self.imitation_outputs(&records)?,
            ExperimentKind::Reinforcement => self.reinforcement_outputs(&records)?,
            ExperimentKind::Comparison => self.comparison_outputs(&records),
        };
        // Every job is finished and saved: the checkpoints of interrupted ones are spent.
        let _ = std::fs::remove_dir_all(self.folder.path("checkpoints"));
        self.folder.write_lines("metrics.jsonl", &lines)?;
        let seconds = started.elapsed().as_secs_f64();
        let name = &self.prepared.spec.name;
        summary["name"] = json!(name);
        summary["wall_seconds"] = json!(seconds);
        self.folder.write_json("summary.json", &summary)?;
        self.folder.write_text(
            "summary.md",
            &format!("# {name}\n\nWall time: {seconds:.1} s\n\n{md}"),
        )?;
        let plots = super::plot(self.folder.root())?;
        Ok(RunReport {
            folder: self.folder.root().to_path_buf(),
            summary,
            plots,
            seconds,
        })
    }

    fn write_model_and_rollouts(
        &self,
        variant: &str,
        seed: u64,
        model: &optinf_framework::ModelSpec,
        rollouts: Option<&optinf_framework::Dataset>,
    ) -> Result<()> {
        // The bytes `OptionModel::save` writes for the same model.
        let text = serde_json::to_string_pretty(model).unwrap_or_default();
        self.folder
            .write_text(&format!("models/{variant}/seed-{seed}.json"), &text)?;
        if let Some(r) = rollouts {
            self.folder.write_text(
                &format!("rollouts/{variant}/seed-{seed}.json"),
                &r.to_json_string(),
            )?;
        }
        Ok(())
    }

    /// One summary per variant of the plan, in plan order, from the jobs of that variant.
    fn per_variant<J, V>(
        &self,
        jobs: &[J],
        variant_of: impl Fn(&J) -> &String,
        summarize: impl Fn(&str, &[&J]) -> V,
    ) -> Vec<V> {
        self.prepared
            .variants
            .iter()
            .map(|v| {
                let js: Vec<&J> = jobs.iter().filter(|j| *variant_of(j) == v.name).collect();
                summarize(&v.name, &js)
            })
            .collect()
    }

    fn imitation_outputs(&self, records: &[JobRecord]) -> Result<Outputs> {
        let results: Vec<&ImitationRecord> = records
            .iter()
            .filter_map(|r| match r {
                JobRecord::Imitation(r) => Some(r),
                _ => None,
            })
            .collect();
        let mut lines = Vec::new();
        for r in &results {
            lines.extend(r.metric_lines());
            self.write_model_and_rollouts(&r.variant, r.seed, &r.model, r.rollouts.as_ref())?;
            let data_file = format!("data/seed-{}.json", r.seed);
            if !self.folder.path(&data_file).exists() || self.force {
                self.folder
                    .write_text(&data_file, &r.demonstrations.to_json_string())?;
            }
        }
        let summaries: Vec<JobSummary> = results.iter().map(|r| r.summary()).collect();
        let variants: Vec<VariantSummary> =
            self.per_variant(&summaries, |j| &j.variant, report::summarize);
        let md = report::markdown(&variants, &summaries);
        Ok((
            lines,
            json!({"kind": "imitation", "variants": variants, "jobs": summaries}),
            md,
        ))
    }

    fn reinforcement_outputs(&self, records: &[JobRecord]) -> Result<Outputs> {
        let results: Vec<&RlRecord> = records
            .iter()
            .filter_map(|r| match r {
                JobRecord::Reinforcement(r) => Some(r),
                _ => None,
            })
            .collect();
        let mut lines = Vec::new();
        for r in &results {
            lines.extend(r.metric_lines());
            self.write_model_and_rollouts(&r.variant, r.seed, &r.model, r.rollouts.as_ref())?;
        }
        let summaries: Vec<RlJobSummary> = results.iter().map(|r| r.summary()).collect();
        let variants: Vec<report::RlVariantSummary> =
            self.per_variant(&summaries, |j| &j.variant, report::summarize_rl);
        let md = report::markdown_rl(&variants, &summaries);
        Ok((
            lines,
            json!({"kind": "reinforcement", "variants": variants, "jobs": summaries}),
            md,
        ))
    }

    fn comparison_outputs(&self, records: &[JobRecord]) -> Outputs {
        let results: Vec<&comparison::ComparisonJob> = records
            .iter()
            .filter_map(|r| match r {
                JobRecord::Comparison(r) => Some(r),
                _ => None,
            })
            .collect();
        let lines: Vec<Value> = results
            .iter()
            .flat_map(|r| comparison::metric_lines(r))
            .collect();
        let mut summaries = Vec::new();
        let mut optimal = Vec::new();
        for v in &self.prepared.variants {
            let opt = reinforcement::optimal_steps(&v.spec.environment);
            optimal.push((v.name.clone(), opt));
            let episodes = v.spec.episodes.unwrap_or(0);
            let checkpoints = v.spec.checkpoints.clone().unwrap_or_else(|| {
                [10, 50, 100, 200, 500, 1000, 2000]
                    .into_iter()
                    .filter(|c| *c <= episodes)
                    .collect()
            });
            for m in v.spec.methods.iter().flatten() {
                let js: Vec<&comparison::ComparisonJob> = results
                    .iter()
                    .copied()
                    .filter(|j| j.variant == v.name && j.method == m.name())
                    .collect();
                summaries.push(comparison::summarize(
                    &v.name,
                    m.name(),
                    &js,
                    &checkpoints,
                    opt,
                ));
            }
        }
        let md = comparison::markdown(&summaries, &optimal);
        (
            lines,
            json!({"kind": "comparison", "methods": summaries, "optimal_steps": optimal}),
            md,
        )
    }
}

type Outputs = (Vec<Value>, Value, String);
