//! The reinforcement-learning loop of the paper's Table 1: L iterations; each samples M episodes
//! from the current hierarchical policy, asks the weighter for RL weights w_t, and runs a few EM
//! iterations whose M-step multiplies every weight by w_t (Sect. 3.2). The result of the EM update
//! is then damped once, π̃ = α π_EM + (1 − α) π_old (Sect. 5.2.1: π is "the resulting policy of the
//! EM update" and π̂ the previous policy), so the number of EM iterations and the damping do not
//! interact. The samples of the last `reuse` iterations form the batch.
//!
//! Episode i of iteration l draws from its own random stream of the seed, so the samples do not
//! depend on the number of threads; episodes run in parallel.

use std::collections::{BTreeMap, VecDeque};
use std::time::Instant;

use optinf_framework::data::{Actions, Dataset, Trajectory};
use optinf_framework::em::{
    EStep, EmWarning, PreparedData, Silent, data_warnings, e_step_into, m_step, run_em_prepared,
};
use optinf_framework::env::Environment;
use optinf_framework::error::{Error, Result, SpecError};
use optinf_framework::model::ModelParameters;
use optinf_framework::policy::ActionMode;
use optinf_framework::rng::{seeded, streams};
use optinf_framework::spec::EmSpec;
use optinf_framework::{OptionModel, Weighter};
use rayon::prelude::*;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Builds a fresh environment (one per episode, so that episodes can run in parallel).
pub type EnvFactory<'a> = dyn Fn() -> Result<Box<dyn Environment>> + Sync + 'a;

/// Settings of the RL loop (`"rl"` of a reinforcement experiment, `docs/algorithms.md#rl-loop`);
/// [`RlSettings::validate`] refuses values out of range with what to write instead.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RlSettings {
    /// L: the policy updates (iterations of the loop), an integer ≥ 1. Required.
    #[schemars(range(min = 1))]
    pub iterations: usize,
    /// M: the episodes sampled from the current policy per iteration, an integer ≥ 1.
    /// Required.
    #[schemars(range(min = 1))]
    pub episodes: usize,
    /// The EM iterations (M-steps) per update (Fig. 6b), an integer ≥ 1. Default 1.
    #[serde(default = "one")]
    #[schemars(range(min = 1))]
    pub em_iterations: usize,
    /// The damping α of each update, π̃ = α π_EM + (1 − α) π_old: in (0, 1], 1 = none.
    /// Default 0.1 (the paper's discrete experiments).
    #[serde(default = "default_damping")]
    #[schemars(range(max = 1.0), extend("exclusiveMinimum" = 0.0))]
    pub damping: f64,
    /// The batch holds the samples of the last `reuse` iterations, an integer ≥ 1 (1: only the
    /// newest). Default 1.
    #[serde(default = "one")]
    #[schemars(range(min = 1))]
    pub reuse: usize,
    /// An option with less unweighted posterior mass than this (in samples) keeps its
    /// parameters: a finite number ≥ 0. Default 1e-3.
    #[serde(default = "default_min_mass")]
    #[schemars(range(min = 0.0))]
    pub min_option_mass: f64,
    /// Evaluate the policy every this many iterations, an integer ≥ 0 (0: never; the last
    /// iteration is always evaluated when `evaluation_episodes` > 0). Default 0.
    #[serde(default)]
    pub evaluation_every: usize,
    /// The episodes per evaluation (actions sampled; no learning), an integer ≥ 0. Default 0
    /// (no evaluation).
    #[serde(default)]
    pub evaluation_episodes: usize,
    /// Keep the policy of an iteration whose weighter reports `converged` = 0 (a REPS or
    /// HiREPS dual that stopped short of its bounds): such weights can leave the trust region
    /// that ε defines (`docs/algorithms.md#rl-loop`). The iteration's diagnostics then carry
    /// `skipped` = 1. Default false: every update is applied, as in the paper.
    #[serde(default)]
    pub skip_unconverged: bool,
    /// Restarts of the initialisation ([`crate::restarts`], `docs/algorithms.md#rl-restarts`):
    /// N initialisations learn for L₀ iterations each and the best goes on. Optional: absent,
    /// the seed's initialisation alone. The experiment runner reads it (through
    /// [`crate::restarts::choose_start`]); [`run_rl_from`] runs the one model it is given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub restarts: Option<crate::restarts::RestartSettings>,
}

