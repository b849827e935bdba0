//! The E-step over a data set: component tables on the stacked batch, then the structured
//! forward–backward recursion per trajectory, in parallel (rayon). Each trajectory's result
//! depends only on its own rows, so the output is identical for any number of threads.
//!
//! With few options and several trajectories the recursion runs four trajectories at a time, one
//! per lane ([`crate::em::batch`], `docs/algorithms.md#e-step-batch`), which gives the same bits
//! as the per-trajectory kernel; so the choice of path, the grouping of trajectories into batches
//! and the split of the batches between threads change no result.

use rayon::prelude::*;

use crate::em::batch::{BATCH_LANES, BatchWorkspace, forward_backward_batch};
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

/// The most options for which [`posteriors_into`] takes the batch path: above four options a
/// step's lane groups already give the per-trajectory kernel independent work.
pub const BATCH_OPTIONS: usize = 4;
/// The fewest trajectories for which [`posteriors_into`] takes the batch path (one full batch).
pub const BATCH_MIN_TRAJECTORIES: usize = BATCH_LANES;
/// The longest trajectory for which [`posteriors_into`] takes the batch path: the batch's
/// workspace holds about 96 bytes per step and option for each of its four trajectories, 1.5
/// times their posteriors; above this length the per-trajectory kernel is used.
pub const BATCH_MAX_STEPS: usize = 1 << 16;

/// Whether [`posteriors_into`] runs the batch kernel on these trajectories.
pub fn takes_batch_path(options: usize, spans: &[(usize, usize)]) -> bool {
    options <= BATCH_OPTIONS
        && spans.len() >= BATCH_MIN_TRAJECTORIES
        && spans.iter().all(|&(_, len)| len <= BATCH_MAX_STEPS)
}

/// [`posteriors`] into `out`, reusing its posteriors' allocations (the EM loop calls this once
/// per iteration with the same `out`).
///
/// For at most [`BATCH_OPTIONS`] options and at least [`BATCH_MIN_TRAJECTORIES`] trajectories
/// of at most [`BATCH_MAX_STEPS`] steps ([`takes_batch_path`]) the trajectories are sorted by
/// length and run four at a time by [`forward_backward_batch`]; the posteriors are the same bits
/// either way.
pub fn posteriors_into(
    tables: &OptionTables,
    spans: &[(usize, usize)],
    out: &mut EStep,
) -> Result<()> {
    out.posteriors.resize_with(spans.len(), Posterior::default);
    if takes_batch_path(tables.options(), spans) {
        batched_into(tables, spans, &mut out.posteriors)?;
    } else {
        one_by_one_into(tables, spans, &mut out.posteriors)?;
    }
    out.log_likelihood = out.posteriors.iter().map(Posterior::log_likelihood).sum();
    Ok(())
}

/// The batch path of [`posteriors_into`]: trajectories in order of length (ties in index order),
/// four per batch, several batches per task and the tasks in parallel; the posteriors are moved
/// into that order and back. A task's batches run in one call of [`forward_backward_batch`], which
/// prefetches each batch's successor; how many share a task changes no bit.
fn batched_into(
    tables: &OptionTables,
    spans: &[(usize, usize)],
    posteriors: &mut [Posterior],
) -> Result<()> {
    let mut order: Vec<usize> = (0..spans.len()).collect();
    order.sort_by_key(|&i| spans[i].1);
    let mut sorted: Vec<Posterior> = order
        .iter()
        .map(|&i| std::mem::take(&mut posteriors[i]))
        .collect();
    let task = BATCH_LANES * batches_per_task(spans.len(), rayon::current_num_threads());
    let result = sorted
        .par_chunks_mut(task)
        .zip(order.par_chunks(task))
        .try_for_each_init(
            || (BatchWorkspace::default(), Vec::new()),
            |(ws, views), (out, batch)| -> Result<()> {
                views.clear();
                views.extend(batch.iter().map(|&i| tables.slice(spans[i].0, spans[i].1)));
                forward_backward_batch(views, out, ws)
                    .map_err(|(j, e)| e.in_trajectory(batch[j]).into())
            },
        );
    for (post, &i) in sorted.into_iter().zip(&order) {
        posteriors[i] = post;
    }
    result
}

/// Batches of four per parallel task for `trajectories` trajectories on `threads` threads: about
/// four tasks per thread, so that the threads stay balanced, and at most
/// [`BATCH_MAX_PER_TASK`] batches per task.
fn batches_per_task(trajectories: usize, threads: usize) -> usize {
    let batches = trajectories.div_ceil(BATCH_LANES);
    (batches / (4 * threads.max(1))).clamp(1, BATCH_MAX_PER_TASK)
}

/// The most batches of four that one parallel task of the batch path runs.
const BATCH_MAX_PER_TASK: usize = 16;

/// The per-trajectory path of [`posteriors_into`], one task per trajectory.
fn one_by_one_into(
    tables: &OptionTables,
    spans: &[(usize, usize)],
    posteriors: &mut [Posterior],
) -> Result<()> {
    posteriors
        .par_iter_mut()
        .zip(spans.par_iter())
        .enumerate()
        .try_for_each(|(i, (post, (start, len)))| -> Result<()> {
            forward_backward_into(tables.slice(*start, *len), post)
                .map_err(|e| e.in_trajectory(i).into())
        })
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
