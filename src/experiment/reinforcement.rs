//! The reinforcement-learning experiment (Sect. 3, 5.2): per variant and seed, run the RL loop of
//! Table 1 from a seeded random initialisation, then evaluate the final policy.

use std::time::Instant;

use optinf_framework::em::initialize_restart;
use optinf_framework::error::{Error, Result, SpecError};
use optinf_framework::registry::{Registry, WeighterContext, split_kind};
use optinf_framework::spec::AutoStrategy;
use optinf_framework::{Dataset, ModelSpec, OptionModel, Space};
use optinf_rl::restarts::{Candidate, RestartReport, choose_start};
use optinf_rl::rl_loop::{ProgressJsonCache, Pruning, RlIteration, RlProgress, run_rl_from};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use super::evaluate::{Evaluation, evaluate, rollouts_over};
use super::imitation::build_environment;
use super::spec::ExperimentSpec;

/// The record of one (variant, seed) job, as the run folder keeps it (`jobs/<id>.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RlRecord {
    /// Variant name.
    pub variant: String,
    /// Seed.
    pub seed: u64,
    /// Every iteration's report.
    pub iterations: Vec<RlIteration>,
    /// The final model (the saved-model format).
    pub model: ModelSpec,
    /// The final evaluation.
    pub evaluation: Evaluation,
    /// A few evaluation rollouts (for plots), when there are any.
    pub rollouts: Option<Dataset>,
    /// The optimal expected steps to goal of the environment, when known (grid worlds).
    pub optimal_steps: Option<f64>,
    /// The environment's observation space.
    pub observation_space: Space,
    /// The environment's action space.
    pub action_space: Space,
    /// What the data could not support, each kind once per job with the RL iteration that
    /// first raised it.
    pub warnings: Vec<String>,
    /// Wall time.
    pub seconds: f64,
    /// The choice among the restarts of the initialisation (`rl.restarts`), when there were
    /// any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub restarts: Option<RestartReport>,
}

/// A job's summary.
#[derive(Debug, Clone, Serialize)]
pub struct RlJobSummary {
    /// Variant.
    pub variant: String,
    /// Seed.
    pub seed: u64,
    /// The final evaluation (the experiment's `evaluation` rollouts).
    pub evaluation: Evaluation,
    /// Mean steps to goal of the final evaluation rollouts.
    pub final_steps_to_goal: f64,
    /// Optimal expected steps to goal (grid worlds).
    pub optimal_steps: Option<f64>,
    /// First iteration whose training episodes averaged at most `target_factor` × optimal steps.
    pub reached_target_at: Option<usize>,
    /// Training average return of the last iteration.
    pub last_training_return: f64,
    /// Wall time.
    pub seconds: f64,
}

/// The factor on the optimal steps to goal that counts as "reached".
pub const TARGET_FACTOR: f64 = 1.25;

impl RlRecord {
    /// The summary of this job.
    pub fn summary(&self) -> RlJobSummary {
        let reached_target_at = self.optimal_steps.and_then(|opt| {
            self.iterations
                .iter()
                .find(|r| r.training.steps_to_goal <= TARGET_FACTOR * opt)
                .map(|r| r.iteration)
        });
        RlJobSummary {
            variant: self.variant.clone(),
            seed: self.seed,
            evaluation: self.evaluation.clone(),
            final_steps_to_goal: self.evaluation.steps_to_goal,
            optimal_steps: self.optimal_steps,
            reached_target_at,
            last_training_return: self
                .iterations
                .last()
                .map_or(f64::NAN, |r| r.training.average_return),
            seconds: self.seconds,
        }
    }

