//! The structured, scaled forward–backward recursion of the option HMM (Sect. 2.2.1, Eqs. 8–12;
//! `docs/algorithms.md#e-step`) in O(T·K).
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
//! two g_t = 2^-e_t, e_t the binary exponent of c_t, so that c_t · g_t ∈ [1, 2): the smallest
//! power of two at or above 1/c_t, read from c_t's exponent bits (exact, no division on the
//! recursion's critical path; `docs/algorithms.md#e-step-scaling`). The identities above hold for
//! any per-step scale, and log p(τ) = Σ_t e_t ln 2 + ln(c_T g_T) + Σ_t max_o log ℓ_t(o). A
//! subnormal c_t, whose exponent bits give no such power of two, is first multiplied by 2^64
//! together with its row, and 64 is subtracted from that step's e_t
//! (`docs/algorithms.md#subnormal-rescue`).
//!
//! Row 0 of the termination table is never read: there is no termination decision before the
//! first step (b_1 = 1), so step 0 uses β = 0 in its place, and whatever the table holds there
//! (even NaN) cannot change the result.

use crate::em::lanes::{Lanes, Portable, exp_neg};
use crate::error::InferenceError;
use crate::tables::TablesRef;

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

    /// Sizes the posterior for `steps × options` as the kernel does (γ keeps its allocation when
    /// its length is already right; every entry is then overwritten by the caller): the batch
    /// kernel's way in (`crate::em::batch`).
    pub(crate) fn reset(&mut self, steps: usize, options: usize) {
        self.steps = steps;
        self.options = options;
        if self.gamma.len() != 2 * steps * options {
            self.gamma.clear();
            self.gamma.resize(2 * steps * options, 0.0);
        }
        self.scratch.clear();
        self.scratch.resize(steps, [0.0; 2]);
    }

    /// γ and the per-step factors (s_t, r_t) for the batch kernel to fill.
    pub(crate) fn parts_mut(&mut self) -> (&mut [f64], &mut [[f64; 2]]) {
        (&mut self.gamma, &mut self.scratch)
    }

    /// The kernel's per-step factors after a pass: s_t (the terminating mass before step t,
    /// scaled) and r_t (the scale of row t − 1 the backward pass uses, 0 where s_t = 0), as
    /// `docs/algorithms.md#e-step-scaling` defines them. Exposed for the tests that compare
    /// kernels bit for bit.
    #[doc(hidden)]
    pub fn scales(&self) -> &[[f64; 2]] {
        &self.scratch
    }

    /// Sets log p(τ) (the batch kernel's way out).
    pub(crate) fn set_log_likelihood(&mut self, log_likelihood: f64) {
        self.log_likelihood = log_likelihood;
    }
}

const W: usize = 4;
/// 2^64: the factor that brings a subnormal normaliser c_t into the normal range.
pub(crate) const RESCUE: f64 = 18_446_744_073_709_551_616.0;
/// log₂ of [`RESCUE`].
pub(crate) const RESCUE_EXPONENT: i64 = 64;
/// How many steps [`prepare`] runs ahead of the recursion: enough for the exponentials of a
/// step to be done when the recursion reaches it.
const LOOKAHEAD: usize = 4;

/// The binary exponent e of a positive finite c, −1023 for a subnormal c: the exponent of the
/// scale 2^−e that [`Lanes::exponent_scale`] computes from the same bits.
#[inline(always)]
fn binary_exponent(c: f64) -> i64 {
    ((c.to_bits() >> 52) & 0x7ff) as i64 - 1023
}

/// The first n four-option groups of a row and the rest (the last K mod 4 options).
#[inline(always)]
fn split_groups(row: &[f64], n: usize) -> (&[[f64; W]], &[f64]) {
    let (head, tail) = row.as_chunks::<W>();
    (&head[..n], tail)
}

