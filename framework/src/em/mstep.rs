//! The M-step (Sect. 2.2.2, Eqs. 13–16; with RL weights Sect. 3.2): weights and targets of every
//! component from the posteriors γ alone (`docs/algorithms.md#m-step-targets`), then the weighted
//! fits.
//!
//! | component     | rows            | weight                     | target                                    |
//! |---------------|-----------------|----------------------------|-------------------------------------------|
//! | sub-policy i  | every step t    | w_t · p(o_t=i\|τ)           | the observed a_t                          |
//! | termination i | t ≥ 2, at s_t   | w_t · p(o_{t-1}=i\|τ)       | 1 − γ_t(i,0) / p(o_{t-1}=i\|τ)             |
//! | activation    | every step t    | w_t · Σ_o γ_t(o,1)          | γ_t(·,1) / Σ_o γ_t(o,1)                    |
//!
//! p(o_{t-1}=i, b_t=0 | τ) = γ_t(i,0) because b_t = 0 implies the option stays. The termination
//! sample of the decision b_t takes w_t, the RL weight of the step at which the decision is taken
//! (the paper writes the weight of the previous step; `docs/algorithms.md#termination-weight`
//! explains the choice). RL weights arrive as log-weights and are shifted by their maximum before
//! exponentiating; the mass of every fit is its unweighted posterior mass, so pseudo-counts and
//! regularisers do not depend on the scale of the RL weights.
//!
//! Which fits are skipped, keeping their parameters (`docs/algorithms.md#min-option-mass`):
//! * option i keeps its sub-policy **and** its termination, and is listed in
//!   [`MStepReport::kept_options`], when its mass Σ_t p(o_t=i|τ) is below `min_option_mass` (which
//!   also raises an [`EmWarning::UnusedOption`]) or when all its weighted values w_t · p(o_t=i|τ) are
//!   zero (no warning);
//! * otherwise its termination alone is kept, without listing the option, when the termination
//!   mass Σ_{t≥2} p(o_{t-1}=i|τ) is below `min_option_mass` or all its termination weights are zero;
//! * the activation is kept when its mass is 0 or all its weights are zero.

use nalgebra::DMatrix;
use rayon::prelude::*;

use crate::component::{
    Activation, FitNote, FitReport, Parametric, SampleWeights, SubPolicy, Termination,
};
use crate::data::Actions;
use crate::em::forward_backward::Posterior;
use crate::em::prepared::PreparedData;
use crate::em::warning::EmWarning;
use crate::error::{Error, Result};
use crate::model::{Bound, OptionModel};
use crate::spec::EmSpec;
use crate::weighter::RlWeights;

/// What the M-step did.
#[derive(Debug, Clone, PartialEq)]
pub struct MStepReport {
    /// Options that kept their sub-policy and termination parameters: posterior mass below
    /// `min_option_mass`, or all weighted values zero. (A termination kept on its own, for want of
    /// termination mass, is not listed here; its report says `kept_parameters`.)
    pub kept_options: Vec<usize>,
    /// The activation fit.
    pub activation: FitReport,
    /// The termination fits (a kept option reports `kept_parameters`).
    pub terminations: Vec<FitReport>,
    /// The sub-policy fits.
    pub sub_policies: Vec<FitReport>,
    /// True when the RL weights were all zero and no component was fitted (every report then
    /// says `kept_parameters`).
    pub skipped: bool,
    /// What the data could not support in this M-step.
    pub warnings: Vec<EmWarning>,
}

/// True when every action in a row with positive weight equals the first such action.
fn identical_actions(actions: &Actions, weights: &[f64]) -> bool {
    let mut rows = weights.iter().enumerate().filter(|(_, w)| **w > 0.0);
    let Some((first, _)) = rows.next() else {
        return false;
    };
    match actions {
        Actions::Continuous(m) => rows.all(|(t, _)| m.row(t) == m.row(first)),
        Actions::Discrete(v) => rows.all(|(t, _)| v[t] == v[first]),
    }
}

/// RL weights per stacked row: exp(log w − max log w), 1 without RL weights.
fn row_weights(data: &PreparedData, weights: Option<&RlWeights>) -> Vec<f64> {
    let n = data.total_steps();
    match weights {
        None => vec![1.0; n],
        Some(w) => {
            let max = w
                .log_weights
                .iter()
                .flat_map(|v| v.iter().copied())
                .filter(|v| v.is_finite())
                .fold(f64::NEG_INFINITY, f64::max);
            let shift = if max.is_finite() { max } else { 0.0 };
            w.log_weights
                .iter()
                .flat_map(|v| v.iter().map(move |x| (x - shift).exp()))
                .collect()
        }
    }
}

