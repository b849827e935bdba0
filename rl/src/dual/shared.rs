//! What the REPS and the HiREPS dual share: the checks of the rewards and the features, the
//! standardised returns the solvers work on, the initial η, the Bellman errors δ = r + Δφ v, the
//! feature sums Σ_i w_i Δφ_i, and the scaling of the value-feature differences.

use nalgebra::{DMatrix, DVector, DVectorViewMut};
use rayon::prelude::*;

use super::{DualError, ETA_MAX};

/// Checks the arrays both duals read: at least one sample, one feature row per reward, and only
/// finite rewards and features.
pub(super) fn check_samples(rewards: &[f64], dphi: &DMatrix<f64>) -> Result<(), DualError> {
    if rewards.is_empty() {
        return Err(DualError::NoSamples);
    }
    if dphi.nrows() != rewards.len() {
        return Err(DualError::FeatureRows {
            rows: dphi.nrows(),
            rewards: rewards.len(),
        });
    }
    if let Some(v) = rewards.iter().chain(dphi.iter()).find(|v| !v.is_finite()) {
        return Err(DualError::NonFinite { value: *v });
    }
    Ok(())
}

/// σ = max(1, std_i r_i), the unit in which the solvers measure the returns.
pub fn return_scale(rewards: &[f64]) -> f64 {
    let n = rewards.len().max(1) as f64;
    let mean = rewards.iter().sum::<f64>() / n;
    let var = rewards.iter().map(|r| (r - mean) * (r - mean)).sum::<f64>() / n;
    let sd = var.sqrt();
    if sd.is_finite() { sd.max(1.0) } else { 1.0 }
}

/// The standardised returns (r_i − r̄)/σ ([`return_scale`]), with r̄ and σ.
///
/// Both duals are invariant under these changes of the returns, which is why the solvers work on
/// the standardised returns and map the solution back:
///
/// * **Shift.** Subtracting c from every return changes neither the weights, the KL nor the
///   gradient (ℓ_i and the log-sum-exp L both move by c/η) and lowers g by exactly c. Without
///   it, constant returns of 1e9 at η = 1e-8 give exponents ℓ ≈ 1e17 whose difference
///   L − Σ ŵ δ/η in ∂g/∂η is lost to rounding (≈ 16 against ε = 0.5).
/// * **Scale.** Dividing the returns by σ and multiplying λ_v by σ divides the optimal η, ξ, v
///   and g − c by σ and leaves the weights, the KL and every gradient component unchanged (so
///   `tolerance` means the same). Without it, returns of magnitude 1e9 need η ≈ 1e9 >
///   [`ETA_MAX`]: η stuck at its bound gives a KL of 3.9 instead of ε = 0.5
///   (`tests/stress.rs`). Returns with a standard deviation up to 1 are not rescaled.
pub fn standardized(rewards: &[f64]) -> (Vec<f64>, f64, f64) {
    let n = rewards.len().max(1) as f64;
    let mean = rewards.iter().sum::<f64>() / n;
    let sigma = return_scale(rewards);
    (
        rewards.iter().map(|r| (r - mean) / sigma).collect(),
        mean,
        sigma,
    )
}

/// Rows per block of the passes over the samples that run side by side on the thread pool.
const PARALLEL_ROWS: usize = 1024;

/// Features per block of [`weighted_feature_sum`]'s columns run side by side.
const PARALLEL_COLUMNS: usize = 16;

/// δ = r + Δφ v, as nalgebra's matrix–vector product computes it (a sum over the columns, entry
/// by entry), in blocks of rows side by side: an entry's sum reads its own row alone, so the bits
/// do not depend on the blocks or the threads.
pub(super) fn bellman_errors(rewards: &[f64], dphi: &DMatrix<f64>, v: &[f64]) -> Vec<f64> {
    let mut delta = rewards.to_vec();
    let v = DVector::from_column_slice(v);
    delta
        .par_chunks_mut(PARALLEL_ROWS)
        .enumerate()
        .for_each(|(block, chunk)| {
            let rows = chunk.len();
            let mut y = DVectorViewMut::from_slice(chunk, rows);
            y.gemv(1.0, &dphi.rows(block * PARALLEL_ROWS, rows), &v, 1.0);
        });
    delta
}