fn one() -> usize {
    1
}
fn default_damping() -> f64 {
    0.1
}
fn default_min_mass() -> f64 {
    1e-3
}

impl RlSettings {
    /// Checks the settings before any work starts.
    pub fn validate(&self) -> Result<(), SpecError> {
        if self.iterations == 0 || self.episodes == 0 {
            return Err(SpecError::invalid(
                "rl",
                "iterations and episodes must be at least 1",
            ));
        }
        if self.em_iterations == 0 {
            return Err(SpecError::invalid(
                "rl.em_iterations",
                "must be at least 1 (the number of M-steps per update)",
            ));
        }
        if self.reuse == 0 {
            return Err(SpecError::invalid(
                "rl.reuse",
                "must be at least 1 (1 uses only the newest samples)",
            ));
        }
        if let Some(r) = &self.restarts {
            r.validate(self.iterations)?;
        }
        EmSpec {
            iterations: self.em_iterations,
            tolerance: 0.0,
            damping: self.damping,
            min_option_mass: self.min_option_mass,
            restarts: 1,
        }
        .validate()
        .map_err(|e| match e {
            SpecError::Invalid { place, message } => SpecError::Invalid {
                place: place.replace("em.", "rl."),
                message,
            },
            other => other,
        })
    }
}

/// Statistics of a set of episodes.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct EpisodeStats {
    /// Episodes.
    pub episodes: usize,
    /// Mean undiscounted return.
    pub average_return: f64,
    /// Mean reward per step.
    pub average_reward: f64,
    /// Mean number of steps until the episode terminated (its length when it did not).
    pub steps_to_goal: f64,
    /// Fraction of episodes that reached a terminal state.
    pub terminated: f64,
    /// Fraction of steps spent in each option.
    pub option_usage: Vec<f64>,
    /// Mean number of steps between changes of the active option.
    pub mean_duration: f64,
    /// The length of every episode, in order (the per-episode steps to goal).
    #[serde(default)]
    pub lengths: Vec<usize>,
}

impl EpisodeStats {
    /// The statistics of `episodes` of a `k`-option policy.
    pub fn of(episodes: &[Trajectory], k: usize) -> Self {
        let n = episodes.len().max(1) as f64;
        let mut usage = vec![0.0; k];
        let (mut steps, mut changes) = (0usize, 0usize);
        for t in episodes {
            steps += t.len();
            if let Some(l) = t.latent() {
                for o in &l.options {
                    if *o < k {
                        usage[*o] += 1.0;
                    }
                }
                changes += 1 + l.options.windows(2).filter(|w| w[0] != w[1]).count();
            }
        }
        EpisodeStats {
            episodes: episodes.len(),
            average_return: episodes.iter().map(Trajectory::total_reward).sum::<f64>() / n,
            average_reward: episodes
                .iter()
                .map(|t| t.total_reward() / t.len() as f64)
                .sum::<f64>()
                / n,
            steps_to_goal: episodes.iter().map(|t| t.len() as f64).sum::<f64>() / n,
            terminated: episodes.iter().filter(|t| t.terminated()).count() as f64 / n,
            option_usage: usage.iter().map(|u| u / steps.max(1) as f64).collect(),
            mean_duration: steps as f64 / changes.max(1) as f64,
            lengths: episodes.iter().map(Trajectory::len).collect(),
        }
    }
}

/// What one iteration of the loop reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RlIteration {
    /// 1-based iteration.
    pub iteration: usize,
    /// The episodes sampled in this iteration (exploration on: the online performance).
    pub training: EpisodeStats,
    /// What the weighter reported (achieved KL, entropy, temperature, ...).
    pub diagnostics: BTreeMap<String, f64>,
    /// Log-likelihood of the batch under the updated model (unweighted).
    pub log_likelihood: f64,
    /// An evaluation of the updated policy, when one was due.
    pub evaluation: Option<EpisodeStats>,
    /// Seconds since the loop started.
    pub seconds: f64,
    /// What the weighted EM update could not support (e.g. RL weights that are all zero).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<EmWarning>,
    /// The options removed after this iteration ([`Pruning`]), as indices of the model this
    /// iteration sampled from; the next iteration's option indices count the kept ones in order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub pruned: Vec<usize>,
}

