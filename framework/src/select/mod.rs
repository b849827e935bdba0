//! Choosing the number of options from the data, the paper's future work (its Sect. 5.2.3):
//! `"options": {"auto": {...}}` in a model spec ([`AutoOptions`]). Two strategies, both in
//! `docs/algorithms.md#auto-options`:
//!
//! * [`AutoStrategy::Select`] ([`criteria`]): fit K = `min` … `max` and choose by the BIC or by
//!   held-out log-likelihood, cross-validated over trajectories;
//! * [`AutoStrategy::PruneMerge`] ([`prune`]): start EM with `max` options, remove an option
//!   without posterior mass or merge two that act alike on the data, and continue EM after each
//!   change.
//!
//! [`fit_auto`] runs either and gives the fitted model, its EM outcome and an [`AutoReport`]:
//! the chosen K, the criterion's table per K, and how K changed.

pub mod criteria;
pub mod divergence;
pub mod prune;
mod resize;

use std::time::Instant;

use serde::Serialize;

use crate::data::Dataset;
use crate::em::{EmObserver, EmOutcome};
use crate::error::{Result, SpecError};
use crate::model::OptionModel;
use crate::registry::Registry;
use crate::spec::{AutoCriterion, AutoOptions, AutoStrategy, ModelSpec, OptionCount};

pub use resize::{keep_options, restrict_options};

/// One candidate number of options of the `select` strategy.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Candidate {
    /// K.
    pub options: usize,
    /// log p(D) of the fit to all the data.
    pub log_likelihood: f64,
    /// The model's free parameters p ([`free_parameters`]).
    pub free_parameters: usize,
    /// −2 log p(D) + p ln N, N the number of steps.
    pub bic: f64,
    /// Σ over trajectories of log p(τ) under the fit without τ's fold (`None` when there are
    /// fewer trajectories than folds).
    pub held_out: Option<f64>,
    /// The standard error of this K's held-out log-likelihood minus the best K's, paired over
    /// trajectories (0 for the best).
    pub held_out_se: Option<f64>,
}

/// One change of K in the `prune_merge` strategy.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OptionChange {
    /// EM iterations run before the change (all rounds together).
    pub after_iterations: usize,
    /// K before.
    pub from: usize,
    /// K after.
    pub to: usize,
    /// What changed and why, e.g. `pruned option 4 (usage 0.003 < 0.02)`.
    pub what: String,
}

/// What the automatic choice did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AutoReport {
    /// The strategy.
    pub strategy: AutoStrategy,
    /// The criterion that decided (`select` only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub criterion: Option<AutoCriterion>,
    /// The chosen K.
    pub chosen: usize,
    /// Every K tried, with its criteria (`select`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub candidates: Vec<Candidate>,
    /// How K changed (`prune_merge`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub changes: Vec<OptionChange>,
    /// Wall time of the whole choice, in seconds.
    pub seconds: f64,
}

impl AutoReport {
    /// The report as a table for a terminal: one row per candidate, or per change.
    pub fn table(&self) -> String {
        let mut out = String::new();
        if !self.candidates.is_empty() {
            out.push_str(
                "   K  log-likelihood   params          BIC     held-out (± s.e. vs best)\n",
            );
            for c in &self.candidates {
                let mark = if c.options == self.chosen { "*" } else { " " };
                let held = match (c.held_out, c.held_out_se) {
                    (Some(h), Some(se)) => format!("{h:12.2} (± {se:.2})"),
                    _ => "           -".into(),
                };
                out.push_str(&format!(
                    "{mark}{:>3}  {:>14.2}  {:>7}  {:>11.2}  {held}\n",
                    c.options, c.log_likelihood, c.free_parameters, c.bic
                ));
            }
        }
        for ch in &self.changes {
            out.push_str(&format!(
                "after {:>4} EM iterations: {} → {} options: {}\n",
                ch.after_iterations, ch.from, ch.to, ch.what
            ));
        }
        out
    }
}

/// A model fitted with an automatically chosen number of options.
#[derive(Debug)]
pub struct AutoFit {
    /// The fitted model (its K is the chosen one).
    pub model: OptionModel,
    /// The EM outcome of its fit (for `prune_merge`, of the last round).
    pub outcome: EmOutcome,
    /// What the choice did.
    pub report: AutoReport,
}

/// The free parameters p of a model: its activation's, terminations' and sub-policies'
/// ([`crate::component::Parametric::free_parameters`]).
pub fn free_parameters(model: &OptionModel) -> usize {
    model.activation().component.free_parameters()
        + model
            .terminations()
            .iter()
            .map(|b| b.component.free_parameters())
            .sum::<usize>()
        + model
            .sub_policies()
            .iter()
            .map(|b| b.component.free_parameters())
            .sum::<usize>()
}

/// `spec` with K options (and no automatic choice).
pub(crate) fn with_options(spec: &ModelSpec, k: usize) -> ModelSpec {
    let mut s = spec.clone();
    s.options = OptionCount::Fixed(k);
    s
}

/// Fits a model whose spec asks for an automatic number of options (`"options": {"auto":
/// ...}`) by the strategy it names; a spec with a fixed K is an error.
pub fn fit_auto(
    spec: &ModelSpec,
    registry: &Registry,
    data: &Dataset,
    observer: &mut dyn EmObserver,
) -> Result<AutoFit> {
    let Some(auto) = spec.options.auto() else {
        return Err(SpecError::invalid(
            "options",
            "is a fixed number; write {\"auto\": {\"max\": K_max}} to choose it from the data",
        )
        .into());
    };
    auto.validate()?;
    let started = Instant::now();
    // Candidates with fewer options than the labels of a recorded latent path would refuse the
    // data; fitting does not read the labels, so the candidates see the data without them.
    let unlabelled;
    let data = if data.trajectories().iter().any(|t| t.latent().is_some()) {
        unlabelled = data.without_latent();
        &unlabelled
    } else {
        data
    };
    let mut fit = match auto.strategy {
        AutoStrategy::Select => criteria::select(spec, auto, registry, data, observer)?,
        AutoStrategy::PruneMerge => prune::prune_merge(spec, auto, registry, data, observer)?,
    };
    fit.report.seconds = started.elapsed().as_secs_f64();
    Ok(fit)
}

/// The settings of `auto` as the fitted model records them, with the report. The wall time is
/// left out, so that the same data, spec and seed give the same model file byte for byte.
pub fn fitted_summary(auto: &AutoOptions, report: &AutoReport) -> serde_json::Value {
    let mut report = serde_json::to_value(report).unwrap_or(serde_json::Value::Null);
    if let Some(r) = report.as_object_mut() {
        r.remove("seconds");
    }
    serde_json::json!({"auto": auto, "report": report})
}
