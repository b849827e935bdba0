//! The `prune_merge` strategy (`docs/algorithms.md#prune-merge`): EM starts with K_max options
//! (the spec's initialisation, with its restarts) and runs to its stopping rule; then, one change
//! at a time while K > `min`, two candidate changes are tried, each followed by EM from the
//! changed model (the kept options' parameters, a fresh activation):
//!
//! 1. removing the option of least usage Σ_t p(o_t = o | τ) / N;
//! 2. merging the pair of options with the smallest symmetric KL divergence on the data
//!    ([`super::divergence::symmetric_kl`]): the option of smaller usage is removed, the other
//!    explains its steps from the next E-step on.
//!
//! A change is made without a test when the usage is below `prune_mass` or the divergence below
//! `merge_kl`; otherwise the candidate of lower BIC is made if it does not raise the BIC. The
//! loop stops when no change is made.

use super::divergence::{responsibilities, symmetric_kl};
use super::{AutoFit, AutoReport, OptionChange, free_parameters, keep_options, with_options};
use crate::data::Dataset;
use crate::em::{EmObserver, EmOutcome, OptionStats, PreparedData, Silent, e_step, run_em};
use crate::error::Result;
use crate::model::OptionModel;
use crate::registry::Registry;
use crate::spec::{AutoOptions, AutoStrategy, ModelSpec};

/// A candidate change: the options to keep, what it is, and whether it is applied without a
/// test (usage below `prune_mass`, divergence below `merge_kl`).
struct Change {
    keep: Vec<usize>,
    what: String,
    certain: bool,
}

/// The candidate changes of `model`: removing its least used option, and merging its two most
/// alike options (removing the less used of them).
fn candidates(
    model: &OptionModel,
    data: &Dataset,
    auto: &AutoOptions,
    seed: u64,
) -> Result<Vec<Change>> {
    let k = model.options();
    if k <= auto.min {
        return Ok(Vec::new());
    }
    let prepared = PreparedData::new(model, data)?;
    let e = e_step(model, &prepared)?;
    let usage = OptionStats::of(&e.posteriors, k).usage;
    let least = (0..k)
        .min_by(|&a, &b| usage[a].total_cmp(&usage[b]))
        .unwrap_or(0);
    let all_but = |o: usize| (0..k).filter(|&x| x != o).collect::<Vec<_>>();
    let mut out = vec![Change {
        keep: all_but(least),
        what: format!("pruned option {least} (usage {:.4})", usage[least]),
        certain: usage[least] < auto.prune_mass,
    }];
    let resp = responsibilities(&e, k);
    let mut best: Option<(f64, usize, usize)> = None;
    for i in 0..k {
        for j in i + 1..k {
            let kl = symmetric_kl(model, &prepared, &resp, i, j, seed)?;
            if best.is_none_or(|(b, ..)| kl < b) {
                best = Some((kl, i, j));
            }
        }
    }
    if let Some((kl, i, j)) = best {
        let (keep, drop) = if usage[i] >= usage[j] { (i, j) } else { (j, i) };
        if drop != least || kl < auto.merge_kl {
            out.push(Change {
                keep: all_but(drop),
                what: format!("merged option {drop} into option {keep} (symmetric KL {kl:.4})"),
                certain: kl < auto.merge_kl,
            });
        }
    }
    Ok(out)
}

/// The BIC of a fitted model on `data` (`N` steps).
fn bic(model: &OptionModel, log_likelihood: f64, steps: usize) -> f64 {
    -2.0 * log_likelihood + free_parameters(model) as f64 * (steps as f64).ln()
}

/// The `prune_merge` strategy.
pub fn prune_merge(
    spec: &ModelSpec,
    auto: &AutoOptions,
    registry: &Registry,
    data: &Dataset,
    observer: &mut dyn EmObserver,
) -> Result<AutoFit> {
    let start = with_options(spec, auto.max);
    let steps: usize = data.trajectories().iter().map(|t| t.len()).sum();
    let mut model = OptionModel::for_data(&start, registry, data)?;
    let mut outcome: EmOutcome = model
        .fit_with(data, None, &mut Silent)
        .map_err(|e| e.within(format!("options.auto: the fit with {} options", auto.max)))?;
    let mut iterations = outcome.iterations();
    let mut changes = Vec::new();
    'rounds: loop {
        let current = bic(&model, outcome.log_likelihood(), steps);
        let mut tried = Vec::new();
        for change in candidates(&model, data, auto, spec.seed)? {
            let mut next = keep_options(&model, &start, registry, &change.keep)?;
            let em = next.em_spec().clone();
            let next_outcome = run_em(&mut next, data, None, &em, &mut Silent).map_err(|e| {
                e.within(format!(
                    "options.auto: EM with {} options",
                    change.keep.len()
                ))
            })?;
            let next_bic = bic(&next, next_outcome.log_likelihood(), steps);
            if change.certain {
                tried.clear();
                tried.push((next_bic, change, next, next_outcome));
                break;
            }
            tried.push((next_bic, change, next, next_outcome));
        }
        let best = tried.into_iter().min_by(|a, b| a.0.total_cmp(&b.0));
        match best {
            Some((next_bic, change, next, next_outcome))
                if change.certain || next_bic <= current =>
            {
                let reason = if change.certain {
                    format!(
                        "{} below prune_mass {} or merge_kl {}",
                        change.what, auto.prune_mass, auto.merge_kl
                    )
                } else {
                    format!("{}: BIC {current:.1} → {next_bic:.1}", change.what)
                };
                changes.push(OptionChange {
                    after_iterations: iterations,
                    from: model.options(),
                    to: change.keep.len(),
                    what: reason,
                });
                iterations += next_outcome.iterations();
                model = next;
                outcome = next_outcome;
            }
            _ => break 'rounds,
        }
    }
    super::criteria::replay(observer, &model, data, &outcome)?;
    Ok(AutoFit {
        report: AutoReport {
            strategy: AutoStrategy::PruneMerge,
            criterion: None,
            chosen: model.options(),
            candidates: Vec::new(),
            changes,
            seconds: 0.0,
        },
        model,
        outcome,
    })
}
