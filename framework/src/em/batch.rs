//! The E-step over a batch: the structured forward–backward recursion of
//! [`forward_backward`](mod@crate::em::forward_backward) on up to four trajectories at once, one
//! trajectory per lane (`docs/algorithms.md#e-step-batch`).
//!
//! With few options the per-trajectory kernel waits on its own recursion: each step's sums need
//! the previous step's, and for K ≤ 4 one lane group is all the work of a step. Here lane j of
//! every vector holds trajectory j, and the K options of a step are a loop over vectors, so four
//! independent recursions share each instruction and the latency chain of one is the work of
//! four.
//!
//! **Bit-identical to the per-trajectory kernel.** Every lane performs exactly the IEEE
//! operations that the per-trajectory kernel performs for that trajectory, in the same order:
//! option o plays the part of lane o mod 4 of the per-trajectory kernel's lane group o / 4, its
//! horizontal sums and maxima become sums and maxima over four accumulators in the same fixed
//! order, and the step functions themselves (the forward group, the backward factor, the
//! posterior of a group, the likelihood terms and the exponential) are the per-trajectory
//! kernel's. The
//! options that pad a partial lane group there add exact zeros, so they are simply left out here.
//!
//! **Prefetch.** For K < 4, while a batch runs its forward pass it asks the cache for the next
//! batch's tables, a share of their lines per step: a batch's twelve table streams are too short
//! for the hardware prefetcher to learn.
//!
//! **Unequal lengths.** The lanes run in lock step to the longest trajectory of the batch; a lane
//! whose trajectory has ended reads a harmless made-up step (log-likelihood 0, activation 1,
//! termination 0), whose results are never used, and its backward pass starts at its own last
//! step. A trajectory that the batch cannot run (a step of zero likelihood, a table of the wrong
//! shape, K above [`BATCH_MAX_OPTIONS`]) is left to the per-trajectory kernel, which reports the
//! error exactly as it would alone.

use crate::em::forward_backward::{
    ForwardStep, Posterior, RESCUE, RESCUE_EXPONENT, backward_factor, forward_backward_into,
    forward_backward_portable, likelihood_terms, posterior_group,
};
use crate::em::lanes::{Lanes, Portable, exp_neg};
use crate::error::InferenceError;
use crate::tables::TablesRef;

/// Trajectories advanced together: one per lane.
pub const BATCH_LANES: usize = 4;
/// The most options the batch kernel runs itself; a batch of more options runs the per-trajectory
/// kernel on each trajectory (the same bits).
pub const BATCH_MAX_OPTIONS: usize = 8;
/// How many steps the preparation (the exponentials) runs ahead of the recursion.
const LOOKAHEAD: usize = 2;

/// One value per lane (per trajectory of the batch).
type Lane4 = [f64; 4];

/// The scratch memory of the batch kernel, reused from batch to batch: the forward rows of the
/// four trajectories interleaved by lane (about 96 bytes per step and option).
#[derive(Debug, Clone, Default)]
pub struct BatchWorkspace {
    /// Row 0: zeros (the "previous row" of step 0); row t + 1: step t's stay slots
    /// `[(t + 1) · 2K + o]` and switch slots `[(t + 1) · 2K + K + o]`.
    rows: Vec<Lane4>,
    /// β_t(o) as the kernel reads it (0 at t = 0), `[t · K + o]`.
    beta: Vec<Lane4>,
    /// Per step: M_t and Σ_o η_t ℓ̃_t (from the preparation), s_t and r_t (from the forward step).
    steps: Vec<[Lane4; 4]>,
    /// The made-up step of a lane whose trajectory has ended: log-likelihoods 0, activations 1,
    /// terminations 0 (K each).
    filler: Vec<f64>,
}