/// [`split_groups`] of a mutable row.
#[inline(always)]
fn split_groups_mut(row: &mut [f64], n: usize) -> (&mut [[f64; W]], &mut [f64]) {
    let (head, tail) = row.as_chunks_mut::<W>();
    (&mut head[..n], tail)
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
/// (1 − β_t(o)) ℓ̃_t(o) B_t(o) / c_t          = [α_t(o,0) / m_{t-1}(o)] B_t(o)
/// β_t(o) Σ_o' η_t(o') ℓ̃_t(o') B_t(o') / c_t  = β_t(o) Σ_o' η_t(o') ℓ̃_t(o') B_t(o') / c_t
/// ```
///
/// because α_t(o,0) = m_{t-1}(o)(1 − β_t(o)) ℓ̃_t(o)/c_t: B_{t-1} needs neither the likelihoods
/// (no second exponential) nor the activation table, only the stored row, its predecessor and
/// the sum Σ_o' η ℓ̃ B_t of the step after, which the pass carries (no division by s_t, which
/// can be subnormal). Where m_{t-1}(o) = 0, γ_{t-1}(o,·) = 0 whatever B_{t-1}(o) is, and it is set
/// to 0; where s_t = 0, every o has m_{t-1}(o) = 0 or β_t(o) = 0, and the second term is dropped.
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

/// Step t's likelihood terms, which do not depend on the recursion and so run [`LOOKAHEAD`]
/// steps ahead of it (the exponentials are most of the work; the recursion's critical path does not wait for
/// them): ℓ̃_t = exp(ℓ_t − max_o ℓ_t), (1 − β_t) ℓ̃_t written into the row's stay slot and η_t ℓ̃_t
/// into its switch slot. Returns max_o ℓ_t and Σ_o η_t ℓ̃_t in every lane, `None` if every
/// log-likelihood is −∞.
#[inline(always)]
fn prepare<L: Lanes, const TAIL: bool>(
    [ll, eta, beta]: [&[f64]; 3],
    row: &mut [f64],
    n: usize,
) -> Option<(L, L)> {
    let (ll_h, ll_t) = split_groups(ll, n);
    let mut top = L::splat(f64::NEG_INFINITY);
    for v in ll_h {
        top = top.max(L::load(v));
    }
    if TAIL {
        top = top.max(L::load_partial(ll_t, f64::NEG_INFINITY));
    }
    let shift = top.max_all();
    if shift.first() == f64::NEG_INFINITY {
        return None;
    }
    let (eta_h, eta_t) = split_groups(eta, n);
    let (beta_h, beta_t) = split_groups(beta, n);
    let (keep, switch) = row.split_at_mut(ll.len());
    let (keep_h, keep_t) = split_groups_mut(keep, n);
    let (switch_h, switch_t) = split_groups_mut(switch, n);
    let mut total = L::splat(0.0);
    for i in 0..n {
        let l = exp_neg(L::load(&ll_h[i]).sub(shift));
        let (k, q) = likelihood_terms(l, L::load(&eta_h[i]), L::load(&beta_h[i]));
        k.store(&mut keep_h[i]);
        q.store(&mut switch_h[i]);
        total = total.add(q);
    }
    if TAIL {
        let l = exp_neg(L::load_partial(ll_t, f64::NEG_INFINITY).sub(shift));
        let (k, q) = likelihood_terms(l, L::load_partial(eta_t, 0.0), L::load_partial(beta_t, 0.0));
        k.store_partial(keep_t);
        q.store_partial(switch_t);
        total = total.add(q);
    }
    Some((shift, total.sum_all()))
}

/// (1 − β) ℓ̃ and η ℓ̃ of one group. (A function, not a closure: closures are not inlined into
/// the `target_feature` caller and would run as scalar calls.)
#[inline(always)]
pub(crate) fn likelihood_terms<L: Lanes>(l: L, eta: L, beta: L) -> (L, L) {
    (L::splat(1.0).sub(beta).mul(l), eta.mul(l))
}

/// What [`prepare`] leaves for the recursion: the step's shift and Σ η ℓ̃, or a shift of −∞
/// for a step whose log-likelihoods are all −∞.
#[inline(always)]
fn prepared<L: Lanes>(p: Option<(L, L)>) -> [f64; 2] {
    match p {
        Some((shift, total)) => [shift.first(), total.first()],
        None => [f64::NEG_INFINITY, 0.0],
    }
}

/// The factors of one forward step: the previous row's terminating mass s_{t-1} and scale
/// g_{t-1}, and Σ_o η_t ℓ̃_t.
pub(crate) struct ForwardStep<L> {
    pub(crate) s: L,
    pub(crate) g: L,
    pub(crate) switch_total: L,
}

impl<L: Lanes> ForwardStep<L> {
    /// One group of [`ForwardStep::row`]: stores nothing, returns α̂_t(·,0).
    #[inline(always)]
    pub(crate) fn group(&self, [keep, beta, ps, pw]: [L; 4], sums: &mut [L; 2]) -> L {
        let u = pw.mul_add(self.s, ps);
        let w = beta.mul_add(self.switch_total, keep);
        sums[0] = u.mul_add(w, sums[0]);
        sums[1] = u.mul_add(beta, sums[1]);
        u.mul(keep).mul(self.g)
    }

    /// One forward step on a prepared row (Eqs. 9–10): with u = α̂_{t-1}(·,0) + s_{t-1} η ℓ̃ the
    /// previous row's mass before its scale (m_{t-1} = g_{t-1} u), overwrites the stay slot
    /// (1 − β_t) ℓ̃_t with α̂_t(·,0) = m_{t-1} (1 − β_t) ℓ̃_t and returns Σ_o u (1 − β_t + β_t Σ η ℓ̃)
    /// and Σ_o u β_t: c_t and s_t before their factor g_{t-1}. The scale is kept out of the sums
    /// so that they need not wait for it.
    #[inline(always)]
    fn row<const TAIL: bool>(
        &self,
        beta: &[f64],
        prev: &[f64],
        row: &mut [f64],
        n: usize,
    ) -> [L; 2] {
        let k = beta.len();
        let (beta_h, beta_t) = split_groups(beta, n);
        let (ps, pw) = prev.split_at(k);
        let (ps_h, ps_t) = split_groups(ps, n);
        let (pw_h, pw_t) = split_groups(pw, n);
        let (stay_h, stay_t) = split_groups_mut(&mut row[..k], n);
        let mut sums = [L::splat(0.0); 2];
        for i in 0..n {
            let inputs = [
                L::load(&stay_h[i]),
                L::load(&beta_h[i]),
                L::load(&ps_h[i]),
                L::load(&pw_h[i]),
            ];
            self.group(inputs, &mut sums).store(&mut stay_h[i]);
        }
        if TAIL {
            let inputs = [
                L::load_partial(stay_t, 0.0),
                L::load_partial(beta_t, 0.0),
                L::load_partial(ps_t, 0.0),
                L::load_partial(pw_t, 0.0),
            ];
            self.group(inputs, &mut sums).store_partial(stay_t);
        }
        sums
    }
}

/// The posterior of one group of a row from its backward factor b = B_t(o) (the scaled
/// backward message): γ(·,0) = α̂(·,0) b and γ(·,1) = s η ℓ̃ b; adds η ℓ̃ b to `acc`.
#[inline(always)]
pub(crate) fn posterior_group<L: Lanes>(ps: L, pw: L, s: L, b: L, acc: &mut L) -> (L, L) {
    *acc = pw.mul_add(b, *acc);
    (ps.mul(b), pw.mul(s).mul(b))
}

/// One group of a backward step on row t−1: from the next row's α̂_t(·,0) and B_t (`ps_next`,
/// `b_next`) and `total` = Σ_o η_t ℓ̃_t B_t, B_{t-1} = α̂_t(·,0)/m_{t-1} · B_t + β_t r_t total
/// (r_t = g_{t-1}: the second term is β_t Σ_o γ_t(o,1) g_{t-1} / s_t), 0 where m_{t-1} = 0.
/// Only the last fused multiply–add waits for `total`.
#[inline(always)]
pub(crate) fn backward_factor<L: Lanes>(
    [ps, pw, beta, ps_next, b_next]: [L; 5],
    s: L,
    r: L,
    total: L,
) -> L {
    let m = pw.mul_add(s, ps);
    let carried = ps_next.div(m).mul(b_next);
    beta.mul(r).mul_add(total, carried).where_positive(m)
}

/// The recursion over lanes `L`; `TAIL` is whether K is not a multiple of the lane count. The
/// last K mod 4 options then run as one more lane group padded with options that cannot occur
/// (log-likelihood −∞, activation, termination and mass 0), which add exact zeros to every sum.
///
/// What step t + 1 waits for is kept short: the exponentials of later steps are computed while
/// step t's sums are reduced ([`prepare`] runs [`LOOKAHEAD`] steps ahead), the horizontal sums
/// leave their total in every lane ([`Lanes::sum_all`]), the scale g_t is read from c_t's
/// exponent bits in the vector unit ([`Lanes::exponent_scale`]) and multiplies the sums after
/// their reduction.
/// The backward pass divides nothing on its path: it carries Σ_o η_t ℓ̃_t B_t.
#[inline(always)]
fn kernel<L: Lanes, const TAIL: bool>(
    tables: TablesRef<'_>,
    out: &mut Posterior,
) -> Result<(), InferenceError> {
    tables.check_shape("posterior")?;
    let (t_len, k) = (tables.steps, tables.options);
    let cells = t_len * k;
    out.steps = t_len;
    out.options = k;
    if out.gamma.len() != 2 * cells {
        out.gamma.clear();
        out.gamma.resize(2 * cells, 0.0);
    }
    out.scratch.clear();
    out.scratch.resize(t_len, [0.0; 2]);
    let n = k / W;
    let zero_likelihood = |step| InferenceError::ZeroLikelihood {
        trajectory: 0,
        step,
    };
    // The "previous row" of step 0 (zeros), later B_t and α̂_t(·, 0) of the backward pass.
    let mut buffer = vec![0.0; 2 * k];
    // Step 0's terminations: there is no decision before the first step (b_1 = 1), so the table's
    // row 0 is never read and step 0 sees β = 0 (its previous mass is 0 anyway).
    let no_termination = vec![0.0; k];
    let mut exponent: i64 = 0;
    let mut shift_sum = 0.0;
    let mut c = 0.0;
    let one = L::splat(1.0);
    let mut g_v = L::splat(0.0);
    {
        let table_row = |t: usize| {
            let r = t * k..(t + 1) * k;
            let beta = if t == 0 {
                &no_termination[..]
            } else {
                &tables.termination[r.clone()]
            };
            [&tables.log_lik[r.clone()], &tables.activation[r], beta]
        };
        // Rows are prepared LOOKAHEAD steps ahead of the recursion; scratch[t] holds step t's
        // shift and Σ η ℓ̃ from its preparation until the recursion replaces them by s_t and r_t.
        for (t, (row, slot)) in out
            .gamma
            .chunks_exact_mut(2 * k)
            .zip(out.scratch.iter_mut())
            .take(LOOKAHEAD)
            .enumerate()
        {
            *slot = prepared(prepare::<L, TAIL>(table_row(t), row, n));
        }
        // s_{t-1} and g_{t-1} (any at t = 0, whose previous row is zeros).
        let mut s_v = one;
        for t in 0..t_len {
            let (done, rest) = out.gamma.split_at_mut(t * 2 * k);
            let prev = if t == 0 {
                &buffer[..]
            } else {
                &done[(t - 1) * 2 * k..]
            };
            let (row, later) = rest.split_at_mut(2 * k);
            // Step t + LOOKAHEAD's exponentials first: they are independent of the recursion,
            // and step t's short critical path, which follows them, then overlaps with the
            // next iteration's exponentials (the reorder buffer does not hold a whole step).
            let ahead = t + LOOKAHEAD;
            if ahead < t_len {
                let row = &mut later[(LOOKAHEAD - 1) * 2 * k..LOOKAHEAD * 2 * k];
                out.scratch[ahead] = prepared(prepare::<L, TAIL>(table_row(ahead), row, n));
            }
            let [shift, switch_total] = out.scratch[t];
            // A step whose log-likelihoods are all −∞ is reported when the recursion reaches
            // it, so that the first failing step is the one reported.
            if shift == f64::NEG_INFINITY {
                return Err(zero_likelihood(t));
            }
            let switch_total = L::splat(switch_total);
            let f = ForwardStep {
                s: s_v,
                g: g_v,
                switch_total,
            };
            let [c_sum, s_sum] = f.row::<TAIL>(table_row(t)[2], prev, row, n);
            // At t = 0 the mass is 0 and s = 1: α_1(o, 1) = η_1(o) ℓ̃_1(o).
            let mut c_v = if t == 0 {
                s_v = one;
                switch_total
            } else {
                s_v = s_sum.sum_all().mul(g_v);
                c_sum.sum_all().mul(g_v)
            };
            c = c_v.first();
            if !(c > 0.0 && c < f64::INFINITY) {
                return Err(zero_likelihood(t));
            }
            // g_{t-1}, the scale step t applied to the previous row.
            let mut g_prev = g_v.first();
            if c < f64::MIN_POSITIVE {
                // A subnormal c_t (the only mass that explains the step sits on options about
                // e^-708 less likely than the best): no single power of two brings it to [1, 2),
                // and B_t ≈ 1/α̂_t would overflow. Rescale step t as if g_{t-1} had been 2^64
                // larger: the row's α̂_t(·,0), s_t and c_t times 2^64 (exact), r_t with them.
                let up = L::splat(RESCUE);
                for v in row[..k].iter_mut() {
                    *v *= RESCUE;
                }
                (s_v, c_v, g_prev) = (s_v.mul(up), c_v.mul(up), g_prev * RESCUE);
                c = c_v.first();
                exponent -= RESCUE_EXPONENT;
                if !g_prev.is_finite() {
                    return Err(zero_likelihood(t));
                }
            }
            let s = s_v.first();
            // r_t = g_{t-1} where the terminating mass is positive (the backward pass's
            // factor of Σ_o η_t ℓ̃_t B_t), 0 where it is 0.
            out.scratch[t] = [s, if s > 0.0 { g_prev } else { 0.0 }];
            g_v = c_v.exponent_scale();
            exponent += binary_exponent(c);
            shift_sum += shift;
        }
    }
    // c_T g_T is exact: g_T is a power of two.
    out.log_likelihood =
        (c * g_v.first()).ln() + exponent as f64 * std::f64::consts::LN_2 + shift_sum;

    // Backward pass. Row T: B_T = 1/c_T. Then for each earlier row t − 1, from B_t and α̂_t(·,0)
    // of row t (kept in `buffer` before row t is overwritten by γ_t) and total_t = Σ_o η ℓ̃ B_t:
    // B_{t-1} = α̂_t(·,0)/m_{t-1} · B_t + β_t r_t total_t and
    // γ_{t-1} = (α̂_{t-1}(·,0), s_{t-1} η ℓ̃) B_{t-1}.
    let (ps_next, b_next) = buffer.split_at_mut(k);
    let (psn_h, psn_t) = split_groups_mut(ps_next, n);
    let (bn_h, bn_t) = split_groups_mut(b_next, n);
    let mut rows = out
        .gamma
        .chunks_exact_mut(2 * k)
        .rev()
        .zip(out.scratch.iter().rev());
    let (mut total, mut r_next) = {
        let (last, &[s, r]) = rows.next().unwrap_or_else(|| unreachable!("T ≥ 1"));
        let (b, s) = (L::splat(1.0 / c), L::splat(s));
        let (st, sw) = last.split_at_mut(k);
        let (st_h, st_t) = split_groups_mut(st, n);
        let (sw_h, sw_t) = split_groups_mut(sw, n);
        let mut acc = L::splat(0.0);
        for i in 0..n {
            let ps = L::load(&st_h[i]);
            ps.store(&mut psn_h[i]);
            b.store(&mut bn_h[i]);
            let (g0, g1) = posterior_group(ps, L::load(&sw_h[i]), s, b, &mut acc);
            g0.store(&mut st_h[i]);
            g1.store(&mut sw_h[i]);
        }
        if TAIL {
            let ps = L::load_partial(st_t, 0.0);
            ps.store_partial(psn_t);
            b.store_partial(bn_t);
            let (g0, g1) = posterior_group(ps, L::load_partial(sw_t, 0.0), s, b, &mut acc);
            g0.store_partial(st_t);
            g1.store_partial(sw_t);
        }
        (acc.sum_all(), L::splat(r))
    };
    for ((row, &[s, r]), beta) in rows.zip(tables.termination.chunks_exact(k).rev()) {
        let s = L::splat(s);
        let (st, sw) = row.split_at_mut(k);
        let (st_h, st_t) = split_groups_mut(st, n);
        let (sw_h, sw_t) = split_groups_mut(sw, n);
        let (beta_h, beta_t) = split_groups(beta, n);
        let mut acc = L::splat(0.0);
        for i in 0..n {
            let (ps, pw) = (L::load(&st_h[i]), L::load(&sw_h[i]));
            let inputs = [
                ps,
                pw,
                L::load(&beta_h[i]),
                L::load(&psn_h[i]),
                L::load(&bn_h[i]),
            ];
            let b = backward_factor(inputs, s, r_next, total);
            ps.store(&mut psn_h[i]);
            b.store(&mut bn_h[i]);
            let (g0, g1) = posterior_group(ps, pw, s, b, &mut acc);
            g0.store(&mut st_h[i]);
            g1.store(&mut sw_h[i]);
        }
        if TAIL {
            let (ps, pw) = (L::load_partial(st_t, 0.0), L::load_partial(sw_t, 0.0));
            let inputs = [
                ps,
                pw,
                L::load_partial(beta_t, 0.0),
                L::load_partial(psn_t, 0.0),
                L::load_partial(bn_t, 0.0),
            ];
            let b = backward_factor(inputs, s, r_next, total);
            ps.store_partial(psn_t);
            b.store_partial(bn_t);
            let (g0, g1) = posterior_group(ps, pw, s, b, &mut acc);
            g0.store_partial(st_t);
            g1.store_partial(sw_t);
        }
        total = acc.sum_all();
        r_next = L::splat(r);
    }
    Ok(())
}
