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
//! messages, so the posterior table is the only T·K-sized allocation.
//!
//! The recursion is written once over a four-lane vector type (four options per vector operation) and runs as
//! AVX2 + FMA code where the CPU has it, as portable code elsewhere; both perform the same IEEE
//! operations and give the same bits. Instead of dividing by c_t, each step scales by the power of
//! two g_t = 2^-e_t nearest below 1/c_t (exact, no division on the recursion's critical path):
//! the identities above hold for any per-step scale, and log p(τ) = Σ_t e_t ln 2 + ln(c_T g_T) +
//! Σ_t max_o log ℓ_t(o).

use crate::em::lanes::{Lanes, Portable, exp_neg};
use crate::em::tables::TablesRef;
use crate::error::InferenceError;

/// The posterior γ_t(o, b) = p(o_t, b_t | τ) of one trajectory and its log-likelihood.
///
/// A posterior can be reused: [`forward_backward_into`] overwrites it and keeps its allocations,
/// which is what the EM loop does from one iteration to the next.
#[derive(Debug, Clone, Default)]
pub struct Posterior {
    steps: usize,
    options: usize,
    /// `[t * 2K + b * K + o]`.
    gamma: Vec<f64>,
    log_likelihood: f64,
    /// Per-step scratch of the recursion (s_t and g_{t-1}); not part of the posterior.
    scratch: Vec<[f64; 2]>,
}

