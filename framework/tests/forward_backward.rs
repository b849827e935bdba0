//! The E-step against exact references: brute-force enumeration of every (o_{1:T}, b_{1:T}) path,
//! and a plain forward pass over the expanded 2K-state HMM.

#![allow(clippy::unwrap_used)]

use optinf_framework::em::forward_backward::forward_backward_portable;
use optinf_framework::em::{
    OptionTables, Posterior, TablesRef, forward_backward, forward_backward_into, viterbi,
};
use optinf_framework::rng::seeded;
use rand::{Rng, RngExt};

/// Random state-dependent tables: every step has its own activation, terminations and
/// likelihoods. With probability `edge` a termination is exactly 0 or 1.
fn random_tables(
    rng: &mut dyn Rng,
    t_len: usize,
    k: usize,
    edge: f64,
    ll_scale: f64,
) -> OptionTables {
    let mut log_lik = vec![0.0; t_len * k];
    let mut act = vec![0.0; t_len * k];
    let mut term = vec![0.0; t_len * k];
    for t in 0..t_len {
        let mut s = 0.0;
        for o in 0..k {
            let v: f64 = rng.random::<f64>() + 0.05;
            act[t * k + o] = v;
            s += v;
        }
        for o in 0..k {
            act[t * k + o] /= s;
            log_lik[t * k + o] = -ll_scale * rng.random::<f64>();
            let u: f64 = rng.random();
            term[t * k + o] = if u < edge / 2.0 {
                0.0
            } else if u < edge {
                1.0
            } else {
                rng.random()
            };
        }
    }
    OptionTables::new(t_len, k, log_lik, act, term).expect("random tables are valid")
}

/// p(o_t, b_t | o_{t-1}) of one step t ≥ 1 of a path (Eq. 1): a termination and a new
/// activation, or the option continued.
fn transition(tab: &OptionTables, t: usize, prev: usize, o: usize, term: bool) -> f64 {
    let r = tab.as_ref();
    let beta = r.termination[t * r.options + prev];
    if term {
        beta * r.activation[t * r.options + o]
    } else if o == prev {
        1.0 - beta
    } else {
        0.0
    }
}

/// The joint probability of one latent path, straight from Eqs. 1 and 4.
fn path_prob(tab: &OptionTables, options: &[usize], terms: &[bool]) -> f64 {
    let r = tab.as_ref();
    let k = r.options;
    let mut p = r.activation[options[0]] * r.log_lik[options[0]].exp();
    for t in 1..r.steps {
        let (prev, o) = (options[t - 1], options[t]);
        p *= transition(tab, t, prev, o, terms[t]) * r.log_lik[t * k + o].exp();
    }
    p
}

/// Every consistent path: o_{1:T} ∈ K^T, b_1 = 1, b_{2:T} ∈ {0,1}^{T−1}.
fn all_paths(t_len: usize, k: usize) -> Vec<(Vec<usize>, Vec<bool>)> {
    let mut out = Vec::new();
    let total = k.pow(t_len as u32) * (1usize << (t_len - 1));
    for code in 0..total {
        let mut c = code;
        let mut options = vec![0; t_len];
        let mut terms = vec![true; t_len];
        for o in options.iter_mut() {
            *o = c % k;
            c /= k;
        }
        for b in terms.iter_mut().skip(1) {
            *b = c % 2 == 1;
            c /= 2;
        }
        out.push((options, terms));
    }
    out
}

/// log p(τ) and every γ_t(o, b) of the forward–backward recursion equal the brute-force
/// enumeration over all paths within 1e-10.
fn check_against_brute_force(case: usize, tab: &OptionTables) {
    let (t_len, k) = (tab.steps(), tab.options());
    let mut z = 0.0;
    let mut gamma = vec![0.0; t_len * 2 * k];
    for (options, terms) in all_paths(t_len, k) {
        let p = path_prob(tab, &options, &terms);
        z += p;
        for t in 0..t_len {
            gamma[t * 2 * k + usize::from(terms[t]) * k + options[t]] += p;
        }
    }
    let post = forward_backward(tab.as_ref()).unwrap();
    assert!(
        (post.log_likelihood() - z.ln()).abs() < 1e-10,
        "case {case}: log p {} vs brute force {}",
        post.log_likelihood(),
        z.ln()
    );
    for t in 0..t_len {
        for o in 0..k {
            for b in [false, true] {
                let exact = gamma[t * 2 * k + usize::from(b) * k + o] / z;
                let got = post.gamma(t, o, b);
                assert!(
                    (got - exact).abs() < 1e-10,
                    "case {case} (T = {t_len}, K = {k}) t {t} o {o} b {b}: {got} vs {exact}"
                );
            }
        }
    }
}

