//! Experiments: `optinf run SPEC` runs an experiment spec end to end — environment, data source,
//! model, EM, evaluation rollouts — into a new run folder holding the spec, the fitted models,
//! metrics as JSON lines, a summary and plots.

pub mod comparison;
pub mod evaluate;
pub mod folder;
pub mod imitation;
pub mod pendulum_plots;
pub mod reinforcement;
pub mod report;
pub mod rl_plots;
pub mod saved;
pub mod spec;

use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use optinf_framework::error::{Error, Result};
use optinf_framework::io::read_text;
use optinf_framework::{Dataset, Space};
use rayon::prelude::*;
use serde_json::{Value, json};

use folder::RunFolder;
use imitation::{JobResult, JobSummary, run_job};
use reinforcement::{RlJobResult, RlJobSummary};
use report::{VariantSummary, markdown, summarize};
use spec::{DataSource, ExperimentKind, ExperimentSpec, merge_patch};

/// How to run an experiment.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Apply the spec's `quick` patch.
    pub quick: bool,
    /// The run folder (default: `runs/<name>-<timestamp>`).
    pub out: Option<PathBuf>,
    /// Reuse an existing `out` folder, replacing its files.
    pub force: bool,
    /// Show a progress bar.
    pub progress: bool,
    /// Plugin libraries to load besides the spec's own `plugins`.
    pub plugins: Vec<PathBuf>,
    /// Continue the interrupted run in `out`: finished jobs are read back, an RL job continues
    /// from its last checkpointed iteration, the rest runs.
    pub resume: bool,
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
    let place = place.to_string();
    let mut value: Value = serde_json::from_str(text).map_err(|e| Error::json(&place, &e))?;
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
    let spec = parse_spec(&value, &place)?;
    Ok((spec, value))
}

fn parse_spec(value: &Value, place: &str) -> Result<ExperimentSpec> {
    let spec: ExperimentSpec = serde_path_to_error::deserialize(value.clone()).map_err(|e| {
        let path = e.path().to_string();
        Error::Json {
            place: if path == "." {
                place.to_string()
            } else {
                format!("{place}: field `{path}`")
            },
            line: 0,
            column: 0,
            message: e.into_inner().to_string(),
        }
    })?;
    spec.validate().map_err(|e| e.within(place))?;
    Ok(spec)
}

/// The variants of an experiment: (name, spec with the variant's setting applied).
fn variants(spec: &ExperimentSpec, value: &Value) -> Result<Vec<(String, ExperimentSpec)>> {
    let sweeps = spec.sweep.as_ref().map(|s| s.list()).unwrap_or_default();
    if sweeps.is_empty() {
        return Ok(vec![("main".to_string(), spec.clone())]);
    }
    // Every combination, the first sweep varying slowest.
    let mut combos: Vec<Vec<usize>> = vec![Vec::new()];
    for s in &sweeps {
        combos = combos
            .into_iter()
            .flat_map(|c| {
                (0..s.values.len()).map(move |i| {
                    let mut c = c.clone();
                    c.push(i);
                    c
                })
            })
            .collect();
    }
    combos
        .into_iter()
        .map(|c| {
            let mut patched = value.clone();
            let mut names = Vec::new();
            for (s, i) in sweeps.iter().zip(&c) {
                s.apply(*i, &mut patched)?;
                names.push(format!("{}-{}", s.name, s.label(*i)));
            }
            // The patched spec keeps its sweeps out of the variant.
            if let Value::Object(o) = &mut patched {
                o.remove("sweep");
            }
            let name = names.join("_");
            Ok((
                name.clone(),
                parse_spec(&patched, &format!("sweep variant {name}"))?,
            ))
        })
        .collect()
}

/// Checks an experiment spec without running anything: expands the sweep variants and, for each,
/// builds the environment and the model (or checks the comparison's methods). Gives the number
/// of variants. `value` is the spec's JSON value as [`parse_spec_str`] gives it.
pub fn check_spec(
    registry: &optinf_framework::Registry,
    spec: &ExperimentSpec,
    value: &Value,
) -> Result<usize> {
    let variants = variants(spec, value)?;
    check_variants(registry, &variants)?;
    Ok(variants.len())
}

