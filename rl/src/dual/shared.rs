//! What the REPS and the HiREPS dual share: the checks of the rewards and the features, the
//! standardised returns the solvers work on, the initial η, the Bellman errors δ = r + Δφ v, the
//! feature sums Σ_i w_i Δφ_i, and the scaling of the value-feature differences.

use nalgebra::{DMatrix, DVector};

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

pub(super) fn bellman_errors(rewards: &[f64], dphi: &DMatrix<f64>, v: &[f64]) -> Vec<f64> {
    // δ = r + Δφ v as one matrix–vector product.
    let mut delta = DVector::from_column_slice(rewards);
    delta.gemv(1.0, dphi, &DVector::from_column_slice(v), 1.0);
    delta.data.into()
}

/// Σ_i w_i Δφ_i = Δφᵀ w (`features`: whether Δφ has columns and `w` was kept; if not, the
/// empty vector).
pub(super) fn weighted_feature_sum(dphi: &DMatrix<f64>, w: &[f64], features: bool) -> DVector<f64> {
    if !features {
        return DVector::zeros(0);
    }
    dphi.tr_mul(&DVector::from_column_slice(w))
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
pub fn normalized_feature_differences(phi: &DMatrix<f64>, next_phi: &DMatrix<f64>) -> DMatrix<f64> {
    let n = phi.nrows();
    let m = phi.ncols();
    let mut out = next_phi - phi;
    for j in 0..m {
        let col = phi
            .column(j)
            .iter()
            .chain(next_phi.column(j).iter())
            .copied()
            .collect::<Vec<_>>();
        let len = col.len() as f64;
        let mean = col.iter().sum::<f64>() / len;
        let var = col.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / len;
        let sd = var.sqrt();
        let size = col.iter().fold(1.0f64, |a, x| a.max(x.abs()));
        if sd > 1e-12 * size {
            for i in 0..n {
                out[(i, j)] /= sd;
            }
        }
    }
    out
}