/// Gives the model with only the options `keep` (indices, in order), from the model after an
/// update and the batch it was updated on (e.g. `optinf_framework::select::restrict_options`).
pub type Restrict<'a> = dyn Fn(&OptionModel, &Dataset, &[usize]) -> Result<OptionModel> + 'a;

/// Pruning unused options during learning, as the paper suggests for a model "initialized with
/// an excessive amount" of options (`docs/algorithms.md#rl-pruning`): after each update but the
/// last, an option that the episodes used on less than `min_usage` of their steps in each of the
/// last `patience` iterations (since the model last changed) is removed, while more than
/// `min_options` remain (the most used are kept).
pub struct Pruning<'a> {
    /// The fraction of the iteration's steps below which an option is removed, in (0, 1).
    pub min_usage: f64,
    /// Iterations in a row below `min_usage` before an option is removed, ≥ 1.
    pub patience: usize,
    /// The fewest options to keep, ≥ 1.
    pub min_options: usize,
    /// Builds the smaller model.
    pub restrict: &'a Restrict<'a>,
}

impl Pruning<'_> {
    /// Each option's count of iterations in a row below `min_usage`, `low`, advanced by one
    /// iteration's shares of the steps `usage`.
    pub fn advance(&self, low: &mut [usize], usage: &[f64]) {
        for (n, u) in low.iter_mut().zip(usage) {
            *n = if *u < self.min_usage { *n + 1 } else { 0 };
        }
    }

    /// The counts of iterations in a row below `min_usage` of a resumed run's `reports`,
    /// counted from the last one that removed options (the indices change there) — what
    /// [`Pruning::advance`] gave when those iterations ran.
    pub fn streaks_of(&self, reports: &[RlIteration], k: usize) -> Vec<usize> {
        let since = reports
            .iter()
            .rposition(|r| !r.pruned.is_empty())
            .map_or(0, |i| i + 1);
        let mut low = vec![0; k];
        for r in &reports[since..] {
            self.advance(&mut low, &r.training.option_usage);
        }
        low
    }

    /// The options to keep given this iteration's shares of the steps `usage` and each
    /// option's iterations in a row below `min_usage` (`low`, this one included), or None to
    /// keep all.
    pub fn keep(&self, usage: &[f64], low: &[usize]) -> Option<Vec<usize>> {
        let k = usage.len();
        let mut keep: Vec<usize> = (0..k).filter(|&o| low[o] < self.patience).collect();
        let floor = self.min_options.clamp(1, k.max(1));
        if keep.len() < floor {
            // The most used options, ties to the lower index, back in index order.
            let mut by_use: Vec<usize> = (0..k).collect();
            by_use.sort_by(|a, b| usage[*b].total_cmp(&usage[*a]).then(a.cmp(b)));
            keep = by_use[..floor].to_vec();
            keep.sort_unstable();
        }
        (keep.len() < k).then_some(keep)
    }
}

/// Hooks into the RL loop.
pub trait RlObserver {
    /// Called after every iteration; an error stops the loop.
    fn observe(&mut self, iteration: &RlIteration) -> Result<()>;
}

impl<F: FnMut(&RlIteration) -> Result<()>> RlObserver for F {
    fn observe(&mut self, iteration: &RlIteration) -> Result<()> {
        self(iteration)
    }
}

/// Stream base of training episodes: iteration l, episode i uses `TRAIN_BASE + l·2^20 + i`.
pub const TRAIN_BASE: u64 = streams::ROLLOUT_BASE;
/// Stream base of evaluation episodes.
pub const EVALUATION_BASE: u64 = 5 << 40;
/// Stream base of the weighter's randomness (plus the iteration).
pub const WEIGHTER_BASE: u64 = 6 << 40;

