//! The `select` strategy (`docs/algorithms.md#option-selection`): fit every K from `min` to
//! `max` on all the data and choose
//!
//! * by the BIC, −2 log p(D | θ̂_K) + p_K ln N, with N the number of steps and p_K the model's
//!   free parameters ([`super::free_parameters`]), the smallest value winning; or
//! * by held-out log-likelihood: the trajectories are dealt into `folds` folds (a seeded
//!   shuffle), every K is fitted without each fold and scores the fold's trajectories, and the
//!   smallest K whose held-out log-likelihood is within one standard error of the best one's
//!   wins (the one-standard-error rule; the error is that of the difference, paired over
//!   trajectories).

use rand::seq::SliceRandom;
use rayon::prelude::*;

use super::{AutoFit, AutoReport, Candidate, free_parameters, with_options};
use crate::data::{Dataset, Trajectory};
use crate::em::{EmObserver, EmOutcome, PreparedData, Silent, e_step};
use crate::error::Result;
use crate::model::OptionModel;
use crate::registry::Registry;
use crate::rng::{seeded, streams};
use crate::spec::{AutoCriterion, AutoOptions, AutoStrategy, ModelSpec};

/// A fit of `spec` with K options to `data`.
fn fit_k(
    spec: &ModelSpec,
    k: usize,
    registry: &Registry,
    data: &Dataset,
    observer: &mut dyn EmObserver,
) -> Result<(OptionModel, EmOutcome)> {
    let spec_k = with_options(spec, k);
    let mut model = OptionModel::for_data(&spec_k, registry, data)?;
    let outcome = model
        .fit_with(data, None, observer)
        .map_err(|e| e.within(format!("options.auto: the fit with {k} options")))?;
    Ok((model, outcome))
}

/// log p(τ) of every trajectory of `data` under `model`.
pub fn trajectory_log_likelihoods(model: &OptionModel, data: &Dataset) -> Result<Vec<f64>> {
    let prepared = PreparedData::new(model, data)?;
    let e = e_step(model, &prepared)?;
    Ok(e.posteriors.iter().map(|p| p.log_likelihood()).collect())
}

/// The fold of every trajectory: a seeded shuffle of 0..n dealt round-robin into `folds`.
pub fn folds_of(n: usize, folds: usize, seed: u64) -> Vec<usize> {
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(&mut seeded(seed, streams::SELECTION));
    let mut fold = vec![0; n];
    for (position, &i) in order.iter().enumerate() {
        fold[i] = position % folds;
    }
    fold
}

/// The held-out log-likelihood of every trajectory under fits with K options that did not see
/// its fold.
fn held_out(
    spec: &ModelSpec,
    k: usize,
    registry: &Registry,
    data: &Dataset,
    fold: &[usize],
    folds: usize,
) -> Result<Vec<f64>> {
    let per_fold: Vec<Vec<(usize, f64)>> = (0..folds)
        .into_par_iter()
        .map(|f| -> Result<Vec<(usize, f64)>> {
            let subset = |inside: bool| -> Vec<(usize, Trajectory)> {
                data.trajectories()
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| (fold[*i] == f) == inside)
                    .map(|(i, t)| (i, t.clone()))
                    .collect()
            };
            let (test, train) = (subset(true), subset(false));
            let set = |ts: &[(usize, Trajectory)]| {
                Dataset::new(
                    data.observation_space().clone(),
                    data.action_space().clone(),
                    ts.iter().map(|(_, t)| t.clone()).collect(),
                )
            };
            let (model, _) = fit_k(spec, k, registry, &set(&train)?, &mut Silent)
                .map_err(|e| e.within(format!("fold {f}")))?;
            let scores = trajectory_log_likelihoods(&model, &set(&test)?)?;
            Ok(test.iter().map(|(i, _)| *i).zip(scores).collect())
        })
        .collect::<Result<_>>()?;
    let mut out = vec![0.0; data.trajectories().len()];
    for (i, ll) in per_fold.into_iter().flatten() {
        out[i] = ll;
    }
    Ok(out)
}

/// Reports the fit `outcome` of `model` to `observer` as if it had watched it (the candidates are
/// fitted in parallel, unobserved).
pub(crate) fn replay(
    observer: &mut dyn EmObserver,
    model: &OptionModel,
    data: &Dataset,
    outcome: &EmOutcome,
) -> Result<()> {
    observer.observe_init(&crate::em::EmStart {
        options: model.options(),
        trajectories: data.trajectories().len(),
        steps: data.trajectories().iter().map(|t| t.len()).sum(),
        max_iterations: model.em_spec().iterations,
        weighted: false,
    })?;
    for report in &outcome.history {
        observer.observe_iteration(report)?;
    }
    observer.observe_final(outcome)
}