/// Raises each step's option marginals to `power` and renormalises them, scaling γ_t(o, ·)
/// accordingly (HiREPS' sharpened responsibilities).
fn sharpen(posteriors: &[Posterior], power: f64) -> Vec<Posterior> {
    posteriors
        .iter()
        .map(|p| {
            let mut q = p.clone();
            let k = p.options();
            let raw = q.raw_mut();
            let mut powered = vec![0.0; k];
            for t in 0..p.steps() {
                let row = &mut raw[t * 2 * k..(t + 1) * 2 * k];
                let mut total = 0.0;
                for o in 0..k {
                    let r = row[o] + row[k + o];
                    powered[o] = if r > 0.0 { r.powf(power) } else { 0.0 };
                    total += powered[o];
                }
                for o in 0..k {
                    let r = row[o] + row[k + o];
                    let f = if r > 0.0 && total > 0.0 {
                        powered[o] / total / r
                    } else {
                        0.0
                    };
                    row[o] *= f;
                    row[k + o] *= f;
                }
            }
            q
        })
        .collect()
}

/// Fits a component, then mixes its parameters with the old ones: π̃ = α π_new + (1 − α) π_old.
fn damped<C: Parametric + ?Sized>(
    component: &mut C,
    alpha: f64,
    fit: impl FnOnce(&mut C) -> Result<FitReport>,
) -> Result<FitReport> {
    if alpha >= 1.0 {
        return fit(component);
    }
    let old = component.parameters();
    let report = fit(component)?;
    let new = component.parameters();
    if new.len() != old.len() {
        return Err(Error::numerical(
            component.kind().to_string(),
            format!(
                "parameter vector changed length in a fit ({} → {}); damping needs a fixed length",
                old.len(),
                new.len()
            ),
        ));
    }
    let mixed: Vec<f64> = new
        .iter()
        .zip(&old)
        .map(|(n, o)| alpha * n + (1.0 - alpha) * o)
        .collect();
    component.set_parameters(&mixed)?;
    Ok(report)
}