    /// One metrics line per iteration, then the evaluation.
    pub fn metric_lines(&self) -> Vec<Value> {
        let mut out: Vec<Value> = self
            .iterations
            .iter()
            .map(|r| {
                let mut v = serde_json::to_value(r).unwrap_or(Value::Null);
                if let Value::Object(o) = &mut v {
                    o.insert("event".into(), json!("rl_iteration"));
                    o.insert("variant".into(), json!(self.variant));
                    o.insert("seed".into(), json!(self.seed));
                }
                v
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

/// The optimal expected steps to goal of a grid-world environment spec (None for other kinds).
pub fn optimal_steps(env_spec: &Value) -> Option<f64> {
    let kind = env_spec.get("type")?.as_str()?;
    let mut params = env_spec.clone();
    if let Value::Object(o) = &mut params {
        o.remove("type");
    }
    let world = optinf_envs::GridWorld::from_kind(kind, &params, "environment").ok()?;
    Some(optinf_envs::grid::value_iteration::solve(&world).start_expected_steps())
}

/// The pruning of a model spec whose options are `{"auto": ...}` (None for a fixed K). In
/// reinforcement learning the options are pruned from `max` during learning; the `select`
/// strategy, which fits every K to fixed data, has no meaning there and is refused.
pub fn pruning_of<'a>(
    spec: &ModelSpec,
    restrict: &'a optinf_rl::rl_loop::Restrict<'a>,
) -> Result<Option<Pruning<'a>>> {
    let Some(auto) = spec.options.auto() else {
        return Ok(None);
    };
    if auto.strategy != AutoStrategy::PruneMerge {
        return Err(Error::from(SpecError::invalid(
            "model.options.auto.strategy",
            "a reinforcement experiment starts with `max` options and prunes the unused ones while it learns: write \"strategy\": \"prune_merge\" (fitting every K, `select`, needs fixed data; it is for imitation)",
        )));
    }
    Ok(Some(Pruning {
        min_usage: auto.prune_mass,
        patience: auto.patience,
        min_options: auto.min,
        restrict,
    }))
}

/// How often a running RL job writes its checkpoint: after its first iteration, then after the
/// first iteration that ends at least this long after the last write, and after the iteration at
/// which a stop was asked for. A checkpoint holds every report and the batch's episodes, so
/// writing one after every iteration cost a tenth of the grid worlds' run time; a job killed
/// without warning loses at most this much work, and resuming it gives the same results, since
/// it replays the iterations after the checkpoint from the same seeds.
pub const CHECKPOINT_INTERVAL: std::time::Duration = std::time::Duration::from_secs(5);

/// Why `rl.restarts` and `"options": {"auto": ...}` are refused together: the candidates'
/// shortened runs would not prune at their last iteration as the full run does.
pub const RESTARTS_WITH_PRUNING: &str = "restarts of the initialisation and pruning (`\"options\": {\"auto\": ...}`) cannot be combined yet: remove one of them";

/// Runs one (variant, seed) job.
pub fn run_job(
    registry: &Registry,
    spec: &ExperimentSpec,
    variant: &str,
    seed: u64,
) -> Result<RlRecord> {
    run_job_checkpointed(registry, spec, variant, seed, None)
}

/// [`run_job`] with a checkpoint file: written (atomically) after every RL iteration with the
/// model, the weighter's state and the loop's progress, and resumed from when it exists.
pub fn run_job_checkpointed(
    registry: &Registry,
    spec: &ExperimentSpec,
    variant: &str,
    seed: u64,
    checkpoint: Option<&std::path::Path>,
) -> Result<RlRecord> {
    let start = Instant::now();
    let rl = spec
        .rl
        .clone()
        .ok_or_else(|| Error::input("experiment", "a reinforcement experiment needs \"rl\""))?;
    let weighter_spec = spec.weighter.clone().ok_or_else(|| {
        Error::input(
            "experiment",
            "a reinforcement experiment needs \"weighter\"",
        )
    })?;
    let make_env = || build_environment(registry, &spec.environment);
    let env = make_env()?;
    let model_spec: ModelSpec = OptionModel::spec_from_value(spec.model.clone(), "model")?;
    // Candidate c of the restarts of the initialisation; candidate 0 is the seed's own.
    let mut candidate = |c: usize| -> Result<Candidate> {
        let mut model = OptionModel::build(
            &model_spec,
            registry,
            Some(&env.observation_space()),
            Some(&env.action_space()),
        )?;
        initialize_restart(&mut model, None, &model_spec.init, seed, c)?;
        let (kind, params) = split_kind(&weighter_spec, "weighter", registry.weighters(), None)?;
        let weighter = registry.build_weighter(
            &kind,
            &params,
            &WeighterContext {
                place: "weighter".into(),
                options: model.options(),
                observation_space: env.observation_space(),
                action_space: env.action_space(),
            },
        )?;
        Ok(Candidate { model, weighter })
    };
    // `"options": {"auto": ...}`: start with `max` options and prune unused ones while learning.
    let restrict = |m: &OptionModel, batch: &Dataset, keep: &[usize]| {
        optinf_framework::select::restrict_options(m, &model_spec, registry, keep, batch)
    };
    let pruning = pruning_of(&model_spec, &restrict)?;
    if rl.restarts.is_some() && pruning.is_some() {
        return Err(Error::from(SpecError::invalid(
            "rl.restarts",
            RESTARTS_WITH_PRUNING,
        )));
    }
    let mut restart_report: Option<RestartReport> = None;
    let (mut model, mut weighter, progress) = match checkpoint.filter(|p| p.exists()) {
        Some(path) => {
            let text = optinf_framework::io::read_text(path)?;
            let v: Value = serde_json::from_str(&text)
                .map_err(|e| Error::json(path.display().to_string(), &e))?;
            let saved = OptionModel::parse_spec(
                v["model"].as_str().unwrap_or_default(),
                &path.display().to_string(),
            )?;
            let Candidate { mut weighter, .. } = candidate(0)?;
            weighter.restore_state(&v["weighter_state"])?;
            if !v["restarts"].is_null() {
                restart_report =
                    Some(serde_json::from_value(v["restarts"].clone()).map_err(|e| {
                        Error::input(path.display().to_string(), format!("restarts: {e}"))
                    })?);
            }
            (
                OptionModel::build(&saved, registry, None, None)?,
                weighter,
                RlProgress::from_json(&v["progress"])?,
            )
        }
        None => match &rl.restarts {
            Some(restarts) => {
                let chosen = choose_start(&mut candidate, &make_env, &rl, restarts, seed)?;
                restart_report = Some(chosen.report);
                (
                    chosen.candidate.model,
                    chosen.candidate.weighter,
                    chosen.progress,
                )
            }
            None => {
                let Candidate { model, weighter } = candidate(0)?;
                (model, weighter, RlProgress::default())
            }
        },
    };
    let (obs, act) = (env.observation_space(), env.action_space());
    // Each iteration's episodes are written to JSON once while they stay in the batch.
    let mut json_cache = ProgressJsonCache::default();
    let mut last_write: Option<Instant> = None;
    let mut save = |p: &RlProgress,
                    m: &OptionModel,
                    w: &dyn optinf_framework::Weighter|
     -> Result<()> {
        // After the first iteration of this start, then at most every CHECKPOINT_INTERVAL, and
        // always when a stop was asked for (the loop stops right after this call).
        let due = last_write.is_none_or(|t| t.elapsed() >= CHECKPOINT_INTERVAL)
            || optinf_framework::interrupt::requested();
        if let Some(path) = checkpoint.filter(|_| due) {
            last_write = Some(Instant::now());
            let v = json!({"model": m.to_json_string(), "weighter_state": w.state(), "progress": p.to_json_cached(&obs, &act, &mut json_cache)?, "restarts": restart_report});
            optinf_framework::io::write_atomic(
                path,
                v.to_string().as_bytes(),
                optinf_framework::io::Overwrite::Replace,
            )?;
        }
        Ok(())
    };
    let iterations = run_rl_from(
        &mut model,
        &make_env,
        weighter.as_mut(),
        &rl,
        seed,
        progress,
        &mut |_: &RlIteration| Ok(()),
        &mut save,
        pruning.as_ref(),
    )?;
    // Each kind of warning once per job, at the first iteration that raised it.
    let mut warned: Vec<optinf_framework::em::EmWarning> = Vec::new();
    let mut warnings = Vec::new();
    for it in &iterations {
        for w in &it.warnings {
            if !warned.iter().any(|x| x.same_subject(w)) {
                warnings.push(format!("RL iteration {}: {w}", it.iteration));
                warned.push(w.clone());
            }
        }
    }
    let (evaluation, rollouts) = evaluate(
        &model,
        &make_env,
        spec.evaluation.rollouts,
        spec.evaluation.success.as_ref(),
        seed,
        3,
    )?;
    model.set_fitted(json!({
        "experiment": spec.name,
        "variant": variant,
        "seed": seed,
        "rl_iterations": iterations.len(),
    }));
    let (observation_space, action_space) = (env.observation_space(), env.action_space());
    let rollouts = rollouts_over(&observation_space, &action_space, rollouts)?;
    Ok(RlRecord {
        variant: variant.to_string(),
        seed,
        iterations,
        model: model.to_spec(),
        evaluation,
        rollouts,
        optimal_steps: optimal_steps(&spec.environment),
        observation_space,
        action_space,
        warnings,
        seconds: start.elapsed().as_secs_f64(),
        restarts: restart_report,
    })
}