#[test]
fn posteriors_equal_brute_force_enumeration_on_random_models() {
    let mut rng = seeded(11, 0);
    let mut cases = 0;
    for case in 0..240 {
        let t_len = 1 + case % 6;
        let k = 1 + (case / 6) % 3;
        let edge = if case % 4 == 0 { 0.3 } else { 0.0 };
        let tab = random_tables(&mut rng, t_len, k, edge, 3.0);
        check_against_brute_force(case, &tab);
        cases += 1;
    }
    assert!(cases >= 200);
}

/// K ≥ 4 runs the recursion four options per vector operation (and K mod 4 options as scalars):
/// the same exact reference for K = 4, 5, 7 and 8.
#[test]
fn vector_lanes_equal_brute_force_enumeration() {
    let mut rng = seeded(12, 0);
    for case in 0..48 {
        let k = [4, 5, 7, 8][case % 4];
        let t_len = 1 + (case / 4) % if k > 5 { 3 } else { 4 };
        let edge = if case % 3 == 0 { 0.3 } else { 0.0 };
        let tab = random_tables(&mut rng, t_len, k, edge, 3.0);
        check_against_brute_force(case, &tab);
    }
}

/// The AVX2 + FMA recursion and the portable one give the same bits (results never depend on
/// the CPU), for every K mod 4 and with exact 0/1 terminations.
#[test]
fn vector_and_portable_recursions_agree_bit_for_bit() {
    let mut rng = seeded(15, 0);
    for (case, k) in [1, 2, 3, 4, 5, 6, 7, 8, 13, 20, 50].into_iter().enumerate() {
        let tab = random_tables(&mut rng, 400, k, 0.1, 30.0);
        let fast = forward_backward(tab.as_ref()).unwrap();
        let mut portable = Posterior::default();
        forward_backward_portable(tab.as_ref(), &mut portable).unwrap();
        assert_eq!(
            fast.log_likelihood().to_bits(),
            portable.log_likelihood().to_bits(),
            "case {case} (K = {k})"
        );
        let same = fast
            .raw()
            .iter()
            .zip(portable.raw())
            .all(|(a, b)| a.to_bits() == b.to_bits());
        assert!(same, "case {case} (K = {k}): γ differs");
    }
}

/// A posterior reused for trajectories of other lengths and option counts (as the EM loop
/// reuses them) holds exactly what a new one would.
#[test]
fn a_reused_posterior_equals_a_new_one() {
    let mut rng = seeded(16, 0);
    let mut reused = Posterior::default();
    for (t_len, k) in [(50, 8), (10, 8), (200, 3), (200, 3), (7, 20), (60, 5)] {
        let tab = random_tables(&mut rng, t_len, k, 0.1, 4.0);
        forward_backward_into(tab.as_ref(), &mut reused).unwrap();
        assert_eq!(
            reused,
            forward_backward(tab.as_ref()).unwrap(),
            "T = {t_len}, K = {k}"
        );
        assert_eq!(reused.raw().len(), t_len * 2 * k);
    }
}

#[test]
fn viterbi_equals_brute_force_maximum() {
    let mut rng = seeded(12, 0);
    for case in 0..200 {
        let t_len = 1 + case % 6;
        let k = 1 + (case / 6) % 3;
        let tab = random_tables(
            &mut rng,
            t_len,
            k,
            if case % 3 == 0 { 0.3 } else { 0.0 },
            3.0,
        );
        let (mut best, mut best_p) = (None, -1.0);
        for (options, terms) in all_paths(t_len, k) {
            let p = path_prob(&tab, &options, &terms);
            if p > best_p {
                best_p = p;
                best = Some((options, terms));
            }
        }
        let v = viterbi(tab.as_ref()).unwrap();
        assert!((v.log_prob - best_p.ln()).abs() < 1e-10, "case {case}");
        // The returned path must itself have the maximal probability (ties may pick another).
        let p = path_prob(&tab, &v.options, &v.terminations);
        assert!(
            (p.ln() - best_p.ln()).abs() < 1e-10,
            "case {case}: path {:?} vs {:?}",
            v,
            best
        );
    }
}

