//! The EM loop (Sect. 2.2, Table 1's inner loop): E-step, report, stop test, M-step.
//!
//! Iteration `i` evaluates the current parameters (E-step), reports them to the observer and stops
//! if the relative change of the log-likelihood, |L_i − L_{i−1}| / max(1, |L_i|), is below the
//! tolerance; otherwise it takes an M-step. After the last allowed M-step a final E-step
//! evaluates the result, so the last report always describes the returned parameters. In imitation
//! mode (no RL weights) the log-likelihood never decreases, up to the components' regularisers.

use std::time::Instant;

use crate::data::Dataset;
use crate::em::estep::{EStep, OptionStats, e_step_into};
use crate::em::mstep::m_step;
use crate::em::prepared::PreparedData;
use crate::em::warning::{EmWarning, data_warnings, push_unique};
use crate::error::Result;
use crate::model::OptionModel;
use crate::spec::EmSpec;
use crate::weighter::RlWeights;

/// What the observer hears after every E-step.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct IterationReport {
    /// 0 for the initial parameters, then the number of M-steps taken.
    pub iteration: usize,
    /// Σ_i log p(τ_i) under the current parameters.
    pub log_likelihood: f64,
    /// Relative change from the previous report.
    pub relative_change: Option<f64>,
    /// Fraction of steps in each option.
    pub option_usage: Vec<f64>,
    /// Expected steps per activation of each option.
    pub mean_duration: Vec<f64>,
    /// Options that kept their parameters in the M-step before this report.
    pub kept_options: Vec<usize>,
    /// Seconds since the loop started.
    pub seconds: f64,
}

/// What the observer hears before the first E-step.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EmStart {
    /// Number of options K.
    pub options: usize,
    /// Number of trajectories.
    pub trajectories: usize,
    /// Number of steps of all trajectories.
    pub steps: usize,
    /// The most M-steps the loop may take.
    pub max_iterations: usize,
    /// True for reinforcement learning (RL weights multiply the M-step's weights).
    pub weighted: bool,
}

/// Hooks into the EM loop (progress bars, metrics files, early stopping), after argmin's
/// observers: `observe_init` before the first E-step, `observe_iteration` after every E-step,
/// `observe_final` with the outcome. An error from any of them stops the loop and is returned.
///
/// A closure `FnMut(&IterationReport) -> Result<()>` is an observer of the iterations;
/// [`Every`] thins one out.
pub trait EmObserver {
    /// Called once, before the first E-step.
    fn observe_init(&mut self, start: &EmStart) -> Result<()> {
        let _ = start;
        Ok(())
    }

    /// Called after every E-step.
    fn observe_iteration(&mut self, report: &IterationReport) -> Result<()>;

    /// Called once with the outcome, after the last E-step.
    fn observe_final(&mut self, outcome: &EmOutcome) -> Result<()> {
        let _ = outcome;
        Ok(())
    }
}

/// An observer that does nothing.
#[derive(Debug, Default, Clone, Copy)]
pub struct Silent;

impl EmObserver for Silent {
    fn observe_iteration(&mut self, _: &IterationReport) -> Result<()> {
        Ok(())
    }
}

impl<F: FnMut(&IterationReport) -> Result<()>> EmObserver for F {
    fn observe_iteration(&mut self, report: &IterationReport) -> Result<()> {
        self(report)
    }
}

/// Passes every `n`-th iteration report (0, n, 2n, …) to the inner observer, and its
/// `observe_init` and `observe_final` calls always; `n = 0` passes no iteration report.
#[derive(Debug, Clone)]
pub struct Every<O> {
    n: usize,
    inner: O,
}

impl<O: EmObserver> Every<O> {
    /// Thins `inner` out to every `n`-th iteration.
    pub fn new(n: usize, inner: O) -> Self {
        Every { n, inner }
    }

    /// The inner observer.
    pub fn into_inner(self) -> O {
        self.inner
    }
}

impl<O: EmObserver> EmObserver for Every<O> {
    fn observe_init(&mut self, start: &EmStart) -> Result<()> {
        self.inner.observe_init(start)
    }

    fn observe_iteration(&mut self, report: &IterationReport) -> Result<()> {
        if self.n > 0 && report.iteration.is_multiple_of(self.n) {
            self.inner.observe_iteration(report)
        } else {
            Ok(())
        }
    }

    fn observe_final(&mut self, outcome: &EmOutcome) -> Result<()> {
        self.inner.observe_final(outcome)
    }
}

/// The result of an EM run.
#[derive(Debug, Clone, PartialEq)]
pub struct EmOutcome {
    /// Every report, the initial one first.
    pub history: Vec<IterationReport>,
    /// True when the tolerance stopped the loop (false when the iteration cap did, or when all
    /// RL weights were zero and the M-step was skipped).
    pub converged: bool,
    /// What the data could not support, each kind once per option or node (see
    /// [`EmWarning`]); empty for a clean fit.
    pub warnings: Vec<EmWarning>,
    /// Which of the `em.restarts` independent initialisations this run is (0 for one).
    pub restart: usize,
    /// The final log-likelihood of every restart (the kept one is the highest).
    pub restart_log_likelihoods: Vec<f64>,
}

impl EmOutcome {
    /// The warnings as the messages printed and saved with a fitted model.
    pub fn warning_messages(&self) -> Vec<String> {
        self.warnings.iter().map(ToString::to_string).collect()
    }

    /// The log-likelihood of the returned parameters.
    pub fn log_likelihood(&self) -> f64 {
        self.history.last().map_or(f64::NAN, |r| r.log_likelihood)
    }

    /// Number of M-steps taken.
    pub fn iterations(&self) -> usize {
        self.history.last().map_or(0, |r| r.iteration)
    }
}

