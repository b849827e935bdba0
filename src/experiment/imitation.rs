//! The imitation-learning experiment (Sect. 5.1): per variant and seed, record demonstrations,
//! fit the option model by EM, and evaluate it by rollouts.

use std::time::Instant;

use optinf_framework::data::Dataset;
use optinf_framework::em::{IterationReport, fit};
use optinf_framework::error::{Error, Result};
use optinf_framework::registry::{EnvironmentContext, Registry, split_kind};
use optinf_framework::{ModelSpec, OptionModel};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use super::evaluate::{Evaluation, evaluate, rollout_set};
use super::spec::{DataSource, ExperimentSpec};

/// The record of one (variant, seed) job, as the run folder keeps it (`jobs/<id>.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ImitationRecord {
    /// Variant name (`options-3`, or `main`).
    pub variant: String,
    /// Seed.
    pub seed: u64,
    /// The EM reports, the initial one first.
    pub history: Vec<IterationReport>,
    /// Whether EM met its tolerance.
    pub converged: bool,
    /// The fitted model (the saved-model format).
    pub model: ModelSpec,
    /// The demonstrations.
    pub demonstrations: Dataset,
    /// The first few evaluation rollouts (for plots), when there are any.
    pub rollouts: Option<Dataset>,
    /// The evaluation.
    pub evaluation: Evaluation,
    /// What the data could not support (EM's warnings).
    pub warnings: Vec<String>,
    /// Wall time of the job.
    pub seconds: f64,
}

/// Summary statistics of a job for the metrics file.
#[derive(Debug, Clone, Serialize)]
pub struct JobSummary {
    /// Variant.
    pub variant: String,
    /// Seed.
    pub seed: u64,
    /// M-steps taken.
    pub em_iterations: usize,
    /// First iteration whose relative change fell below 1e-3 (None: never).
    pub converged_at: Option<usize>,
    /// Whether the log-likelihood never decreased (beyond 1e-9 relative).
    pub monotone: bool,
    /// Final log-likelihood.
    pub log_likelihood: f64,
    /// Posterior option usage of the demonstrations under the final model.
    pub posterior_usage: Vec<f64>,
    /// The evaluation.
    pub evaluation: Evaluation,
    /// Wall time.
    pub seconds: f64,
}

impl ImitationRecord {
    /// The summary of this job.
    pub fn summary(&self) -> JobSummary {
        let lls: Vec<f64> = self.history.iter().map(|r| r.log_likelihood).collect();
        let monotone = lls
            .windows(2)
            .all(|w| w[1] >= w[0] - 1e-9 * w[0].abs().max(1.0));
        let converged_at = self
            .history
            .iter()
            .find(|r| r.relative_change.is_some_and(|c| c < 1e-3))
            .map(|r| r.iteration);
        JobSummary {
            variant: self.variant.clone(),
            seed: self.seed,
            em_iterations: self.history.last().map_or(0, |r| r.iteration),
            converged_at,
            monotone,
            log_likelihood: lls.last().copied().unwrap_or(f64::NAN),
            posterior_usage: self
                .history
                .last()
                .map(|r| r.option_usage.clone())
                .unwrap_or_default(),
            evaluation: self.evaluation.clone(),
            seconds: self.seconds,
        }
    }

    /// The metrics lines of this job: one per EM iteration, then the evaluation.
    pub fn metric_lines(&self) -> Vec<Value> {
        let mut out: Vec<Value> = self
            .history
            .iter()
            .map(|r| {
                json!({
                    "event": "em_iteration",
                    "variant": self.variant,
                    "seed": self.seed,
                    "iteration": r.iteration,
                    "log_likelihood": r.log_likelihood,
                    "relative_change": r.relative_change,
                    "option_usage": r.option_usage,
                    "mean_duration": r.mean_duration,
                    "kept_options": r.kept_options,
                })
            })
            .collect();
        let mut s = serde_json::to_value(self.summary()).unwrap_or(Value::Null);
        if let Value::Object(o) = &mut s {
            o.insert("event".into(), json!("evaluation"));
        }
        out.push(s);
        out
    }
}

