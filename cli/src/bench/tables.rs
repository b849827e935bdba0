//! Random component tables, the E-step's input in the E-step figures and in the criterion
//! benchmarks (`benches/kernels.rs` includes this file).

use optinf_framework::em::OptionTables;
use optinf_framework::rand::RngExt;
use optinf_framework::rng::seeded;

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
