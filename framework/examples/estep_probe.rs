//! Runs the structured forward–backward recursion on random tables, for profilers
//! (`valgrind --tool=callgrind target/release/examples/estep_probe 8 1000 20`).
use optinf_framework::em::{OptionTables, forward_backward};
use optinf_framework::rng::seeded;
use rand::RngExt;

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let (k, t_len, reps) = (
        args.first().copied().unwrap_or(8),
        args.get(1).copied().unwrap_or(1000),
        args.get(2).copied().unwrap_or(20),
    );
    let mut rng = seeded(1, 0);
    let n = t_len * k;
    let act: Vec<f64> = (0..n).map(|_| 1.0 / k as f64).collect();
    let log_lik: Vec<f64> = (0..n).map(|_| -20.0 * rng.random::<f64>()).collect();
    let term: Vec<f64> = (0..n).map(|_| rng.random::<f64>()).collect();
    let tables = OptionTables::new(t_len, k, log_lik, act, term).expect("valid tables");
    let mut total = 0.0;
    for _ in 0..reps {
        total += forward_backward(tables.as_ref())
            .expect("finite")
            .log_likelihood();
    }
    println!("{total}");
}
