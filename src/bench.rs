//! `optinf bench`: the benchmark suite (issue 8). Every figure is a median over repetitions after a
//! warm-up, printed as a human line and, with `--json`, as one `JSON {...}` line — the format of
//! the peer scripts in `bench/`, so one script can put them side by side. Speed is measured here,
//! never in timed tests; quote ratios between figures of one run (the machines are shared).

use std::path::PathBuf;
use std::time::Instant;

use nalgebra::DMatrix;
use optinf_framework::component::SampleWeights;
use optinf_framework::data::{Action, Actions, Dataset, Trajectory};
use optinf_framework::em::{
    OptionTables, Posterior, PreparedData, TablesRef, e_step, forward_backward,
    forward_backward_into, initialize, m_step, posteriors,
};
use optinf_framework::env::Environment;
use optinf_framework::error::{Error, Result};
use optinf_framework::policy::ActionMode;
use optinf_framework::rand_distr::{Distribution, StandardNormal};
use optinf_framework::registry::{EnvironmentContext, Registry};
use optinf_framework::rng::seeded;
use optinf_framework::spec::EmSpec;
use optinf_framework::{ModelSpec, OptionModel, SubPolicy};
use optinf_rl::dual::{DualOptions, HiRepsProblem, RepsProblem};
use optinf_rl::lspi::{LspiSettings, lspi_tabular};
use optinf_rl::transitions::Transitions;
use rand::{Rng, RngExt};
use serde_json::{Map, Value, json};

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
            v["per_s_median"] = json!(w / self.median_s);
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

