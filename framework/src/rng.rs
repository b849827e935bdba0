//! Seeded random number generators.
//!
//! Every run takes a seed. Each independent consumer (initialisation, trajectory `i` of a batch of
//! rollouts, ...) draws from its own ChaCha8 stream of that seed, so results do not depend on the
//! order in which threads run.

pub use rand::rngs::ChaCha8Rng;
use rand::{Rng, RngExt, SeedableRng};

/// The generator for `seed`, stream `stream`.
pub fn seeded(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

/// Well-known stream numbers, so that consumers never share a stream by accident.
pub mod streams {
    /// Model initialisation.
    pub const INIT: u64 = 1;
    /// Choosing the number of options: the folds of cross-validation and the Monte Carlo
    /// estimates of the divergence between two options.
    pub const SELECTION: u64 = 2;
    /// Rollouts: episode `i` uses `ROLLOUT_BASE + i`.
    pub const ROLLOUT_BASE: u64 = 1 << 32;
}

/// Draws an index from a discrete distribution given as probabilities (summing to about 1).
pub fn sample_index(probs: &[f64], rng: &mut dyn Rng) -> usize {
    let total: f64 = probs.iter().sum();
    let mut u = rng.random::<f64>() * total;
    for (i, p) in probs.iter().enumerate() {
        if u < *p {
            return i;
        }
        u -= p;
    }
    probs.iter().rposition(|p| *p > 0.0).unwrap_or(0)
}
