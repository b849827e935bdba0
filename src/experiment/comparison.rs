//! The comparison of Fig. 5: steps to goal over episodes on a grid world, for the proposed method
//! (the RL loop of Table 1, one method per weighter) and the option-discovery baselines (Q-Cut,
//! L-Cut) with flat Q-learning, every method on the same seeds.
//!
//! Protocols (kept as the paper and `docs/algorithms.md#baselines` state them, and reported with
//! the results): the proposed method's episodes are the paper's 500-step episodes, so an episode
//! that misses the goal counts 500 steps; the baselines' episodes run until the goal or
//! T_max = 10 000 primitive steps.

use std::time::Instant;

use optinf_baselines::{BaselineSpec, DiscoveredOption, run_baseline};
use optinf_framework::error::{Error, Result};
use optinf_framework::registry::{Registry, split_kind};
use serde::Serialize;
use serde_json::{Value, json};

use super::reinforcement;
use super::report::Spread;
use super::spec::{ExperimentSpec, Method};

/// Episodes averaged around each point of the curves and tables (a moving window).
pub const WINDOW: usize = 10;

/// One (map, method, seed) job.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct ComparisonJob {
    /// The map variant.
    pub variant: String,
    /// The method's name.
    pub method: String,
    /// Seed.
    pub seed: u64,
    /// Steps to goal of every episode.
    pub steps: Vec<usize>,
    /// Options a baseline discovered.
    pub options: Vec<DiscoveredOption>,
    /// Wall time.
    pub seconds: f64,
}

