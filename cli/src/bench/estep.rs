//! The E-step kernel figures: `estep/K{k}/T{t}` (the forward–backward pass on random tables),
//! `estep_traffic/K{k}/T{t}` (the same memory accesses without the arithmetic, the floor the
//! kernel is compared with) and `memcpy` (the machine's copy bandwidth, the reference of the
//! bandwidth fractions in [`super::derived`]).

use optinf_framework::em::{Posterior, TablesRef, forward_backward_into};
use optinf_framework::error::Result;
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
/// its `estep_traffic` floor.
pub(super) fn figures(opts: &BenchOptions, sink: &mut Sink<'_>) -> Result<()> {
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
