//! The memory probe: `estep_memory/K20/T1000000`, the peak extra resident memory of one E-step,
//! measured in a fresh process (`optinf bench-memory-probe`) because the peak resident size
//! belongs to the whole process. Not in a quick run.

use std::time::Instant;

use optinf_framework::em::forward_backward;
use optinf_framework::error::{Error, Result};
use serde_json::{Map, Value, json};

use super::{BenchOptions, Figure, Sink, random_tables};

/// `estep_memory/K20/T1000000`, unless the run is quick.
pub(super) fn figures(opts: &BenchOptions, sink: &mut Sink<'_>) -> Result<()> {
    if opts.wants("estep_memory") && !opts.quick {
        sink.push(estep_memory()?);
    }
    Ok(())
}

/// Peak extra memory of one E-step at T = 10^6, K = 20, in a fresh process (the peak resident
/// size is a property of the whole process).
fn estep_memory() -> Result<Figure> {
    let exe = std::env::current_exe().map_err(|e| Error::io("current executable", e))?;
    let out = std::process::Command::new(exe)
        .arg("bench-memory-probe")
        .output()
        .map_err(|e| Error::io("bench-memory-probe", e))?;
    if !out.status.success() {
        return Err(Error::input(
            "bench estep_memory",
            String::from_utf8_lossy(&out.stderr).into_owned(),
        ));
    }
    let v: Value =
        serde_json::from_slice(&out.stdout).map_err(|e| Error::json("bench-memory-probe", &e))?;
    let mut f = Figure {
        name: "estep_memory/K20/T1000000".into(),
        median_s: v["seconds"].as_f64().unwrap_or(f64::NAN),
        min_s: v["seconds"].as_f64().unwrap_or(f64::NAN),
        max_s: v["seconds"].as_f64().unwrap_or(f64::NAN),
        reps: 1,
        work: None,
        extra: Map::new(),
    };
    for k in ["peak_extra_bytes", "posterior_bytes", "ratio_to_posterior"] {
        f.extra.insert(k.into(), v[k].clone());
    }
    Ok(f)
}

fn rss_kib(field: &str) -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status
        .lines()
        .find(|l| l.starts_with(field))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

/// The probe run by the `estep_memory` benchmark in its own process: prints JSON.
pub fn memory_probe() -> Result<Value> {
    let (t, k) = (1_000_000usize, 20usize);
    let tables = random_tables(t, k, 1);
    // Touch everything, then measure the resident size before the E-step and the peak after.
    let before = rss_kib("VmRSS:").unwrap_or(f64::NAN) * 1024.0;
    let t0 = Instant::now();
    let post = forward_backward(tables.as_ref())?;
    let seconds = t0.elapsed().as_secs_f64();
    let peak = rss_kib("VmHWM:").unwrap_or(f64::NAN) * 1024.0;
    std::hint::black_box(post.log_likelihood());
    let posterior_bytes = (t * k * 2 * 8) as f64;
    Ok(json!({
        "seconds": seconds,
        "peak_extra_bytes": peak - before,
        "posterior_bytes": posterior_bytes,
        "ratio_to_posterior": (peak - before) / posterior_bytes,
    }))
}
