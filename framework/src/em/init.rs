//! Initialisation (`docs/algorithms.md#initialisation`): identical options stay identical under
//! EM, so the symmetry between options is broken before the first E-step, from the spec's seed.
//!
//! * `perturb`: every sub-policy is fitted to all the data (when there is data) and then each
//!   option's components get seeded noise of the given scale.
//! * `kmeans`: k-means (k-means++ seeding, Lloyd iterations, several restarts) on the standardised
//!   columns of (φ(s), a), φ being the first sub-policy's feature node and a one-hot for discrete
//!   actions; each option's sub-policy is then fitted to its cluster. Columns are standardised
//!   because unscaled, large actions (the pendulum's ±300 Nm) would dominate the distance; then
//!   the action block is scaled so that it carries as much total variance as the feature block
//!   (a wide feature map would otherwise drown the actions, and options differ by their actions). The
//!   activation and terminations keep their initial state (uniform activation, the spec's
//!   termination prior); the first E-step assigns them data.
//!
//! k-means is written here (≈60 lines) rather than taken from linfa-clustering, which would bring
//! ndarray into a framework that otherwise speaks nalgebra.

use nalgebra::DMatrix;
use rand::{Rng, RngExt};

use crate::component::SampleWeights;
use crate::data::{Actions, Dataset};
use crate::em::prepared::PreparedData;
use crate::error::{Error, Result};
use crate::model::OptionModel;
use crate::rng::{seeded, streams};
use crate::spec::InitSpec;

/// Initialises `model` as `init` says, from `seed`. `data` may be absent (reinforcement learning
/// starts without data): then `perturb` only perturbs and `kmeans` is refused.
pub fn initialize(
    model: &mut OptionModel,
    data: Option<&Dataset>,
    init: &InitSpec,
    seed: u64,
) -> Result<()> {
    initialize_restart(model, data, init, seed, 0)
}

/// [`initialize`] for restart `restart` of a fit: restart r draws from its own stream of the
/// seed (restart 0 is [`initialize`]).
pub fn initialize_restart(
    model: &mut OptionModel,
    data: Option<&Dataset>,
    init: &InitSpec,
    seed: u64,
    restart: usize,
) -> Result<()> {
    init.validate()?;
    let mut rng = seeded(seed, streams::INIT + ((restart as u64) << 16));
    match init {
        InitSpec::None => Ok(()),
        InitSpec::Perturb { scale } => {
            if let Some(data) = data {
                let prepared = PreparedData::new(model, data)?;
                let ones = vec![1.0; prepared.total_steps()];
                for o in 0..model.options() {
                    let node = model.sub_policies()[o].node;
                    let phi = prepared.features().get(node);
                    model.sub_policy_mut(o).fit(
                        phi,
                        prepared.actions(),
                        SampleWeights::new(&ones),
                    )?;
                }
            }
            perturb_all(model, &mut rng, *scale)
        }
        InitSpec::Kmeans {
            iterations,
            restarts,
        } => {
            let data = data.ok_or_else(|| {
                Error::input(
                    "init (kmeans)",
                    "k-means initialisation needs data; for reinforcement learning from scratch use {\"type\": \"perturb\"}",
                )
            })?;
            let prepared = PreparedData::new(model, data)?;
            let node = model.sub_policies()[0].node;
            let x = standardized(
                prepared.features().get(node),
                prepared.actions(),
                model.action_space().discrete_size(),
            );
            let k = model.options();
            let mut best: Option<(f64, Vec<usize>)> = None;
            for _ in 0..*restarts {
                let (cost, labels) = kmeans(&x, k, *iterations, &mut rng);
                if best.as_ref().is_none_or(|(c, _)| cost < *c) {
                    best = Some((cost, labels));
                }
            }
            let labels = best.map(|(_, l)| l).unwrap_or_default();
            let mut values = vec![0.0; prepared.total_steps()];
            for o in 0..k {
                for (v, l) in values.iter_mut().zip(&labels) {
                    *v = if *l == o { 1.0 } else { 0.0 };
                }
                let node = model.sub_policies()[o].node;
                let phi = prepared.features().get(node);
                if values.iter().any(|v| *v > 0.0) {
                    model.sub_policy_mut(o).fit(
                        phi,
                        prepared.actions(),
                        SampleWeights::new(&values),
                    )?;
                } else {
                    // An empty cluster: start this option from a perturbed pooled fit.
                    let ones = vec![1.0; values.len()];
                    let sp = model.sub_policy_mut(o);
                    sp.fit(phi, prepared.actions(), SampleWeights::new(&ones))?;
                    sp.perturb(&mut rng, 0.5)?;
                }
            }
            Ok(())
        }
    }
}

/// Perturbs every component of every option.
fn perturb_all(model: &mut OptionModel, rng: &mut dyn Rng, scale: f64) -> Result<()> {
    model.activation_mut().perturb(rng, scale)?;
    for o in 0..model.options() {
        model.sub_policy_mut(o).perturb(rng, scale)?;
        model.termination_mut(o).perturb(rng, scale)?;
    }
    Ok(())
}

