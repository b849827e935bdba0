//! Threads: `threads/estep64` (the E-step on 64 trajectories) and `threads/rollouts64` (64
//! pendulum rollouts), each timed on one and on two threads.

use optinf_framework::em::posteriors;
use optinf_framework::env::Environment;
use optinf_framework::error::{Error, Result};
use optinf_framework::policy::ActionMode;
use optinf_framework::registry::Registry;
use rayon::ThreadPool;
use serde_json::json;

use super::em::pendulum_model;
use super::{BenchOptions, Figure, Sink, measure, random_tables};

/// The E-step on 64 trajectories, and 64 pendulum rollouts, with 1 and with 2 threads.
pub(super) fn figures(registry: &Registry, opts: &BenchOptions, sink: &mut Sink<'_>) -> Result<()> {
    let pool = |n: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map_err(|e| Error::input("bench threads", e.to_string()))
    };
    if !opts.wants("threads/") {
        return Ok(());
    }
    let pools = [pool(1)?, pool(2)?];
    let t_len = if opts.quick { 2_000 } else { 10_000 };
    let k = 8;
    let tables = random_tables(64 * t_len, k, 77);
    let spans: Vec<(usize, usize)> = (0..64).map(|i| (i * t_len, t_len)).collect();
    let reps = if opts.quick { 3 } else { 9 };
    if opts.wants("threads/estep64") {
        sink.push(one_and_two(&pools, "threads/estep64", reps, || {
            posteriors(&tables, &spans).map(|e| e.log_likelihood)
        })?);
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
        let mut f = one_and_two(&pools, "threads/rollouts64", reps, run)?;
        f.work = Some((64.0, "episodes"));
        sink.push(f);
    }
    Ok(())
}

/// `work` timed on one thread (`{name}/1`) and on two (`{name}/2`): the two-thread figure, named
/// `name`, with the one-thread median and the speedup (one-thread over two-thread median).
fn one_and_two<T>(
    pools: &[ThreadPool; 2],
    name: &str,
    reps: usize,
    work: impl Fn() -> Result<T> + Sync,
) -> Result<Figure> {
    let one = pools[0].install(|| measure(&format!("{name}/1"), reps, &work))?;
    let mut f = pools[1].install(|| measure(&format!("{name}/2"), reps, &work))?;
    f.name = name.into();
    f.extra
        .insert("one_thread_median_s".into(), json!(one.median_s));
    f.extra
        .insert("speedup".into(), json!(one.median_s / f.median_s));
    Ok(f)
}