/// The per-trajectory kernel a batch falls back to.
type Single = fn(TablesRef<'_>, &mut Posterior) -> Result<(), InferenceError>;

/// A trajectory of a batch without a posterior: its index in the batch and the error the
/// per-trajectory kernel gives for it.
pub type BatchError = (usize, InferenceError);

/// Runs the structured forward–backward recursion on every trajectory of `tables`, four at a time
/// (one per lane), writing posterior i into `out[i]` and reusing its allocations.
///
/// Each posterior is bit-identical to what [`forward_backward_into`] gives for that trajectory
/// alone (γ and log p(τ)), whichever trajectories share its batch. Trajectories of similar lengths
/// should be neighbours: a batch runs for as many steps as its longest trajectory. For K < 4 each
/// batch prefetches the next one's tables, so one call on many trajectories runs faster than one
/// call per batch when the tables do not fit in cache.
///
/// # Errors
/// The first trajectory (in the order of `tables`) without a posterior, with the error that
/// [`forward_backward_into`] gives for it; a shape error at index 0 if `tables` and `out` differ
/// in length.
#[allow(unsafe_code)]
pub fn forward_backward_batch(
    tables: &[TablesRef<'_>],
    out: &mut [Posterior],
    ws: &mut BatchWorkspace,
) -> Result<(), BatchError> {
    #[cfg(target_arch = "x86_64")]
    if crate::em::lanes::has_avx2() {
        #[target_feature(enable = "avx2,fma")]
        fn avx2(
            tables: &[TablesRef<'_>],
            out: &mut [Posterior],
            ws: &mut BatchWorkspace,
        ) -> Result<(), BatchError> {
            batches::<crate::em::lanes::Avx2>(tables, out, ws, forward_backward_into)
        }
        // SAFETY: the CPU has AVX2 and FMA (detected above).
        return unsafe { avx2(tables, out, ws) };
    }
    forward_backward_batch_portable(tables, out, ws)
}

/// [`forward_backward_batch`] with the portable lanes whatever the CPU (tested against the AVX2
/// version and the per-trajectory kernel bit for bit).
#[doc(hidden)]
pub fn forward_backward_batch_portable(
    tables: &[TablesRef<'_>],
    out: &mut [Posterior],
    ws: &mut BatchWorkspace,
) -> Result<(), BatchError> {
    batches::<Portable>(tables, out, ws, forward_backward_portable)
}

/// The lane kernel alone on one batch of one to four trajectories, without the per-trajectory
/// fallback: true when it ran, false when it left the batch to the per-trajectory kernel (more
/// than four trajectories or [`BATCH_MAX_OPTIONS`] options, unequal K, a bad shape, an error).
/// Lets the tests check that the lane kernel itself, not the fallback, gives the same bits.
#[doc(hidden)]
#[allow(unsafe_code)]
pub fn lane_kernel(
    tables: &[TablesRef<'_>],
    out: &mut [Posterior],
    ws: &mut BatchWorkspace,
    portable: bool,
) -> bool {
    if tables.is_empty() || tables.len() > BATCH_LANES || tables.len() != out.len() {
        return false;
    }
    #[cfg(target_arch = "x86_64")]
    if !portable && crate::em::lanes::has_avx2() {
        #[target_feature(enable = "avx2,fma")]
        fn avx2(tables: &[TablesRef<'_>], out: &mut [Posterior], ws: &mut BatchWorkspace) -> bool {
            lanes_for_k::<crate::em::lanes::Avx2>(tables, &[], out, ws)
        }
        // SAFETY: the CPU has AVX2 and FMA (detected above).
        return unsafe { avx2(tables, out, ws) };
    }
    lanes_for_k::<Portable>(tables, &[], out, ws)
}

/// The batches of four, in order.
#[inline(always)]
fn batches<L: Lanes>(
    tables: &[TablesRef<'_>],
    out: &mut [Posterior],
    ws: &mut BatchWorkspace,
    single: Single,
) -> Result<(), BatchError> {
    if tables.len() != out.len() {
        let message = format!(
            "{} trajectories' tables for {} posteriors; give one posterior per trajectory",
            tables.len(),
            out.len()
        );
        return Err((0, InferenceError::Shape { message }));
    }
    let groups = tables.chunks(BATCH_LANES).zip(out.chunks_mut(BATCH_LANES));
    for (i, (batch, out)) in groups.enumerate() {
        let next = tables.get((i + 1) * BATCH_LANES..).unwrap_or(&[]);
        one_batch::<L>(batch, next, out, ws, single).map_err(|(j, e)| (i * BATCH_LANES + j, e))?;
    }
    Ok(())
}

/// One batch of one to four trajectories: the lane kernel for its K, or each trajectory alone
/// when the lane kernel cannot run it; `next` (the trajectories after it) is prefetched.
#[inline(always)]
fn one_batch<L: Lanes>(
    tables: &[TablesRef<'_>],
    next: &[TablesRef<'_>],
    out: &mut [Posterior],
    ws: &mut BatchWorkspace,
    single: Single,
) -> Result<(), BatchError> {
    if !lanes_for_k::<L>(tables, next, out, ws) {
        for (j, (tables, out)) in tables.iter().zip(out.iter_mut()).enumerate() {
            single(*tables, out).map_err(|e| (j, e))?;
        }
    }
    Ok(())
}

/// [`kernel`] for the batch's K, if the batch can run it (one K, every table of the right shape,
/// K ≤ [`BATCH_MAX_OPTIONS`]), prefetching the first four trajectories of `next`.
#[inline(always)]
fn lanes_for_k<L: Lanes>(
    tables: &[TablesRef<'_>],
    next: &[TablesRef<'_>],
    out: &mut [Posterior],
    ws: &mut BatchWorkspace,
) -> bool {
    let k = tables[0].options;
    let fits = tables
        .iter()
        .all(|t| t.options == k && t.check_shape("posterior").is_ok());
    fits && match k {
        1 => kernel::<L, 1>(tables, next, out, ws),
        2 => kernel::<L, 2>(tables, next, out, ws),
        3 => kernel::<L, 3>(tables, next, out, ws),
        4 => kernel::<L, 4>(tables, next, out, ws),
        5..=BATCH_MAX_OPTIONS => kernel::<L, BATCH_MAX_OPTIONS>(tables, next, out, ws),
        _ => false,
    }
}

/// The four lanes' values of options o0..o0 + 4 (fewer at the end of a row, the rest 0): four
/// rows, one per trajectory, transposed so that vector i holds option o0 + i of every lane.
#[inline(always)]
fn load_group<L: Lanes>(rows: &[&[f64]; 4], o0: usize) -> [L; 4] {
    #[inline(always)]
    fn one<L: Lanes>(row: &[f64]) -> L {
        match row.first_chunk::<4>() {
            Some(v) => L::load(v),
            None => L::load_partial(row, 0.0),
        }
    }
    L::transpose([
        one(&rows[0][o0..]),
        one(&rows[1][o0..]),
        one(&rows[2][o0..]),
        one(&rows[3][o0..]),
    ])
}

/// The lanes of a vector.
#[inline(always)]
fn lanes<L: Lanes>(v: L) -> Lane4 {
    let mut a = [0.0; 4];
    v.store(&mut a);
    a
}

/// Σ over the four accumulators in the per-trajectory kernel's order of a horizontal sum,
/// (a₀ + a₂) + (a₁ + a₃) ([`Lanes::sum_all`]).
#[inline(always)]
fn sum4<L: Lanes>(a: [L; 4]) -> L {
    a[0].add(a[2]).add(a[1].add(a[3]))
}

/// A vector of 1 in the lanes whose bit is set in `mask`, 0 elsewhere.
#[inline(always)]
fn from_mask<L: Lanes>(mask: u32) -> L {
    L::load(&std::array::from_fn(|j| f64::from(mask >> j & 1)))
}

/// The lanes active at step t (bit j: t < T_j), from the lengths as f64 lanes.
#[inline(always)]
fn active_at<L: Lanes>(lens: L, t: usize) -> u32 {
    lens.mask_gt(L::splat(t as f64))
}

/// The next batch's tables, fetched into the cache while this batch runs: a share of their
/// cache lines at each step of the forward pass, so that all of them have been asked for by the
/// batch's last step (`docs/algorithms.md#e-step-batch`). A prefetch is a hint; it changes no value.
///
/// Why by hand: a batch starts twelve new streams (three tables for each of four trajectories),
/// each only T·K·8 bytes long, and the hardware prefetcher has not learned them before they end.
struct Ahead<'b> {
    /// The next batch's log-likelihood, activation and termination tables, lane by lane.
    regions: [&'b [f64]; 3 * BATCH_LANES],
    /// How many of `regions` are used.
    used: usize,
    /// The region and the offset (in f64) of the next line to ask for.
    region: usize,
    offset: usize,
    /// Lines asked for per step: all the next batch's lines over this batch's steps.
    per_step: usize,
}

/// f64 per 64-byte cache line.
const LINE: usize = 8;

impl<'b> Ahead<'b> {
    /// The lines of `next`'s tables spread over `steps` steps.
    fn new(next: &[TablesRef<'b>], steps: usize) -> Self {
        let mut ahead = Ahead {
            regions: [&[]; 3 * BATCH_LANES],
            used: 0,
            region: 0,
            offset: 0,
            per_step: 0,
        };
        let mut lines = 0;
        for t in next.iter().take(BATCH_LANES) {
            for table in [t.log_lik, t.activation, t.termination] {
                ahead.regions[ahead.used] = table;
                ahead.used += 1;
                // A table need not start at a line's start: one line more.
                lines += table.len().div_ceil(LINE) + 1;
            }
        }
        ahead.per_step = lines.div_ceil(steps.max(1));
        ahead
    }

    /// Asks for the next `per_step` lines.
    #[inline(always)]
    #[allow(unsafe_code)]
    fn step(&mut self) {
        for _ in 0..self.per_step {
            while self.region < self.used && self.offset >= self.regions[self.region].len() {
                self.region += 1;
                self.offset = 0;
            }
            let Some(region) = self.regions[..self.used].get(self.region) else {
                return;
            };
            #[cfg(target_arch = "x86_64")]
            {
                let p = region[self.offset..].as_ptr().cast::<i8>();
                // SAFETY: a prefetch only hints the cache (it never faults); `p` points into a
                // table.
                unsafe { std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(p) };
            }
            #[cfg(not(target_arch = "x86_64"))]
            let _ = region;
            self.offset += LINE;
        }
    }
}

/// Where the lanes read a step's tables.
struct Sources<'b> {
    /// Trajectory j's log-likelihood, activation and termination tables.
    tables: [[&'b [f64]; 4]; 3],
    lens: [usize; BATCH_LANES],
    filler: &'b [f64],
    k: usize,
}

impl<'b> Sources<'b> {
    /// The lanes' tables; a padding lane (past the batch's trajectories) has none.
    fn new(tables: &[TablesRef<'b>], filler: &'b [f64], k: usize) -> Self {
        let mut out = Sources {
            tables: [[&[]; 4]; 3],
            lens: [0; BATCH_LANES],
            filler,
            k,
        };
        for (j, t) in tables.iter().enumerate() {
            out.lens[j] = t.steps;
            out.tables[0][j] = t.log_lik;
            out.tables[1][j] = t.activation;
            out.tables[2][j] = t.termination;
        }
        out
    }

    /// The four lanes' rows of table `which` (0: log-likelihood, 1: activation, 2:
    /// termination) at step t: the filler for a lane past its trajectory's end, and
    /// terminations 0 at t = 0 (the table's row 0 is never read, as in the per-trajectory
    /// kernel).
    #[inline(always)]
    fn rows(&self, which: usize, t: usize) -> [&'b [f64]; 4] {
        let k = self.k;
        let filler = &self.filler[which * k..(which + 1) * k];
        let mut rows = [filler; 4];
        if which == 2 && t == 0 {
            return rows;
        }
        for (j, row) in rows.iter_mut().enumerate() {
            if t < self.lens[j] {
                *row = &self.tables[which][j][t * k..(t + 1) * k];
            }
        }
        rows
    }
}

/// Step t's likelihood terms for the four lanes (the per-trajectory kernel's `prepare`): writes
/// (1 − β_t) ℓ̃_t into the stay slots, η_t ℓ̃_t into the switch slots and β_t into `beta_row`;
/// returns M_t = max_o log ℓ_t(o) and Σ_o η_t ℓ̃_t. The maximum is taken as the per-trajectory
/// kernel's lane maximum is: four running maxima (option o into maximum o mod 4), then
/// [`Lanes::max_all`]'s pairs, and option o is shifted by that maximum's lane o mod 4 (they
/// differ at most in the sign of a zero).
#[inline(always)]
fn prepare<L: Lanes, const KC: usize>(
    sources: &Sources<'_>,
    t: usize,
    row: &mut [Lane4],
    beta_row: &mut [Lane4],
) -> [L; 2] {
    let k = sources.k;
    let zero = L::splat(0.0);
    let (mut ll, mut eta, mut beta) = ([zero; KC], [zero; KC], [zero; KC]);
    let rows = [sources.rows(0, t), sources.rows(1, t), sources.rows(2, t)];
    for o0 in (0..k).step_by(4) {
        let g = [
            load_group::<L>(&rows[0], o0),
            load_group::<L>(&rows[1], o0),
            load_group::<L>(&rows[2], o0),
        ];
        for i in 0..4.min(k - o0) {
            (ll[o0 + i], eta[o0 + i], beta[o0 + i]) = (g[0][i], g[1][i], g[2][i]);
        }
    }
    let mut top = [L::splat(f64::NEG_INFINITY); 4];
    for o in 0..k {
        top[o % 4] = top[o % 4].max(ll[o]);
    }
    let h = [
        top[0].max(top[2]),
        top[1].max(top[3]),
        top[2].max(top[0]),
        top[3].max(top[1]),
    ];
    let shift = [
        h[0].max(h[1]),
        h[1].max(h[0]),
        h[2].max(h[3]),
        h[3].max(h[2]),
    ];
    let mut total = [zero; 4];
    let (stay, switch) = row.split_at_mut(k);
    for o in 0..k {
        let l = exp_neg(ll[o].sub(shift[o % 4]));
        let (keep, q) = likelihood_terms(l, eta[o], beta[o]);
        keep.store(&mut stay[o]);
        q.store(&mut switch[o]);
        beta[o].store(&mut beta_row[o]);
        total[o % 4] = total[o % 4].add(q);
    }
    [shift[0], sum4(total)]
}

/// [`prepare`] of step t into the workspace.
#[inline(always)]
fn prepare_step<L: Lanes, const KC: usize>(
    sources: &Sources<'_>,
    t: usize,
    rows: &mut [Lane4],
    beta: &mut [Lane4],
    steps: &mut [[Lane4; 4]],
) {
    let k = sources.k;
    let row = &mut rows[(t + 1) * 2 * k..(t + 2) * 2 * k];
    let [shift, total] = prepare::<L, KC>(sources, t, row, &mut beta[t * k..(t + 1) * k]);
    shift.store(&mut steps[t][0]);
    total.store(&mut steps[t][1]);
}

/// The lane kernel for `KC` options (`KC` = K for K ≤ 4, a bound on K above): the forward pass
/// over the longest trajectory's steps, then the backward pass writing γ into each posterior.
/// Returns false, with the posteriors in no particular state, when a lane's trajectory has a step
/// that the per-trajectory kernel reports as an error; the caller then runs each trajectory
/// alone. The forward pass prefetches `next`'s tables ([`Ahead`]).
#[inline(always)]
fn kernel<L: Lanes, const KC: usize>(
    tables: &[TablesRef<'_>],
    next: &[TablesRef<'_>],
    out: &mut [Posterior],
    ws: &mut BatchWorkspace,
) -> bool {
    let k = if KC <= 4 { KC } else { tables[0].options };
    let BatchWorkspace {
        rows,
        beta,
        steps,
        filler,
    } = ws;
    if filler.len() != 3 * k {
        filler.clear();
        filler.extend((0..3 * k).map(|i| if (k..2 * k).contains(&i) { 1.0 } else { 0.0 }));
    }
    let sources = Sources::new(tables, filler, k);
    let lens = sources.lens;
    let t_max = lens.iter().copied().max().unwrap_or(0);
    if rows.len() < (t_max + 1) * 2 * k {
        rows.resize((t_max + 1) * 2 * k, [0.0; 4]);
    }
    rows[..2 * k].fill([0.0; 4]);
    if beta.len() < t_max * k {
        beta.resize(t_max * k, [0.0; 4]);
    }
    if steps.len() < t_max {
        steps.resize(t_max, [[0.0; 4]; 4]);
    }
    for (post, &len) in out.iter_mut().zip(&lens) {
        post.reset(len, k);
    }
    // Lane j is active at step t while t < T_j.
    let lens_v = L::load(&lens.map(|l| l as f64));
    for t in 0..LOOKAHEAD.min(t_max) {
        prepare_step::<L, KC>(&sources, t, rows, beta, steps);
    }

    // Forward pass. Per lane: the running exponent Σ e_t − 64 R and the running Σ M_t (exact
    // integers and the per-trajectory kernel's sum, in vectors), and c_T, g_T, and both sums at
    // the lane's last step.
    let (mut exponent, mut shift_sum) = (L::splat(0.0), L::splat(0.0));
    let mut last = [[1.0f64; 4]; 4];
    let one = L::splat(1.0);
    let mut s_v = one;
    let mut g_v = L::splat(0.0);
    // K < 4 only: at K = 4 the prefetch gained nothing on 1000 trajectories and cost 5–10 % in
    // cache (`docs/algorithms.md#e-step-batch`).
    let mut ahead = Ahead::new(if KC < 4 { next } else { &[] }, t_max);
    for t in 0..t_max {
        if KC < 4 {
            ahead.step();
        }
        if t + LOOKAHEAD < t_max {
            prepare_step::<L, KC>(&sources, t + LOOKAHEAD, rows, beta, steps);
        }
        let active = active_at(lens_v, t);
        let shift = L::load(&steps[t][0]);
        if shift.mask_gt(L::splat(f64::NEG_INFINITY)) & active != active {
            return false;
        }
        let (done, rest) = rows.split_at_mut((t + 1) * 2 * k);
        let prev = &done[t * 2 * k..];
        let row = &mut rest[..2 * k];
        let beta_t = &beta[t * k..(t + 1) * k];
        let switch_total = L::load(&steps[t][1]);
        let f = ForwardStep {
            s: s_v,
            g: g_v,
            switch_total,
        };
        let mut sums = [[L::splat(0.0); 2]; 4];
        for o in 0..k {
            let inputs = [
                L::load(&row[o]),
                L::load(&beta_t[o]),
                L::load(&prev[o]),
                L::load(&prev[k + o]),
            ];
            f.group(inputs, &mut sums[o % 4]).store(&mut row[o]);
        }
        let mut c_v = if t == 0 {
            s_v = one;
            switch_total
        } else {
            let [a, b, c, d] = sums;
            s_v = sum4([a[1], b[1], c[1], d[1]]).mul(g_v);
            sum4([a[0], b[0], c[0], d[0]]).mul(g_v)
        };
        let mut g_prev = g_v;
        let inf = L::splat(f64::INFINITY);
        if c_v.mask_gt(L::splat(0.0)) & inf.mask_gt(c_v) & active != active {
            return false;
        }
        let subnormal = L::splat(f64::MIN_POSITIVE).mask_gt(c_v) & active;
        if subnormal != 0 {
            // The per-trajectory kernel's rescue of a subnormal c_t, on the lanes that need it
            // (the others are multiplied by 1, which changes no bit).
            let rescued = from_mask::<L>(subnormal);
            let up = L::splat(RESCUE).where_positive_or(rescued, one);
            for v in row[..k].iter_mut() {
                L::load(v).mul(up).store(v);
            }
            (s_v, c_v, g_prev) = (s_v.mul(up), c_v.mul(up), g_prev.mul(up));
            exponent = exponent.sub(rescued.mul(L::splat(RESCUE_EXPONENT as f64)));
            if inf.mask_gt(g_prev) & active != active {
                return false;
            }
        }
        steps[t][2] = lanes(s_v);
        steps[t][3] = lanes(g_prev.where_positive(s_v));
        g_v = c_v.exponent_scale();
        exponent = exponent.add(c_v.exponent());
        shift_sum = shift_sum.add(shift);
        let ending = active & !active_at(lens_v, t + 1);
        if ending != 0 {
            let now = [lanes(c_v), lanes(g_v), lanes(exponent), lanes(shift_sum)];
            for j in (0..4).filter(|j| ending >> j & 1 == 1) {
                for (l, n) in last.iter_mut().zip(&now) {
                    l[j] = n[j];
                }
            }
        }
    }
    let [last_c, last_g, last_exponent, last_shift] = last;
    for (j, post) in out.iter_mut().enumerate() {
        post.set_log_likelihood(
            (last_c[j] * last_g[j]).ln()
                + last_exponent[j] * std::f64::consts::LN_2
                + last_shift[j],
        );
    }

    // Backward pass, from the longest trajectory's last step; lane j starts at its own last
    // step with B_T = 1/c_T.
    let b_last = one.div(L::load(&last_c));
    let zero = L::splat(0.0);
    let mut ps_next = [zero; KC];
    let mut b_next = [zero; KC];
    let mut total = zero;
    let mut r_next = zero;
    let mut stay = [zero; KC];
    let mut switch = [zero; KC];
    // Each lane's γ and per-step factors (empty for a padding lane, which is never active).
    let mut gammas: [&mut [f64]; BATCH_LANES] = Default::default();
    let mut scales: [&mut [[f64; 2]]; BATCH_LANES] = Default::default();
    for ((post, gamma), scale) in out.iter_mut().zip(&mut gammas).zip(&mut scales) {
        (*gamma, *scale) = post.parts_mut();
    }
    for t in (0..t_max).rev() {
        let [_, _, s_lanes, r_lanes] = steps[t];
        let (s, r) = (L::load(&s_lanes), L::load(&r_lanes));
        let row = &rows[(t + 1) * 2 * k..(t + 2) * 2 * k];
        let active = active_at(lens_v, t);
        let starting = active & !active_at(lens_v, t + 1);
        let later = t + 1 < t_max;
        let beta_next = if later {
            &beta[(t + 1) * k..(t + 2) * k]
        } else {
            &[]
        };
        let mut acc = [zero; 4];
        for o in 0..k {
            let (ps, pw) = (L::load(&row[o]), L::load(&row[k + o]));
            let mut b = if later {
                let inputs = [ps, pw, L::load(&beta_next[o]), ps_next[o], b_next[o]];
                backward_factor(inputs, s, r_next, total)
            } else {
                zero
            };
            if starting != 0 {
                b = b_last.where_positive_or(from_mask::<L>(starting), b);
            }
            ps_next[o] = ps;
            b_next[o] = b;
            (stay[o], switch[o]) = posterior_group(ps, pw, s, b, &mut acc[o % 4]);
        }
        total = sum4(acc);
        r_next = r;
        for (j, scales) in scales.iter_mut().enumerate() {
            if active >> j & 1 == 1 {
                scales[t] = [s_lanes[j], r_lanes[j]];
            }
        }
        for o0 in (0..k).step_by(4) {
            let (mut gs, mut gw) = ([zero; 4], [zero; 4]);
            for i in 0..4.min(k - o0) {
                (gs[i], gw[i]) = (stay[o0 + i], switch[o0 + i]);
            }
            let (gs, gw) = (L::transpose(gs), L::transpose(gw));
            for (j, gamma) in gammas.iter_mut().enumerate() {
                if active >> j & 1 == 1 {
                    let row = &mut gamma[t * 2 * k..(t + 1) * 2 * k];
                    gs[j].store_partial(&mut row[o0..k]);
                    gw[j].store_partial(&mut row[k + o0..]);
                }
            }
        }
    }
    true
}
