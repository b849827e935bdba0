//! Pendulum simulation throughput on one core: full 100-step episodes (30 300 sub-steps each).
//!
//! `cargo run --release -p optinf-envs --example pendulum_throughput [episodes]`
//!
//! Prints episodes/s for (a) the environment stepped with a bang-bang/PD torque through
//! `Environment::step`, and (b) `demos::record` of the demonstration policy (with the data set).

use std::time::Instant;

use optinf_envs::demos;
use optinf_envs::pendulum::Pendulum;
use optinf_framework::data::Action;
use optinf_framework::env::Environment;
use optinf_framework::rng::seeded;

fn main() {
    let episodes: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(5000);
    let mut env = Pendulum::default();
    let mut rng = seeded(1, 0);
    let mut checksum = 0.0;
    let start = Instant::now();
    for _ in 0..episodes {
        let mut obs = env.reset(&mut rng).expect("reset");
        loop {
            let u = -(100.0 * obs[0] + 20.0 * obs[2]);
            let step = env
                .step(&Action::Continuous(vec![u]), &mut rng)
                .expect("step");
            checksum += step.reward;
            obs = step.observation;
            if step.truncated {
                break;
            }
        }
    }
    let secs = start.elapsed().as_secs_f64();
    println!(
        "Environment::step: {episodes} episodes in {secs:.3} s = {:.0} episodes/s ({:.1} M sub-steps/s; checksum {checksum:.3})",
        episodes as f64 / secs,
        episodes as f64 * 30_300.0 / secs / 1e6
    );
    let mut demo = demos::demonstrator_for(&env, &serde_json::Value::Null).expect("demonstrator");
    let start = Instant::now();
    let data = demos::record(&mut env, demo.as_mut(), episodes, 2).expect("record");
    let secs = start.elapsed().as_secs_f64();
    println!(
        "demos::record: {} episodes in {secs:.3} s = {:.0} episodes/s",
        data.len(),
        data.len() as f64 / secs
    );
}
