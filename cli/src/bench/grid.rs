//! Grid Q-learning: `grid_qlearning_steps`, tabular ε-greedy Q-learning on the 10×10 grid
//! through the `Environment` trait. The grid is also the LSPI figures' environment.

use optinf_framework::data::Action;
use optinf_framework::env::Environment;
use optinf_framework::error::Result;
use optinf_framework::registry::{EnvironmentContext, Registry};
use optinf_framework::rng::seeded;
use rand::RngExt;
use serde_json::json;

use super::{BenchOptions, Figure, Sink, measure};

/// `grid_qlearning_steps`.
pub(super) fn figures(registry: &Registry, opts: &BenchOptions, sink: &mut Sink<'_>) -> Result<()> {
    if opts.wants("grid_qlearning") {
        sink.push(grid_qlearning(registry, opts)?);
    }
    Ok(())
}

const GRID10: &str = "S.........\n..........\n..........\n..........\n..........\n..........\n..........\n..........\n..........\n.........G\n";

/// The 10×10 grid from the top-left corner to the bottom-right one, `steps` steps per episode.
pub(super) fn grid10(registry: &Registry, steps: usize) -> Result<Box<dyn Environment>> {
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
        || {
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
