//! `optinf bench`: the benchmark suite (issue 8). Every figure is a median over repetitions after a
//! warm-up, printed as a human line and, with `--json`, as one `JSON {...}` line — the format of
//! the peer scripts in `bench/`, so one script can put them side by side. Speed is measured here,
//! never in timed tests; quote ratios between figures of one run (the machines are shared).
//!
//! This module holds the suite's options, the [`Figure`] type, the timing loop, the runner and the
//! [`derived`] figures; each family of figures is measured in its own module, in the order
//! [`run`] calls them.

mod em;
mod estep;
mod grid;
mod memory;
mod pendulum;
mod plugin;
mod tables;
mod threads;
mod updates;

use std::path::PathBuf;
use std::time::Instant;

use optinf_framework::error::Result;
use serde_json::{Map, Value, json};

pub use memory::memory_probe;
pub use tables::random_tables;

/// One measured figure.
#[derive(Debug, Clone)]
pub struct Figure {
    /// A stable name, e.g. `estep/K8/T100000`.
    pub name: String,
    /// Median seconds per repetition.
    pub median_s: f64,
    /// Fastest repetition.
    pub min_s: f64,
    /// Slowest repetition.
    pub max_s: f64,
    /// Repetitions timed.
    pub reps: usize,
    /// Work per repetition and its unit (for a throughput), if any.
    pub work: Option<(f64, &'static str)>,
    /// Further numbers (ratios, bandwidths, iteration counts).
    pub extra: Map<String, Value>,
}

impl Figure {
    /// Work per second at the median.
    pub fn per_s(&self) -> Option<f64> {
        self.work.map(|(w, _)| w / self.median_s)
    }

    /// The JSON line.
    pub fn json(&self) -> Value {
        let mut v = json!({
            "name": self.name,
            "median_s": self.median_s,
            "min_s": self.min_s,
            "max_s": self.max_s,
            "reps": self.reps,
        });
        if let Some((w, unit)) = self.work {
            v["work"] = json!(w);
            v["unit"] = json!(unit);
            v["per_s_median"] = json!(self.per_s());
        }
        for (k, x) in &self.extra {
            v[k] = x.clone();
        }
        v
    }

    /// The human line.
    pub fn line(&self) -> String {
        let mut s = format!(
            "{}: median {:.3} ms (min {:.3}, max {:.3}) over {} reps",
            self.name,
            self.median_s * 1e3,
            self.min_s * 1e3,
            self.max_s * 1e3,
            self.reps
        );
        if let Some((w, unit)) = self.work {
            s.push_str(&format!("; {:.4e} {unit}/s", w / self.median_s));
        }
        for (k, x) in &self.extra {
            s.push_str(&format!("; {k} {x}"));
        }
        s
    }
}

/// What to run.
#[derive(Debug, Clone, Default)]
pub struct BenchOptions {
    /// Smaller sizes and fewer repetitions (a smoke run).
    pub quick: bool,
    /// Only figures whose name starts with one of these (all when empty).
    pub only: Vec<String>,
    /// The linear-Gaussian plugin for the overhead benchmark (default: next to this program).
    pub plugin: Option<PathBuf>,
}

impl BenchOptions {
    fn wants(&self, name: &str) -> bool {
        self.only.is_empty() || self.only.iter().any(|p| name.starts_with(p.as_str()))
    }
}

/// The figures measured so far; `out` hears each one as it is added.
struct Sink<'a> {
    out: &'a mut dyn FnMut(&Figure),
    figures: Vec<Figure>,
}

impl Sink<'_> {
    fn push(&mut self, f: Figure) {
        (self.out)(&f);
        self.figures.push(f);
    }
}

/// Times `f` `reps` times after one untimed warm-up.
fn measure<T>(name: &str, reps: usize, mut f: impl FnMut() -> Result<T>) -> Result<Figure> {
    f()?;
    let mut times = Vec::with_capacity(reps);
    for _ in 0..reps {
        let t0 = Instant::now();
        std::hint::black_box(f()?);
        times.push(t0.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    Ok(Figure {
        name: name.to_string(),
        median_s: times[times.len() / 2],
        min_s: times[0],
        max_s: times[times.len() - 1],
        reps,
        work: None,
        extra: Map::new(),
    })
}

/// Runs the suite; `out` hears every figure as it is measured.
pub fn run(opts: &BenchOptions, out: &mut dyn FnMut(&Figure)) -> Result<Vec<Figure>> {
    let registry = optinf::registry()?;
    let mut sink = Sink {
        out,
        figures: Vec::new(),
    };
    estep::figures(opts, &mut sink)?;
    memory::figures(opts, &mut sink)?;
    em::figures(&registry, opts, &mut sink)?;
    plugin::figures(opts, &mut sink)?;
    grid::figures(&registry, opts, &mut sink)?;
    pendulum::figures(opts, &mut sink)?;
    updates::figures(&registry, opts, &mut sink)?;
    threads::figures(&registry, opts, &mut sink)?;
    Ok(sink.figures)
}

/// The least-squares slope of log(time) on log(K) over the E-step figures at one T.
pub fn k_exponent(figures: &[Figure], t: usize, ks: &[usize]) -> Option<f64> {
    let pts: Vec<(f64, f64)> = ks
        .iter()
        .filter_map(|k| {
            figures
                .iter()
                .find(|f| f.name == format!("estep/K{k}/T{t}"))
                .map(|f| ((*k as f64).ln(), f.median_s.ln()))
        })
        .collect();
    if pts.len() < 2 {
        return None;
    }
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    Some(sxy / sxx)
}

/// Derived figures: the K exponent, T linearity and the E-step's bandwidth against memcpy.
pub fn derived(figures: &[Figure]) -> Vec<Value> {
    let mut out = Vec::new();
    if let Some(e) = k_exponent(figures, 100_000, &[8, 20, 50]) {
        out.push(json!({"name": "estep_k_exponent/T100000", "value": e, "note": "slope of log time on log K, K = 8, 20, 50"}));
    }
    for k in [8usize, 20] {
        let f = |t: usize| {
            figures
                .iter()
                .find(|f| f.name == format!("estep/K{k}/T{t}"))
                .map(|f| f.median_s)
        };
        if let (Some(a), Some(b)) = (f(100_000), f(1_000_000)) {
            out.push(json!({"name": format!("estep_t_ratio/K{k}"), "value": b / a, "note": "time at T = 10^6 over time at T = 10^5 (linear: 10)"}));
        }
    }
    let copy = figures.iter().find(|f| f.name == "memcpy").and_then(|f| {
        f.extra
            .get("read_plus_write_bytes_per_s")
            .and_then(Value::as_f64)
    });
    for k in [8usize, 20] {
        let time = |name: String| figures.iter().find(|f| f.name == name).map(|f| f.median_s);
        if let (Some(e), Some(floor)) = (
            time(format!("estep/K{k}/T100000")),
            time(format!("estep_traffic/K{k}/T100000")),
        ) {
            out.push(json!({"name": format!("estep/K{k}/T100000_over_traffic"), "value": e / floor, "note": "E-step time over the time of its memory accesses alone (1: memory-bound)"}));
        }
    }
    if let Some(c) = copy {
        for f in figures.iter().filter(|f| f.name.starts_with("estep/")) {
            if let Some(b) = f.extra.get("model_bytes_per_s").and_then(Value::as_f64) {
                out.push(json!({"name": format!("{}_bandwidth_fraction", f.name), "value": b / c, "note": "modelled E-step bytes/s over memcpy read+write bytes/s"}));
            }
        }
    }
    out
}
