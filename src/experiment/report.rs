//! Aggregates of an experiment's jobs: per variant, the mean and spread over seeds.

use serde::Serialize;

use super::imitation::JobSummary;
use super::reinforcement::RlJobSummary;

/// Mean, standard deviation, minimum and maximum of a set of numbers.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Spread {
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation (0 for one value).
    pub std: f64,
    /// Minimum.
    pub min: f64,
    /// Maximum.
    pub max: f64,
}

impl Spread {
    /// The spread of `values` (NaN fields when empty).
    pub fn of(values: &[f64]) -> Spread {
        let n = values.len() as f64;
        if values.is_empty() {
            return Spread {
                mean: f64::NAN,
                std: f64::NAN,
                min: f64::NAN,
                max: f64::NAN,
            };
        }
        let mean = values.iter().sum::<f64>() / n;
        let var = if values.len() > 1 {
            values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)
        } else {
            0.0
        };
        Spread {
            mean,
            std: var.sqrt(),
            min: values.iter().copied().fold(f64::INFINITY, f64::min),
            max: values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        }
    }
}

/// One variant's aggregate over seeds.
#[derive(Debug, Clone, Serialize)]
pub struct VariantSummary {
    /// Variant name.
    pub variant: String,
    /// Number of seeds.
    pub seeds: usize,
    /// Seeds whose log-likelihood reached a relative change below 1e-3 within 10 EM iterations.
    pub converged_within_10: usize,
    /// Seeds whose log-likelihood never decreased.
    pub monotone: usize,
    /// Success rate of the stochastic policy over seeds.
    pub success_rate: Option<Spread>,
    /// Success rate with mean actions over seeds.
    pub success_rate_mean_action: Option<Spread>,
    /// Average reward per step over seeds.
    pub average_reward: Spread,
    /// Final log-likelihood over seeds.
    pub log_likelihood: Spread,
    /// Seeds in which some option has less than 1 % posterior usage.
    pub seeds_with_unused_option: usize,
    /// Wall time of the variant's jobs (sum over seeds).
    pub seconds: f64,
}

/// Aggregates the jobs of one variant.
pub fn summarize(variant: &str, jobs: &[&JobSummary]) -> VariantSummary {
    let rates: Vec<f64> = jobs
        .iter()
        .filter_map(|j| j.evaluation.success_rate)
        .collect();
    let rates_mean: Vec<f64> = jobs
        .iter()
        .filter_map(|j| j.evaluation.success_rate_mean_action)
        .collect();
    VariantSummary {
        variant: variant.to_string(),
        seeds: jobs.len(),
        converged_within_10: jobs
            .iter()
            .filter(|j| j.converged_at.is_some_and(|i| i <= 10))
            .count(),
        monotone: jobs.iter().filter(|j| j.monotone).count(),
        success_rate: (!rates.is_empty()).then(|| Spread::of(&rates)),
        success_rate_mean_action: (!rates_mean.is_empty()).then(|| Spread::of(&rates_mean)),
        average_reward: Spread::of(
            &jobs
                .iter()
                .map(|j| j.evaluation.average_reward)
                .collect::<Vec<_>>(),
        ),
        log_likelihood: Spread::of(&jobs.iter().map(|j| j.log_likelihood).collect::<Vec<_>>()),
        seeds_with_unused_option: jobs
            .iter()
            .filter(|j| j.posterior_usage.iter().any(|u| *u < 0.01))
            .count(),
        seconds: jobs.iter().map(|j| j.seconds).sum(),
    }
}

fn pct(s: &Option<Spread>) -> String {
    match s {
        Some(s) => format!(
            "{:.1} ± {:.1} % ({:.0}–{:.0})",
            100.0 * s.mean,
            100.0 * s.std,
            100.0 * s.min,
            100.0 * s.max
        ),
        None => "–".into(),
    }
}

