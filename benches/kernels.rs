//! Criterion benchmarks of the hot kernels: the E-step (structured forward–backward and
//! posteriors) over K options and T steps, and pendulum episodes. `optinf bench --json` runs the
//! whole suite (with the peers' figures in `scripts/bench_vs_peers.py`); these give criterion's
//! confidence intervals and change detection between runs of `cargo bench`.

#![allow(clippy::unwrap_used, missing_docs)]

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use optinf_framework::em::forward_backward;

#[path = "../cli/src/bench/tables.rs"]
mod tables;
use tables::random_tables;

/// The E-step alone, from given component tables (issue 8: K ∈ {2, 8, 20, 50}; T = 10^3, 10^5 —
/// T = 10^6 is in `optinf bench`, too slow for criterion's repetitions).
fn estep(c: &mut Criterion) {
    let mut group = c.benchmark_group("estep");
    group.sample_size(20);
    for t in [1_000usize, 100_000] {
        for k in [2usize, 8, 20, 50] {
            let tables = random_tables(t, k, (t * 100 + k) as u64);
            group.throughput(Throughput::Elements(t as u64));
            group.bench_with_input(
                BenchmarkId::new(format!("K{k}"), t),
                &tables,
                |b, tables| b.iter(|| forward_backward(tables.as_ref()).unwrap()),
            );
        }
    }
    group.finish();
}

criterion_group!(benches, estep);
criterion_main!(benches);