/// A plain HMM forward pass over the expanded chain with states (o, b), O(T·(2K)²).
fn expanded_hmm_log_likelihood(tab: &OptionTables) -> f64 {
    let r = tab.as_ref();
    let k = r.options;
    let n = 2 * k;
    let state = |o: usize, b: usize| b * k + o;
    let mut alpha = vec![0.0; n];
    for o in 0..k {
        alpha[state(o, 1)] = r.activation[o] * r.log_lik[o].exp();
    }
    let mut c: f64 = alpha.iter().sum();
    alpha.iter_mut().for_each(|a| *a /= c);
    let mut log_p = c.ln();
    for t in 1..r.steps {
        // A_t[(o', b'), (o, b)] = p(o_t = o, b_t = b | o_{t-1} = o').
        let mut trans = vec![0.0; n * n];
        for op in 0..k {
            let beta = r.termination[t * k + op];
            for bp in 0..2 {
                let from = state(op, bp);
                trans[from * n + state(op, 0)] += 1.0 - beta;
                for o in 0..k {
                    trans[from * n + state(o, 1)] += beta * r.activation[t * k + o];
                }
            }
        }
        let mut next = vec![0.0; n];
        for (to, nx) in next.iter_mut().enumerate() {
            let mut s = 0.0;
            for (from, a) in alpha.iter().enumerate() {
                s += a * trans[from * n + to];
            }
            *nx = s * r.log_lik[t * k + to % k].exp();
        }
        c = next.iter().sum();
        next.iter_mut().for_each(|a| *a /= c);
        log_p += c.ln();
        alpha = next;
    }
    log_p
}

#[test]
fn log_likelihood_equals_expanded_hmm_forward_pass() {
    let mut rng = seeded(13, 0);
    for case in 0..30 {
        let k = 1 + case % 10;
        let tab = random_tables(&mut rng, 500, k, 0.05, 2.0);
        let got = forward_backward(tab.as_ref()).unwrap().log_likelihood();
        let want = expanded_hmm_log_likelihood(&tab);
        assert!(
            (got - want).abs() < 1e-9,
            "case {case} (K = {k}): {got} vs {want}"
        );
    }
}

#[test]
fn posteriors_sum_to_one_at_every_step() {
    let mut rng = seeded(14, 0);
    let tab = random_tables(&mut rng, 300, 4, 0.1, 5.0);
    let post = forward_backward(tab.as_ref()).unwrap();
    for t in 0..300 {
        let s: f64 = post.stay(t).iter().chain(post.switch(t)).sum();
        assert!((s - 1.0).abs() < 1e-12, "t {t}: {s}");
    }
    // b_1 = 1: nothing stays at the first step.
    assert!(post.stay(0).iter().all(|g| *g == 0.0));
}

#[test]
fn a_million_steps_of_tiny_likelihoods_stay_finite_and_exact() {
    let (t_len, k) = (1_000_000, 3);
    // Equal likelihoods e^-500 for every option: p(τ) = e^{-500 T} exactly, since the latent
    // transitions sum to one.
    let log_lik = vec![-500.0; t_len * k];
    let act: Vec<f64> = (0..t_len * k).map(|i| [0.2, 0.3, 0.5][i % k]).collect();
    let term: Vec<f64> = (0..t_len * k)
        .map(|i| [0.0, 0.5, 1.0][(i / k) % 3])
        .collect();
    let tab = OptionTables::new(t_len, k, log_lik, act, term).unwrap();
    let post = forward_backward(tab.as_ref()).unwrap();
    let want = -500.0 * t_len as f64;
    assert!(post.log_likelihood().is_finite());
    assert!(
        ((post.log_likelihood() - want) / want).abs() < 1e-12,
        "{}",
        post.log_likelihood()
    );
    assert!(post.raw().iter().all(|g| g.is_finite() && *g >= 0.0));
    // Distinct likelihoods around e^-500 (one option 10 nats better at every step).
    let log_lik: Vec<f64> = (0..t_len * k)
        .map(|i| if i % k == 1 { -490.0 } else { -500.0 })
        .collect();
    let act = vec![1.0 / 3.0; t_len * k];
    let term = vec![0.1; t_len * k];
    let tab = OptionTables::new(t_len, k, log_lik, act, term).unwrap();
    let post = forward_backward(tab.as_ref()).unwrap();
    assert!(post.log_likelihood().is_finite());
    assert!(post.raw().iter().all(|g| g.is_finite()));
    assert!(post.option_marginal(t_len / 2, 1) > 0.99);
}

