//! Pendulum episodes: `pendulum_episodes`, the environment alone under a fixed linear policy.

use optinf_framework::data::Action;
use optinf_framework::env::Environment;
use optinf_framework::error::Result;
use optinf_framework::rng::seeded;

use super::{BenchOptions, Figure, Sink, measure};

/// `pendulum_episodes`.
pub(super) fn figures(opts: &BenchOptions, sink: &mut Sink<'_>) -> Result<()> {
    if opts.wants("pendulum_episodes") {
        sink.push(pendulum_episodes(opts)?);
    }
    Ok(())
}

/// Pendulum episodes (10 kHz integration, 303 sub-steps per action, 100 actions) with the peer
/// script's linear policy u = clip(w · (cos θ, sin θ, θ̇)), one thread.
fn pendulum_episodes(opts: &BenchOptions) -> Result<Figure> {
    let n = if opts.quick { 20 } else { 200 };
    let mut env = optinf_envs::Pendulum::new(optinf_envs::PendulumSettings::default())?;
    let mut rng = seeded(5, 0);
    let w = [-5.0, 10.0, -2.0];
    let mut f = measure("pendulum_episodes", if opts.quick { 3 } else { 7 }, || {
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
    })?;
    f.work = Some((n as f64, "episodes"));
    Ok(f)
}