/// Times `f` `reps` times after one untimed warm-up; `setup` runs before every call, untimed.
fn measure<S, T>(
    name: &str,
    reps: usize,
    mut setup: impl FnMut() -> S,
    mut f: impl FnMut(S) -> Result<T>,
) -> Result<Figure> {
    f(setup())?;
    let mut times = Vec::with_capacity(reps);
    for _ in 0..reps {
        let s = setup();
        let t0 = Instant::now();
        std::hint::black_box(f(s)?);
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

/// Random state-dependent component tables for T steps and K options (as an E-step sees them).
pub fn random_tables(t_len: usize, k: usize, seed: u64) -> OptionTables {
    let mut rng = seeded(seed, 0);
    let n = t_len * k;
    let mut log_lik = Vec::with_capacity(n);
    let mut act = Vec::with_capacity(n);
    let mut term = Vec::with_capacity(n);
    for _ in 0..t_len {
        let raw: Vec<f64> = (0..k).map(|_| rng.random::<f64>() + 0.1).collect();
        let s: f64 = raw.iter().sum();
        for r in raw {
            act.push(r / s);
            log_lik.push(-20.0 * rng.random::<f64>());
            term.push(rng.random::<f64>());
        }
    }
    // The tables are valid by construction.
    OptionTables::new(t_len, k, log_lik, act, term)
        .unwrap_or_else(|e| unreachable!("random tables: {e}"))
}

/// Bytes an E-step moves per (step, option) in our traffic model: the three tables read by the
/// forward pass (3 × 8), the termination table read again by the backward pass (8), the
/// posterior row written forward (16, and 16 more read for ownership of the cache line) and read
/// and written backward (32).
pub const ESTEP_BYTES_PER_CELL: f64 = 96.0;

fn memcpy(opts: &BenchOptions) -> Result<Figure> {
    let n = if opts.quick { 8 << 20 } else { 32 << 20 }; // f64s: 64 MB or 256 MB
    let src = vec![1.0f64; n];
    let mut dst = vec![0.0f64; n];
    let mut f = measure(
        "memcpy",
        if opts.quick { 3 } else { 7 },
        || (),
        |_| {
            dst.copy_from_slice(std::hint::black_box(&src));
            Ok(dst[n / 2])
        },
    )?;
    let bytes = (n * 8) as f64;
    f.work = Some((bytes, "bytes"));
    f.extra.insert(
        "read_plus_write_bytes_per_s".into(),
        json!(2.0 * bytes / f.median_s),
    );
    Ok(f)
}

fn estep(
    opts: &BenchOptions,
    out: &mut dyn FnMut(&Figure),
    figures: &mut Vec<Figure>,
) -> Result<()> {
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
            let mut f = measure(
                &name,
                reps,
                || (),
                |_| {
                    forward_backward_into(tables.as_ref(), &mut post)?;
                    Ok(post.log_likelihood())
                },
            )?;
            let cells = (t * k) as f64;
            f.work = Some((t as f64, "steps"));
            f.extra
                .insert("ns_per_cell".into(), json!(f.median_s * 1e9 / cells));
            f.extra.insert(
                "model_bytes_per_s".into(),
                json!(ESTEP_BYTES_PER_CELL * cells / f.median_s),
            );
            out(&f);
            figures.push(f);
            let traffic = format!("estep_traffic/K{k}/T{t}");
            if t == 100_000 && k >= 8 && opts.wants(&traffic) {
                let mut rows = vec![0.0; 2 * t * k];
                let f = measure(
                    &traffic,
                    reps,
                    || (),
                    |_| Ok(estep_traffic(tables.as_ref(), &mut rows)),
                )?;
                out(&f);
                figures.push(f);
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

fn pendulum_model(
    registry: &Registry,
    options: usize,
    sub_policy: &str,
    episodes: usize,
) -> Result<(OptionModel, Dataset)> {
    let spec = json!({
        "options": options,
        "features": {
            "quad": {"type": "polynomial", "input": "state", "degree": 2},
            "lin": {"type": "bias", "input": "state"}
        },
        "activation": {"type": "softmax", "features": "quad"},
        "termination": {"type": "logistic", "features": "quad", "init_prob": 0.5},
        "sub_policy": {"type": sub_policy, "features": "lin"},
        "init": {"type": "kmeans"}
    });
    let spec: ModelSpec =
        serde_json::from_value(spec).map_err(|e| Error::input("bench", e.to_string()))?;
    let mut env = optinf_envs::Pendulum::new(optinf_envs::PendulumSettings::default())?;
    let mut demo = optinf_envs::demonstrator_for(&env, &Value::Null)?;
    let data = optinf_envs::record(&mut env, demo.as_mut(), episodes, 0)?;
    let mut model = OptionModel::for_data(&spec, registry, &data)?;
    initialize(&mut model, Some(&data), &spec.init, 0)?;
    Ok((model, data))
}

/// One EM iteration (E-step and M-step) of the pendulum imitation model.
fn em_iteration(
    registry: &Registry,
    name: &str,
    sub_policy: &str,
    episodes: usize,
    reps: usize,
) -> Result<Figure> {
    let (mut model, data) = pendulum_model(registry, 3, sub_policy, episodes)?;
    let prepared = PreparedData::new(&model, &data)?;
    let em = EmSpec::default();
    let snapshot = model.snapshot();
    let mut f = measure(
        name,
        reps,
        || (),
        |_| {
            model.restore(&snapshot)?;
            let e = e_step(&model, &prepared)?;
            m_step(&mut model, &prepared, &e.posteriors, None, &em)?;
            Ok(e.log_likelihood)
        },
    )?;
    f.work = Some((data.total_steps() as f64, "steps"));
    Ok(f)
}

fn plugin_path(opts: &BenchOptions) -> Option<PathBuf> {
    if let Some(p) = &opts.plugin {
        return Some(p.clone());
    }
    let exe = std::env::current_exe().ok()?;
    let file = format!(
        "{}optinf_test_plugin_linear_gaussian{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    );
    let p = exe.parent()?.join(file);
    p.exists().then_some(p)
}

fn plugin_overhead(
    opts: &BenchOptions,
    out: &mut dyn FnMut(&Figure),
    figures: &mut Vec<Figure>,
) -> Result<()> {
    let Some(lib) = plugin_path(opts) else {
        eprintln!(
            "plugin_overhead: skipped; build the plugin first (cargo build --release -p optinf-test-plugin-linear-gaussian) or pass --plugin-lib"
        );
        return Ok(());
    };
    let registry = crate::registry_with_plugins(&[lib])?;
    for episodes in [5usize, 50] {
        let reps = if opts.quick { 5 } else { 31 };
        // Interleave the two so that machine noise hits both alike.
        let mut built_in = Vec::new();
        let mut plugin = Vec::new();
        for round in 0..3 {
            built_in.push(em_iteration(
                &registry,
                &format!("plugin_overhead/builtin/{episodes}ep/{round}"),
                "linear_gaussian",
                episodes,
                reps,
            )?);
            plugin.push(em_iteration(
                &registry,
                &format!("plugin_overhead/plugin/{episodes}ep/{round}"),
                "lg/linear_gaussian",
                episodes,
                reps,
            )?);
        }
        let best = |v: &[Figure]| v.iter().map(|f| f.median_s).fold(f64::INFINITY, f64::min);
        let (b, p) = (best(&built_in), best(&plugin));
        let mut f = built_in.swap_remove(0);
        f.name = format!("plugin_overhead/{episodes}ep");
        f.median_s = p;
        f.extra.insert("builtin_median_s".into(), json!(b));
        f.extra.insert("plugin_median_s".into(), json!(p));
        f.extra
            .insert("ratio_plugin_to_builtin".into(), json!(p / b));
        out(&f);
        figures.push(f);
    }
    Ok(())
}

const GRID10: &str = "S.........\n..........\n..........\n..........\n..........\n..........\n..........\n..........\n..........\n.........G\n";

fn grid10(registry: &Registry, steps: usize) -> Result<Box<dyn Environment>> {
    registry.build_environment(
        "grid",
        &json!({"map_text": GRID10, "steps": steps}),
        &EnvironmentContext {
            place: "bench".into(),
        },
    )
}

/// Tabular ε-greedy Q-learning on the 10×10 0.8-success grid through the `Environment` trait: one
/// environment step and one Q update per step (what mushroom-rl's `Core.learn` does).
fn grid_qlearning(registry: &Registry, opts: &BenchOptions) -> Result<Figure> {
    let n = if opts.quick { 100_000 } else { 1_000_000 };
    let mut env = grid10(registry, 100)?;
    let mut rng = seeded(3, 0);
    let mut f = measure(
        "grid_qlearning_steps",
        if opts.quick { 3 } else { 7 },
        || (),
        |_| {
            let mut q = vec![[0.0f64; 4]; 100];
            let (alpha, gamma, eps) = (0.1, 0.95, 0.1);
            let mut s = env.reset(&mut rng)?[0] as usize;
            for _ in 0..n {
                let a = if rng.random::<f64>() < eps {
                    rng.random_range(0..4)
                } else {
                    let row = q[s];
                    (0..4).fold(0, |b, i| if row[i] > row[b] { i } else { b })
                };
                let step = env.step(&Action::Discrete(a), &mut rng)?;
                let s2 = step.observation[0] as usize;
                let target = step.reward
                    + if step.terminated {
                        0.0
                    } else {
                        gamma * q[s2].iter().copied().fold(f64::NEG_INFINITY, f64::max)
                    };
                q[s][a] += alpha * (target - q[s][a]);
                s = if step.terminated || step.truncated {
                    env.reset(&mut rng)?[0] as usize
                } else {
                    s2
                };
            }
            Ok(q[0][0])
        },
    )?;
    f.work = Some((n as f64, "steps"));
    Ok(f)
}

/// Pendulum episodes (10 kHz integration, 303 sub-steps per action, 100 actions) with the peer
/// script's linear policy u = clip(w · (cos θ, sin θ, θ̇)), one thread.
fn pendulum_episodes(opts: &BenchOptions) -> Result<Figure> {
    let n = if opts.quick { 20 } else { 200 };
    let mut env = optinf_envs::Pendulum::new(optinf_envs::PendulumSettings::default())?;
    let mut rng = seeded(5, 0);
    let w = [-5.0, 10.0, -2.0];
    let mut f = measure(
        "pendulum_episodes",
        if opts.quick { 3 } else { 7 },
        || (),
        |_| {
            let mut total = 0.0;
            for _ in 0..n {
                let mut obs = env.reset(&mut rng)?;
                loop {
                    let u = w[0] * obs[1] + w[1] * obs[0] + w[2] * obs[2];
                    let step = env.step(&Action::Continuous(vec![u]), &mut rng)?;
                    total += step.reward;
                    obs = step.observation;
                    if step.terminated || step.truncated {
                        break;
                    }
                }
            }
            Ok(total)
        },
    )?;
    f.work = Some((n as f64, "episodes"));
    Ok(f)
}

/// N transitions on the 10×10 0.8-success grid from a uniform-random policy with uniform starts
/// over the cells (so every pair is covered), as the peer script collects them.
fn lspi_data(registry: &Registry, n: usize) -> Result<Transitions> {
    let mut env = grid10(registry, 100)?;
    let mut rng = seeded(9, 0);
    let mut trajectories = Vec::new();
    let mut total = 0;
    while total < n {
        let len = 100.min(n - total);
        let mut state = env.reset(&mut rng)?;
        // A uniform start: random moves before recording.
        for _ in 0..rng.random_range(0..30) {
            let s = env.step(&Action::Discrete(rng.random_range(0..4)), &mut rng)?;
            if s.terminated || s.truncated {
                state = env.reset(&mut rng)?;
            } else {
                state = s.observation;
            }
        }
        let mut states = Vec::new();
        let mut actions = Vec::new();
        let mut rewards = Vec::new();
        let mut terminated = false;
        for _ in 0..len {
            let a = rng.random_range(0..4);
            let s = env.step(&Action::Discrete(a), &mut rng)?;
            states.push(std::mem::replace(&mut state, s.observation));
            actions.push(a);
            rewards.push(s.reward);
            if s.terminated || s.truncated {
                terminated = s.terminated;
                break;
            }
        }
        total += states.len();
        trajectories.push(
            Trajectory::from_rows(&states, Actions::Discrete(actions))?
                .with_rewards(rewards)?
                .with_final_state(state, terminated),
        );
    }
    let data = Dataset::new(env.observation_space(), env.action_space(), trajectories)?;
    Transitions::from_dataset(&data, "bench")
}

fn lspi(
    registry: &Registry,
    opts: &BenchOptions,
    out: &mut dyn FnMut(&Figure),
    figures: &mut Vec<Figure>,
) -> Result<()> {
    for n in [10_000usize, 50_000] {
        let name = format!("lspi_fit/{n}");
        if !opts.wants(&name) {
            continue;
        }
        let tr = lspi_data(registry, n)?;
        // mushroom-rl's stopping rule (‖Δw‖ < 1e-2) and γ, for a like-for-like comparison.
        let settings = LspiSettings {
            gamma: 0.95,
            epsilon: 1e-2,
            ..LspiSettings::default()
        };
        let mut iterations = 0;
        let mut f = measure(
            &name,
            if opts.quick { 3 } else { 11 },
            || (),
            |_| {
                let r = lspi_tabular(&tr, 100, 4, &settings, "bench")?;
                iterations = r.iterations;
                Ok(r.w[0])
            },
        )?;
        f.work = Some((n as f64, "transitions"));
        f.extra.insert("lspi_iterations".into(), json!(iterations));
        out(&f);
        figures.push(f);
    }
    Ok(())
}

fn normal(rng: &mut dyn Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// One REPS update on 1000 samples of a 10-dimensional parameter (the peer's episodic setting):
/// the dual (η only, ε = 0.05) and the weighted ML fit of a full-covariance Gaussian.
fn reps_update(registry: &Registry, opts: &BenchOptions) -> Result<Figure> {
    let (n, d) = (1000usize, 10usize);
    let mut rng = seeded(2, 0);
    let theta = DMatrix::from_fn(n, d, |_, _| normal(&mut rng));
    let returns: Vec<f64> = (0..n)
        .map(|i| {
            -100.0 * (0..d).map(|j| (theta[(i, j)] - 0.5).powi(2)).sum::<f64>() / d as f64
                + normal(&mut rng)
        })
        .collect();
    let no_features = DMatrix::zeros(n, 0);
    let ones = DMatrix::from_element(n, 1, 1.0);
    let ctx = optinf_framework::conformance::component_context(
        optinf_framework::Space::boxed(vec![1.0], vec![1.0]),
        1,
        optinf_framework::Space::unbounded(d),
    );
    let mut policy = registry.build_sub_policy("linear_gaussian", &json!({}), &ctx)?;
    let actions = Actions::Continuous(theta.clone());
    let mut f = measure(
        "reps_update/1000",
        if opts.quick { 5 } else { 51 },
        || (),
        |_| {
            let problem = RepsProblem {
                rewards: &returns,
                dphi: &no_features,
                epsilon: 0.05,
                lambda_v: 0.0,
            };
            let sol = problem
                .solve(&DualOptions::default())
                .map_err(|e| Error::numerical("bench reps", e))?;
            let w: Vec<f64> = sol.log_weights.iter().map(|l| l.exp()).collect();
            policy.fit(&ones, &actions, SampleWeights::new(&w))?;
            Ok(sol.eta)
        },
    )?;
    f.work = Some((n as f64, "samples"));
    Ok(f)
}

/// One HiREPS update on 1000 samples with 3 options and 5 value features: the dual (η, ξ, v) and
/// the weighted ML fits of the three linear-Gaussian options.
fn hireps_update(registry: &Registry, opts: &BenchOptions) -> Result<Figure> {
    let (n, k, m) = (1000usize, 3usize, 5usize);
    let mut rng = seeded(4, 0);
    let rewards: Vec<f64> = (0..n).map(|_| normal(&mut rng)).collect();
    let dphi = DMatrix::from_fn(n, m, |_, _| normal(&mut rng));
    let resp = DMatrix::from_fn(n, k, |_, _| rng.random::<f64>() + 0.05);
    let log_resp = DMatrix::from_fn(n, k, |i, o| (resp[(i, o)] / resp.row(i).sum()).ln());
    let states = DMatrix::from_fn(n, 4, |_, j| if j == 3 { 1.0 } else { normal(&mut rng) });
    let actions = Actions::Continuous(DMatrix::from_fn(n, 1, |_, _| normal(&mut rng)));
    let ctx = optinf_framework::conformance::component_context(
        optinf_framework::Space::unbounded(4),
        k,
        optinf_framework::Space::unbounded(1),
    );
    let mut policies: Vec<Box<dyn SubPolicy>> = (0..k)
        .map(|_| registry.build_sub_policy("linear_gaussian", &json!({}), &ctx))
        .collect::<Result<_>>()?;
    let mut f = measure(
        "hireps_update/1000",
        if opts.quick { 5 } else { 31 },
        || (),
        |_| {
            let problem = HiRepsProblem {
                rewards: &rewards,
                dphi: &dphi,
                log_resp: &log_resp,
                epsilon: 0.5,
                kappa: 0.8 * 1.0,
                lambda_v: 1e-6,
            };
            let sol = problem
                .solve(&DualOptions::default())
                .map_err(|e| Error::numerical("bench hireps", e))?;
            for (o, p) in policies.iter_mut().enumerate() {
                let w: Vec<f64> = (0..n).map(|i| sol.normalized[(i, o)]).collect();
                p.fit(&states, &actions, SampleWeights::with_mass(&w, n as f64))?;
            }
            Ok(sol.eta)
        },
    )?;
    f.work = Some((n as f64, "samples"));
    Ok(f)
}

/// The E-step on 64 trajectories, and 64 pendulum rollouts, with 1 and with 2 threads.
fn threads(
    registry: &Registry,
    opts: &BenchOptions,
    out: &mut dyn FnMut(&Figure),
    figures: &mut Vec<Figure>,
) -> Result<()> {
    let pool = |n: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map_err(|e| Error::input("bench threads", e.to_string()))
    };
    if !opts.wants("threads/") {
        return Ok(());
    }
    let (p1, p2) = (pool(1)?, pool(2)?);
    let t_len = if opts.quick { 2_000 } else { 10_000 };
    let k = 8;
    let tables = random_tables(64 * t_len, k, 77);
    let spans: Vec<(usize, usize)> = (0..64).map(|i| (i * t_len, t_len)).collect();
    let reps = if opts.quick { 3 } else { 9 };
    if opts.wants("threads/estep64") {
        let one = p1.install(|| {
            measure(
                "threads/estep64/1",
                reps,
                || (),
                |_| posteriors(&tables, &spans).map(|e| e.log_likelihood),
            )
        })?;
        let two = p2.install(|| {
            measure(
                "threads/estep64/2",
                reps,
                || (),
                |_| posteriors(&tables, &spans).map(|e| e.log_likelihood),
            )
        })?;
        let mut f = two.clone();
        f.name = "threads/estep64".into();
        f.extra
            .insert("one_thread_median_s".into(), json!(one.median_s));
        f.extra
            .insert("speedup".into(), json!(one.median_s / two.median_s));
        out(&f);
        figures.push(f);
    }
    if opts.wants("threads/rollouts64") {
        let (model, _) = pendulum_model(registry, 3, "linear_gaussian", 5)?;
        let make_env = || -> Result<Box<dyn Environment>> {
            Ok(Box::new(optinf_envs::Pendulum::new(
                optinf_envs::PendulumSettings::default(),
            )?))
        };
        let run = || {
            optinf_rl::rl_loop::sample_episodes(&model, &make_env, 64, 1, 0, ActionMode::Sample)
                .map(|e| e.len())
        };
        let one = p1.install(|| measure("threads/rollouts64/1", reps, || (), |_| run()))?;
        let two = p2.install(|| measure("threads/rollouts64/2", reps, || (), |_| run()))?;
        let mut f = two.clone();
        f.name = "threads/rollouts64".into();
        f.work = Some((64.0, "episodes"));
        f.extra
            .insert("one_thread_median_s".into(), json!(one.median_s));
        f.extra
            .insert("speedup".into(), json!(one.median_s / two.median_s));
        out(&f);
        figures.push(f);
    }
    Ok(())
}

/// Runs the suite; `out` hears every figure as it is measured.
pub fn run(opts: &BenchOptions, out: &mut dyn FnMut(&Figure)) -> Result<Vec<Figure>> {
    let registry = crate::registry()?;
    let mut figures = Vec::new();
    let push = |f: Figure, figures: &mut Vec<Figure>, out: &mut dyn FnMut(&Figure)| {
        out(&f);
        figures.push(f);
    };
    if opts.wants("memcpy") {
        push(memcpy(opts)?, &mut figures, out);
    }
    estep(opts, out, &mut figures)?;
    if opts.wants("estep_memory") && !opts.quick {
        push(estep_memory()?, &mut figures, out);
    }
    if opts.wants("em_iteration") {
        let mut f = em_iteration(
            &registry,
            "em_iteration/pendulum",
            "linear_gaussian",
            5,
            if opts.quick { 5 } else { 51 },
        )?;
        f.extra.insert("options".into(), json!(3));
        push(f, &mut figures, out);
    }
    if opts.wants("plugin_overhead") {
        plugin_overhead(opts, out, &mut figures)?;
    }
    if opts.wants("grid_qlearning") {
        push(grid_qlearning(&registry, opts)?, &mut figures, out);
    }
    if opts.wants("pendulum_episodes") {
        push(pendulum_episodes(opts)?, &mut figures, out);
    }
    lspi(&registry, opts, out, &mut figures)?;
    if opts.wants("reps_update") {
        push(reps_update(&registry, opts)?, &mut figures, out);
    }
    if opts.wants("hireps_update") {
        push(hireps_update(&registry, opts)?, &mut figures, out);
    }
    threads(&registry, opts, out, &mut figures)?;
    Ok(figures)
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