/// One M-step on a prepared data set.
pub fn m_step(
    model: &mut OptionModel,
    data: &PreparedData,
    posteriors: &[Posterior],
    weights: Option<&RlWeights>,
    em: &EmSpec,
) -> Result<MStepReport> {
    let k = model.options();
    let n = data.total_steps();
    if posteriors.len() != data.trajectories() {
        return Err(Error::input(
            "M-step",
            format!(
                "{} posteriors for {} trajectories",
                posteriors.len(),
                data.trajectories()
            ),
        ));
    }
    let sharpened;
    let posteriors = match weights {
        Some(w) if w.posterior_power != 1.0 => {
            sharpened = sharpen(posteriors, w.posterior_power);
            &sharpened[..]
        }
        _ => posteriors,
    };
    let w = row_weights(data, weights);
    if w.len() != n {
        return Err(Error::input(
            "M-step",
            format!("{} RL weights for {n} steps", w.len()),
        ));
    }
    // All RL weights zero (every log-weight −∞): every weighted fit would be 0/0. Skip the
    // M-step and keep every parameter, saying so, rather than fitting on nothing.
    if weights.is_some() && w.iter().all(|v| *v == 0.0) {
        return Ok(MStepReport {
            kept_options: Vec::new(),
            activation: FitReport::kept(),
            terminations: vec![FitReport::kept(); k],
            sub_policies: vec![FitReport::kept(); k],
            skipped: true,
            warnings: vec![EmWarning::ZeroRlWeights { steps: n }],
        });
    }
    // Stacked posterior rows: marginal r_t(o), stay γ_t(o,0), switch γ_t(o,1).
    let mut marginal = vec![0.0; n * k];
    let mut stay = vec![0.0; n * k];
    let mut switch = vec![0.0; n * k];
    for (i, p) in posteriors.iter().enumerate() {
        let (start, len) = data.span(i);
        if p.steps() != len || p.options() != k {
            return Err(Error::input(
                "M-step",
                format!("posterior {i} has the wrong shape"),
            ));
        }
        for t in 0..len {
            let row = start + t;
            for o in 0..k {
                let (s, b) = (p.stay(t)[o], p.switch(t)[o]);
                stay[row * k + o] = s;
                switch[row * k + o] = b;
                marginal[row * k + o] = s + b;
            }
        }
    }

    // The 2K + 1 weighted fits are independent of each other: they run side by side on the
    // caller's thread pool, each one with its own weight buffers, and their reports and warnings
    // are gathered in the order of the sequential M-step (the sub-policies, the terminations, the
    // activation, each in option order), so neither the parameters nor the report depend on the
    // number of threads. An error is the first one in that order.
    let shared = Shared {
        data,
        w: &w,
        marginal: &marginal,
        stay: &stay,
        switch: &switch,
        k,
        alpha: em.damping,
        min_option_mass: em.min_option_mass,
    };
    // Whether option o keeps its sub-policy and termination (from its posterior mass alone), for
    // the termination fits, which run beside the sub-policy fits.
    let kept: Vec<bool> = (0..k)
        .map(|o| {
            let (mut mass, mut any) = (0.0, false);
            for row in 0..n {
                let r = marginal[row * k + o];
                mass += r;
                any |= w[row] * r != 0.0;
            }
            mass < em.min_option_mass || !any
        })
        .collect();
    let (activation, terminations, sub_policies) = model.components_mut();
    // The activation first: it is usually the largest fit, and the first half of the list is
    // the part the calling thread keeps, so it starts at once while another thread takes the
    // rest.
    let mut fits: Vec<Fit<'_>> = Vec::with_capacity(2 * k + 1);
    fits.push(Fit::Activation(activation));
    fits.extend(sub_policies.iter_mut().map(Fit::SubPolicy));
    fits.extend(terminations.iter_mut().map(Fit::Termination));
    let run = |(i, fit): (usize, Fit<'_>)| match fit {
        Fit::Activation(c) => fit_activation(&shared, c),
        Fit::SubPolicy(c) => fit_sub_policy(&shared, i - 1, c),
        Fit::Termination(_) if kept[i - 1 - k] => Ok((FitReport::kept(), Vec::new())),
        Fit::Termination(c) => fit_termination(&shared, i - 1 - k, c),
    };
    // One thread: the fits in order on the caller's thread, with no hand-over to the pool.
    let mut outcomes: Vec<FitOutcome> = if rayon::current_num_threads() > 1 {
        fits.into_par_iter().enumerate().map(run).collect()
    } else {
        fits.into_iter().enumerate().map(run).collect()
    };
    let terms = outcomes.split_off(k + 1);
    let subs = outcomes.split_off(1);
    let act = outcomes
        .pop()
        .unwrap_or_else(|| Ok((FitReport::kept(), Vec::new())));
    let mut warnings = Vec::new();
    let mut kept_options = Vec::new();
    let mut sub_reports = Vec::with_capacity(k);
    for (o, r) in subs.into_iter().enumerate() {
        let (report, w) = r?;
        if kept[o] {
            kept_options.push(o);
        }
        sub_reports.push(report);
        warnings.extend(w);
    }
    let mut term_reports = Vec::with_capacity(k);
    for r in terms {
        let (report, w) = r?;
        term_reports.push(report);
        warnings.extend(w);
    }
    let (activation, w) = act?;
    warnings.extend(w);
    Ok(MStepReport {
        kept_options,
        activation,
        terminations: term_reports,
        sub_policies: sub_reports,
        skipped: false,
        warnings,
    })
}

