//! The E-step over a data set: component tables on the stacked batch, then the structured
//! forward–backward recursion per trajectory, in parallel (rayon). Each trajectory's result
//! depends only on its own rows, so the output is identical for any number of threads.

use rayon::prelude::*;

use crate::em::forward_backward::{Posterior, forward_backward_into};
use crate::em::prepared::PreparedData;
use crate::em::viterbi::{ViterbiPath, viterbi};
use crate::error::Result;
use crate::model::OptionModel;
use crate::tables::OptionTables;

/// The posteriors of every trajectory and the total log-likelihood.
#[derive(Debug, Clone, Default)]
pub struct EStep {
    /// γ of each trajectory.
    pub posteriors: Vec<Posterior>,
    /// Σ_i log p(τ_i).
    pub log_likelihood: f64,
}

/// Option usage and durations implied by a set of posteriors.
#[derive(Debug, Clone, PartialEq)]
pub struct OptionStats {
    /// Expected number of steps in each option, Σ_t p(o_t = i | τ).
    pub mass: Vec<f64>,
    /// Expected number of activations of each option, Σ_t γ_t(i, 1).
    pub activations: Vec<f64>,
    /// Fraction of steps in each option.
    pub usage: Vec<f64>,
    /// Expected steps per activation (mass / activations; 0 for an unused option).
    pub mean_duration: Vec<f64>,
}

impl OptionStats {
    /// Statistics of the posteriors.
    pub fn of(posteriors: &[Posterior], options: usize) -> Self {
        let mut mass = vec![0.0; options];
        let mut activations = vec![0.0; options];
        let mut steps = 0usize;
        for p in posteriors {
            steps += p.steps();
            for t in 0..p.steps() {
                let (stay, switch) = (p.stay(t), p.switch(t));
                for o in 0..options {
                    mass[o] += stay[o] + switch[o];
                    activations[o] += switch[o];
                }
            }
        }
        let usage = mass.iter().map(|m| m / steps.max(1) as f64).collect();
        let mean_duration = mass
            .iter()
            .zip(&activations)
            .map(|(m, a)| if *a > 0.0 { m / a } else { 0.0 })
            .collect();
        OptionStats {
            mass,
            activations,
            usage,
            mean_duration,
        }
    }
}

/// The stacked component tables of a prepared data set, errors placed at trajectory and step.
pub fn tables(model: &OptionModel, data: &PreparedData) -> Result<OptionTables> {
    model
        .tables(data.features(), data.actions())
        .map_err(|e| data.place_error(e))
}

/// The forward–backward recursion on every trajectory of a stacked table, trajectory `i` being
/// the rows `spans[i] = (start, len)`, in parallel; the result is the same for any number of
/// threads.
pub fn posteriors(tables: &OptionTables, spans: &[(usize, usize)]) -> Result<EStep> {
    let mut out = EStep::default();
    posteriors_into(tables, spans, &mut out)?;
    Ok(out)
}

/// [`posteriors`] into `out`, reusing its posteriors' allocations (the EM loop calls this once
/// per iteration with the same `out`).
pub fn posteriors_into(
    tables: &OptionTables,
    spans: &[(usize, usize)],
    out: &mut EStep,
) -> Result<()> {
    out.posteriors.resize_with(spans.len(), Posterior::default);
    out.posteriors
        .par_iter_mut()
        .zip(spans.par_iter())
        .enumerate()
        .try_for_each(|(i, (post, (start, len)))| -> Result<()> {
            forward_backward_into(tables.slice(*start, *len), post)
                .map_err(|e| e.in_trajectory(i).into())
        })?;
    out.log_likelihood = out.posteriors.iter().map(Posterior::log_likelihood).sum();
    Ok(())
}

/// Runs the E-step on every trajectory.
pub fn e_step(model: &OptionModel, data: &PreparedData) -> Result<EStep> {
    let mut out = EStep::default();
    e_step_into(model, data, &mut out)?;
    Ok(out)
}

/// [`e_step`] into `out`, reusing its allocations.
pub fn e_step_into(model: &OptionModel, data: &PreparedData, out: &mut EStep) -> Result<()> {
    let tables = tables(model, data)?;
    let spans: Vec<(usize, usize)> = (0..data.trajectories()).map(|i| data.span(i)).collect();
    posteriors_into(&tables, &spans, out)
}

/// The most likely (option, termination) path of every trajectory.
pub fn most_likely_paths(model: &OptionModel, data: &PreparedData) -> Result<Vec<ViterbiPath>> {
    let tables = tables(model, data)?;
    (0..data.trajectories())
        .into_par_iter()
        .map(|i| {
            let (start, len) = data.span(i);
            viterbi(tables.slice(start, len)).map_err(|e| e.in_trajectory(i).into())
        })
        .collect()
}
