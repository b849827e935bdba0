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

/// The window mean of the episode in progress when `x` environment steps have been used (the
/// first episode whose cumulative steps reach `x`; the last episode past the end).
pub fn window_mean_at_step(steps: &[usize], x: f64) -> f64 {
    let mut used = 0usize;
    for (e, s) in steps.iter().enumerate() {
        used += s;
        if used as f64 >= x {
            return window_mean(steps, e + 1);
        }
    }
    window_mean(steps, steps.len())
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
    /// The first episode within 1.25× over seeds, a seed that never got there counting the
    /// episodes run (a censored value, so the mean is a lower bound when some seed failed).
    pub first_within_target_censored: Spread,
    /// The area under the steps-to-goal curve over seeds, per episode: the mean steps to goal
    /// over all episodes, which is also the environment steps used divided by the episodes.
    pub mean_steps_per_episode: Spread,
    /// Environment steps used (the sum of the steps to goal of every episode), over seeds.
    pub environment_steps: Spread,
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
        .collect::<Vec<Option<usize>>>();
    let first_within_target_censored = Spread::of(
        &jobs
            .iter()
            .zip(&first_within_target)
            .map(|(j, f)| f.unwrap_or(j.steps.len()) as f64)
            .collect::<Vec<_>>(),
    );
    let used: Vec<f64> = jobs
        .iter()
        .map(|j| j.steps.iter().sum::<usize>() as f64)
        .collect();
    let per_episode: Vec<f64> = jobs
        .iter()
        .zip(&used)
        .map(|(j, u)| u / j.steps.len().max(1) as f64)
        .collect();
    MethodSummary {
        variant: variant.to_string(),
        method: method.to_string(),
        seeds: jobs.len(),
        at,
        first_within_target,
        first_within_target_censored,
        mean_steps_per_episode: Spread::of(&per_episode),
        environment_steps: Spread::of(&used),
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

/// The standard error of a spread over `n` values (0 for one value).
pub fn standard_error(s: &Spread, n: usize) -> f64 {
    if n > 1 {
        s.std / (n as f64).sqrt()
    } else {
        0.0
    }
}

/// The Markdown tables: one per map, methods as rows, checkpoints as columns, then the area
/// under the steps-to-goal curve and the first episode within 1.25× of the optimum.
pub fn markdown(summaries: &[MethodSummary], optimal: &[(String, Option<f64>)]) -> String {
    let mut s = format!(
        "Steps to goal: mean ± standard error over seeds of the mean of the {WINDOW} episodes ending at each episode count. \
         AUC / episode: the mean steps to goal over all episodes (the environment steps used ÷ the episodes), mean ± s.e. \
         First within 1.25×: the first episode whose {WINDOW}-episode mean is within 1.25× of the optimal expected steps; \
         mean ± s.e. over seeds, a seed that never got there counting the episodes run (so a lower bound), and how many seeds got there.\n\n"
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
        s.push_str(" AUC / episode | first within 1.25× | seeds within 1.25× | first episode within 1.25× (per seed) | options found (per seed) |\n|---|");
        for _ in &first.at {
            s.push_str("---|");
        }
        s.push_str("---|---|---|---|---|\n");
        for m in rows {
            s.push_str(&format!("| {} |", m.method));
            for (_, sp) in &m.at {
                s.push_str(&format!(
                    " {:.0} ± {:.0} |",
                    sp.mean,
                    standard_error(sp, m.seeds)
                ));
            }
            let first: Vec<String> = m
                .first_within_target
                .iter()
                .map(|f| f.map_or("–".into(), |e| e.to_string()))
                .collect();
            let reached = m.first_within_target.iter().flatten().count();
            let opts: Vec<String> = m.options_per_seed.iter().map(|n| n.to_string()).collect();
            s.push_str(&format!(
                " {:.1} ± {:.1} | {}{:.0} ± {:.0} | {reached}/{} | {} | {} |\n",
                m.mean_steps_per_episode.mean,
                standard_error(&m.mean_steps_per_episode, m.seeds),
                if reached < m.seeds { "≥ " } else { "" },
                m.first_within_target_censored.mean,
                standard_error(&m.first_within_target_censored, m.seeds),
                m.seeds,
                first.join(" "),
                opts.join(" ")
            ));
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

#[cfg(test)]
mod tests {
    use super::*;

    fn job(seed: u64, steps: Vec<usize>) -> ComparisonJob {
        ComparisonJob {
            variant: "map".into(),
            method: "m".into(),
            seed,
            steps,
            options: Vec::new(),
            seconds: 0.0,
        }
    }

    #[test]
    fn the_area_and_the_first_episode_within_target_are_per_seed_then_over_seeds() {
        // Seed 0 reaches 10 steps at episode 10 of 20; seed 1 never comes within 1.25 × 10.
        let fast = job(0, vec![10; 20]);
        let slow = job(1, vec![500; 20]);
        let jobs = [&fast, &slow];
        let m = summarize("map", "m", &jobs, &[10, 20], Some(10.0));
        assert_eq!(m.first_within_target, vec![Some(10), None]);
        // The seed that never got there counts the 20 episodes it ran.
        assert_eq!(m.first_within_target_censored.mean, 15.0);
        assert_eq!(m.mean_steps_per_episode.mean, 255.0);
        assert_eq!(m.environment_steps.mean, 0.5 * (200.0 + 10_000.0));
        let md = markdown(&[m], &[("map".into(), Some(10.0))]);
        // The standard error of {10, 500} is 245: std 346.48 / sqrt 2.
        assert!(
            md.contains("| m | 255 ± 245 | 255 ± 245 | 255.0 ± 245.0 | ≥ 15 ± 5 | 1/2 | 10 – |"),
            "{md}"
        );
    }

    #[test]
    fn the_curve_against_steps_takes_the_episode_in_progress() {
        // Episodes of 100, 100, then twenty of 1 step: by step 150 the second episode runs.
        let mut steps = vec![100, 100];
        steps.extend([1; 20]);
        assert_eq!(window_mean_at_step(&steps, 50.0), 100.0);
        assert_eq!(window_mean_at_step(&steps, 150.0), 100.0);
        assert_eq!(window_mean_at_step(&steps, 201.0), 67.0);
        // Past the end: the last window (ten 1-step episodes).
        assert_eq!(window_mean_at_step(&steps, 1e9), 1.0);
    }

    #[test]
    fn the_standard_error_of_one_seed_is_zero() {
        let s = Spread::of(&[3.0]);
        assert_eq!(standard_error(&s, 1), 0.0);
        let s = Spread::of(&[1.0, 3.0, 5.0, 7.0]);
        assert!((standard_error(&s, 4) - s.std / 2.0).abs() < 1e-12);
    }
}