/// `n` episodes of the current policy, episode i from stream `base + i`, in parallel.
pub fn sample_episodes(
    model: &OptionModel,
    make_env: &EnvFactory<'_>,
    n: usize,
    seed: u64,
    base: u64,
    mode: ActionMode,
) -> Result<Vec<Trajectory>> {
    (0..n)
        .into_par_iter()
        .map(|i| {
            let mut env = make_env()?;
            let mut rng = seeded(seed, base + i as u64);
            model.rollout(env.as_mut(), mode, None, &mut rng)
        })
        .collect()
}

/// α · new + (1 − α) · old, component by component (the damped update of Sect. 5.2.1, in each
/// component's mixing coordinates, see [`optinf_framework::Parametric::parameters`]).
fn mix(new: &ModelParameters, old: &ModelParameters, alpha: f64) -> ModelParameters {
    let m = |n: &[f64], o: &[f64]| {
        n.iter()
            .zip(o)
            .map(|(n, o)| alpha * n + (1.0 - alpha) * o)
            .collect::<Vec<f64>>()
    };
    ModelParameters {
        activation: m(&new.activation, &old.activation),
        terminations: new
            .terminations
            .iter()
            .zip(&old.terminations)
            .map(|(n, o)| m(n, o))
            .collect(),
        sub_policies: new
            .sub_policies
            .iter()
            .zip(&old.sub_policies)
            .map(|(n, o)| m(n, o))
            .collect(),
    }
}

/// The EM iterations of a damped update: what `run_em_prepared` does with a tolerance of 0 (the
/// initial E-step, then an M-step and an E-step per iteration, stopping early when the RL weights
/// are all zero), without the last E-step, whose log-likelihood is of the undamped model that
/// the damping replaces at once (the loop scores the damped model instead). The model's
/// parameters and the warnings (the data's, then each M-step's, each subject once) are the same
/// bits as `run_em_prepared` gives. Like it, a stop request ends the update after an E-step.
fn damped_em_update(
    model: &mut OptionModel,
    data: &PreparedData,
    weights: &optinf_framework::weighter::RlWeights,
    em: &EmSpec,
) -> Result<Vec<EmWarning>> {
    em.validate()?;
    let mut warnings: Vec<EmWarning> = Vec::new();
    let push = |list: &mut Vec<EmWarning>, w: EmWarning| {
        if !list.iter().any(|x| x.same_subject(&w)) {
            list.push(w);
        }
    };
    for w in data_warnings(model, data, Some(weights)) {
        push(&mut warnings, w);
    }
    let mut estep = EStep::default();
    for iteration in 0..em.iterations {
        e_step_into(model, data, &mut estep)?;
        optinf_framework::interrupt::check(|| format!("EM iteration {iteration}"))?;
        let m = m_step(model, data, &estep.posteriors, Some(weights), em)?;
        for w in m.warnings {
            push(&mut warnings, w);
        }
        if m.skipped {
            break;
        }
    }
    Ok(warnings)
}

/// Runs the loop; returns every iteration's report.
pub fn run_rl(
    model: &mut OptionModel,
    make_env: &EnvFactory<'_>,
    weighter: &mut dyn Weighter,
    settings: &RlSettings,
    seed: u64,
    observer: &mut dyn RlObserver,
) -> Result<Vec<RlIteration>> {
    run_rl_from(
        model,
        make_env,
        weighter,
        settings,
        seed,
        RlProgress::default(),
        observer,
        &mut |_: &RlProgress, _: &OptionModel, _: &dyn Weighter| Ok(()),
        None,
    )
}

/// What the loop carries between iterations besides the model and the weighter: the reports so
/// far and the recent samples (the batch of the next update reuses them). With the model's
/// parameters and the weighter's [`Weighter::state`] it is a complete checkpoint: every random
/// stream is derived from the seed and the iteration, so a run resumed from it gives the same
/// numbers as one that was never stopped.
#[derive(Debug, Clone, Default)]
pub struct RlProgress {
    /// The reports of the completed iterations.
    pub reports: Vec<RlIteration>,
    /// The episodes of the last `reuse` iterations, oldest first.
    pub recent: VecDeque<Vec<Trajectory>>,
}