#[test]
fn one_option_and_one_step_are_exact() {
    // K = 1: log p is the sum of the log-likelihoods, whatever the terminations.
    let log_lik = vec![-1.0, -2.0, -3.0];
    let tab = OptionTables::new(3, 1, log_lik, vec![1.0; 3], vec![0.0, 1.0, 0.0]).unwrap();
    let post = forward_backward(tab.as_ref()).unwrap();
    assert!((post.log_likelihood() + 6.0).abs() < 1e-14);
    assert_eq!(post.gamma(1, 0, true), 1.0);
    assert_eq!(post.gamma(2, 0, false), 1.0);
    // T = 1: p = Σ_o η(o) ℓ(o).
    let tab = OptionTables::new(
        1,
        2,
        vec![(0.5f64).ln(), (0.25f64).ln()],
        vec![0.4, 0.6],
        vec![0.3, 0.3],
    )
    .unwrap();
    let post = forward_backward(tab.as_ref()).unwrap();
    let p: f64 = 0.4 * 0.5 + 0.6 * 0.25;
    assert!((post.log_likelihood() - p.ln()).abs() < 1e-14);
    assert!((post.gamma(0, 0, true) - 0.2 / p).abs() < 1e-14);
}

#[test]
fn impossible_data_is_a_typed_error_not_nan() {
    // Option 0 never terminates and explains only the first action; option 1 only the second.
    let ninf = f64::NEG_INFINITY;
    let log_lik = vec![0.0, ninf, ninf, 0.0];
    let tab = OptionTables::new(
        2,
        2,
        log_lik,
        vec![1.0, 0.0, 0.5, 0.5],
        vec![0.0, 0.0, 0.0, 0.0],
    )
    .unwrap();
    let err = forward_backward(tab.as_ref()).unwrap_err();
    assert!(err.to_string().contains("step 1"), "{err}");
    let bad = OptionTables::new(1, 1, vec![f64::NAN], vec![1.0], vec![0.0]).unwrap_err();
    assert!(bad.to_string().contains("log-likelihood is NaN"), "{bad}");
    let bad = OptionTables::new(2, 1, vec![0.0, 0.0], vec![1.0, 1.0], vec![0.0, 1.5]).unwrap_err();
    assert!(bad.to_string().contains("termination is 1.5"), "{bad}");
    // Hand-built views whose tables are shorter than steps × options: an error, not a panic.
    let short = [0.0; 3];
    for (steps, options) in [(2, 2), (1, 0)] {
        let view = TablesRef {
            steps,
            options,
            log_lik: &short,
            activation: &short,
            termination: &short,
        };
        let err = forward_backward(view).unwrap_err();
        assert!(err.to_string().contains("OptionTables::new"), "{err}");
        let err = viterbi(view).unwrap_err();
        assert!(err.to_string().contains("OptionTables::new"), "{err}");
    }
}

/// A terminating mass s_t in the subnormal range (terminations of 1e-310): its reciprocal would
/// overflow, and the posteriors must still equal the brute-force enumeration.
#[test]
fn subnormal_terminating_mass_stays_exact() {
    let mut rng = seeded(17, 0);
    for (case, k) in [2, 3, 5, 8].into_iter().enumerate() {
        let t_len = 3;
        let base = random_tables(&mut rng, t_len, k, 0.0, 3.0);
        let r = base.as_ref();
        let mut term = r.termination.to_vec();
        for o in 0..k {
            term[k + o] = 1e-310 * (1.0 + o as f64);
        }
        let tab =
            OptionTables::new(t_len, k, r.log_lik.to_vec(), r.activation.to_vec(), term).unwrap();
        let post = forward_backward(tab.as_ref()).unwrap();
        assert!(
            post.raw().iter().all(|g| g.is_finite()),
            "K = {k}: {:?}",
            post.raw()
        );
        check_against_brute_force(case, &tab);
    }
}

/// log p of one latent path in log space (Eqs. 1 and 4), exact where the linear-space product of
/// `path_prob` would be subnormal.
fn path_log_prob(tab: &OptionTables, options: &[usize], terms: &[bool]) -> f64 {
    let r = tab.as_ref();
    let k = r.options;
    let mut lp = r.activation[options[0]].ln() + r.log_lik[options[0]];
    for t in 1..r.steps {
        let (prev, o) = (options[t - 1], options[t]);
        lp += transition(tab, t, prev, o, terms[t]).ln() + r.log_lik[t * k + o];
    }
    lp
}

