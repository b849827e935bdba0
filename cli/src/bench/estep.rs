//! The E-step kernel figures: `estep/K{k}/T{t}` (the forward–backward pass on random tables),
//! `estep_traffic/K{k}/T{t}` (the same memory accesses without the arithmetic, the floor the
//! kernel is compared with), `memcpy` (the machine's copy bandwidth, the reference of the
//! bandwidth fractions in [`super::derived`]) and `estep_batch/K{k}/N{1000,40}xT100` (the batch
//! kernel on 1000 or 40 trajectories of 100 steps, with the per-trajectory kernel on the same
//! data as its `/per_trajectory` sibling).
//!
//! The batch figures' model is a time-homogeneous option model with categorical actions, so that
//! it is also an ordinary 2K-state HMM: with `OPTINF_BENCH_EXPORT=<dir>` in the environment, each
//! is written to `<dir>/estep_batch_K{k}.json` (model, actions, lengths, log-likelihood and the
//! first trajectory's posterior) for `scripts/peers/estep_batch_hmmlearn.py`, which times
//! hmmlearn's `score_samples(X, lengths)` on it.

use std::time::Instant;

use optinf_framework::em::{
    BatchWorkspace, OptionTables, Posterior, TablesRef, forward_backward_batch,
    forward_backward_into,
};
use optinf_framework::error::{Error, Result};
use optinf_framework::rand::RngExt;
use optinf_framework::rng::{sample_index, seeded};
use serde_json::json;

use super::{BenchOptions, Figure, Sink, measure, random_tables};

/// Bytes an E-step moves per (step, option) in our traffic model: the three tables read by the
/// forward pass (3 × 8), the termination table read again by the backward pass (8), the
/// posterior row written forward (16, and 16 more read for ownership of the cache line) and read
/// and written backward (32).
pub const ESTEP_BYTES_PER_CELL: f64 = 96.0;

/// `memcpy`: one copy of 64 MB (quick) or 256 MB of `f64`s.
fn memcpy(opts: &BenchOptions) -> Result<Figure> {
    let n = if opts.quick { 8 << 20 } else { 32 << 20 }; // f64s: 64 MB or 256 MB
    let src = vec![1.0f64; n];
    let mut dst = vec![0.0f64; n];
    let mut f = measure("memcpy", if opts.quick { 3 } else { 7 }, || {
        dst.copy_from_slice(std::hint::black_box(&src));
        Ok(dst[n / 2])
    })?;
    let bytes = (n * 8) as f64;
    f.work = Some((bytes, "bytes"));
    f.extra.insert(
        "read_plus_write_bytes_per_s".into(),
        json!(2.0 * bytes / f.median_s),
    );
    Ok(f)
}

/// `memcpy`, then `estep/K{k}/T{t}` over the grid of sizes, each K ≥ 8 at T = 10^5 followed by
/// its `estep_traffic` floor, then the batch figures.
pub(super) fn figures(opts: &BenchOptions, sink: &mut Sink<'_>) -> Result<()> {
    kernel_figures(opts, sink)?;
    batch_figures(opts, sink)
}

/// `memcpy`, `estep/K{k}/T{t}` and `estep_traffic/K{k}/T{t}`.
fn kernel_figures(opts: &BenchOptions, sink: &mut Sink<'_>) -> Result<()> {
    if opts.wants("memcpy") {
        sink.push(memcpy(opts)?);
    }
    let ts: &[usize] = if opts.quick {
        &[1_000, 100_000]
    } else {
        &[1_000, 100_000, 1_000_000]
    };
    let ks: &[usize] = if opts.quick { &[2, 8] } else { &[2, 8, 20, 50] };
    for &t in ts {
        for &k in ks {
            let name = format!("estep/K{k}/T{t}");
            if !opts.wants(&name) {
                continue;
            }
            let tables = random_tables(t, k, (t * 100 + k) as u64);
            let reps = if t >= 1_000_000 {
                3
            } else if t >= 100_000 {
                7
            } else {
                21
            };
            // The posterior is reused from call to call, as the EM loop reuses it.
            let mut post = Posterior::default();
            let mut f = measure(&name, reps, || {
                forward_backward_into(tables.as_ref(), &mut post)?;
                Ok(post.log_likelihood())
            })?;
            let cells = (t * k) as f64;
            f.work = Some((t as f64, "steps"));
            f.extra
                .insert("ns_per_cell".into(), json!(f.median_s * 1e9 / cells));
            f.extra.insert(
                "model_bytes_per_s".into(),
                json!(ESTEP_BYTES_PER_CELL * cells / f.median_s),
            );
            sink.push(f);
            let traffic = format!("estep_traffic/K{k}/T{t}");
            if t == 100_000 && k >= 8 && opts.wants(&traffic) {
                let mut rows = vec![0.0; 2 * t * k];
                let f = measure(&traffic, reps, || {
                    Ok(estep_traffic(tables.as_ref(), &mut rows))
                })?;
                sink.push(f);
            }
        }
    }
    Ok(())
}