/// The matrix [φ, a] with every column scaled to zero mean and unit variance (constant columns
/// become zero).
fn standardized(phi: &DMatrix<f64>, actions: &Actions, discrete: Option<usize>) -> DMatrix<f64> {
    let n = phi.nrows();
    let da = match (actions, discrete) {
        (Actions::Discrete(_), Some(m)) => m,
        (Actions::Discrete(_), None) => 1,
        (Actions::Continuous(a), _) => a.ncols(),
    };
    let mut x = DMatrix::zeros(n, phi.ncols() + da);
    x.columns_mut(0, phi.ncols()).copy_from(phi);
    match actions {
        Actions::Discrete(v) => {
            for (t, a) in v.iter().enumerate() {
                if *a < da {
                    x[(t, phi.ncols() + a)] = 1.0;
                }
            }
        }
        Actions::Continuous(a) => x.columns_mut(phi.ncols(), da).copy_from(a),
    }
    let mut live = vec![false; x.ncols()];
    for (j, alive) in live.iter_mut().enumerate() {
        let mut col = x.column_mut(j);
        let mean = col.mean();
        let var = col.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n.max(1) as f64;
        let sd = var.sqrt();
        *alive = sd > 1e-12;
        for v in col.iter_mut() {
            *v = if sd > 1e-12 { (*v - mean) / sd } else { 0.0 };
        }
    }
    // Balance the blocks: the action columns together carry as much variance as the feature
    // columns together, so that a wide feature map does not drown the actions.
    let n_phi = live[..phi.ncols()].iter().filter(|l| **l).count();
    let n_act = live[phi.ncols()..].iter().filter(|l| **l).count();
    if n_phi > 0 && n_act > 0 {
        let w = (n_phi as f64 / n_act as f64).sqrt();
        for j in phi.ncols()..x.ncols() {
            x.column_mut(j).iter_mut().for_each(|v| *v *= w);
        }
    }
    x
}

fn sq_dist(x: &DMatrix<f64>, i: usize, c: &DMatrix<f64>, j: usize) -> f64 {
    (0..x.ncols())
        .map(|d| (x[(i, d)] - c[(j, d)]).powi(2))
        .sum()
}

/// k-means with k-means++ seeding; returns the within-cluster sum of squares and the labels.
fn kmeans(x: &DMatrix<f64>, k: usize, iterations: usize, rng: &mut dyn Rng) -> (f64, Vec<usize>) {
    let n = x.nrows();
    let d = x.ncols();
    let mut centres = DMatrix::zeros(k, d);
    if n == 0 {
        return (0.0, Vec::new());
    }
    let first = rng.random_range(0..n);
    centres.row_mut(0).copy_from(&x.row(first));
    let mut nearest: Vec<f64> = (0..n).map(|i| sq_dist(x, i, &centres, 0)).collect();
    for c in 1..k {
        let total: f64 = nearest.iter().sum();
        let pick = if total > 0.0 {
            let mut u = rng.random::<f64>() * total;
            let mut idx = n - 1;
            for (i, w) in nearest.iter().enumerate() {
                if u < *w {
                    idx = i;
                    break;
                }
                u -= w;
            }
            idx
        } else {
            rng.random_range(0..n)
        };
        centres.row_mut(c).copy_from(&x.row(pick));
        for (i, v) in nearest.iter_mut().enumerate() {
            *v = v.min(sq_dist(x, i, &centres, c));
        }
    }
    let mut labels = vec![0usize; n];
    let mut cost = f64::INFINITY;
    for _ in 0..iterations.max(1) {
        let mut changed = false;
        let mut new_cost = 0.0;
        for (i, label) in labels.iter_mut().enumerate() {
            let (mut best, mut best_d) = (0, f64::INFINITY);
            for c in 0..k {
                let dist = sq_dist(x, i, &centres, c);
                if dist < best_d {
                    best = c;
                    best_d = dist;
                }
            }
            if *label != best {
                changed = true;
                *label = best;
            }
            new_cost += best_d;
        }
        cost = new_cost;
        let mut sums = DMatrix::<f64>::zeros(k, d);
        let mut counts = vec![0usize; k];
        for (i, l) in labels.iter().enumerate() {
            counts[*l] += 1;
            for j in 0..d {
                sums[(*l, j)] += x[(i, j)];
            }
        }
        for c in 0..k {
            if counts[c] > 0 {
                for j in 0..d {
                    centres[(c, j)] = sums[(c, j)] / counts[c] as f64;
                }
            }
        }
        if !changed {
            break;
        }
    }
    (cost, labels)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kmeans_separates_two_blobs() {
        let mut rng = seeded(3, 0);
        let x = DMatrix::from_fn(40, 2, |i, j| {
            if i < 20 {
                j as f64 * 0.01 + i as f64 * 1e-3
            } else {
                10.0 + j as f64 * 0.01
            }
        });
        let (_, labels) = kmeans(&x, 2, 50, &mut rng);
        assert!(labels[..20].iter().all(|l| *l == labels[0]));
        assert!(labels[20..].iter().all(|l| *l == labels[20]));
        assert_ne!(labels[0], labels[20]);
    }
}