/// A Markdown table of the variants, and the per-seed details.
pub fn markdown(variants: &[VariantSummary], jobs: &[JobSummary]) -> String {
    let mut s = String::new();
    s.push_str("| variant | seeds | converged ≤ 10 it. | monotone | success (sampled) | success (mean action) | reward / step | unused option |\n");
    s.push_str("|---|---|---|---|---|---|---|---|\n");
    for v in variants {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {:.3} ± {:.3} | {} |\n",
            v.variant,
            v.seeds,
            v.converged_within_10,
            v.monotone,
            pct(&v.success_rate),
            pct(&v.success_rate_mean_action),
            v.average_reward.mean,
            v.average_reward.std,
            v.seeds_with_unused_option
        ));
    }
    s.push_str("\n## Per seed\n\n| variant | seed | EM it. | rel.change < 1e-3 at | log-likelihood | posterior usage | rollout usage | success | success (mean) |\n|---|---|---|---|---|---|---|---|---|\n");
    let fmt = |v: &[f64]| {
        v.iter()
            .map(|u| format!("{u:.2}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    for j in jobs {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {:.2} | {} | {} | {} | {} |\n",
            j.variant,
            j.seed,
            j.em_iterations,
            j.converged_at.map_or("–".into(), |i| i.to_string()),
            j.log_likelihood,
            fmt(&j.posterior_usage),
            fmt(&j.evaluation.option_usage),
            j.evaluation
                .success_rate
                .map_or("–".into(), |r| format!("{:.2}", r)),
            j.evaluation
                .success_rate_mean_action
                .map_or("–".into(), |r| format!("{:.2}", r)),
        ));
    }
    s
}

/// One variant of a reinforcement experiment, aggregated over seeds.
#[derive(Debug, Clone, Serialize)]
pub struct RlVariantSummary {
    /// Variant name.
    pub variant: String,
    /// Number of seeds.
    pub seeds: usize,
    /// Mean steps to goal of the final evaluation rollouts, over seeds.
    pub final_steps_to_goal: Spread,
    /// Final average return, over seeds.
    pub final_return: Spread,
    /// Final average reward per step, over seeds.
    pub final_reward_per_step: Spread,
    /// Final success rate (when the experiment has a criterion), over seeds.
    pub success_rate: Option<Spread>,
    /// Optimal expected steps to goal (grid worlds).
    pub optimal_steps: Option<f64>,
    /// Seeds whose final steps to goal is within the target factor of the optimum.
    pub seeds_within_target: usize,
    /// Per seed: the first iteration whose training episodes reached the target (None: never).
    pub reached_target_at: Vec<Option<usize>>,
    /// Wall time of the variant's jobs (sum over seeds).
    pub seconds: f64,
}

/// Aggregates the jobs of one variant of a reinforcement experiment.
pub fn summarize_rl(variant: &str, jobs: &[&RlJobSummary]) -> RlVariantSummary {
    let optimal = jobs.iter().find_map(|j| j.optimal_steps);
    let rates: Vec<f64> = jobs
        .iter()
        .filter_map(|j| j.evaluation.success_rate)
        .collect();
    RlVariantSummary {
        variant: variant.to_string(),
        seeds: jobs.len(),
        final_steps_to_goal: Spread::of(
            &jobs
                .iter()
                .map(|j| j.final_steps_to_goal)
                .collect::<Vec<_>>(),
        ),
        final_return: Spread::of(
            &jobs
                .iter()
                .map(|j| j.evaluation.average_return)
                .collect::<Vec<_>>(),
        ),
        final_reward_per_step: Spread::of(
            &jobs
                .iter()
                .map(|j| j.evaluation.average_reward)
                .collect::<Vec<_>>(),
        ),
        success_rate: (!rates.is_empty()).then(|| Spread::of(&rates)),
        optimal_steps: optimal,
        seeds_within_target: optimal.map_or(0, |o| {
            jobs.iter()
                .filter(|j| j.final_steps_to_goal <= super::reinforcement::TARGET_FACTOR * o)
                .count()
        }),
        reached_target_at: jobs.iter().map(|j| j.reached_target_at).collect(),
        seconds: jobs.iter().map(|j| j.seconds).sum(),
    }
}