fn check_variants(
    registry: &optinf_framework::Registry,
    variants: &[(String, ExperimentSpec)],
) -> Result<()> {
    for (name, v) in variants {
        if v.kind == ExperimentKind::Comparison {
            comparison::check(registry, v)?;
            continue;
        }
        let env = imitation::build_environment(registry, &v.environment)?;
        let model_spec = optinf_framework::OptionModel::spec_from_value(
            v.model.clone(),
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

fn progress(options: &RunOptions, jobs: usize, name: &str) -> ProgressBar {
    if !options.progress {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::new(jobs as u64);
    b.set_style(
        ProgressStyle::with_template(
            "{spinner} {elapsed_precise} [{bar:30}] {pos}/{len} jobs {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    b.set_message(name.to_string());
    b
}

/// Runs an experiment spec file.
pub fn run(path: &Path, options: &RunOptions) -> Result<RunReport> {
    let start = Instant::now();
    let (spec, mut value) = read_spec(path, options.quick)?;
    // Plugins: the command line's, then the spec's (relative to the spec's folder), recorded as
    // absolute paths in the run folder's spec so that `optinf plot` finds them again.
    let mut plugins: Vec<PathBuf> = options.plugins.clone();
    plugins.extend(crate::resolve_plugins(path, &spec.plugins));
    let plugins: Vec<PathBuf> = plugins
        .iter()
        .map(|p| std::fs::canonicalize(p).unwrap_or_else(|_| p.clone()))
        .collect();
    let registry = crate::registry_with_plugins(&plugins)?;
    value["plugins"] = json!(plugins);
    let in_spec = |e: Error| e.within(path.display());
    let variants = variants(&spec, &value).map_err(in_spec)?;
    // Check every variant's model and environment before any work starts.
    check_variants(&registry, &variants).map_err(in_spec)?;
    let folder = if options.resume {
        let out = options.out.as_ref().ok_or_else(|| {
            Error::input("--resume", "name the run folder to resume with --out DIR")
        })?;
        let folder = RunFolder::open(out)?;
        let recorded: Value = serde_json::from_str(&read_text(&folder.path("spec.json"))?)
            .map_err(|e| Error::json(folder.path("spec.json").display().to_string(), &e))?;
        if recorded != value {
            return Err(Error::input(
                out.display().to_string(),
                "the run folder was started with another spec (or another --quick or --plugin); resume with the same ones, or start a new run",
            ));
        }
        folder
    } else {
        let folder = match &options.out {
            Some(p) => RunFolder::create(p, options.force)?,
            None => RunFolder::fresh(Path::new("runs"), &spec.name)?,
        };
        folder.write_json("spec.json", &value)?;
        folder
    };
    let seeds = spec.seeds.list();
    let jobs: Vec<(usize, u64)> = (0..variants.len())
        .flat_map(|v| seeds.iter().map(move |s| (v, *s)))
        .collect();
    let bar = progress(options, jobs.len(), &spec.name);
    let (lines, summary, md) = match spec.kind {
        ExperimentKind::Imitation => {
            run_imitation(&registry, &spec, &variants, &jobs, &folder, &bar, options)?
        }
        ExperimentKind::Reinforcement => {
            run_reinforcement(&registry, &variants, &jobs, &folder, &bar)?
        }
        ExperimentKind::Comparison => run_comparison(&registry, &variants, &seeds, &folder, &bar)?,
    };
    bar.finish_and_clear();
    // Every job is finished and saved: the checkpoints of interrupted ones are spent.
    let _ = std::fs::remove_dir_all(folder.path("checkpoints"));
    folder.write_lines("metrics.jsonl", &lines)?;
    let seconds = start.elapsed().as_secs_f64();
    let mut summary = summary;
    summary["name"] = json!(spec.name);
    summary["wall_seconds"] = json!(seconds);
    folder.write_json("summary.json", &summary)?;
    folder.write_text(
        "summary.md",
        &format!("# {}\n\nWall time: {seconds:.1} s\n\n{md}", spec.name),
    )?;
    let plots = plot(folder.root())?;
    Ok(RunReport {
        folder: folder.root().to_path_buf(),
        summary,
        plots,
        seconds,
    })
}

type Outputs = (Vec<Value>, Value, String);

/// A finished job saved in the run folder, if there is one.
fn read_saved(path: &Path) -> Result<Option<Value>> {
    if !path.exists() {
        return Ok(None);
    }
    let text = read_text(path)?;
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| Error::json(path.display().to_string(), &e))
}

fn run_imitation(
    registry: &optinf_framework::Registry,
    spec: &ExperimentSpec,
    variants: &[(String, ExperimentSpec)],
    jobs: &[(usize, u64)],
    folder: &RunFolder,
    bar: &ProgressBar,
    options: &RunOptions,
) -> Result<Outputs> {
    let file_data = match &spec.data {
        Some(DataSource::File { path }) => Some(Dataset::read(path)?),
        _ => None,
    };
    let results: Vec<JobResult> = jobs
        .par_iter()
        .map(|(v, seed)| {
            let (name, vspec) = &variants[*v];
            let saved = folder.path(&format!("jobs/{name}/seed-{seed}.json"));
            let r = match read_saved(&saved)? {
                Some(v) => JobResult::from_json(&v),
                None => run_job(registry, vspec, name, *seed, file_data.as_ref()).and_then(|r| {
                    folder.write_json(&format!("jobs/{name}/seed-{seed}.json"), &r.to_json()?)?;
                    Ok(r)
                }),
            };
            bar.inc(1);
            r
        })
        .collect::<Result<_>>()?;
    let mut lines = Vec::new();
    for r in &results {
        lines.extend(r.metric_lines());
        folder.write_text(
            &format!("models/{}/seed-{}.json", r.variant, r.seed),
            &r.model,
        )?;
        let data_file = format!("data/seed-{}.json", r.seed);
        if !folder.path(&data_file).exists() || options.force {
            folder.write_text(&data_file, &r.demonstrations.to_json_string())?;
        }
        let spaces = (
            r.demonstrations.observation_space(),
            r.demonstrations.action_space(),
        );
        write_rollouts(folder, &r.variant, r.seed, spaces, &r.rollouts)?;
    }
    let summaries: Vec<JobSummary> = results.iter().map(JobResult::summary).collect();
    let variant_summaries: Vec<VariantSummary> = variants
        .iter()
        .map(|(name, _)| {
            let js: Vec<&JobSummary> = summaries.iter().filter(|j| &j.variant == name).collect();
            summarize(name, &js)
        })
        .collect();
    let md = markdown(&variant_summaries, &summaries);
    Ok((
        lines,
        json!({"kind": "imitation", "variants": variant_summaries, "jobs": summaries}),
        md,
    ))
}

fn write_rollouts(
    folder: &RunFolder,
    variant: &str,
    seed: u64,
    spaces: (&Space, &Space),
    rollouts: &[optinf_framework::Trajectory],
) -> Result<()> {
    if !rollouts.is_empty() {
        let d = Dataset::new(spaces.0.clone(), spaces.1.clone(), rollouts.to_vec())?;
        folder.write_text(
            &format!("rollouts/{variant}/seed-{seed}.json"),
            &d.to_json_string(),
        )?;
    }
    Ok(())
}

fn run_reinforcement(
    registry: &optinf_framework::Registry,
    variants: &[(String, ExperimentSpec)],
    jobs: &[(usize, u64)],
    folder: &RunFolder,
    bar: &ProgressBar,
) -> Result<Outputs> {
    let results: Vec<RlJobResult> = jobs
        .par_iter()
        .map(|(v, seed)| {
            let (name, vspec) = &variants[*v];
            let saved = folder.path(&format!("jobs/{name}/seed-{seed}.json"));
            let checkpoint = folder.path(&format!("checkpoints/{name}/seed-{seed}.json"));
            let r = match read_saved(&saved)? {
                Some(v) => RlJobResult::from_json(&v),
                None => reinforcement::run_job_checkpointed(
                    registry,
                    vspec,
                    name,
                    *seed,
                    Some(&checkpoint),
                )
                .and_then(|r| {
                    folder.write_json(&format!("jobs/{name}/seed-{seed}.json"), &r.to_json()?)?;
                    let _ = std::fs::remove_file(&checkpoint);
                    Ok(r)
                }),
            };
            bar.inc(1);
            r
        })
        .collect::<Result<_>>()?;
    let mut lines = Vec::new();
    for r in &results {
        lines.extend(r.metric_lines());
        folder.write_text(
            &format!("models/{}/seed-{}.json", r.variant, r.seed),
            &r.model,
        )?;
        write_rollouts(
            folder,
            &r.variant,
            r.seed,
            (&r.observation_space, &r.action_space),
            &r.rollouts,
        )?;
    }
    let summaries: Vec<RlJobSummary> = results.iter().map(RlJobResult::summary).collect();
    let variant_summaries: Vec<report::RlVariantSummary> = variants
        .iter()
        .map(|(name, _)| {
            let js: Vec<&RlJobSummary> = summaries.iter().filter(|j| &j.variant == name).collect();
            report::summarize_rl(name, &js)
        })
        .collect();
    let md = report::markdown_rl(&variant_summaries, &summaries);
    Ok((
        lines,
        json!({"kind": "reinforcement", "variants": variant_summaries, "jobs": summaries}),
        md,
    ))
}

fn run_comparison(
    registry: &optinf_framework::Registry,
    variants: &[(String, ExperimentSpec)],
    seeds: &[u64],
    folder: &RunFolder,
    bar: &ProgressBar,
) -> Result<Outputs> {
    let mut jobs = Vec::new();
    for (v, (_, spec)) in variants.iter().enumerate() {
        for m in 0..spec.methods.as_ref().map_or(0, Vec::len) {
            for s in seeds {
                jobs.push((v, m, *s));
            }
        }
    }
    bar.set_length(jobs.len() as u64);
    let results: Vec<comparison::ComparisonJob> =
        jobs.par_iter()
            .map(|(v, m, seed)| {
                let (name, spec) = &variants[*v];
                let methods = spec.methods.as_deref().unwrap_or_default();
                let rel = format!("jobs/{name}/method-{m}/seed-{seed}.json");
                let r = match read_saved(&folder.path(&rel))? {
                    Some(v) => serde_json::from_value(v)
                        .map_err(|e| Error::input(rel.clone(), format!("saved job: {e}"))),
                    None => comparison::run_job(registry, spec, name, &methods[*m], *seed)
                        .and_then(|r| {
                            folder.write_json(&rel, &r)?;
                            Ok(r)
                        }),
                };
                bar.inc(1);
                r
            })
            .collect::<Result<_>>()?;
    let lines: Vec<Value> = results.iter().flat_map(comparison::metric_lines).collect();
    let mut summaries = Vec::new();
    let mut optimal = Vec::new();
    for (name, spec) in variants {
        let opt = reinforcement::optimal_steps(&spec.environment);
        optimal.push((name.clone(), opt));
        let episodes = spec.episodes.unwrap_or(0);
        let checkpoints = spec.checkpoints.clone().unwrap_or_else(|| {
            [10, 50, 100, 200, 500, 1000, 2000]
                .into_iter()
                .filter(|c| *c <= episodes)
                .collect()
        });
        for m in spec.methods.iter().flatten() {
            let js: Vec<&comparison::ComparisonJob> = results
                .iter()
                .filter(|j| &j.variant == name && j.method == m.name())
                .collect();
            summaries.push(comparison::summarize(
                name,
                m.name(),
                &js,
                &checkpoints,
                opt,
            ));
        }
    }
    let md = comparison::markdown(&summaries, &optimal);
    Ok((
        lines,
        json!({"kind": "comparison", "methods": summaries, "optimal_steps": optimal}),
        md,
    ))
}

/// Draws (or redraws) the plots of a run folder.
pub fn plot(run: &Path) -> Result<Vec<PathBuf>> {
    let folder = RunFolder::open(run)?;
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
        pendulum_plots::loglik(&folder)?
    };
    if kind == "pendulum" {
        files.extend(pendulum_plots::pendulum(&folder, &registry)?);
    }
    Ok(files)
}