/// The mean and the standard error of the mean of `d`.
fn mean_se(d: &[f64]) -> (f64, f64) {
    let n = d.len() as f64;
    let mean = d.iter().sum::<f64>() / n;
    if d.len() < 2 {
        return (mean, 0.0);
    }
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

/// The index of the smallest candidate whose held-out log-likelihood is within one standard
/// error of the best (`scores[c][i]`: candidate c, trajectory i), and each candidate's standard
/// error of its summed difference to the best.
pub fn one_standard_error(scores: &[Vec<f64>]) -> (usize, Vec<f64>) {
    let total = |c: &Vec<f64>| c.iter().sum::<f64>();
    let best = (0..scores.len())
        .max_by(|&a, &b| total(&scores[a]).total_cmp(&total(&scores[b])))
        .unwrap_or(0);
    let n = scores[best].len() as f64;
    let mut ses = Vec::with_capacity(scores.len());
    let mut chosen = None;
    for (c, s) in scores.iter().enumerate() {
        let d: Vec<f64> = scores[best].iter().zip(s).map(|(b, x)| b - x).collect();
        let (mean, se) = mean_se(&d);
        ses.push(se * n);
        if chosen.is_none() && mean <= se {
            chosen = Some(c);
        }
    }
    (chosen.unwrap_or(best), ses)
}

/// The `select` strategy.
pub fn select(
    spec: &ModelSpec,
    auto: &AutoOptions,
    registry: &Registry,
    data: &Dataset,
    observer: &mut dyn EmObserver,
) -> Result<AutoFit> {
    let ks: Vec<usize> = (auto.min..=auto.max).collect();
    let steps: usize = data.trajectories().iter().map(|t| t.len()).sum();
    let fits: Vec<(OptionModel, EmOutcome)> = ks
        .par_iter()
        .map(|&k| fit_k(spec, k, registry, data, &mut Silent))
        .collect::<Result<_>>()?;
    let n_traj = data.trajectories().len();
    let held: Option<Vec<Vec<f64>>> = if n_traj >= auto.folds {
        let fold = folds_of(n_traj, auto.folds, spec.seed);
        Some(
            ks.iter()
                .map(|&k| held_out(spec, k, registry, data, &fold, auto.folds))
                .collect::<Result<_>>()?,
        )
    } else {
        None
    };
    let held_choice = held.as_deref().map(one_standard_error);
    let mut candidates: Vec<Candidate> = fits
        .iter()
        .zip(&ks)
        .map(|((model, outcome), &k)| {
            let p = free_parameters(model);
            let ll = outcome.log_likelihood();
            Candidate {
                options: k,
                log_likelihood: ll,
                free_parameters: p,
                bic: -2.0 * ll + p as f64 * (steps as f64).ln(),
                held_out: None,
                held_out_se: None,
            }
        })
        .collect();
    if let (Some(h), Some((_, ses))) = (&held, &held_choice) {
        for (c, (scores, se)) in candidates.iter_mut().zip(h.iter().zip(ses)) {
            c.held_out = Some(scores.iter().sum());
            c.held_out_se = Some(*se);
        }
    }
    let by_bic = (0..candidates.len())
        .min_by(|&a, &b| candidates[a].bic.total_cmp(&candidates[b].bic))
        .unwrap_or(0);
    let index = match (auto.criterion, &held_choice) {
        (AutoCriterion::HeldOut, Some((i, _))) => *i,
        (AutoCriterion::HeldOut, None) => {
            return Err(crate::error::SpecError::invalid(
                "options.auto",
                format!(
                    "`held_out` with {} folds needs at least {} trajectories, the data have {n_traj}; lower `folds` or use `bic`",
                    auto.folds, auto.folds
                ),
            )
            .into());
        }
        (AutoCriterion::Bic, _) => by_bic,
    };
    let (model, outcome) = fits.into_iter().nth(index).ok_or_else(|| {
        crate::error::Error::numerical("options.auto", "no candidate number of options")
    })?;
    replay(observer, &model, data, &outcome)?;
    Ok(AutoFit {
        report: AutoReport {
            strategy: AutoStrategy::Select,
            criterion: Some(auto.criterion),
            chosen: ks[index],
            candidates,
            changes: Vec::new(),
            seconds: 0.0,
        },
        model,
        outcome,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_one_standard_error_rule_takes_the_smallest_k_not_clearly_worse() {
        // Candidate 0 is worse than 1 on every trajectory by 5; 2 is better than 1 by 0.1 on
        // average with a spread of 1: 1 is within one s.e. of the best (2), 0 is not.
        let base = vec![-100.0, -90.0, -110.0, -95.0];
        let c0: Vec<f64> = base.iter().map(|x| x - 5.0).collect();
        let c2: Vec<f64> = base
            .iter()
            .zip([1.1, -0.9, 1.1, -0.9])
            .map(|(x, d)| x + d)
            .collect();
        let (chosen, ses) = one_standard_error(&[c0, base.clone(), c2]);
        assert_eq!(chosen, 1);
        assert_eq!(ses[2], 0.0);
        // With the spread removed, 2 is clearly better and wins.
        let c2: Vec<f64> = base.iter().map(|x| x + 0.1).collect();
        assert_eq!(one_standard_error(&[base.clone(), c2]).0, 1);
    }

    #[test]
    fn folds_deal_every_trajectory_once_and_depend_on_the_seed() {
        let f = folds_of(12, 5, 3);
        for k in 0..5 {
            let n = f.iter().filter(|x| **x == k).count();
            assert!(n == 2 || n == 3, "{f:?}");
        }
        assert_eq!(f, folds_of(12, 5, 3));
        assert_ne!(f, folds_of(12, 5, 4));
    }
}
