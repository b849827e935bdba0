//! The batch E-step (`docs/algorithms.md#e-step-batch`) against the per-trajectory kernel, bit for
//! bit: γ, log p(τ) and the per-step factors (s_t, r_t) of every trajectory, on random models of
//! varied lengths (T = 1, unequal lengths, partial batches), K = 1..8 and beyond, with exact 0/1
//! terminations, impossible options and subnormal normalisers; on the AVX2 and the portable
//! lanes; and through `posteriors`, whatever the number of threads.

#![allow(clippy::unwrap_used)]

use optinf_framework::em::batch::{
    BatchError, BatchWorkspace, forward_backward_batch_portable, lane_kernel,
};
use optinf_framework::em::forward_backward::forward_backward_portable;
use optinf_framework::em::{
    OptionTables, Posterior, TablesRef, forward_backward_batch, forward_backward_into, posteriors,
};
use optinf_framework::rng::seeded;
use rand::{Rng, RngExt};

/// Random stacked tables of trajectories of the given lengths: state-dependent activations,
/// terminations exactly 0 or 1 with probability `edge`, log-likelihoods in [−scale, 0], and with
/// probability `impossible` an option of a step that cannot explain its action (−∞).
fn random_tables(
    rng: &mut dyn Rng,
    lens: &[usize],
    k: usize,
    edge: f64,
    scale: f64,
    impossible: f64,
) -> (OptionTables, Vec<(usize, usize)>) {
    let total: usize = lens.iter().sum();
    let (mut log_lik, mut act, mut term) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..total {
        let raw: Vec<f64> = (0..k).map(|_| rng.random::<f64>() + 0.05).collect();
        let sum: f64 = raw.iter().sum();
        let keep = rng.random_range(0..k);
        for (o, r) in raw.into_iter().enumerate() {
            act.push(r / sum);
            let cut = o != keep && rng.random::<f64>() < impossible;
            log_lik.push(if cut {
                f64::NEG_INFINITY
            } else {
                -scale * rng.random::<f64>()
            });
            let u: f64 = rng.random();
            term.push(if u < edge / 2.0 {
                0.0
            } else if u < edge {
                1.0
            } else {
                rng.random()
            });
        }
    }
    let mut spans = Vec::new();
    let mut start = 0;
    for &len in lens {
        spans.push((start, len));
        start += len;
    }
    let tables = OptionTables::new(total, k, log_lik, act, term).unwrap();
    (tables, spans)
}

/// [`random_tables`] drawn again until every trajectory has a posterior (exact 0/1 terminations
/// and impossible options together can make a trajectory impossible).
fn possible_tables(
    rng: &mut dyn Rng,
    lens: &[usize],
    k: usize,
    edge: f64,
    scale: f64,
    impossible: f64,
) -> (OptionTables, Vec<(usize, usize)>) {
    for _ in 0..1000 {
        let (tables, spans) = random_tables(rng, lens, k, edge, scale, impossible);
        let mut p = Posterior::default();
        if spans
            .iter()
            .all(|&(s, l)| forward_backward_into(tables.slice(s, l), &mut p).is_ok())
        {
            return (tables, spans);
        }
    }
    panic!("no possible tables for K = {k}, lengths {lens:?}");
}

/// Whether two posteriors hold the same bits: γ, log p(τ) and the per-step factors.
fn same_bits(a: &Posterior, b: &Posterior) -> Result<(), String> {
    if (a.steps(), a.options()) != (b.steps(), b.options()) {
        return Err(format!(
            "shape {}×{} vs {}×{}",
            a.steps(),
            a.options(),
            b.steps(),
            b.options()
        ));
    }
    if a.log_likelihood().to_bits() != b.log_likelihood().to_bits() {
        return Err(format!(
            "log p {:e} vs {:e}",
            a.log_likelihood(),
            b.log_likelihood()
        ));
    }
    if let Some(i) = (0..a.raw().len()).find(|&i| a.raw()[i].to_bits() != b.raw()[i].to_bits()) {
        return Err(format!("γ cell {i}: {:e} vs {:e}", a.raw()[i], b.raw()[i]));
    }
    if a.scales().len() != b.scales().len() {
        return Err("number of scales".into());
    }
    let scales = a.scales().iter().zip(b.scales());
    for (t, (x, y)) in scales.enumerate() {
        if x.map(f64::to_bits) != y.map(f64::to_bits) {
            return Err(format!("step {t}: (s, r) {x:?} vs {y:?}"));
        }
    }
    Ok(())
}

