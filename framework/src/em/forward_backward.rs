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

use crate::em::fastexp::exp_neg;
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

/// Σ_t log c_t without a logarithm per step: the running product is kept as a mantissa in
/// [1, 2) and a binary exponent, and one logarithm is taken at the end.
#[derive(Debug, Clone, Copy)]
struct LogProduct {
    mantissa: f64,
    exponent: i64,
    /// Logarithms of factors too small for the exponent trick (below 2^-1000), added directly.
    extra: f64,
}

impl Default for LogProduct {
    fn default() -> Self {
        LogProduct {
            mantissa: 1.0,
            exponent: 0,
            extra: 0.0,
        }
    }
}

impl LogProduct {
    const EXPONENT_MASK: u64 = 0x7ff << 52;

    #[inline(always)]
    fn push(&mut self, c: f64) {
        if c < 1e-300 {
            self.extra += c.ln();
            return;
        }
        let p = self.mantissa * c;
        let bits = p.to_bits();
        self.exponent += ((bits & Self::EXPONENT_MASK) >> 52) as i64 - 1023;
        self.mantissa = f64::from_bits((bits & !Self::EXPONENT_MASK) | (1023 << 52));
    }

    fn ln(&self) -> f64 {
        self.mantissa.ln() + self.exponent as f64 * std::f64::consts::LN_2 + self.extra
    }
}