/// One of the M-step's fits: the component it fits (the option is its place in the list).
enum Fit<'m> {
    SubPolicy(&'m mut Bound<Box<dyn SubPolicy>>),
    Termination(&'m mut Bound<Box<dyn Termination>>),
    Activation(&'m mut Bound<Box<dyn Activation>>),
}

/// What every fit of one M-step reads: the data, the RL weight of each row and the stacked
/// posterior rows (marginal r_t(o), stay γ_t(o,0), switch γ_t(o,1), row-major `n × K`).
struct Shared<'a> {
    data: &'a PreparedData,
    w: &'a [f64],
    marginal: &'a [f64],
    stay: &'a [f64],
    switch: &'a [f64],
    k: usize,
    alpha: f64,
    min_option_mass: f64,
}

/// A fit's report and the warnings it raised.
type FitOutcome = Result<(FitReport, Vec<EmWarning>)>;

/// Sub-policy o: weights w_t · p(o_t = o | τ), target the observed a_t (the table above).
fn fit_sub_policy(sh: &Shared<'_>, o: usize, c: &mut Bound<Box<dyn SubPolicy>>) -> FitOutcome {
    let (n, k) = (sh.w.len(), sh.k);
    let mut values = vec![0.0; n];
    let mut mass = 0.0;
    for (row, v) in values.iter_mut().enumerate() {
        let r = sh.marginal[row * k + o];
        *v = sh.w[row] * r;
        mass += r;
    }
    let mut warnings = Vec::new();
    if mass < sh.min_option_mass || values.iter().all(|v| *v == 0.0) {
        if mass < sh.min_option_mass {
            warnings.push(EmWarning::UnusedOption {
                option: o,
                mass,
                min_option_mass: sh.min_option_mass,
            });
        }
        return Ok((FitReport::kept(), warnings));
    }
    let phi = sh.data.features().get(c.node);
    let sw = SampleWeights::with_mass(&values, mass);
    let actions = sh.data.actions();
    let component = c.component.as_mut();
    let report = damped(component, sh.alpha, |c| c.fit(phi, actions, sw))
        .map_err(|e| e.within(format!("M-step of option {o}, sub_policy[{o}]")))?;
    let kind = component.kind();
    for note in &report.notes {
        match note {
            FitNote::VarianceAtFloor {
                raised,
                dims,
                floor,
            } => warnings.push(EmWarning::VarianceAtFloor {
                option: o,
                kind: kind.to_string(),
                samples: values.iter().filter(|v| **v > 0.0).count(),
                identical_actions: identical_actions(actions, &values),
                raised: *raised,
                dims: *dims,
                floor: *floor,
            }),
            FitNote::ParameterAtBound { .. } => {
                warnings.extend(at_bound(note, format!("sub_policy[{o}]"), kind))
            }
        }
    }
    Ok((report, warnings))
}

/// Termination o: rows t ≥ 2 (the first row of each trajectory has weight 0), weights
/// w_t · p(o_{t−1} = o | τ), targets 1 − γ_t(o,0) / p(o_{t−1} = o | τ).
fn fit_termination(sh: &Shared<'_>, o: usize, c: &mut Bound<Box<dyn Termination>>) -> FitOutcome {
    let (n, k) = (sh.w.len(), sh.k);
    let mut values = vec![0.0; n];
    let mut targets = vec![0.5; n];
    // The first rows of the trajectories, marked once (not searched for per row).
    let mut is_start = vec![false; n];
    for i in 0..sh.data.trajectories() {
        let (start, _) = sh.data.span(i);
        if start < n {
            is_start[start] = true;
        }
    }
    let mut mass = 0.0;
    for row in 0..n {
        if is_start[row] {
            continue;
        }
        let prev = sh.marginal[(row - 1) * k + o];
        if prev <= 0.0 {
            continue;
        }
        values[row] = sh.w[row] * prev;
        targets[row] = (1.0 - sh.stay[row * k + o] / prev).clamp(0.0, 1.0);
        mass += prev;
    }
    if mass < sh.min_option_mass || values.iter().all(|v| *v == 0.0) {
        return Ok((FitReport::kept(), Vec::new()));
    }
    let phi = sh.data.features().get(c.node);
    let sw = SampleWeights::with_mass(&values, mass);
    let component = c.component.as_mut();
    let report = damped(component, sh.alpha, |c| c.fit(phi, &targets, sw))
        .map_err(|e| e.within(format!("M-step of option {o}, termination[{o}]")))?;
    let warnings = report
        .notes
        .iter()
        .filter_map(|note| at_bound(note, format!("termination[{o}]"), component.kind()))
        .collect();
    Ok((report, warnings))
}

/// The activation: weights w_t · Σ_o γ_t(o,1), targets γ_t(·,1) / Σ_o γ_t(o,1).
fn fit_activation(sh: &Shared<'_>, c: &mut Bound<Box<dyn Activation>>) -> FitOutcome {
    let (n, k) = (sh.w.len(), sh.k);
    let mut act_targets = DMatrix::from_element(n, k, 1.0 / k as f64);
    let mut values = vec![0.0; n];
    let mut mass = 0.0;
    for row in 0..n {
        let total: f64 = sh.switch[row * k..(row + 1) * k].iter().sum();
        if total > 0.0 {
            for o in 0..k {
                act_targets[(row, o)] = sh.switch[row * k + o] / total;
            }
            values[row] = sh.w[row] * total;
        }
        mass += total;
    }
    if mass <= 0.0 || values.iter().all(|v| *v == 0.0) {
        return Ok((FitReport::kept(), Vec::new()));
    }
    let phi = sh.data.features().get(c.node);
    let sw = SampleWeights::with_mass(&values, mass);
    let component = c.component.as_mut();
    let report = damped(component, sh.alpha, |c| c.fit(phi, &act_targets, sw))
        .map_err(|e| e.within("M-step, activation"))?;
    let warnings = report
        .notes
        .iter()
        .filter_map(|note| at_bound(note, "activation".into(), component.kind()))
        .collect();
    Ok((report, warnings))
}

/// The warning of a fit's general [`FitNote::ParameterAtBound`] about `component` (`None` for
/// other notes).
fn at_bound(note: &FitNote, component: String, kind: &str) -> Option<EmWarning> {
    match note {
        FitNote::ParameterAtBound {
            parameter,
            raised,
            count,
            bound,
        } => Some(EmWarning::ParameterAtBound {
            component,
            kind: kind.to_string(),
            parameter: parameter.clone(),
            raised: *raised,
            count: *count,
            bound: *bound,
        }),
        FitNote::VarianceAtFloor { .. } => None,
    }
}
