//! The sampling checks of a sub-policy (`sampling_agrees_with_density`): on one feature row,
//! draws from `sample` must agree with the density `log_prob` describes — a Pearson χ² test
//! for discrete actions; the sample mean, Stein's identities and the normalisation of the
//! density for continuous ones.

use nalgebra::{DMatrix, DVector};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use super::compare::within;
use super::sub_policy::action_table;
use crate::component::SubPolicy;
use crate::conformance::guard::call;
use crate::conformance::stats::{Z, chi_square_quantile, mean_se, pearson_chi_square};
use crate::data::{Action, Actions};

/// Discrete actions `0..m` on `row`: probabilities sum to 1, `mean_action` is the most probable
/// action, and `draws` draws pass Pearson's χ² test against `exp(log_prob)`.
pub(super) fn sampling_discrete(
    c: &dyn SubPolicy,
    row: &[f64],
    m: usize,
    draws: usize,
    rng: &mut dyn Rng,
) -> Result<String, String> {
    let x = DMatrix::from_row_slice(1, row.len(), row);
    let lp = action_table(c, &x, m)?;
    let probs: Vec<f64> = lp.row(0).iter().map(|v| v.exp()).collect();
    let total: f64 = probs.iter().sum();
    if (total - 1.0).abs() > 1e-9 {
        return Err(format!(
            "exp(log_prob) over the {m} actions sums to {total}; expected 1 (within 1e-9)"
        ));
    }
    let mut counts = vec![0usize; m];
    for _ in 0..draws {
        match call("sample", || c.sample(row, rng))? {
            Action::Discrete(a) if a < m => counts[a] += 1,
            other => {
                return Err(format!(
                    "sample gave {other:?}; expected an action in 0..{m}"
                ));
            }
        }
    }
    let mean = match call("mean_action", || c.mean_action(row))? {
        Action::Discrete(a) if a < m => a,
        other => {
            return Err(format!(
                "mean_action gave {other:?}; expected an action in 0..{m}"
            ));
        }
    };
    let best = probs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if probs[mean] < best - 1e-12 {
        return Err(format!(
            "mean_action is {mean} with probability {}, but the most probable action has {best}; expected the most probable action",
            probs[mean]
        ));
    }
    match pearson_chi_square(&counts, &probs, draws) {
        None => Ok(format!(
            "one action carries all the probability and all {draws} draws"
        )),
        Some((x2, df)) => {
            let q = chi_square_quantile(df);
            if x2 <= q {
                Ok(format!(
                    "χ² = {x2:.1} ≤ {q:.1} (df {df}, 1 − 1e-6 quantile) over {draws} draws"
                ))
            } else {
                Err(format!(
                    "{draws} draws have counts {counts:?} against probabilities {probs:.4?}: χ² = {x2:.1}, expected at most {q:.1} (df {df}, 1 − 1e-6 quantile); sample does not draw from exp(log_prob)"
                ))
            }
        }
    }
}

