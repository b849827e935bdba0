//! Runs flat Q-learning, Q-Cut and L-Cut with the defaults on the three 20×20 grid worlds and
//! prints the steps to goal at a few episodes, the options found and the wall time.
//!
//! `cargo run -p optinf-baselines --release --example baselines -- [episodes] [seed] [seeds]`
//! (defaults: 200 episodes, seed 1, 1 seed). With `seeds` > 1 a second table gives the mean
//! steps to goal over seeds `seed..seed + seeds` at the same episodes.

use std::time::Instant;

use optinf_baselines::{BaselineSpec, run_baseline};
use optinf_envs::GridWorld;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let episodes: usize = args.get(1).map_or(Ok(200), |s| s.parse())?;
    let seed: u64 = args.get(2).map_or(Ok(1), |s| s.parse())?;
    let seeds: u64 = args.get(3).map_or(Ok(1), |s| s.parse())?;
    let marks: Vec<usize> = [1, 10, 50, 100, 200]
        .into_iter()
        .filter(|&e| e <= episodes)
        .collect();
    let header = |extra: &str, columns: usize| {
        print!("| map | method |");
        for m in &marks {
            print!(" ep {m} |");
        }
        println!("{extra}");
        print!("|---|---|");
        for _ in &marks {
            print!("---|");
        }
        println!("{}", "---|".repeat(columns));
    };
    let specs = [
        BaselineSpec::q_learning(),
        BaselineSpec::q_cut(),
        BaselineSpec::l_cut(),
    ];
    println!("episodes {episodes}, seed {seed}");
    header(
        " mean last 10 | options (created after episode, |I_o|, T_o as (row, col)) | wall s |",
        3,
    );
    for map in ["two_rooms", "corridors", "obstacles"] {
        let world = GridWorld::named(map)?;
        for spec in &specs {
            let t0 = Instant::now();
            let run = run_baseline(spec, &world, episodes, seed)?;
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
                        .map(|&t| format!("{:?}", world.map().position(t)))
                        .collect();
                    format!(
                        "ep {}: |I|={} T={}",
                        o.episode + 1,
                        o.initiation.len(),
                        cells.join("")
                    )
                })
                .collect();
            let opts = if opts.is_empty() {
                "none".to_string()
            } else {
                opts.join("; ")
            };
            println!(" {mean:.1} | {opts} | {wall:.2} |");
        }
    }
    if seeds > 1 {
        println!("\nmean steps to goal over seeds {seed}..{}", seed + seeds);
        header(" options (mean) | wall s (all seeds) |", 2);
        for map in ["two_rooms", "corridors", "obstacles"] {
            let world = GridWorld::named(map)?;
            for spec in &specs {
                let t0 = Instant::now();
                let mut sums = vec![0.0; marks.len()];
                let mut options = 0.0;
                for s in seed..seed + seeds {
                    let run = run_baseline(spec, &world, episodes, s)?;
                    for (k, &m) in marks.iter().enumerate() {
                        sums[k] += run.steps_to_goal[m - 1] as f64 / seeds as f64;
                    }
                    options += run.options.len() as f64 / seeds as f64;
                }
                print!("| {map} | {} |", spec.kind());
                for v in sums {
                    print!(" {v:.0} |");
                }
                println!(" {options:.1} | {:.2} |", t0.elapsed().as_secs_f64());
            }
        }
    }
    Ok(())
}
