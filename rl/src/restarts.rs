//! Restarts of the initialisation (`docs/algorithms.md#rl-restarts`): N candidate
//! initialisations each learn for L₀ iterations of the loop; the one whose training return was
//! highest over the last `window` of them goes on to the full run, the others are dropped.
//!
//! A run that collapses onto one option in its first iterations stays a one-option policy, which
//! cannot hold the pendulum; that shows in its return long before the run ends. Every candidate
//! draws the same training episodes' random streams (the streams depend on the seed and the
//! iteration only), so the comparison is between initialisations and not between samples, and
//! the chosen candidate's continuation is bit for bit the run that would have started from its
//! initialisation alone.

use optinf_framework::error::{Result, SpecError};
use optinf_framework::{OptionModel, Weighter};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::rl_loop::{EnvFactory, RlProgress, RlSettings, run_rl_from};

/// `"restarts"` of the RL settings: how many initialisations to try and how long each learns
/// before one is chosen; [`RestartSettings::validate`] refuses values out of range.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RestartSettings {
    /// N: the initialisations tried, an integer ≥ 1 (1: the seed's initialisation alone, as
    /// without restarts). Required.
    #[schemars(range(min = 1))]
    pub candidates: usize,
    /// L₀: the iterations each candidate learns before the choice, an integer ≥ 1 and below
    /// `rl.iterations`. Required.
    #[schemars(range(min = 1))]
    pub iterations: usize,
    /// The candidate with the highest mean training return over its last `window` of the L₀
    /// iterations goes on, an integer in 1..=L₀. Default 5.
    #[serde(default = "default_window")]
    #[schemars(range(min = 1))]
    pub window: usize,
}

fn default_window() -> usize {
    5
}

impl RestartSettings {
    /// Checks the settings against the run's `iterations`; the message says what to write.
    pub fn validate(&self, iterations: usize) -> Result<(), SpecError> {
        if self.candidates == 0 {
            return Err(SpecError::invalid(
                "rl.restarts.candidates",
                "must be at least 1 (1 tries the seed's initialisation alone)",
            ));
        }
        if self.iterations == 0 || self.iterations >= iterations {
            return Err(SpecError::invalid(
                "rl.restarts.iterations",
                format!(
                    "must be at least 1 and below rl.iterations = {iterations} (the candidates learn this long before one goes on), got {}",
                    self.iterations
                ),
            ));
        }
        if self.window == 0 || self.window > self.iterations {
            return Err(SpecError::invalid(
                "rl.restarts.window",
                format!(
                    "must be in 1..={} (rl.restarts.iterations), got {}",
                    self.iterations, self.window
                ),
            ));
        }
        Ok(())
    }
}

/// What the choice saw: each candidate's score and the one chosen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RestartReport {
    /// The mean training return of each candidate over the last `window` of its L₀ iterations,
    /// in candidate order (NaN scores as the lowest).
    pub scores: Vec<f64>,
    /// The index of the candidate that went on (the first of the highest scores).
    pub chosen: usize,
    /// L₀.
    pub iterations: usize,
    /// The wall time the candidates that were dropped took together, in seconds.
    pub seconds: f64,
}

/// One initialisation: a model and the weighter that learns it.
pub struct Candidate {
    /// The initialised model.
    pub model: OptionModel,
    /// A fresh weighter for it.
    pub weighter: Box<dyn Weighter>,
}

/// The chosen candidate after its L₀ iterations, with the loop's progress to go on from.
pub struct Chosen {
    /// The candidate, as it stands after L₀ iterations.
    pub candidate: Candidate,
    /// Its reports and recent samples ([`run_rl_from`] goes on from them).
    pub progress: RlProgress,
    /// What the choice saw.
    pub report: RestartReport,
}

/// The score of a candidate: the mean training return of the last `window` reports.
fn score(progress: &RlProgress, window: usize) -> f64 {
    let last = &progress.reports[progress.reports.len().saturating_sub(window)..];
    let s = last.iter().map(|r| r.training.average_return).sum::<f64>() / last.len() as f64;
    if s.is_nan() { f64::NEG_INFINITY } else { s }
}

/// Runs candidates 0..N for L₀ iterations each (`make(c)` builds candidate c; candidate 0 is the
/// seed's own initialisation) and returns the one with the highest score (its mean training
/// return over its last `window` iterations), ties to the lower index. The loop's settings are `settings` with L₀ iterations; an evaluation that only the
/// shortened run would make (its last iteration) is dropped from the reports, so that they are
/// those of the full run. Candidates run one after another; each one's episodes run in
/// parallel as in the loop. There is no pruning of options here: a shortened run would not prune
/// at its last iteration L₀ as the full run does.
pub fn choose_start(
    make: &mut dyn FnMut(usize) -> Result<Candidate>,
    make_env: &EnvFactory<'_>,
    settings: &RlSettings,
    restarts: &RestartSettings,
    seed: u64,
) -> Result<Chosen> {
    restarts.validate(settings.iterations)?;
    let short = RlSettings {
        iterations: restarts.iterations,
        restarts: None,
        ..settings.clone()
    };
    let due =
        |l: usize| settings.evaluation_every > 0 && l.is_multiple_of(settings.evaluation_every);
    let mut best: Option<(Candidate, RlProgress, f64)> = None;
    let (mut scores, mut seconds) = (Vec::with_capacity(restarts.candidates), Vec::new());
    for c in 0..restarts.candidates {
        let mut candidate = make(c)?;
        let mut last = RlProgress::default();
        run_rl_from(
            &mut candidate.model,
            make_env,
            candidate.weighter.as_mut(),
            &short,
            seed,
            RlProgress::default(),
            &mut |_: &crate::rl_loop::RlIteration| Ok(()),
            &mut |p: &RlProgress, _: &OptionModel, _: &dyn Weighter| {
                if p.reports.len() == restarts.iterations {
                    last = p.clone();
                }
                Ok(())
            },
            None,
        )
        .map_err(|e| e.within(format!("restart candidate {c}")))?;
        if let Some(r) = last
            .reports
            .last_mut()
            .filter(|_| !due(restarts.iterations))
        {
            r.evaluation = None;
        }
        let s = score(&last, restarts.window);
        scores.push(s);
        seconds.push(last.reports.last().map_or(0.0, |r| r.seconds));
        if best.as_ref().is_none_or(|(_, _, b)| s > *b) {
            best = Some((candidate, last, s));
        }
    }
    let chosen = scores
        .iter()
        .position(|s| Some(*s) == best.as_ref().map(|b| b.2))
        .unwrap_or(0);
    let (candidate, progress, _) = best.ok_or_else(|| {
        optinf_framework::Error::from(SpecError::invalid(
            "rl.restarts.candidates",
            "must be at least 1",
        ))
    })?;
    let dropped = seconds.iter().sum::<f64>() - seconds[chosen];
    Ok(Chosen {
        candidate,
        progress,
        report: RestartReport {
            scores,
            chosen,
            iterations: restarts.iterations,
            seconds: dropped,
        },
    })
}