/// The E-step's memory accesses without its arithmetic, the floor its time is compared with:
/// a forward pass that reads the three tables and writes each step's 2K-wide row, and a
/// backward pass that reads the rows and the termination table in reverse and writes the rows.
fn estep_traffic(tables: TablesRef<'_>, rows: &mut [f64]) -> f64 {
    let k = tables.options;
    let forward = tables
        .log_lik
        .chunks_exact(k)
        .zip(tables.activation.chunks_exact(k))
        .zip(tables.termination.chunks_exact(k))
        .zip(rows.chunks_exact_mut(2 * k));
    for (((ll, eta), beta), row) in forward {
        let (stay, switch) = row.split_at_mut(k);
        for o in 0..k {
            stay[o] = ll[o] + beta[o];
            switch[o] = eta[o];
        }
    }
    let backward = rows
        .chunks_exact_mut(2 * k)
        .rev()
        .zip(tables.termination.chunks_exact(k).rev());
    for (row, beta) in backward {
        let (stay, switch) = row.split_at_mut(k);
        for o in 0..k {
            stay[o] *= beta[o];
            switch[o] += stay[o];
        }
    }
    rows[0]
}

/// Trajectories and steps of the batch figures.
const BATCH_N: usize = 1000;
/// Trajectories of the batch figures whose tables and posteriors stay in the caches (3.2 MB for
/// K = 8 at N = 1000 trajectories would not), the kernels' speed without the memory's.
const BATCH_N_CACHED: usize = 40;
const BATCH_T: usize = 100;
/// Action symbols of the batch figures' categorical sub-policies.
const SYMBOLS: usize = 4;

/// A time-homogeneous option model with categorical actions and data sampled from it: its
/// component tables, and what the hmmlearn peer needs to build the same model as a 2K-state HMM.
struct HomogeneousModel {
    /// η(o).
    activation: Vec<f64>,
    /// β(o).
    termination: Vec<f64>,
    /// π(a | o), `[o][a]`.
    emission: Vec<Vec<f64>>,
    /// The actions of all trajectories, one after the other.
    actions: Vec<usize>,
    lengths: Vec<usize>,
}

impl HomogeneousModel {
    /// A random model (activations from a flat Dirichlet-like draw, terminations in [0.05, 0.3],
    /// emissions that favour one symbol per option) and `n` trajectories of `t_len` steps drawn
    /// from it, all from `seed`.
    fn sample(k: usize, n: usize, t_len: usize, seed: u64) -> Self {
        let mut rng = seeded(seed, 0);
        let normalised = |v: Vec<f64>| {
            let s: f64 = v.iter().sum();
            v.into_iter().map(|x| x / s).collect::<Vec<f64>>()
        };
        let activation = normalised((0..k).map(|_| rng.random::<f64>() + 0.2).collect());
        let termination = (0..k).map(|_| 0.05 + 0.25 * rng.random::<f64>()).collect();
        let emission = (0..k)
            .map(|o| {
                let raw = (0..SYMBOLS)
                    .map(|a| rng.random::<f64>() + if a == o % SYMBOLS { 2.0 } else { 0.1 })
                    .collect();
                normalised(raw)
            })
            .collect();
        let mut model = HomogeneousModel {
            activation,
            termination,
            emission,
            actions: Vec::with_capacity(n * t_len),
            lengths: vec![t_len; n],
        };
        for _ in 0..n {
            let mut o = sample_index(&model.activation, &mut rng);
            for t in 0..t_len {
                if t > 0 && rng.random::<f64>() < model.termination[o] {
                    o = sample_index(&model.activation, &mut rng);
                }
                model
                    .actions
                    .push(sample_index(&model.emission[o], &mut rng));
            }
        }
        model
    }

    /// The component tables of the stacked trajectories (log π(a_t | o), η, β at every step).
    fn tables(&self) -> Result<OptionTables> {
        let k = self.activation.len();
        let mut log_lik = Vec::with_capacity(self.actions.len() * k);
        for &a in &self.actions {
            log_lik.extend(self.emission.iter().map(|e| e[a].ln()));
        }
        let steps = self.actions.len();
        let activation = self.activation.repeat(steps);
        let termination = self.termination.repeat(steps);
        Ok(OptionTables::new(
            steps,
            k,
            log_lik,
            activation,
            termination,
        )?)
    }

    /// The JSON the hmmlearn peer reads, with optinf's results on it to check against.
    fn export(&self, log_likelihood: f64, first: &Posterior) -> serde_json::Value {
        let gamma: Vec<&[f64]> = first.raw().chunks(2 * first.options()).collect();
        json!({
            "options": self.activation.len(),
            "symbols": SYMBOLS,
            "activation": self.activation,
            "termination": self.termination,
            "emission": self.emission,
            "actions": self.actions,
            "lengths": self.lengths,
            "log_likelihood": log_likelihood,
            "state_order": "state b*K + o: (option o, termination b), b = 1 when o was activated at this step",
            "first_posterior": gamma,
        })
    }
}