impl RlProgress {
    /// The progress as JSON (episodes in the demonstrations format).
    pub fn to_json(
        &self,
        observation_space: &optinf_framework::Space,
        action_space: &optinf_framework::Space,
    ) -> Result<serde_json::Value> {
        self.to_json_cached(
            observation_space,
            action_space,
            &mut ProgressJsonCache::default(),
        )
    }

    /// [`RlProgress::to_json`], with the JSON of each iteration's episodes taken from `cache`
    /// when the cache holds the same episodes (bit for bit) from an earlier call, so that a loop
    /// writing a checkpoint after every iteration writes each iteration's episodes to JSON once
    /// instead of once per iteration they stay in the batch. The result is the same.
    pub fn to_json_cached(
        &self,
        observation_space: &optinf_framework::Space,
        action_space: &optinf_framework::Space,
        cache: &mut ProgressJsonCache,
    ) -> Result<serde_json::Value> {
        let mut kept = Vec::with_capacity(self.recent.len());
        let mut recent = Vec::with_capacity(self.recent.len());
        for eps in &self.recent {
            let hit = cache
                .entries
                .iter()
                .position(|(cached, _)| same_episodes(cached, eps));
            let entry = match hit {
                Some(i) => cache.entries.swap_remove(i),
                None => {
                    let json =
                        Dataset::new(observation_space.clone(), action_space.clone(), eps.clone())?
                            .to_json_string();
                    (eps.clone(), json)
                }
            };
            recent.push(entry.1.clone());
            kept.push(entry);
        }
        cache.entries = kept;
        Ok(serde_json::json!({"reports": self.reports, "recent": recent}))
    }

    /// Progress from [`RlProgress::to_json`].
    pub fn from_json(v: &serde_json::Value) -> Result<Self> {
        let reports: Vec<RlIteration> =
            serde_json::from_value(v["reports"].clone()).map_err(|e| {
                optinf_framework::Error::input("RL checkpoint", format!("reports: {e}"))
            })?;
        let recent =
            v["recent"]
                .as_array()
                .map(|a| {
                    a.iter()
                        .map(|d| {
                            Ok(Dataset::from_json_str(
                                d.as_str().unwrap_or_default(),
                                "RL checkpoint",
                            )?
                            .into_trajectories())
                        })
                        .collect::<Result<VecDeque<_>>>()
                })
                .transpose()?
                .unwrap_or_default();
        Ok(RlProgress { reports, recent })
    }
}

/// The JSON of the episode sets of earlier [`RlProgress::to_json_cached`] calls, with the
/// episodes it was made from.
#[derive(Debug, Clone, Default)]
pub struct ProgressJsonCache {
    entries: Vec<(Vec<Trajectory>, String)>,
}

/// Whether two episode sets are the same bit for bit (so that their JSON is the same: `==` on
/// numbers would call 0 and −0 equal).
fn same_episodes(a: &[Trajectory], b: &[Trajectory]) -> bool {
    let bits = |x: &[f64], y: &[f64]| {
        x.len() == y.len() && x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits())
    };
    let opt_bits = |x: Option<&[f64]>, y: Option<&[f64]>| match (x, y) {
        (None, None) => true,
        (Some(x), Some(y)) => bits(x, y),
        _ => false,
    };
    a.len() == b.len()
        && a.iter().zip(b).all(|(x, y)| {
            x.states().shape() == y.states().shape()
                && bits(x.states().as_slice(), y.states().as_slice())
                && match (x.actions(), y.actions()) {
                    (Actions::Discrete(p), Actions::Discrete(q)) => p == q,
                    (Actions::Continuous(p), Actions::Continuous(q)) => {
                        p.shape() == q.shape() && bits(p.as_slice(), q.as_slice())
                    }
                    _ => false,
                }
                && opt_bits(x.rewards(), y.rewards())
                && opt_bits(x.final_state(), y.final_state())
                && x.terminated() == y.terminated()
                && x.latent() == y.latent()
        })
}

