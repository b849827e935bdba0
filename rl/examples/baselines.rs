//! Runs flat Q-learning, Q-Cut and L-Cut with the defaults on the three 20×20 grid worlds and
//! prints the steps to goal at a few episodes, the options found and the wall time.
//!
//! `cargo run -p optinf-rl --release --example baselines -- [episodes] [seed]`
//! (defaults: 200 episodes, seed 1).

use std::time::Instant;

use optinf_envs::GridWorld;
use optinf_rl::baselines::{BaselineSpec, run_baseline};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let episodes: usize = args.get(1).map_or(Ok(200), |s| s.parse())?;
    let seed: u64 = args.get(2).map_or(Ok(1), |s| s.parse())?;
    let marks: Vec<usize> = [1, 10, 50, 100, 200]
        .into_iter()
        .filter(|&e| e <= episodes)
        .collect();
    println!("episodes {episodes}, seed {seed}");
    print!("| map | method |");
    for m in &marks {
        print!(" ep {m} |");
    }
    println!(" mean last 10 | options | wall s |");
    for map in ["two_rooms", "corridors", "obstacles"] {
        let world = GridWorld::named(map)?;
        for spec in [
            BaselineSpec::q_learning(),
            BaselineSpec::q_cut(),
            BaselineSpec::l_cut(),
        ] {
            let t0 = Instant::now();
            let run = run_baseline(&spec, &world, episodes, seed)?;
            let wall = t0.elapsed().as_secs_f64();
            print!("| {map} | {} |", spec.kind());
            for &m in &marks {
                print!(" {} |", run.steps_to_goal[m - 1]);
            }
            let tail = &run.steps_to_goal[episodes.saturating_sub(10)..];
            let mean = tail.iter().sum::<usize>() as f64 / tail.len() as f64;
            let opts: Vec<String> = run
                .options
                .iter()
                .map(|o| {
                    let cells: Vec<String> = o
                        .targets
                        .iter()
                        .map(|&t| {
                            let (r, c) = world.map().position(t);
                            format!("({r},{c})")
                        })
                        .collect();
                    format!(
                        "ep {}: |I|={} T={}",
                        o.episode,
                        o.initiation.len(),
                        cells.join("")
                    )
                })
                .collect();
            println!(
                " {mean:.1} | {} | {wall:.2} |",
                if opts.is_empty() {
                    "none".into()
                } else {
                    opts.join("; ")
                }
            );
        }
    }
    Ok(())
}
