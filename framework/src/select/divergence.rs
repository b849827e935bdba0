//! How alike two options act on the data (`docs/algorithms.md#prune-merge`): the symmetric KL
//! divergence KL(i ‖ j) + KL(j ‖ i) of their sub-policies plus that of their terminations,
//! averaged over the steps of the data weighted by how much either option explains each step,
//! r_t = p(o_t = i | τ) + p(o_t = j | τ).
//!
//! * Terminations: Bernoulli, exact from β_i(s_t), β_j(s_t) (clamped to [1e-12, 1 − 1e-12]).
//! * Discrete sub-policies: exact, Σ_a π_i(a|s_t) (log π_i − log π_j).
//! * Continuous sub-policies: Monte Carlo, `DRAWS` seeded draws of each option at each of at
//!   most `ROWS` steps (the steps of largest r_t), KL(i ‖ j) ≈ mean over draws a ~ π_i of
//!   log π_i(a) − log π_j(a).

use nalgebra::DMatrix;

use crate::data::{Action, Actions};
use crate::em::{EStep, PreparedData};
use crate::error::Result;
use crate::model::OptionModel;
use crate::rng::{seeded, streams};
use crate::space::Space;

/// Draws per step of the Monte Carlo estimate for continuous actions.
pub const DRAWS: usize = 16;
/// The most steps the Monte Carlo estimate visits.
pub const ROWS: usize = 200;

/// p(o_t = o | τ) of every step of the data, row-major (step, option).
pub fn responsibilities(e: &EStep, options: usize) -> Vec<Vec<f64>> {
    let mut out = Vec::new();
    for p in &e.posteriors {
        for t in 0..p.steps() {
            let (stay, switch) = (p.stay(t), p.switch(t));
            out.push((0..options).map(|o| stay[o] + switch[o]).collect());
        }
    }
    out
}

fn bernoulli_symmetric(p: f64, q: f64) -> f64 {
    let c = |x: f64| x.clamp(1e-12, 1.0 - 1e-12);
    let (p, q) = (c(p), c(q));
    (p - q) * ((p / q).ln() - ((1.0 - p) / (1.0 - q)).ln())
}

/// Rows of `phi` as a matrix.
fn rows_of(phi: &DMatrix<f64>, rows: &[usize]) -> DMatrix<f64> {
    DMatrix::from_fn(rows.len(), phi.ncols(), |r, c| phi[(rows[r], c)])
}

/// The symmetric KL of the sub-policies of options `i` and `j` at each of `rows`.
fn sub_policy_symmetric(
    model: &OptionModel,
    data: &PreparedData,
    i: usize,
    j: usize,
    rows: &[usize],
    seed: u64,
) -> Result<Vec<f64>> {
    let (a, b) = (&model.sub_policies()[i], &model.sub_policies()[j]);
    let (phi_a, phi_b) = (data.features().get(a.node), data.features().get(b.node));
    let (xa, xb) = (rows_of(phi_a, rows), rows_of(phi_b, rows));
    match model.action_space() {
        Space::Discrete { n } => {
            let mut out = vec![0.0; rows.len()];
            for action in 0..*n {
                let acts = Actions::Discrete(vec![action; rows.len()]);
                let la = a.component.log_prob(&xa, &acts)?;
                let lb = b.component.log_prob(&xb, &acts)?;
                for r in 0..rows.len() {
                    let (pa, pb) = (la[r].exp(), lb[r].exp());
                    if pa > 0.0 || pb > 0.0 {
                        let d = la[r].max(-700.0) - lb[r].max(-700.0);
                        out[r] += (pa - pb) * d;
                    }
                }
            }
            Ok(out)
        }
        Space::Box { low, .. } => {
            let d = low.len();
            let mut rng = seeded(seed, streams::SELECTION + ((i as u64) << 20) + j as u64);
            let mut out = vec![0.0; rows.len()];
            for (from, to, x_from, x_to) in [(a, b, &xa, &xb), (b, a, &xb, &xa)] {
                for r in 0..rows.len() {
                    let row_from: Vec<f64> = x_from.row(r).iter().copied().collect();
                    let draws: Vec<Vec<f64>> = (0..DRAWS)
                        .map(|_| match from.component.sample(&row_from, &mut rng)? {
                            Action::Continuous(v) => Ok(v),
                            Action::Discrete(k) => Ok(vec![k as f64]),
                        })
                        .collect::<Result<_>>()?;
                    let acts = Actions::from_rows(&draws, d);
                    let rep =
                        |x: &DMatrix<f64>| DMatrix::from_fn(DRAWS, x.ncols(), |_, c| x[(r, c)]);
                    let l_from = from.component.log_prob(&rep(x_from), &acts)?;
                    let l_to = to.component.log_prob(&rep(x_to), &acts)?;
                    let kl: f64 = l_from
                        .iter()
                        .zip(l_to.iter())
                        .map(|(p, q)| p - q.max(-700.0))
                        .sum::<f64>()
                        / DRAWS as f64;
                    out[r] += kl.max(0.0);
                }
            }
            Ok(out)
        }
    }
}

/// The symmetric KL divergence of options `i` and `j` on the data (sub-policies plus
/// terminations, nats per step), weighted by r_t = p(o_t = i) + p(o_t = j); `resp` from
/// [`responsibilities`].
pub fn symmetric_kl(
    model: &OptionModel,
    data: &PreparedData,
    resp: &[Vec<f64>],
    i: usize,
    j: usize,
    seed: u64,
) -> Result<f64> {
    let weight: Vec<f64> = resp.iter().map(|r| r[i] + r[j]).collect();
    let total: f64 = weight.iter().sum();
    if total <= 0.0 {
        return Ok(0.0);
    }
    // The steps either option explains most, at most ROWS of them for Monte Carlo.
    let mut rows: Vec<usize> = (0..weight.len()).filter(|&t| weight[t] > 0.0).collect();
    if matches!(model.action_space(), Space::Box { .. }) && rows.len() > ROWS {
        rows.sort_by(|&a, &b| weight[b].total_cmp(&weight[a]).then(a.cmp(&b)));
        rows.truncate(ROWS);
        rows.sort_unstable();
    }
    let sub = sub_policy_symmetric(model, data, i, j, &rows, seed)?;
    let (ti, tj) = (&model.terminations()[i], &model.terminations()[j]);
    let bi = ti
        .component
        .prob_terminate(&rows_of(data.features().get(ti.node), &rows))?;
    let bj = tj
        .component
        .prob_terminate(&rows_of(data.features().get(tj.node), &rows))?;
    let w_rows: f64 = rows.iter().map(|&t| weight[t]).sum();
    let mut acc = 0.0;
    for (r, &t) in rows.iter().enumerate() {
        acc += weight[t] * (sub[r] + bernoulli_symmetric(bi[r], bj[r]));
    }
    Ok(acc / w_rows)
}

#[cfg(test)]
mod tests {
    use super::bernoulli_symmetric;

    #[test]
    fn the_bernoulli_divergence_is_zero_only_for_equal_probabilities() {
        assert_eq!(bernoulli_symmetric(0.3, 0.3), 0.0);
        // KL(p‖q) + KL(q‖p) = (p − q) (logit p − logit q).
        let (p, q): (f64, f64) = (0.2, 0.6);
        let kl = |a: f64, b: f64| a * (a / b).ln() + (1.0 - a) * ((1.0 - a) / (1.0 - b)).ln();
        assert!((bernoulli_symmetric(p, q) - (kl(p, q) + kl(q, p))).abs() < 1e-15);
    }
}