/// Two posteriors are equal when their steps, options, γ and log-likelihood are.
impl PartialEq for Posterior {
    fn eq(&self, other: &Self) -> bool {
        self.steps == other.steps
            && self.options == other.options
            && self.gamma == other.gamma
            && self.log_likelihood == other.log_likelihood
    }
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

const W: usize = 4;
const EXPONENT_BITS: u64 = 0x7ff << 52;

/// g = 2^-e and e for the binary exponent e of a positive normal c, so that g·c ∈ [1, 2).
#[inline(always)]
fn pow2_scale(c: f64) -> (f64, i64) {
    let bits = c.to_bits() & EXPONENT_BITS;
    (
        f64::from_bits((2046u64 << 52) - bits),
        (bits >> 52) as i64 - 1023,
    )
}

/// max_o v[o] (the tail padded with −∞).
#[inline(always)]
fn max_of<L: Lanes, const TAIL: bool>(v: &[f64]) -> f64 {
    let (head, tail) = v.as_chunks::<W>();
    let mut acc = L::splat(f64::NEG_INFINITY);
    for c in head {
        acc = acc.max(L::load(c));
    }
    if TAIL {
        acc = acc.max(L::load_partial(tail, f64::NEG_INFINITY));
    }
    acc.hmax(f64::NEG_INFINITY)
}

/// Runs the structured forward–backward recursion on one trajectory's tables.
///
/// See [`forward_backward_into`], which this calls with a new [`Posterior`].
pub fn forward_backward(tables: TablesRef<'_>) -> Result<Posterior, InferenceError> {
    let mut posterior = Posterior::default();
    forward_backward_into(tables, &mut posterior)?;
    Ok(posterior)
}

/// Runs the structured forward–backward recursion (Eqs. 8–12) on one trajectory's tables,
/// overwriting `out` and reusing its allocations.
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
/// Storage: row t holds α̂_t(o,0) and η_t(o) ℓ̃_t(o) (the switch slot before its factor s_t, so
/// that the step needs one pass over its options); the scale g_{t-1} of the previous row is
/// applied when the row is read. Memory: the posterior table (T × 2K) and two numbers per step.
#[allow(unsafe_code)]
pub fn forward_backward_into(
    tables: TablesRef<'_>,
    out: &mut Posterior,
) -> Result<(), InferenceError> {
    #[cfg(target_arch = "x86_64")]
    if crate::em::lanes::has_avx2() {
        #[target_feature(enable = "avx2,fma")]
        fn avx2(tables: TablesRef<'_>, out: &mut Posterior) -> Result<(), InferenceError> {
            if tables.options.is_multiple_of(W) {
                kernel::<crate::em::lanes::Avx2, false>(tables, out)
            } else {
                kernel::<crate::em::lanes::Avx2, true>(tables, out)
            }
        }
        // SAFETY: the CPU has AVX2 and FMA (detected above).
        return unsafe { avx2(tables, out) };
    }
    forward_backward_portable(tables, out)
}

/// [`forward_backward_into`] with the portable lanes whatever the CPU (the reference the AVX2
/// version is tested against bit for bit).
#[doc(hidden)]
pub fn forward_backward_portable(
    tables: TablesRef<'_>,
    out: &mut Posterior,
) -> Result<(), InferenceError> {
    if tables.options.is_multiple_of(W) {
        kernel::<Portable, false>(tables, out)
    } else {
        kernel::<Portable, true>(tables, out)
    }
}

/// The broadcast factors of one forward step: the likelihood shift, 1, and the scales g_{t-1}
/// and s_{t-1} g_{t-1} of the previous row's stay and switch slots.
struct ForwardStep<L> {
    shift: L,
    one: L,
    g: L,
    sg: L,
}

impl<L: Lanes> ForwardStep<L> {
    /// One group of four options of a forward step: from ℓ_t, η_t, β_t and the previous row's
    /// two slots, (α̂_t(o, 0), η_t ℓ̃_t); adds them and m β_t to `sums`.
    #[inline(always)]
    fn group(&self, [ll, eta, beta, ps, pw]: [L; 5], sums: &mut [L; 3]) -> (L, L) {
        let l = exp_neg(ll.sub(self.shift));
        let m = ps.mul(self.g).add(pw.mul(self.sg));
        let stay = m.mul(self.one.sub(beta).mul(l));
        let switch = eta.mul(l);
        sums[0] = sums[0].add(stay);
        sums[1] = sums[1].add(switch);
        sums[2] = sums[2].add(m.mul(beta));
        (stay, switch)
    }
}

/// One group of four options of a backward step: B_{t-1} from γ_t(·, 0) in `q`, then
/// (γ_{t-1}(·, 0), γ_{t-1}(·, 1)) from the row's two slots (the switch slot times s_{t-1});
/// Σ γ_{t-1}(·, 1) is added to `acc`.
#[inline(always)]
fn backward_group<L: Lanes>([ps, pw, q, beta]: [L; 4], leave: L, s_prev: L, acc: &mut L) -> (L, L) {
    let switch = pw.mul(s_prev);
    let m = ps.add(switch);
    let b = q.div(m).add(beta.mul(leave)).where_positive(m);
    let (g0, g1) = (ps.mul(b), switch.mul(b));
    *acc = acc.add(g1);
    (g0, g1)
}

/// The recursion over lanes `L`; `TAIL` is whether K is not a multiple of the lane count. The
/// last K mod 4 options then run as one more lane group padded with options that cannot occur
/// (log-likelihood −∞, activation, termination and mass 0), which add exact zeros to every sum.
#[inline(always)]
fn kernel<L: Lanes, const TAIL: bool>(
    tables: TablesRef<'_>,
    out: &mut Posterior,
) -> Result<(), InferenceError> {
    let (t_len, k) = (tables.steps, tables.options);
    if t_len == 0 {
        return Err(InferenceError::Shape {
            message: "a trajectory with no steps has no posterior".into(),
        });
    }
    out.steps = t_len;
    out.options = k;
    if out.gamma.len() != t_len * 2 * k {
        out.gamma.clear();
        out.gamma.resize(t_len * 2 * k, 0.0);
    }
    out.scratch.clear();
    out.scratch.resize(t_len, [0.0; 2]);
    let (gamma, scratch) = (&mut out.gamma, &mut out.scratch);
    // Zeros: the "previous row" of step 0, later γ_t(·, 0) of the backward pass.
    let mut q = vec![0.0; k];
    let mut exponent: i64 = 0;
    let mut shift_sum = 0.0;
    let mut c = 0.0;
    // g_{t-1} and s_{t-1} g_{t-1}: the factors of the previous row's two slots.
    let (mut g_prev, mut sg_prev) = (0.0, 0.0);
    let mut g = 1.0;
    for (t, scratch) in scratch.iter_mut().enumerate() {
        let r = t * k..(t + 1) * k;
        let (ll, eta, beta) = (
            &tables.log_lik[r.clone()],
            &tables.activation[r.clone()],
            &tables.termination[r],
        );
        let shift = max_of::<L, TAIL>(ll);
        if shift == f64::NEG_INFINITY {
            return Err(InferenceError::ZeroLikelihood {
                trajectory: 0,
                step: t,
            });
        }
        let (done, rest) = gamma.split_at_mut(t * 2 * k);
        let (ps, pw) = if t == 0 {
            (&q[..], &q[..])
        } else {
            done[(t - 1) * 2 * k..].split_at(k)
        };
        let (st, sw) = rest[..2 * k].split_at_mut(k);
        let (ll_h, ll_t) = ll.as_chunks::<W>();
        let n = ll_h.len();
        let (eta_h, eta_t) = eta.as_chunks::<W>();
        let (beta_h, beta_t) = beta.as_chunks::<W>();
        let (ps_h, ps_t) = ps.as_chunks::<W>();
        let (pw_h, pw_t) = pw.as_chunks::<W>();
        let (st_h, st_t) = st.as_chunks_mut::<W>();
        let (sw_h, sw_t) = sw.as_chunks_mut::<W>();
        let (eta_h, beta_h, ps_h, pw_h, st_h, sw_h) = (
            &eta_h[..n],
            &beta_h[..n],
            &ps_h[..n],
            &pw_h[..n],
            &mut st_h[..n],
            &mut sw_h[..n],
        );
        let f = ForwardStep {
            shift: L::splat(shift),
            one: L::splat(1.0),
            g: L::splat(g_prev),
            sg: L::splat(sg_prev),
        };
        let mut sums = [L::splat(0.0); 3];
        for i in 0..n {
            let inputs = [
                L::load(&ll_h[i]),
                L::load(&eta_h[i]),
                L::load(&beta_h[i]),
                L::load(&ps_h[i]),
                L::load(&pw_h[i]),
            ];
            let (stay, switch) = f.group(inputs, &mut sums);
            stay.store(&mut st_h[i]);
            switch.store(&mut sw_h[i]);
        }
        if TAIL {
            let inputs = [
                L::load_partial(ll_t, f64::NEG_INFINITY),
                L::load_partial(eta_t, 0.0),
                L::load_partial(beta_t, 0.0),
                L::load_partial(ps_t, 0.0),
                L::load_partial(pw_t, 0.0),
            ];
            let (stay, switch) = f.group(inputs, &mut sums);
            stay.store_partial(st_t);
            switch.store_partial(sw_t);
        }
        let [a_stay, a_switch, a_s] = sums;
        // At t = 0 the mass is 0 and s = 1: α_1(o, 1) = η_1(o) ℓ̃_1(o).
        let s = if t == 0 { 1.0 } else { a_s.hsum(0.0) };
        c = a_stay.hsum(0.0) + s * a_switch.hsum(0.0);
        if !(c > 0.0 && c.is_finite()) {
            return Err(InferenceError::ZeroLikelihood {
                trajectory: 0,
                step: t,
            });
        }
        // A subnormal c has no exponent bits to read: scale it into the normal range first.
        let pre = if c < f64::MIN_POSITIVE {
            exponent -= 600;
            2f64.powi(600)
        } else {
            1.0
        };
        let (scale, e) = pow2_scale(c * pre);
        exponent += e;
        *scratch = [s, g_prev];
        g = scale * pre;
        g_prev = g;
        sg_prev = s * g;
        shift_sum += shift;
    }
    // c_T g_T ∈ [1, 2) is exact: g is a power of two.
    out.log_likelihood = (c * g).ln() + exponent as f64 * std::f64::consts::LN_2 + shift_sum;

    // Backward pass. γ_T = α̂_T / c_T; then for each earlier row, with γ_t(·, 0) in q:
    // B_{t-1}(o) = γ_t(o,0)/m(o) + β_t(o) Σ_o' γ_t(o',1) g_{t-1}/s_t, m(o) the row's
    // α̂_{t-1}(o,0) + s_{t-1} η ℓ̃, and γ_{t-1} = α̂_{t-1} B_{t-1}.
    let (gamma, scratch) = (&mut out.gamma, &out.scratch);
    let mut rows = gamma.chunks_exact_mut(2 * k).rev();
    let mut switched = {
        let last = rows.next().unwrap_or_else(|| unreachable!("T ≥ 1"));
        let inv_c = 1.0 / c;
        let s_last = scratch[t_len - 1][0];
        let (st, sw) = last.split_at_mut(k);
        for (v, q) in st.iter_mut().zip(q.iter_mut()) {
            *v *= inv_c;
            *q = *v;
        }
        let mut total = 0.0;
        for v in sw.iter_mut() {
            *v *= s_last * inv_c;
            total += *v;
        }
        total
    };
    let steps = rows
        .zip(tables.termination.chunks_exact(k).rev())
        .zip(scratch.iter().rev().zip(scratch.iter().rev().skip(1)));
    for ((row, beta), (&[s, g_prev], &[s_prev, _])) in steps {
        // Σ_o' γ_t(o',1) g_{t-1} / s_t, divided rather than multiplied by a stored 1/s_t: s_t can
        // be subnormal (a termination of 1e-310), and its reciprocal would overflow to ∞.
        let leave = if s > 0.0 { switched / s * g_prev } else { 0.0 };
        let (ps, pw) = row.split_at_mut(k);
        let (ps_h, ps_t) = ps.as_chunks_mut::<W>();
        let n = ps_h.len();
        let (pw_h, pw_t) = pw.as_chunks_mut::<W>();
        let (q_h, q_t) = q.as_chunks_mut::<W>();
        let (beta_h, beta_t) = beta.as_chunks::<W>();
        let (pw_h, q_h, beta_h) = (&mut pw_h[..n], &mut q_h[..n], &beta_h[..n]);
        let (vl, vsp) = (L::splat(leave), L::splat(s_prev));
        let mut acc = L::splat(0.0);
        for i in 0..n {
            let inputs = [
                L::load(&ps_h[i]),
                L::load(&pw_h[i]),
                L::load(&q_h[i]),
                L::load(&beta_h[i]),
            ];
            let (g0, g1) = backward_group(inputs, vl, vsp, &mut acc);
            g0.store(&mut ps_h[i]);
            g1.store(&mut pw_h[i]);
            g0.store(&mut q_h[i]);
        }
        if TAIL {
            let inputs = [
                L::load_partial(ps_t, 0.0),
                L::load_partial(pw_t, 0.0),
                L::load_partial(q_t, 0.0),
                L::load_partial(beta_t, 0.0),
            ];
            let (g0, g1) = backward_group(inputs, vl, vsp, &mut acc);
            g0.store_partial(ps_t);
            g1.store_partial(pw_t);
            g0.store_partial(q_t);
        }
        switched = acc.hsum(0.0);
    }
    Ok(())
}