/// Builds the experiment's environment.
pub fn build_environment(
    registry: &Registry,
    spec: &Value,
) -> Result<Box<dyn optinf_framework::Environment>> {
    let (kind, params) = split_kind(spec, "environment", registry.environments(), None)?;
    registry.build_environment(
        &kind,
        &params,
        &EnvironmentContext {
            place: "environment".into(),
        },
    )
}

/// Runs one (variant, seed) job of an imitation experiment whose spec (with the variant's
/// setting applied) is `spec`.
pub fn run_job(
    registry: &Registry,
    spec: &ExperimentSpec,
    variant: &str,
    seed: u64,
    file_data: Option<&Dataset>,
) -> Result<ImitationRecord> {
    let start = Instant::now();
    let mut env = build_environment(registry, &spec.environment)?;
    let demonstrations = match (&spec.data, file_data) {
        (_, Some(d)) => d.clone(),
        (None, None) => {
            return Err(Error::input(
                "experiment",
                "an imitation experiment needs \"data\"",
            ));
        }
        (Some(DataSource::Demonstrator { episodes, settings }), None) => {
            let (kind, params) = split_kind(
                &spec.environment,
                "environment",
                registry.environments(),
                None,
            )?;
            let mut demo = optinf_envs::demonstrator(&kind, &params, settings)?;
            optinf_envs::record(env.as_mut(), demo.as_mut(), *episodes, seed)?
        }
        (Some(DataSource::File { path }), None) => Dataset::read(path)?,
    };
    let mut model_spec = OptionModel::spec_from_value(spec.model.clone(), "model")?;
    let mut history = Vec::new();
    let mut observer = |r: &IterationReport| -> Result<()> {
        history.push(r.clone());
        optinf_framework::interrupt::check(|| {
            format!("EM iteration {} of {variant}, seed {seed}", r.iteration)
        })
    };
    let (mut model, outcome, auto) = if let Some(auto) = model_spec.options.auto().cloned() {
        // The number of options is chosen from the demonstrations (the history is the chosen
        // fit's).
        model_spec.seed = seed;
        let fit = optinf_framework::select::fit_auto(
            &model_spec,
            registry,
            &demonstrations,
            &mut observer,
        )?;
        let summary = optinf_framework::select::fitted_summary(&auto, &fit.report);
        (fit.model, fit.outcome, Some(summary))
    } else {
        let mut model = OptionModel::for_data(&model_spec, registry, &demonstrations)?;
        let outcome = fit(
            &mut model,
            &demonstrations,
            None,
            &model_spec.init,
            seed,
            &model_spec.em,
            &mut observer,
        )?;
        (model, outcome, None)
    };
    let mut summary = json!({
        "experiment": spec.name,
        "variant": variant,
        "seed": seed,
        "em_iterations": outcome.iterations(),
        "converged": outcome.converged,
        "log_likelihood": outcome.log_likelihood(),
        "restart": outcome.restart,
        "restart_log_likelihoods": outcome.restart_log_likelihoods,
    });
    if !outcome.warnings.is_empty() {
        summary["warnings"] = json!(outcome.warning_messages());
    }
    if let Some(auto) = auto {
        summary["options"] = auto;
    }
    model.set_fitted(summary);
    let (evaluation, rollouts) = evaluate(
        &model,
        &|| build_environment(registry, &spec.environment),
        spec.evaluation.rollouts,
        spec.evaluation.success.as_ref(),
        seed,
        3,
    )?;
    let rollouts = rollout_set(&demonstrations, rollouts)?;
    Ok(ImitationRecord {
        variant: variant.to_string(),
        seed,
        history,
        converged: outcome.converged,
        model: model.to_spec(),
        demonstrations,
        rollouts,
        evaluation,
        warnings: outcome.warning_messages(),
        seconds: start.elapsed().as_secs_f64(),
    })
}