/// Σ_i w_i Δφ_i = Δφᵀ w (`features`: whether Δφ has columns and `w` was kept; if not, the
/// empty vector): each feature's dot product as nalgebra's `tr_mul` computes it, in blocks of
/// features side by side (the same bits for any blocks and threads).
pub(super) fn weighted_feature_sum(dphi: &DMatrix<f64>, w: &[f64], features: bool) -> DVector<f64> {
    if !features {
        return DVector::zeros(0);
    }
    let w = DVector::from_column_slice(w);
    let mut out = vec![0.0; dphi.ncols()];
    out.par_chunks_mut(PARALLEL_COLUMNS)
        .enumerate()
        .for_each(|(block, chunk)| {
            for (j, o) in chunk.iter_mut().enumerate() {
                *o = dphi.column(block * PARALLEL_COLUMNS + j).dot(&w);
            }
        });
    DVector::from_vec(out)
}

/// η₀ = max(1e-3, std(r) / √(2ε)) (`docs/algorithms.md#dual-solvers`), at most [`ETA_MAX`].
pub fn initial_eta(rewards: &[f64], epsilon: f64) -> f64 {
    let n = rewards.len() as f64;
    let mean = rewards.iter().sum::<f64>() / n;
    let var = rewards.iter().map(|r| (r - mean) * (r - mean)).sum::<f64>() / n;
    (var.sqrt() / (2.0 * epsilon).sqrt()).clamp(1e-3, ETA_MAX)
}

/// Scales value-feature differences column by column: Δφ_j / σ_j, σ_j the standard deviation of
/// feature j over the batch's states and next states pooled (the mean cancels in Δφ = φ(s') −
/// φ(s), so centring is implicit). A constant column (σ_j ≤ 1e-12 · max(1, |φ_j|)) keeps its
/// scale; its Δφ is 0 anyway. Returns Δφ in normalised units.
///
/// The columns are independent, and run side by side on the thread pool (the same bits for any
/// number of threads).
pub fn normalized_feature_differences(phi: &DMatrix<f64>, next_phi: &DMatrix<f64>) -> DMatrix<f64> {
    let n = phi.nrows();
    let mut out = next_phi - phi;
    if n == 0 {
        return out;
    }
    out.as_mut_slice()
        .par_chunks_mut(n)
        .enumerate()
        .for_each(|(j, out_col)| {
            let (a, b) = (phi.column(j), next_phi.column(j));
            let (a, b) = (a.as_slice(), b.as_slice());
            let len = (2 * n) as f64;
            let mean = a.iter().chain(b).sum::<f64>() / len;
            let var = a
                .iter()
                .chain(b)
                .map(|x| (x - mean) * (x - mean))
                .sum::<f64>()
                / len;
            let sd = var.sqrt();
            let size = a.iter().chain(b).fold(1.0f64, |acc, x| acc.max(x.abs()));
            if sd > 1e-12 * size {
                for x in out_col.iter_mut() {
                    *x /= sd;
                }
            }
        });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn irregular(n: usize, m: usize) -> DMatrix<f64> {
        DMatrix::from_fn(n, m, |i, j| {
            let t = (i * 31 + j * 17) as f64;
            (t * 0.37).sin() * (1.0 + (t * 0.011).cos() * 1e3)
        })
    }

    /// The blocked passes give the bits of nalgebra's plain products, at sizes below one block,
    /// at whole blocks and with a remainder.
    #[test]
    fn the_blocked_passes_have_the_bits_of_the_plain_products() {
        for (n, m) in [(1, 1), (7, 3), (1024, 16), (3000, 64), (2500, 37), (5, 0)] {
            let dphi = irregular(n, m);
            let r: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).cos()).collect();
            let v: Vec<f64> = (0..m).map(|j| (j as f64 * 1.3).sin() * 10.0).collect();
            let mut want = DVector::from_column_slice(&r);
            want.gemv(1.0, &dphi, &DVector::from_column_slice(&v), 1.0);
            let got = bellman_errors(&r, &dphi, &v);
            assert!(
                got.iter()
                    .zip(want.iter())
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "δ of {n} × {m}"
            );
            let want = dphi.tr_mul(&DVector::from_column_slice(&r));
            let got = weighted_feature_sum(&dphi, &r, m > 0);
            assert_eq!(got.len(), want.len());
            assert!(
                got.iter()
                    .zip(want.iter())
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "Δφᵀw of {n} × {m}"
            );
        }
    }
}