/// A Markdown table of a reinforcement experiment. The grid-world columns (steps to goal, the
/// optimum, the 1.25× target) appear only when some variant has a known optimum, so that a
/// pendulum run's table holds the return, the reward per step and the success rate alone.
pub fn markdown_rl(variants: &[RlVariantSummary], jobs: &[RlJobSummary]) -> String {
    let grid = variants.iter().any(|v| v.optimal_steps.is_some());
    let mut s = String::from(if grid {
        "| variant | seeds | final steps to goal | optimal | within 1.25× | first iteration within 1.25× (per seed) | final return | reward / step | success |\n|---|---|---|---|---|---|---|---|---|\n"
    } else {
        "| variant | seeds | final return | reward / step | success |\n|---|---|---|---|---|\n"
    });
    for v in variants {
        let reached: Vec<String> = v
            .reached_target_at
            .iter()
            .map(|r| r.map_or("–".into(), |i| i.to_string()))
            .collect();
        s.push_str(&format!("| {} | {} |", v.variant, v.seeds));
        if grid {
            s.push_str(&format!(
                " {:.1} ± {:.1} | {} | {} | {} |",
                v.final_steps_to_goal.mean,
                v.final_steps_to_goal.std,
                v.optimal_steps.map_or("–".into(), |o| format!("{o:.2}")),
                v.seeds_within_target,
                reached.join(" "),
            ));
        }
        s.push_str(&format!(
            " {:.1} ± {:.1} | {:.3} ± {:.3} | {} |\n",
            v.final_return.mean,
            v.final_return.std,
            v.final_reward_per_step.mean,
            v.final_reward_per_step.std,
            pct(&v.success_rate),
        ));
    }
    s.push_str(if grid {
        "\n## Per seed\n\n| variant | seed | final steps to goal | first iteration within 1.25× | last training return | rollout option usage | success |\n|---|---|---|---|---|---|---|\n"
    } else {
        "\n## Per seed\n\n| variant | seed | last training return | reward / step | rollout option usage | success |\n|---|---|---|---|---|---|\n"
    });
    for j in jobs {
        s.push_str(&format!("| {} | {} |", j.variant, j.seed));
        if grid {
            s.push_str(&format!(
                " {:.1} | {} |",
                j.final_steps_to_goal,
                j.reached_target_at.map_or("–".into(), |i| i.to_string()),
            ));
        }
        s.push_str(&format!(" {:.1} |", j.last_training_return));
        if !grid {
            s.push_str(&format!(" {:.3} |", j.evaluation.average_reward));
        }
        s.push_str(&format!(
            " {} | {} |\n",
            j.evaluation
                .option_usage
                .iter()
                .map(|u| format!("{u:.2}"))
                .collect::<Vec<_>>()
                .join(" "),
            j.evaluation
                .success_rate
                .map_or("–".into(), |r| format!("{r:.2}")),
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::evaluate::Evaluation;

    fn job(optimal: Option<f64>) -> RlJobSummary {
        RlJobSummary {
            variant: "v".into(),
            seed: 3,
            evaluation: Evaluation {
                rollouts: 10,
                success_rate: Some(0.5),
                average_reward: -0.25,
                average_return: -25.0,
                steps_to_goal: 100.0,
                option_usage: vec![0.75, 0.25],
                ..Evaluation::default()
            },
            final_steps_to_goal: 100.0,
            optimal_steps: optimal,
            reached_target_at: None,
            last_training_return: -30.0,
            seconds: 1.0,
        }
    }

    fn table(optimal: Option<f64>) -> String {
        let jobs = vec![job(optimal)];
        let refs: Vec<&RlJobSummary> = jobs.iter().collect();
        markdown_rl(&[summarize_rl("v", &refs)], &jobs)
    }

    #[test]
    fn the_pendulum_table_has_no_grid_world_columns() {
        let s = table(None);
        assert!(!s.contains("steps to goal"), "{s}");
        assert!(!s.contains("optimal"), "{s}");
        assert!(!s.contains("1.25×"), "{s}");
        assert!(s.contains("| variant | seeds | final return | reward / step | success |"));
        // The per-seed row keeps the reward per step, the option usage and the success.
        assert!(
            s.contains("| v | 3 | -30.0 | -0.250 | 0.75 0.25 | 0.50 |"),
            "{s}"
        );
        // Every row has as many cells as its header.
        for block in s.split("\n\n") {
            let rows: Vec<&str> = block.lines().filter(|l| l.starts_with('|')).collect();
            if let Some(h) = rows.first() {
                let n = h.matches('|').count();
                assert!(rows.iter().all(|r| r.matches('|').count() == n), "{block}");
            }
        }
    }

    #[test]
    fn the_grid_world_table_keeps_steps_to_goal_and_the_optimum() {
        let s = table(Some(40.0));
        assert!(
            s.contains("| final steps to goal | optimal | within 1.25× |"),
            "{s}"
        );
        assert!(s.contains("| v | 1 | 100.0 ± 0.0 | 40.00 | 0 | – |"), "{s}");
        assert!(
            s.contains("| v | 3 | 100.0 | – | -30.0 | 0.75 0.25 | 0.50 |"),
            "{s}"
        );
    }
}