/// Σ of a short slice with four independent partial sums (shorter dependency chains than a
/// left-to-right sum; the order is fixed, so the result is deterministic).
#[inline(always)]
fn sum(v: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let chunks = v.chunks_exact(4);
    let rest = chunks.remainder();
    for c in chunks {
        acc[0] += c[0];
        acc[1] += c[1];
        acc[2] += c[2];
        acc[3] += c[3];
    }
    let mut tail = 0.0;
    for x in rest {
        tail += x;
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// Σ_i a_i b_i, four partial sums as in [`sum`].
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let ca = a.chunks_exact(4);
    let cb = b.chunks_exact(4);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        acc[0] += x[0] * y[0];
        acc[1] += x[1] * y[1];
        acc[2] += x[2] * y[2];
        acc[3] += x[3] * y[3];
    }
    let mut tail = 0.0;
    for (x, y) in ra.iter().zip(rb) {
        tail += x * y;
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// Writes ℓ̃_t = exp(log ℓ_t − shift) into `out`.
#[inline(always)]
fn shifted_likelihoods(log_lik: &[f64], shift: f64, out: &mut [f64]) {
    for (l, &x) in out.iter_mut().zip(log_lik) {
        *l = exp_neg(x - shift);
    }
}

/// Runs the structured forward–backward recursion on one trajectory's tables.
///
/// The backward pass runs on the stored forward messages alone. With
/// m_{t-1}(o) = α_{t-1}(o,0) + α_{t-1}(o,1) and s_t = Σ_o m_{t-1}(o) β_t(o) (the terminating mass),
/// the two terms of the backward recursion of the module docs are
///
/// ```text
/// (1 − β_t(o)) ℓ̃_t(o) B_t(o) / c_t      = γ_t(o,0) / m_{t-1}(o)
/// β_t(o) Σ_o' η_t(o') ℓ̃_t(o') B_t(o') / c_t = β_t(o) Σ_o' γ_t(o',1) / s_t
/// ```
///
/// because α_t(o,0) = m_{t-1}(o)(1 − β_t(o)) ℓ̃_t(o)/c_t and α_t(o,1) = s_t η_t(o) ℓ̃_t(o)/c_t. So
/// B_{t-1}(o) = γ_t(o,0)/m_{t-1}(o) + β_t(o) Σ_o' γ_t(o',1)/s_t needs neither the likelihoods
/// (no second exponential) nor the activation table. Where m_{t-1}(o) = 0, γ_{t-1}(o,·) = 0
/// whatever B_{t-1}(o) is, and it is set to 0; where s_t = 0, every o has m_{t-1}(o) = 0 or
/// β_t(o) = 0, and the second term is 0.
///
/// Memory: the posterior table (T × 2K) holds the forward messages and is overwritten with γ;
/// besides it only s_t (one number per step) is kept.
///
/// The function is compiled for AVX-512, AVX2 + FMA and the baseline, and the best version for
/// the running CPU is chosen at run time (the `multiversion` crate); every version does the same
/// operations in the same order, so results do not depend on the CPU's vector width.
#[allow(unsafe_code)]
#[multiversion::multiversion(targets(
    "x86_64+avx512f+avx512dq+avx512vl+avx2+fma",
    "x86_64+avx2+fma"
))]
pub fn forward_backward(tables: TablesRef<'_>) -> Result<Posterior, InferenceError> {
    let (t_len, k) = (tables.steps, tables.options);
    if t_len == 0 {
        return Err(InferenceError::Shape {
            message: "a trajectory with no steps has no posterior".into(),
        });
    }
    // Every row is written once by the forward pass, so the table is filled by appending rows
    // (no zero-initialisation pass over T × 2K values).
    let mut gamma: Vec<f64> = Vec::with_capacity(t_len * 2 * k);
    let mut terminating = vec![0.0; t_len];
    let mut lt = vec![0.0; k];
    let mut mass = vec![0.0; k];
    let mut row = vec![0.0; 2 * k];
    let mut log_scale = LogProduct::default();
    let mut shift_sum = 0.0;

    let rows = tables
        .log_lik
        .chunks_exact(k)
        .zip(tables.activation.chunks_exact(k))
        .zip(tables.termination.chunks_exact(k));
    for (t, ((ll, eta), beta)) in rows.enumerate() {
        let shift = ll.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if shift == f64::NEG_INFINITY {
            return Err(InferenceError::ZeroLikelihood {
                trajectory: 0,
                step: t,
            });
        }
        shifted_likelihoods(ll, shift, &mut lt);
        let (stay, switch) = row.split_at_mut(k);
        let c = if t == 0 {
            stay.fill(0.0);
            let (switch, eta, lt) = (&mut switch[..k], &eta[..k], &lt[..k]);
            for o in 0..k {
                switch[o] = eta[o] * lt[o];
            }
            sum(switch)
        } else {
            let prev = &gamma[(t - 1) * 2 * k..t * 2 * k];
            let (prev_stay, prev_switch) = prev.split_at(k);
            let (mass, prev_stay, prev_switch) =
                (&mut mass[..k], &prev_stay[..k], &prev_switch[..k]);
            let (stay, switch, eta, beta, lt) = (
                &mut stay[..k],
                &mut switch[..k],
                &eta[..k],
                &beta[..k],
                &lt[..k],
            );
            for o in 0..k {
                mass[o] = prev_stay[o] + prev_switch[o];
            }
            let s = dot(mass, beta);
            terminating[t] = s;
            for o in 0..k {
                stay[o] = mass[o] * (1.0 - beta[o]) * lt[o];
                switch[o] = s * eta[o] * lt[o];
            }
            sum(stay) + sum(switch)
        };
        if !(c > 0.0 && c.is_finite()) {
            return Err(InferenceError::ZeroLikelihood {
                trajectory: 0,
                step: t,
            });
        }
        let inv = 1.0 / c;
        gamma.extend(row.iter().map(|v| v * inv));
        log_scale.push(c);
        shift_sum += shift;
    }
    let log_likelihood = log_scale.ln() + shift_sum;

    // Backward pass on the forward messages, overwriting them with γ.
    let mut b = vec![1.0; k];
    for t in (0..t_len).rev() {
        let (done, rest) = gamma.split_at_mut(t * 2 * k);
        let (stay, switch) = rest[..2 * k].split_at_mut(k);
        let (stay, switch, bk) = (&mut stay[..k], &mut switch[..k], &b[..k]);
        for o in 0..k {
            stay[o] *= bk[o];
            switch[o] *= bk[o];
        }
        if t == 0 {
            break;
        }
        let switched = sum(switch);
        let (prev_stay, prev_switch) = done[(t - 1) * 2 * k..].split_at(k);
        let beta = &tables.termination[t * k..(t + 1) * k];
        let s = terminating[t];
        let leave = if s > 0.0 { switched / s } else { 0.0 };
        let (bk, prev_stay, prev_switch, beta) =
            (&mut b[..k], &prev_stay[..k], &prev_switch[..k], &beta[..k]);
        for o in 0..k {
            let m = prev_stay[o] + prev_switch[o];
            bk[o] = if m > 0.0 {
                stay[o] / m + beta[o] * leave
            } else {
                0.0
            };
        }
    }

    Ok(Posterior {
        steps: t_len,
        options: k,
        gamma,
        log_likelihood,
    })
}