/// Relative change of the log-likelihood, scaled by max(1, |L|).
fn relative_change(previous: f64, current: f64) -> f64 {
    (current - previous).abs() / current.abs().max(1.0)
}

/// Initialises the model and runs EM `em.restarts` times from independent initialisations
/// (restart r draws from its own seed stream), keeping the run with the highest final
/// log-likelihood. With one restart this is [`initialize`](crate::em::initialize) followed by
/// [`run_em`]. The observer hears the kept run only (replayed after all restarts when there
/// are several).
pub fn fit(
    model: &mut OptionModel,
    data: &Dataset,
    weights: Option<&RlWeights>,
    init: &crate::spec::InitSpec,
    seed: u64,
    em: &EmSpec,
    observer: &mut dyn EmObserver,
) -> Result<EmOutcome> {
    em.validate()?;
    let prepared = PreparedData::new(model, data)?;
    if let Some(w) = weights {
        w.check(data, "RL weights")?;
    }
    if em.restarts == 1 {
        crate::em::init::initialize_restart(model, Some(data), init, seed, 0)?;
        return run_em_prepared(model, &prepared, weights, em, observer);
    }
    let start = model.snapshot();
    let mut best: Option<(f64, usize, EmOutcome, crate::model::ModelParameters)> = None;
    let mut log_likelihoods = Vec::with_capacity(em.restarts);
    for r in 0..em.restarts {
        model.restore(&start)?;
        crate::em::init::initialize_restart(model, Some(data), init, seed, r)?;
        let outcome = run_em_prepared(model, &prepared, weights, em, &mut Silent)?;
        let ll = outcome.log_likelihood();
        log_likelihoods.push(ll);
        if best.as_ref().is_none_or(|(b, ..)| ll > *b) {
            best = Some((ll, r, outcome, model.snapshot()));
        }
    }
    let (_, restart, mut outcome, params) =
        best.ok_or_else(|| crate::error::Error::input("fit", "no restart ran"))?;
    model.restore(&params)?;
    outcome.restart = restart;
    outcome.restart_log_likelihoods = log_likelihoods;
    observer.observe_init(&start_of(model, &prepared, weights, em))?;
    for report in &outcome.history {
        observer.observe_iteration(report)?;
    }
    observer.observe_final(&outcome)?;
    Ok(outcome)
}

fn start_of(
    model: &OptionModel,
    data: &PreparedData,
    weights: Option<&RlWeights>,
    em: &EmSpec,
) -> EmStart {
    EmStart {
        options: model.options(),
        trajectories: data.trajectories(),
        steps: data.total_steps(),
        max_iterations: em.iterations,
        weighted: weights.is_some(),
    }
}

/// Runs EM on a data set (imitation learning when `weights` is `None`).
pub fn run_em(
    model: &mut OptionModel,
    data: &Dataset,
    weights: Option<&RlWeights>,
    em: &EmSpec,
    observer: &mut dyn EmObserver,
) -> Result<EmOutcome> {
    let prepared = PreparedData::new(model, data)?;
    if let Some(w) = weights {
        w.check(data, "RL weights")?;
    }
    run_em_prepared(model, &prepared, weights, em, observer)
}

/// Runs EM on a prepared data set.
///
/// Warnings about the data (see [`data_warnings`]) and about each M-step are collected in
/// [`EmOutcome::warnings`]. When the RL weights are all zero the M-step is skipped: the loop stops
/// after the initial E-step with the parameters unchanged and an [`EmWarning::ZeroRlWeights`].
pub fn run_em_prepared(
    model: &mut OptionModel,
    data: &PreparedData,
    weights: Option<&RlWeights>,
    em: &EmSpec,
    observer: &mut dyn EmObserver,
) -> Result<EmOutcome> {
    em.validate()?;
    let start = Instant::now();
    let mut history: Vec<IterationReport> = Vec::new();
    let mut kept = Vec::new();
    let mut converged = false;
    let mut iteration = 0;
    let mut warnings = Vec::new();
    for w in data_warnings(model, data, weights) {
        push_unique(&mut warnings, w);
    }
    observer.observe_init(&start_of(model, data, weights, em))?;
    // One set of posteriors, overwritten by every E-step (no T × 2K allocation per iteration).
    let mut estep = EStep::default();
    loop {
        e_step_into(model, data, &mut estep)?;
        let stats = OptionStats::of(&estep.posteriors, model.options());
        let change = history
            .last()
            .map(|r| relative_change(r.log_likelihood, estep.log_likelihood));
        let report = IterationReport {
            iteration,
            log_likelihood: estep.log_likelihood,
            relative_change: change,
            option_usage: stats.usage,
            mean_duration: stats.mean_duration,
            kept_options: std::mem::take(&mut kept),
            seconds: start.elapsed().as_secs_f64(),
        };
        observer.observe_iteration(&report)?;
        history.push(report);
        // A stop request (Ctrl-C) ends the loop after a completed iteration, in every restart.
        crate::interrupt::check(|| format!("EM iteration {iteration}"))?;
        if change.is_some_and(|c| c < em.tolerance) {
            converged = true;
            break;
        }
        if iteration >= em.iterations {
            break;
        }
        let m = m_step(model, data, &estep.posteriors, weights, em)?;
        for w in m.warnings {
            push_unique(&mut warnings, w);
        }
        if m.skipped {
            break;
        }
        kept = m.kept_options;
        iteration += 1;
    }
    let log_likelihood = history.last().map_or(f64::NAN, |r| r.log_likelihood);
    let outcome = EmOutcome {
        history,
        converged,
        warnings,
        restart: 0,
        restart_log_likelihoods: vec![log_likelihood],
    };
    observer.observe_final(&outcome)?;
    Ok(outcome)
}