/// A step whose normaliser c_t is subnormal: the only mass that can explain it (1e-10) sits on
/// an option with likelihood e^−707 relative to the step's best option, which has no mass, and
/// the rest on an option with likelihood e^−800 (0 in f64). The recursion rescales the step by 2^64
/// (without it, B_t ≈ 1/α̂_t overflowed and the posteriors were NaN; before this kernel, the scale
/// overflowed and the step was reported impossible). The product that makes α̂_t is rounded in the
/// subnormal range: 9.9e-318 on a spacing of 4.9e-324, a relative error up to 2.5e-7, so the
/// log-space enumeration is matched to 1e-6 (this run: 2.4e-10 in log p, 3e-14 in γ).
#[test]
fn a_subnormal_normaliser_is_scaled_back_and_stays_close_to_brute_force() {
    let third = 1.0 / 3.0;
    let tab = OptionTables::new(
        3,
        3,
        vec![0.0, 0.0, 0.0, -707.0, 0.0, -800.0, 0.0, 0.0, 0.0],
        vec![1e-10, 0.0, 1.0 - 1e-10, 0.0, 1.0, 0.0, third, third, third],
        vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 0.5, 0.5],
    )
    .unwrap();
    let paths: Vec<(f64, Vec<usize>, Vec<bool>)> = all_paths(3, 3)
        .into_iter()
        .map(|(o, b)| (path_log_prob(&tab, &o, &b), o, b))
        .collect();
    let top = paths.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
    let z: f64 = paths.iter().map(|p| (p.0 - top).exp()).sum();
    let log_z = top + z.ln();
    for post in [forward_backward(tab.as_ref()).unwrap(), {
        let mut p = Posterior::default();
        forward_backward_portable(tab.as_ref(), &mut p).unwrap();
        p
    }] {
        assert!(
            (post.log_likelihood() - log_z).abs() < 1e-6,
            "log p {} vs {log_z}",
            post.log_likelihood()
        );
        let mut gamma = [0.0; 18];
        for (lp, options, terms) in &paths {
            for t in 0..3 {
                gamma[t * 6 + usize::from(terms[t]) * 3 + options[t]] += (lp - log_z).exp();
            }
        }
        for (i, (got, exact)) in post.raw().iter().zip(gamma).enumerate() {
            assert!((got - exact).abs() < 1e-6, "cell {i}: {got} vs {exact}");
        }
    }
}

/// Row 0 of the termination table is not a decision (b_1 = 1) and `OptionTables::new` does not
/// check it, so whatever a hand-built table holds there must leave the result unchanged: the
/// posteriors and log p(τ) are bit for bit those of the same table with a probability in row 0,
/// on both recursions, for every K mod 4 and for a single step. (Before the kernel stopped
/// reading that row, β_1 = NaN gave ZeroLikelihood at step 1, or NaN posteriors when T = 1.)
#[test]
fn the_first_termination_row_is_never_read() {
    let mut rng = seeded(18, 0);
    for (t_len, k) in [
        (1, 1),
        (1, 4),
        (2, 2),
        (5, 3),
        (50, 4),
        (50, 5),
        (30, 8),
        (9, 13),
    ] {
        let base = random_tables(&mut rng, t_len, k, 0.1, 5.0);
        let r = base.as_ref();
        let reference = forward_backward(r).unwrap();
        for junk in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 7.0, -3.0] {
            let mut term = r.termination.to_vec();
            term[..k].fill(junk);
            let tab = OptionTables::new(t_len, k, r.log_lik.to_vec(), r.activation.to_vec(), term)
                .expect("row 0 of the termination table is not checked");
            let fast = forward_backward(tab.as_ref())
                .unwrap_or_else(|e| panic!("T = {t_len}, K = {k}, β_1 = {junk}: {e}"));
            let mut portable = Posterior::default();
            forward_backward_portable(tab.as_ref(), &mut portable).unwrap();
            for (name, post) in [("vector", &fast), ("portable", &portable)] {
                assert_eq!(
                    post.log_likelihood().to_bits(),
                    reference.log_likelihood().to_bits(),
                    "{name}, T = {t_len}, K = {k}, β_1 = {junk}: log p"
                );
                let same = post
                    .raw()
                    .iter()
                    .zip(reference.raw())
                    .all(|(a, b)| a.to_bits() == b.to_bits());
                assert!(
                    same,
                    "{name}, T = {t_len}, K = {k}, β_1 = {junk}: γ differs"
                );
            }
            assert_eq!(
                viterbi(tab.as_ref()).unwrap(),
                viterbi(r).unwrap(),
                "T = {t_len}, K = {k}, β_1 = {junk}: Viterbi path"
            );
        }
    }
}