/// Continuous actions of dimension `da` on `row`: the sample mean is `mean_action`, Stein's
/// identities hold with the score of `log_prob` (central differences), and the density
/// integrates to 1 (importance sampling from a widened Gaussian fitted to the draws).
pub(super) fn sampling_continuous(
    c: &dyn SubPolicy,
    row: &[f64],
    da: usize,
    draws: usize,
    rng: &mut dyn Rng,
) -> Result<String, String> {
    let mut samples = DMatrix::zeros(draws, da);
    for i in 0..draws {
        match call("sample", || c.sample(row, rng))? {
            Action::Continuous(v) if v.len() == da && v.iter().all(|x| x.is_finite()) => {
                for j in 0..da {
                    samples[(i, j)] = v[j];
                }
            }
            other => {
                return Err(format!(
                    "sample gave {other:?}; expected {da} finite numbers"
                ));
            }
        }
    }
    let mu = match call("mean_action", || c.mean_action(row))? {
        Action::Continuous(v) if v.len() == da => v,
        other => return Err(format!("mean_action gave {other:?}; expected {da} numbers")),
    };
    let mut msgs = Vec::new();
    // 1. The sample mean is the mean action.
    let mut sd = vec![0.0; da];
    for j in 0..da {
        let col: Vec<f64> = samples.column(j).iter().copied().collect();
        let (m, se) = mean_se(&col);
        sd[j] = se * (draws as f64).sqrt();
        if (m - mu[j]).abs() > Z * se {
            return Err(format!(
                "dimension {j}: the mean of {draws} draws is {m:.5} but mean_action is {:.5}; expected them within 5 standard errors ({:.2e})",
                mu[j],
                Z * se
            ));
        }
    }
    msgs.push("sample mean = mean_action".to_string());
    // 2. Stein's identities with the score by central differences of log_prob.
    let phi = DMatrix::from_fn(draws * 2 * da, row.len(), |_, j| row[j]);
    let mut acts = DMatrix::zeros(draws * 2 * da, da);
    let h: Vec<f64> = sd.iter().map(|s| 1e-4 * s.max(1e-8)).collect();
    for i in 0..draws {
        for k in 0..da {
            for (s, sign) in [(0, 1.0), (1, -1.0)] {
                let r = (i * da + k) * 2 + s;
                for j in 0..da {
                    acts[(r, j)] = samples[(i, j)];
                }
                acts[(r, k)] += sign * h[k];
            }
        }
    }
    let lp = call("log_prob", || c.log_prob(&phi, &Actions::Continuous(acts)))?;
    let score =
        |i: usize, k: usize| (lp[(i * da + k) * 2] - lp[(i * da + k) * 2 + 1]) / (2.0 * h[k]);
    for k in 0..da {
        let g: Vec<f64> = (0..draws).map(|i| score(i, k)).collect();
        let (m, se) = mean_se(&g);
        if !within(m, Z * se + 1e-6) {
            return Err(format!(
                "E[∂ log p/∂a_{k}] over {draws} draws is {m:.4}; expected 0 within 5 standard errors ({:.2e}): sample does not draw from the density of log_prob",
                Z * se
            ));
        }
        for j in 0..da {
            let v: Vec<f64> = (0..draws)
                .map(|i| (samples[(i, j)] - mu[j]) * score(i, k))
                .collect();
            let (m, se) = mean_se(&v);
            let target = if j == k { -1.0 } else { 0.0 };
            if !within(m - target, Z * se + 1e-6) {
                return Err(format!(
                    "E[(a_{j} − μ_{j}) ∂ log p/∂a_{k}] over {draws} draws is {m:.4}; expected {target} within 5 standard errors ({:.2e}) (Stein's identity): the spread of the samples does not match the density",
                    Z * se
                ));
            }
        }
    }
    msgs.push("Stein's identities hold".to_string());
    // 3. The density integrates to 1: importance sampling from a widened Gaussian fitted to the draws.
    let mean = DVector::from_fn(da, |j, _| samples.column(j).mean());
    let mut cov = DMatrix::zeros(da, da);
    for i in 0..draws {
        let r = samples.row(i).transpose() - &mean;
        cov += &r * r.transpose();
    }
    cov /= draws as f64;
    cov *= 2.25;
    for j in 0..da {
        cov[(j, j)] += 1e-12 * (1.0 + cov[(j, j)]);
    }
    let chol = cov.clone().cholesky().ok_or_else(|| {
        "the draws have a singular covariance; cannot test the density's normalisation".to_string()
    })?;
    let l = chol.l();
    let log_det: f64 = 2.0 * l.diagonal().iter().map(|v| v.ln()).sum::<f64>();
    let mut q_acts = DMatrix::zeros(draws, da);
    let mut log_q = vec![0.0; draws];
    for i in 0..draws {
        let e = DVector::from_fn(da, |_, _| {
            let v: f64 = StandardNormal.sample(rng);
            v
        });
        let a = &mean + &l * &e;
        for j in 0..da {
            q_acts[(i, j)] = a[j];
        }
        log_q[i] =
            -0.5 * (e.norm_squared() + da as f64 * (2.0 * std::f64::consts::PI).ln() + log_det);
    }
    let phi = DMatrix::from_fn(draws, row.len(), |_, j| row[j]);
    let lp = call("log_prob", || {
        c.log_prob(&phi, &Actions::Continuous(q_acts))
    })?;
    let w: Vec<f64> = (0..draws).map(|i| (lp[i] - log_q[i]).exp()).collect();
    let (z, se) = mean_se(&w);
    if !within(z - 1.0, Z * se + 1e-3) {
        return Err(format!(
            "the density integrates to {z:.4} (importance sampling, {draws} draws); expected 1 within 5 standard errors ({:.2e}) + 1e-3",
            Z * se
        ));
    }
    msgs.push(format!("∫ p = {z:.4}"));
    Ok(msgs.join(", "))
}
