//! The most likely (option, termination) path of a trajectory: max-product over the structured
//! chain, O(T·K) like the forward pass.
//!
//! ```text
//! δ_1(o,1) = log η_1(o) + log ℓ_1(o),   δ_1(o,0) = −∞
//! δ_t(o,0) = max_b δ_{t-1}(o,b) + log(1 − β_t(o)) + log ℓ_t(o)
//! δ_t(o,1) = max_{o',b} [δ_{t-1}(o',b) + log β_t(o')] + log η_t(o) + log ℓ_t(o)
//! ```

use crate::error::InferenceError;
use crate::tables::TablesRef;

/// The most likely latent path.
#[derive(Debug, Clone, PartialEq)]
pub struct ViterbiPath {
    /// o_t for every step.
    pub options: Vec<usize>,
    /// b_t for every step (`b_1 = true`).
    pub terminations: Vec<bool>,
    /// log p(τ, o_{1:T}, b_{1:T}) of the path.
    pub log_prob: f64,
}

/// Finds the most likely path. Ties go to the lower option index and to "no termination".
pub fn viterbi(tables: TablesRef<'_>) -> Result<ViterbiPath, InferenceError> {
    tables.check_shape("path")?;
    let (t_len, k) = (tables.steps, tables.options);
    let ln = |p: f64| if p > 0.0 { p.ln() } else { f64::NEG_INFINITY };
    let mut stay = vec![f64::NEG_INFINITY; k];
    let mut switch: Vec<f64> = (0..k)
        .map(|o| ln(tables.activation[o]) + tables.log_lik[o])
        .collect();
    // back_stay[t*k + o]: b_{t-1} of the best path into (o, 0) at t.
    // back_switch[t]: (o_{t-1}, b_{t-1}) of the best path into any (o, 1) at t.
    let mut back_stay = vec![false; t_len * k];
    let mut back_switch = vec![(0usize, false); t_len];
    let mut new_stay = vec![0.0; k];
    let mut new_switch = vec![0.0; k];
    for t in 1..t_len {
        let r = t * k..(t + 1) * k;
        let (ll, eta, beta) = (
            &tables.log_lik[r.clone()],
            &tables.activation[r.clone()],
            &tables.termination[r],
        );
        let mut best = (f64::NEG_INFINITY, 0usize, false);
        for o in 0..k {
            let (prev, prev_b) = if switch[o] > stay[o] {
                (switch[o], true)
            } else {
                (stay[o], false)
            };
            back_stay[t * k + o] = prev_b;
            new_stay[o] = prev + ln(1.0 - beta[o]) + ll[o];
            let leave = prev + ln(beta[o]);
            if leave > best.0 {
                best = (leave, o, prev_b);
            }
        }
        back_switch[t] = (best.1, best.2);
        for o in 0..k {
            new_switch[o] = best.0 + ln(eta[o]) + ll[o];
        }
        std::mem::swap(&mut stay, &mut new_stay);
        std::mem::swap(&mut switch, &mut new_switch);
    }
    let mut end = (f64::NEG_INFINITY, 0usize, false);
    for o in 0..k {
        if stay[o] > end.0 {
            end = (stay[o], o, false);
        }
        if switch[o] > end.0 {
            end = (switch[o], o, true);
        }
    }
    if end.0 == f64::NEG_INFINITY {
        return Err(InferenceError::ZeroLikelihood {
            trajectory: 0,
            step: t_len - 1,
        });
    }
    let mut options = vec![0; t_len];
    let mut terminations = vec![false; t_len];
    let (mut o, mut b) = (end.1, end.2);
    for t in (0..t_len).rev() {
        options[t] = o;
        terminations[t] = b || t == 0;
        if t == 0 {
            break;
        }
        if b {
            (o, b) = back_switch[t];
        } else {
            b = back_stay[t * k + o];
        }
    }
    Ok(ViterbiPath {
        options,
        terminations,
        log_prob: end.0,
    })
}
