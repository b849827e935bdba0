//! The structured, scaled forward–backward recursion of the option HMM (Sect. 2.2.1, Eqs. 8–12;
//! DESIGN §3) in O(T·K).
//!
//! Because b_t = 0 forces o_t = o_{t-1} (Eq. 1), the (o, b) chain needs no K × K transition
//! matrix: the only coupling between options is the scalar Σ_{o'} m_{t-1}(o') β_t(o'). With
//! ℓ̃_t(o) = ℓ_t(o) / max_o ℓ_t(o) (log-likelihoods shifted by their per-step maximum before
//! exponentiating, so that densities of e^-1000 are safe) and scaled messages:
//!
//! ```text
//! α_1(o,1) = η_1(o) ℓ̃_1(o),  α_1(o,0) = 0
//! m_{t-1}(o) = α_{t-1}(o,0) + α_{t-1}(o,1)
//! α_t(o,0) = m_{t-1}(o) (1 − β_t(o)) ℓ̃_t(o)
//! α_t(o,1) = [Σ_{o'} m_{t-1}(o') β_t(o')] η_t(o) ℓ̃_t(o)
//! c_t = Σ_{o,b} α_t(o,b);  α_t ← α_t / c_t;  log p(τ) = Σ_t (log c_t + max_o log ℓ_t(o))
//!
//! B_T(o) = 1
//! B_{t-1}(o') = [(1 − β_t(o')) ℓ̃_t(o') B_t(o') + β_t(o') Σ_o η_t(o) ℓ̃_t(o) B_t(o)] / c_t
//! γ_t(o,b) = α_t(o,b) B_t(o)                                   (Eq. 8: p(o_t, b_t | τ))
//! ```
//!
//! The backward message depends on o_t only, not on b_t. γ is written over the stored forward
//! messages, so the posterior table is the only T·K-sized allocation besides the shifted
//! likelihoods.

use crate::em::tables::TablesRef;
use crate::error::InferenceError;

/// The posterior γ_t(o, b) = p(o_t, b_t | τ) of one trajectory and its log-likelihood.
#[derive(Debug, Clone, PartialEq)]
pub struct Posterior {
    steps: usize,
    options: usize,
    /// `[t * 2K + b * K + o]`.
    gamma: Vec<f64>,
    log_likelihood: f64,
}

impl Posterior {
    /// Number of steps T.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Number of options K.
    pub fn options(&self) -> usize {
        self.options
    }

    /// log p(τ) (Eq. 3's marginal likelihood).
    pub fn log_likelihood(&self) -> f64 {
        self.log_likelihood
    }

    /// γ_t(o, b).
    pub fn gamma(&self, t: usize, o: usize, b: bool) -> f64 {
        self.gamma[t * 2 * self.options + usize::from(b) * self.options + o]
    }

    /// γ_t(·, 0): the option continued at step t.
    pub fn stay(&self, t: usize) -> &[f64] {
        let k = self.options;
        &self.gamma[t * 2 * k..t * 2 * k + k]
    }

    /// γ_t(·, 1): a termination at step t activated the option.
    pub fn switch(&self, t: usize) -> &[f64] {
        let k = self.options;
        &self.gamma[t * 2 * k + k..(t + 1) * 2 * k]
    }

    /// p(o_t = o | τ) = γ_t(o,0) + γ_t(o,1).
    pub fn option_marginal(&self, t: usize, o: usize) -> f64 {
        self.gamma(t, o, false) + self.gamma(t, o, true)
    }

    /// The raw table, `[t * 2K + b * K + o]`.
    pub fn raw(&self) -> &[f64] {
        &self.gamma
    }

    /// Mutable raw table (used to sharpen responsibilities, see [`crate::weighter::RlWeights`]).
    pub(crate) fn raw_mut(&mut self) -> &mut [f64] {
        &mut self.gamma
    }
}

/// Runs the structured forward–backward recursion on one trajectory's tables.
pub fn forward_backward(tables: TablesRef<'_>) -> Result<Posterior, InferenceError> {
    let (t_len, k) = (tables.steps, tables.options);
    if t_len == 0 {
        return Err(InferenceError::Shape {
            message: "a trajectory with no steps has no posterior".into(),
        });
    }
    let mut gamma = vec![0.0; t_len * 2 * k];
    let mut lik = vec![0.0; t_len * k];
    let mut scale = vec![0.0; t_len];
    let mut log_likelihood = 0.0;

    for t in 0..t_len {
        let ll = &tables.log_lik[t * k..(t + 1) * k];
        let shift = ll.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if shift == f64::NEG_INFINITY {
            return Err(InferenceError::ZeroLikelihood {
                trajectory: 0,
                step: t,
            });
        }
        let lt = &mut lik[t * k..(t + 1) * k];
        for (l, &x) in lt.iter_mut().zip(ll) {
            *l = (x - shift).exp();
        }
        let eta = &tables.activation[t * k..(t + 1) * k];
        let (done, rest) = gamma.split_at_mut(t * 2 * k);
        let row = &mut rest[..2 * k];
        let (stay, switch) = row.split_at_mut(k);
        if t == 0 {
            for o in 0..k {
                stay[o] = 0.0;
                switch[o] = eta[o] * lt[o];
            }
        } else {
            let prev = &done[(t - 1) * 2 * k..t * 2 * k];
            let beta = &tables.termination[t * k..(t + 1) * k];
            let mut terminated = 0.0;
            for o in 0..k {
                let m = prev[o] + prev[k + o];
                terminated += m * beta[o];
                stay[o] = m * (1.0 - beta[o]) * lt[o];
            }
            for o in 0..k {
                switch[o] = terminated * eta[o] * lt[o];
            }
        }
        let c: f64 = stay.iter().sum::<f64>() + switch.iter().sum::<f64>();
        if !(c > 0.0 && c.is_finite()) {
            return Err(InferenceError::ZeroLikelihood {
                trajectory: 0,
                step: t,
            });
        }
        let inv = 1.0 / c;
        for v in row.iter_mut() {
            *v *= inv;
        }
        scale[t] = c;
        log_likelihood += c.ln() + shift;
    }

    // Backward pass, overwriting the forward messages with γ.
    let mut b_next = vec![1.0; k];
    let mut b_prev = vec![0.0; k];
    for t in (0..t_len).rev() {
        {
            let row = &mut gamma[t * 2 * k..(t + 1) * 2 * k];
            for o in 0..k {
                row[o] *= b_next[o];
                row[k + o] *= b_next[o];
            }
        }
        if t == 0 {
            break;
        }
        let lt = &lik[t * k..(t + 1) * k];
        let eta = &tables.activation[t * k..(t + 1) * k];
        let beta = &tables.termination[t * k..(t + 1) * k];
        let mut v = 0.0;
        for o in 0..k {
            v += eta[o] * lt[o] * b_next[o];
        }
        let inv = 1.0 / scale[t];
        for o in 0..k {
            b_prev[o] = ((1.0 - beta[o]) * lt[o] * b_next[o] + beta[o] * v) * inv;
        }
        std::mem::swap(&mut b_next, &mut b_prev);
    }

    Ok(Posterior {
        steps: t_len,
        options: k,
        gamma,
        log_likelihood,
    })
}