/// Runs the loop from `progress` (the iterations it holds are done), calling `checkpoint` after
/// every completed iteration and stopping with [`optinf_framework::Error::Interrupted`] after
/// the checkpoint when an interrupt was requested ([`optinf_framework::interrupt`]). With
/// `pruning`, unused options are removed after each update ([`Pruning`]).
#[allow(clippy::too_many_arguments)]
pub fn run_rl_from(
    model: &mut OptionModel,
    make_env: &EnvFactory<'_>,
    weighter: &mut dyn Weighter,
    settings: &RlSettings,
    seed: u64,
    progress: RlProgress,
    observer: &mut dyn RlObserver,
    checkpoint: &mut dyn FnMut(&RlProgress, &OptionModel, &dyn Weighter) -> Result<()>,
    pruning: Option<&Pruning<'_>>,
) -> Result<Vec<RlIteration>> {
    settings.validate()?;
    let start = Instant::now();
    // A resumed run's clock goes on from where the interrupted one stopped.
    let elapsed_before = progress.reports.last().map_or(0.0, |r| r.seconds);
    let probe = make_env()?;
    let (obs, act) = (probe.observation_space(), probe.action_space());
    drop(probe);
    // EM runs undamped; the update as a whole is damped below.
    let em = EmSpec {
        iterations: settings.em_iterations,
        tolerance: 0.0,
        damping: 1.0,
        min_option_mass: settings.min_option_mass,
        restarts: 1,
    };
    let mut k = model.options();
    let RlProgress {
        mut reports,
        mut recent,
    } = progress;
    let mut low = pruning.map_or_else(|| vec![0; k], |p| p.streaks_of(&reports, k));
    for l in reports.len()..settings.iterations {
        // Every failure of an iteration names it.
        let at = |e: Error| e.within(format!("RL iteration {}", l + 1));
        let base = TRAIN_BASE + ((l as u64) << 20);
        let episodes = sample_episodes(
            model,
            make_env,
            settings.episodes,
            seed,
            base,
            ActionMode::Sample,
        )
        .map_err(at)?;
        let training = EpisodeStats::of(&episodes, k);
        if recent.len() == settings.reuse {
            recent.pop_front();
        }
        recent.push_back(episodes);
        let batch = Dataset::new(
            obs.clone(),
            act.clone(),
            recent.iter().flatten().cloned().collect(),
        )
        .map_err(|e| at(e.into()))?;
        let mut rng = seeded(seed, WEIGHTER_BASE + l as u64);
        let weights = weighter
            .weights(&batch, model, &mut rng)
            .map_err(|e| at(e.within(format!("weighter `{}`", weighter.kind()))))?;
        let skip = settings.skip_unconverged
            && weights
                .diagnostics
                .get("converged")
                .is_some_and(|c| *c == 0.0);
        let mut diagnostics = weights.diagnostics.clone();
        if skip {
            diagnostics.insert("skipped".into(), 1.0);
        }
        let before = model.snapshot();
        // The batch's features, computed once for the update and the score of the damped model
        // (they depend on the feature graph only, which an update does not change).
        let prepared = PreparedData::new(model, &batch).map_err(at)?;
        weights.check(&batch, "RL weights").map_err(at)?;
        let (log_likelihood, warnings) = if settings.damping < 1.0 && !skip {
            let warnings = damped_em_update(model, &prepared, &weights, &em).map_err(at)?;
            let after = model.snapshot();
            model
                .restore(&mix(&after, &before, settings.damping))
                .map_err(at)?;
            // Score the batch under the damped model that the next iteration samples from.
            let ll = optinf_framework::em::e_step(model, &prepared)
                .map_err(at)?
                .log_likelihood;
            (ll, warnings)
        } else {
            let update = EmSpec {
                // A skipped update scores the batch (EM's initial E-step) and changes nothing.
                iterations: if skip { 0 } else { em.iterations },
                ..em.clone()
            };
            let outcome = run_em_prepared(model, &prepared, Some(&weights), &update, &mut Silent)
                .map_err(at)?;
            (outcome.log_likelihood(), outcome.warnings)
        };
        let mut pruned = Vec::new();
        if let Some(p) = pruning {
            p.advance(&mut low, &training.option_usage);
        }
        // No removal after the last update: nothing would learn to cover its states.
        let last = l + 1 == settings.iterations;
        if let Some((p, keep)) = pruning
            .filter(|_| !last)
            .and_then(|p| p.keep(&training.option_usage, &low).map(|keep| (p, keep)))
        {
            *model = (p.restrict)(model, &batch, &keep)
                .map_err(|e| at(e.within("pruning unused options")))?;
            pruned = (0..k).filter(|o| !keep.contains(o)).collect();
            k = keep.len();
            low = vec![0; k];
            // The reused episodes name options by their old indices: forget their paths
            // (fitting does not read them).
            for episodes in recent.iter_mut() {
                for t in episodes.iter_mut() {
                    *t = t.clone().without_latent();
                }
            }
        }
        let evaluate = settings.evaluation_episodes > 0
            && (l + 1 == settings.iterations
                || (settings.evaluation_every > 0 && (l + 1) % settings.evaluation_every == 0));
        let evaluation = if evaluate {
            let eval = sample_episodes(
                model,
                make_env,
                settings.evaluation_episodes,
                seed,
                EVALUATION_BASE + ((l as u64) << 20),
                ActionMode::Sample,
            )
            .map_err(at)?;
            Some(EpisodeStats::of(&eval, k))
        } else {
            None
        };
        let report = RlIteration {
            iteration: l + 1,
            training,
            diagnostics,
            log_likelihood,
            evaluation,
            seconds: elapsed_before + start.elapsed().as_secs_f64(),
            warnings,
            pruned,
        };
        observer.observe(&report)?;
        reports.push(report);
        let progress = RlProgress { reports, recent };
        checkpoint(&progress, model, weighter)?;
        optinf_framework::interrupt::check(|| format!("RL iteration {}", l + 1))?;
        RlProgress { reports, recent } = progress;
    }
    Ok(reports)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;
    use optinf_framework::Space;
    use optinf_framework::data::Latent;

    fn episode(states: &[f64], reward: f64) -> Trajectory {
        let t = states.len();
        Trajectory::new(
            DMatrix::from_column_slice(t, 1, states),
            Actions::Discrete(vec![1; t]),
        )
        .unwrap()
        .with_rewards(vec![reward; t])
        .unwrap()
        .with_latent(Latent {
            options: vec![0; t],
            terminations: vec![true; t],
        })
        .unwrap()
    }

    /// The cached JSON is the uncached JSON at every step of a loop: episodes added, dropped,
    /// stripped of their latent paths (pruning), and a reward whose only change is the sign of
    /// a zero (equal under `==`, not in JSON).
    #[test]
    fn cached_progress_json_is_the_uncached_json() {
        let (obs, act) = (Space::discrete(3), Space::discrete(2));
        let mut cache = ProgressJsonCache::default();
        let mut progress = RlProgress::default();
        let check = |p: &RlProgress, cache: &mut ProgressJsonCache| {
            let cached = p.to_json_cached(&obs, &act, cache).unwrap();
            assert_eq!(cached, p.to_json(&obs, &act).unwrap());
            cached
        };
        for l in 0..4 {
            if progress.recent.len() == 2 {
                progress.recent.pop_front();
            }
            progress
                .recent
                .push_back(vec![episode(&[0.0, 1.0], l as f64), episode(&[2.0], -1.0)]);
            check(&progress, &mut cache);
        }
        let inner = |v: &serde_json::Value| -> String {
            v["recent"]
                .as_array()
                .unwrap()
                .iter()
                .map(|s| s.as_str().unwrap().to_string())
                .collect()
        };
        assert!(inner(&check(&progress, &mut cache)).contains("\"options\""));
        for eps in progress.recent.iter_mut() {
            for t in eps.iter_mut() {
                *t = t.clone().without_latent();
            }
        }
        let stripped = check(&progress, &mut cache);
        assert!(!inner(&stripped).contains("\"options\""));
        progress.recent.back_mut().unwrap()[1] = episode(&[2.0], 0.0);
        let plus = check(&progress, &mut cache);
        progress.recent.back_mut().unwrap()[1] = episode(&[2.0], -0.0);
        let minus = check(&progress, &mut cache);
        assert_ne!(plus, minus);
    }
}