/// `estep_batch/K{k}/N1000xT100` and its `/per_trajectory` sibling, K = 2, 3, 4, 8: the batch
/// kernel and the per-trajectory kernel on one thread on the same 1000 trajectories, timed in
/// alternation; the batch figure carries the speed-up (per-trajectory median over batch median).
/// Then the same at N = 40 trajectories (`estep_batch/K{k}/N40xT100`), whose data stay in the
/// caches: at N = 1000 a slow or shared memory can bound both kernels.
fn batch_figures(opts: &BenchOptions, sink: &mut Sink<'_>) -> Result<()> {
    let export = std::env::var_os("OPTINF_BENCH_EXPORT").map(std::path::PathBuf::from);
    for (k, n) in [2usize, 3, 4, 8]
        .into_iter()
        .flat_map(|k| [(k, BATCH_N), (k, BATCH_N_CACHED)])
    {
        let name = format!("estep_batch/K{k}/N{n}xT{BATCH_T}");
        if !opts.wants(&name) {
            continue;
        }
        let model = HomogeneousModel::sample(k, n, BATCH_T, 1000 + k as u64);
        let tables = model.tables()?;
        let views: Vec<TablesRef<'_>> =
            (0..n).map(|i| tables.slice(i * BATCH_T, BATCH_T)).collect();
        let mut batch_out = vec![Posterior::default(); n];
        let mut single_out = vec![Posterior::default(); n];
        let mut ws = BatchWorkspace::default();
        let mut batch = || -> Result<f64> {
            forward_backward_batch(&views, &mut batch_out, &mut ws)
                .map_err(|(i, e)| Error::from(e.in_trajectory(i)))?;
            Ok(batch_out.iter().map(Posterior::log_likelihood).sum())
        };
        let mut single = || -> Result<f64> {
            for (v, p) in views.iter().zip(single_out.iter_mut()) {
                forward_backward_into(*v, p)?;
            }
            Ok(single_out.iter().map(Posterior::log_likelihood).sum())
        };
        let reps = if opts.quick { 5 } else { 21 };
        let (ll, [mut fb, mut fs]) = alternate(&name, reps, &mut batch, &mut single)?;
        if batch_out != single_out {
            return Err(Error::input(
                "bench estep_batch",
                "the batch and the per-trajectory kernels disagree",
            ));
        }
        let steps = (n * BATCH_T) as f64;
        for f in [&mut fb, &mut fs] {
            f.work = Some((steps, "steps"));
            f.extra
                .insert("ns_per_step".into(), json!(f.median_s * 1e9 / steps));
        }
        fb.extra.insert(
            "speedup_over_per_trajectory".into(),
            json!(fs.median_s / fb.median_s),
        );
        fb.extra.insert("log_likelihood".into(), json!(ll));
        sink.push(fb);
        sink.push(fs);
        if let Some(dir) = export.as_ref().filter(|_| n == BATCH_N) {
            let path = dir.join(format!("estep_batch_K{k}.json"));
            let text = model.export(ll, &batch_out[0]).to_string();
            std::fs::create_dir_all(dir)
                .and_then(|()| std::fs::write(&path, text))
                .map_err(|e| {
                    Error::input("OPTINF_BENCH_EXPORT", format!("{}: {e}", path.display()))
                })?;
        }
    }
    Ok(())
}

/// Times `a` (figure `name`) and `b` (figure `{name}/per_trajectory`) `reps` times each, in
/// alternation after one warm-up of each, so that a change of machine load hits both alike.
/// Returns `a`'s last result and the two figures.
fn alternate(
    name: &str,
    reps: usize,
    a: &mut dyn FnMut() -> Result<f64>,
    b: &mut dyn FnMut() -> Result<f64>,
) -> Result<(f64, [Figure; 2])> {
    a()?;
    b()?;
    let mut times = [Vec::with_capacity(reps), Vec::with_capacity(reps)];
    let mut last = 0.0;
    for _ in 0..reps {
        let t0 = Instant::now();
        last = std::hint::black_box(a()?);
        times[0].push(t0.elapsed().as_secs_f64());
        let t0 = Instant::now();
        std::hint::black_box(b()?);
        times[1].push(t0.elapsed().as_secs_f64());
    }
    let figure = |name: String, mut t: Vec<f64>| {
        t.sort_by(f64::total_cmp);
        Figure {
            name,
            median_s: t[t.len() / 2],
            min_s: t[0],
            max_s: t[t.len() - 1],
            reps,
            work: None,
            extra: serde_json::Map::new(),
        }
    };
    let [ta, tb] = times;
    let fa = figure(name.to_string(), ta);
    let fb = figure(format!("{name}/per_trajectory"), tb);
    Ok((last, [fa, fb]))
}