/// The per-trajectory posteriors, by the dispatching and by the portable kernel (which agree).
fn one_by_one(views: &[TablesRef<'_>]) -> Vec<Posterior> {
    views
        .iter()
        .map(|v| {
            let mut p = Posterior::default();
            forward_backward_into(*v, &mut p).unwrap();
            let mut q = Posterior::default();
            forward_backward_portable(*v, &mut q).unwrap();
            same_bits(&p, &q).unwrap();
            p
        })
        .collect()
}

/// A batch entry point (dispatched or portable).
type BatchRun =
    fn(&[TablesRef<'_>], &mut [Posterior], &mut BatchWorkspace) -> Result<(), BatchError>;

/// The batch kernel (AVX2 where the CPU has it, and portable) against the per-trajectory one,
/// with reused posteriors and workspace.
fn check(case: &str, tables: &OptionTables, spans: &[(usize, usize)], ws: &mut BatchWorkspace) {
    let views: Vec<TablesRef<'_>> = spans.iter().map(|&(s, l)| tables.slice(s, l)).collect();
    let reference = one_by_one(&views);
    let runs: [(&str, BatchRun); 2] = [
        ("dispatched", forward_backward_batch),
        ("portable", forward_backward_batch_portable),
    ];
    for (name, run) in runs {
        // Posteriors that held something else before, as in the EM loop.
        let mut out: Vec<Posterior> = reference.iter().rev().cloned().collect();
        run(&views, &mut out, ws).unwrap_or_else(|(i, e)| panic!("{case} {name}: {i}: {e}"));
        for (i, (got, want)) in out.iter().zip(&reference).enumerate() {
            same_bits(got, want).unwrap_or_else(|e| panic!("{case} {name}: trajectory {i}: {e}"));
        }
    }
    // The lane kernel itself (not its per-trajectory fallback) on each batch of four.
    let k = tables.options();
    for portable in [false, true] {
        let mut out: Vec<Posterior> = reference.iter().rev().cloned().collect();
        let batches = views.chunks(4).zip(out.chunks_mut(4));
        for (b, (views, out)) in batches.enumerate() {
            let ran = lane_kernel(views, out, ws, portable);
            assert_eq!(ran, k <= 8, "{case}: batch {b}, portable {portable}");
        }
        if k <= 8 {
            for (i, (got, want)) in out.iter().zip(&reference).enumerate() {
                same_bits(got, want).unwrap_or_else(|e| {
                    panic!("{case}: lane kernel (portable {portable}), trajectory {i}: {e}")
                });
            }
        }
    }
}

#[test]
fn batch_equals_per_trajectory_kernel_bit_for_bit() {
    let mut rng = seeded(31, 0);
    let mut ws = BatchWorkspace::default();
    let mut cases = 0;
    for k in 1..=8 {
        for round in 0..12 {
            // Equal lengths, T = 1, unequal lengths, partial batches (1..7 trajectories).
            let n = 1 + (round * 5 + k) % 9;
            let lens: Vec<usize> = match round % 4 {
                0 => vec![40; n],
                1 => (0..n).map(|i| 1 + i % 2).collect(),
                _ => (0..n).map(|_| rng.random_range(1..90)).collect(),
            };
            let (edge, scale, impossible) = match round % 3 {
                0 => (0.0, 5.0, 0.0),
                1 => (0.3, 30.0, 0.2),
                _ => (0.1, 800.0, 0.1),
            };
            let (tables, spans) = possible_tables(&mut rng, &lens, k, edge, scale, impossible);
            check(
                &format!("K = {k}, round {round}, lens {lens:?}"),
                &tables,
                &spans,
                &mut ws,
            );
            cases += 1;
        }
    }
    // More options than the batch kernel takes: each trajectory alone, the same bits.
    for k in [9, 13] {
        let (tables, spans) = possible_tables(&mut rng, &[30, 7, 1, 12, 30], k, 0.1, 5.0, 0.1);
        check(&format!("K = {k}"), &tables, &spans, &mut ws);
        cases += 1;
    }
    assert_eq!(cases, 98);
}

/// Subnormal normalisers (the 2^64 rescue) and subnormal terminating masses in some lanes of a
/// batch and not in others, at different steps.
#[test]
fn rescued_steps_are_bit_identical() {
    let mut rng = seeded(32, 0);
    let mut ws = BatchWorkspace::default();
    // The step of `a_subnormal_normaliser_is_scaled_back...` (forward_backward.rs): only an
    // option e^-707 less likely than the step's best carries mass at step 1.
    let third = 1.0 / 3.0;
    let rescue = (
        [0.0, 0.0, 0.0, -707.0, 0.0, -800.0, 0.0, 0.0, 0.0],
        [1e-10, 0.0, 1.0 - 1e-10, 0.0, 1.0, 0.0, third, third, third],
        // A terminating mass of 1e-320 at step 1, so that r_1 (= 2^64 g_0 after the rescue) is
        // not 0 and the rescue shows in the scales.
        [0.0, 0.0, 0.0, 0.0, 0.0, 1e-320, 0.5, 0.5, 0.5],
    );
    for shape in 0..6 {
        let lens = [
            [3, 20, 3, 9],
            [20, 3, 3, 3],
            [3, 1, 7, 3],
            [3, 3, 3, 3],
            [3, 1, 50, 2],
            [2, 3, 2, 2],
        ][shape];
        let (base, spans) = random_tables(&mut rng, &lens, 3, 0.1, 4.0, 0.0);
        let r = base.as_ref();
        let (mut ll, mut act, mut term) = (
            r.log_lik.to_vec(),
            r.activation.to_vec(),
            r.termination.to_vec(),
        );
        for (i, &(start, len)) in spans.iter().enumerate() {
            if len == 3 && (i + shape) % 2 == 0 {
                ll[start * 3..start * 3 + 9].copy_from_slice(&rescue.0);
                act[start * 3..start * 3 + 9].copy_from_slice(&rescue.1);
                term[start * 3..start * 3 + 9].copy_from_slice(&rescue.2);
            } else if len > 2 {
                // A subnormal terminating mass at step 1.
                for o in 0..3 {
                    term[(start + 1) * 3 + o] = 1e-310 * (1.0 + o as f64);
                }
            }
        }
        let tables = OptionTables::new(base.steps(), 3, ll, act, term).unwrap();
        let views: Vec<_> = spans.iter().map(|&(s, l)| tables.slice(s, l)).collect();
        // The rescue happened in the per-trajectory kernel: r_1 is 2^64 g_0.
        let rescued = one_by_one(&views)
            .iter()
            .any(|p| p.steps() == 3 && p.scales()[1][1] > 1e18);
        assert!(rescued, "shape {shape}: no rescued step");
        check(&format!("shape {shape}"), &tables, &spans, &mut ws);
    }
}

/// `base` with every option impossible (log-likelihood −∞) at row `row` of the stacked tables.
fn impossible_step(base: &OptionTables, row: usize) -> OptionTables {
    let (r, k) = (base.as_ref(), base.options());
    let mut ll = r.log_lik.to_vec();
    ll[row * k..(row + 1) * k].fill(f64::NEG_INFINITY);
    let (activation, termination) = (r.activation.to_vec(), r.termination.to_vec());
    OptionTables::new(base.steps(), k, ll, activation, termination).unwrap()
}

/// A trajectory with an impossible step in a batch: the same error as the per-trajectory kernel
/// gives, at the right index; the others of the batch are unaffected in a later, clean run.
#[test]
fn impossible_data_gives_the_per_trajectory_error() {
    let mut rng = seeded(33, 0);
    let mut ws = BatchWorkspace::default();
    for (bad, k) in [(0, 2), (2, 3), (5, 4), (3, 1)] {
        let lens = [10, 12, 10, 8, 10, 11];
        let (base, spans) = random_tables(&mut rng, &lens, k, 0.1, 4.0, 0.0);
        let tables = impossible_step(&base, spans[bad].0 + 4);
        let views: Vec<_> = spans.iter().map(|&(s, l)| tables.slice(s, l)).collect();
        let mut alone = Posterior::default();
        let expected = forward_backward_into(views[bad], &mut alone).unwrap_err();
        let mut out = vec![Posterior::default(); views.len()];
        let (i, err) = forward_backward_batch(&views, &mut out, &mut ws).unwrap_err();
        assert_eq!((i, err.to_string()), (bad, expected.to_string()));
        let (i, err) = forward_backward_batch_portable(&views, &mut out, &mut ws).unwrap_err();
        assert_eq!((i, err.to_string()), (bad, expected.to_string()));
        let e = posteriors(&tables, &spans).unwrap_err();
        assert!(
            e.to_string().contains(&format!("trajectory {bad}")),
            "K = {k}: {e}"
        );
    }
    // The same through `posteriors` with several batches per parallel task: the error names the
    // trajectory's own index, not its place in the sorted order or in its task.
    let lens: Vec<usize> = (0..40).map(|i| 6 + (i * 7) % 13).collect();
    let (base, spans) = random_tables(&mut rng, &lens, 3, 0.1, 4.0, 0.0);
    let tables = impossible_step(&base, spans[29].0 + 2);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let e = pool.install(|| posteriors(&tables, &spans)).unwrap_err();
    assert!(e.to_string().contains("trajectory 29"), "{e}");

    // Tables and posteriors of different counts, and views of the wrong shape.
    let (tables, spans) = random_tables(&mut rng, &[5, 5], 2, 0.1, 4.0, 0.0);
    let views: Vec<_> = spans.iter().map(|&(s, l)| tables.slice(s, l)).collect();
    let mut out = vec![Posterior::default()];
    assert!(forward_backward_batch(&views, &mut out, &mut ws).is_err());
    let short = [0.0; 3];
    let bad = TablesRef {
        steps: 2,
        options: 2,
        log_lik: &short,
        activation: &short,
        termination: &short,
    };
    let mut out = vec![Posterior::default(); 2];
    let (i, err) = forward_backward_batch(&[views[0], bad], &mut out, &mut ws).unwrap_err();
    assert_eq!(i, 1);
    assert!(err.to_string().contains("OptionTables::new"), "{err}");
}

/// The E-step over a data set (which takes the batch path for few options and many
/// trajectories) gives the per-trajectory posteriors, on one thread and on two, in index order;
/// with 300 trajectories a parallel task runs up to 16 batches, each prefetching the next.
#[test]
fn posteriors_are_the_per_trajectory_ones_for_any_thread_count() {
    let mut rng = seeded(34, 0);
    for (k, n) in [
        (1, 37),
        (2, 37),
        (3, 37),
        (4, 37),
        (6, 37),
        (2, 300),
        (3, 300),
    ] {
        let lens: Vec<usize> = (0..n).map(|_| rng.random_range(1..120)).collect();
        let (tables, spans) = possible_tables(&mut rng, &lens, k, 0.1, 10.0, 0.05);
        let views: Vec<_> = spans.iter().map(|&(s, l)| tables.slice(s, l)).collect();
        let reference = one_by_one(&views);
        let total: f64 = reference.iter().map(Posterior::log_likelihood).sum();
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let e = pool.install(|| posteriors(&tables, &spans)).unwrap();
            assert_eq!(e.log_likelihood.to_bits(), total.to_bits(), "K = {k}");
            for (i, (got, want)) in e.posteriors.iter().zip(&reference).enumerate() {
                same_bits(got, want)
                    .unwrap_or_else(|m| panic!("K = {k}, {threads} threads, trajectory {i}: {m}"));
            }
        }
    }
}