/// Runs one job.
pub fn run_job(
    registry: &Registry,
    spec: &ExperimentSpec,
    variant: &str,
    method: &Method,
    seed: u64,
) -> Result<ComparisonJob> {
    let start = Instant::now();
    let episodes = spec.episodes.unwrap_or(0);
    let (steps, options) = match method {
        Method::Proposed {
            model,
            weighter,
            rl,
            ..
        } => {
            let mut s = spec.clone();
            s.model = model.clone();
            s.weighter = Some(weighter.clone());
            let mut rl = rl.clone();
            rl.iterations = episodes.div_ceil(rl.episodes);
            rl.evaluation_episodes = 0;
            s.rl = Some(rl);
            s.evaluation.rollouts = 1;
            let r = reinforcement::run_job(registry, &s, variant, seed)?;
            let mut steps: Vec<usize> = r
                .iterations
                .iter()
                .flat_map(|i| i.training.lengths.iter().copied())
                .collect();
            steps.truncate(episodes);
            (steps, Vec::new())
        }
        Method::Baseline { baseline, .. } => {
            let bs = BaselineSpec::from_json(baseline)?;
            let (kind, params) = split_kind(
                &spec.environment,
                "environment",
                registry.environments(),
                None,
            )?;
            let world = optinf_envs::GridWorld::from_kind(&kind, &params, "environment")?;
            let run = run_baseline(&bs, &world, episodes, seed)?;
            (run.steps_to_goal, run.options)
        }
    };
    Ok(ComparisonJob {
        variant: variant.to_string(),
        method: method.name().to_string(),
        seed,
        steps,
        options,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// The mean of the `WINDOW` episodes ending at episode `e` (1-based; fewer at the start).
pub fn window_mean(steps: &[usize], e: usize) -> f64 {
    let end = e.min(steps.len());
    let begin = end.saturating_sub(WINDOW);
    if end == begin {
        return f64::NAN;
    }
    steps[begin..end].iter().sum::<usize>() as f64 / (end - begin) as f64
}

/// One method on one map, aggregated over seeds.
#[derive(Debug, Clone, Serialize)]
pub struct MethodSummary {
    /// Map variant.
    pub variant: String,
    /// Method.
    pub method: String,
    /// Seeds.
    pub seeds: usize,
    /// Per checkpoint: the window mean of steps to goal, over seeds.
    pub at: Vec<(usize, Spread)>,
    /// Per seed: the first episode whose window mean is within 1.25× the optimal steps.
    pub first_within_target: Vec<Option<usize>>,
    /// Options the baseline discovered (per seed: count).
    pub options_per_seed: Vec<usize>,
    /// Wall time of the method's jobs (sum over seeds).
    pub seconds: f64,
}

/// Aggregates the jobs of one (map, method).
pub fn summarize(
    variant: &str,
    method: &str,
    jobs: &[&ComparisonJob],
    checkpoints: &[usize],
    optimal: Option<f64>,
) -> MethodSummary {
    let at = checkpoints
        .iter()
        .map(|c| {
            (
                *c,
                Spread::of(
                    &jobs
                        .iter()
                        .map(|j| window_mean(&j.steps, *c))
                        .collect::<Vec<_>>(),
                ),
            )
        })
        .collect();
    let first_within_target = jobs
        .iter()
        .map(|j| {
            optimal.and_then(|o| {
                (WINDOW..=j.steps.len())
                    .find(|e| window_mean(&j.steps, *e) <= reinforcement::TARGET_FACTOR * o)
            })
        })
        .collect();
    MethodSummary {
        variant: variant.to_string(),
        method: method.to_string(),
        seeds: jobs.len(),
        at,
        first_within_target,
        options_per_seed: jobs.iter().map(|j| j.options.len()).collect(),
        seconds: jobs.iter().map(|j| j.seconds).sum(),
    }
}

/// The metrics lines of a job: its steps per episode and the options it discovered.
pub fn metric_lines(job: &ComparisonJob) -> Vec<Value> {
    vec![json!({
        "event": "episodes",
        "variant": job.variant,
        "method": job.method,
        "seed": job.seed,
        "steps_to_goal": job.steps,
        "options": job.options.iter().map(|o| json!({
            "episode": o.episode,
            "kind": o.kind,
            "initiation_size": o.initiation.len(),
            "targets": o.targets,
        })).collect::<Vec<_>>(),
        "seconds": job.seconds,
    })]
}

/// The Markdown tables: one per map, methods as rows, checkpoints as columns.
pub fn markdown(summaries: &[MethodSummary], optimal: &[(String, Option<f64>)]) -> String {
    let mut s = format!(
        "Steps to goal: mean ± std over seeds of the mean of the {WINDOW} episodes ending at each episode count.\n\n"
    );
    let mut variants: Vec<&str> = Vec::new();
    for m in summaries {
        if !variants.contains(&m.variant.as_str()) {
            variants.push(&m.variant);
        }
    }
    for v in variants {
        let rows: Vec<&MethodSummary> = summaries.iter().filter(|m| m.variant == v).collect();
        let opt = optimal.iter().find(|(n, _)| n == v).and_then(|(_, o)| *o);
        s.push_str(&format!(
            "## {v} (optimal expected steps {})\n\n",
            opt.map_or("–".into(), |o| format!("{o:.2}"))
        ));
        let Some(first) = rows.first() else { continue };
        s.push_str("| method |");
        for (c, _) in &first.at {
            s.push_str(&format!(" ep {c} |"));
        }
        s.push_str(" first episode within 1.25× (per seed) | options found (per seed) |\n|---|");
        for _ in &first.at {
            s.push_str("---|");
        }
        s.push_str("---|---|\n");
        for m in rows {
            s.push_str(&format!("| {} |", m.method));
            for (_, sp) in &m.at {
                s.push_str(&format!(" {:.0} ± {:.0} |", sp.mean, sp.std));
            }
            let first: Vec<String> = m
                .first_within_target
                .iter()
                .map(|f| f.map_or("–".into(), |e| e.to_string()))
                .collect();
            let opts: Vec<String> = m.options_per_seed.iter().map(|n| n.to_string()).collect();
            s.push_str(&format!(" {} | {} |\n", first.join(" "), opts.join(" ")));
        }
        s.push('\n');
    }
    s
}

/// Checks that every proposed method's model builds for the environment.
pub fn check(registry: &Registry, spec: &ExperimentSpec) -> Result<()> {
    let env = super::imitation::build_environment(registry, &spec.environment)?;
    for m in spec.methods.iter().flatten() {
        if let Method::Proposed { name, model, .. } = m {
            let model_spec: optinf_framework::ModelSpec = serde_json::from_value(model.clone())
                .map_err(|e| Error::Json {
                    place: format!("method `{name}`: model"),
                    line: 0,
                    column: 0,
                    message: e.to_string(),
                })?;
            optinf_framework::OptionModel::build(
                &model_spec,
                registry,
                Some(&env.observation_space()),
                Some(&env.action_space()),
            )?;
        }
    }
    Ok(())
}
