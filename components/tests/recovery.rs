//! Recovery of known parameters from N = 10 000 samples drawn from them, with tolerances derived
//! from the sample size (never tuned):
//!
//! * linear Gaussian: Cov(Ŵ_j·) = Σ_jj (ΦᵀΦ)⁻¹ exactly for least squares given Φ, so
//!   |Ŵ_jk − W_jk| ≤ 5 √(Σ_jj [(ΦᵀΦ)⁻¹]_kk) (+ the ridge's bias, bounded below); the ML covariance
//!   has Var(Σ̂_jk) ≈ (Σ_jj Σ_kk + Σ_jk²)/N (Wishart) and bias −(d/N) Σ_jk, so
//!   |Σ̂_jk − Σ_jk| ≤ 5 √((Σ_jj Σ_kk + Σ_jk²)/N) + (d/N)|Σ_jk|;
//! * logistic and softmax: the ML estimate is asymptotically N(θ, I(θ)⁻¹) with the Fisher
//!   information I(θ) = Σ_t (diag π_t − π_t π_tᵀ) ⊗ φ_t φ_tᵀ at the true θ, so
//!   |θ̂_i − θ_i| ≤ 5 √([I⁻¹]_ii) + |λ [I⁻¹ θ]_i| (the second term bounds the L2 term's bias).
//!
//! Five standard errors: a correct fit fails a given coordinate with probability 5.7e-7; seeds
//! are fixed, so the verdict is reproducible.

// Test helpers as well as tests may unwrap: a failed unwrap is a failed test (clippy.toml's
// allow-unwrap-in-tests covers only #[test] functions).
#![allow(clippy::unwrap_used)]

use nalgebra::{DMatrix, DVector};
use optinf_components::glm::SolverSettings;
use optinf_components::{CovarianceKind, LinearGaussian, LogisticTermination, SoftmaxActivation};
use optinf_framework::component::{Activation, Parametric, SampleWeights, SubPolicy, Termination};
use optinf_framework::data::Actions;
use optinf_framework::policy::sample_index;
use optinf_framework::rng::seeded;
use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};

const N: usize = 10_000;
const Z: f64 = 5.0;

/// φ = [1, x_1, x_2] with x uniform in [−1, 1]².
fn inputs(rng: &mut dyn Rng) -> DMatrix<f64> {
    DMatrix::from_fn(N, 3, |_, j| {
        if j == 0 {
            1.0
        } else {
            -1.0 + 2.0 * rng.random::<f64>()
        }
    })
}

#[test]
fn linear_gaussian_recovers_w_and_the_full_covariance() {
    let mut rng = seeded(31, 0);
    let phi = inputs(&mut rng);
    let w = DMatrix::from_row_slice(2, 3, &[0.5, -1.0, 2.0, -0.3, 0.8, 0.1]);
    let sigma = DMatrix::from_row_slice(2, 2, &[0.5, 0.2, 0.2, 0.3]);
    let l = sigma.clone().cholesky().unwrap().l();
    let mut a = DMatrix::zeros(N, 2);
    for t in 0..N {
        let e = DVector::from_fn(2, |_, _| {
            let v: f64 = StandardNormal.sample(&mut rng);
            v
        });
        let mean = &w * phi.row(t).transpose();
        a.row_mut(t).copy_from(&(mean + &l * e).transpose());
    }
    let ridge = 1e-6;
    let mut g = LinearGaussian::new(2, 3, CovarianceKind::Full, ridge, 1e-3, 1.0);
    g.fit(
        &phi,
        &Actions::Continuous(a),
        SampleWeights::new(&vec![1.0; N]),
    )
    .unwrap();

    let gram_inv = (phi.transpose() * &phi).try_inverse().unwrap();
    for j in 0..2 {
        for k in 0..3 {
            let se = (sigma[(j, j)] * gram_inv[(k, k)]).sqrt();
            // The ridge shifts Ŵ by at most ρ ‖(ΦᵀΦ)⁻¹‖ ‖W‖ ≈ 1e-6 · 3e-4 · 2.3: negligible, bounded.
            let tol = Z * se + ridge * gram_inv.norm() * w.norm();
            let err = (g.weights()[(j, k)] - w[(j, k)]).abs();
            eprintln!("W[{j}][{k}]: error {err:.2e}, tolerance {tol:.2e} (SE {se:.2e})");
            assert!(
                err <= tol,
                "W[{j}][{k}] = {} vs {}: error {err:.2e} > 5 SE = {tol:.2e}",
                g.weights()[(j, k)],
                w[(j, k)]
            );
        }
    }
    let d = 3.0;
    for j in 0..2 {
        for k in 0..2 {
            let s = sigma[(j, k)];
            let se = ((sigma[(j, j)] * sigma[(k, k)] + s * s) / N as f64).sqrt();
            let tol = Z * se + d / N as f64 * s.abs();
            let err = (g.cov()[(j, k)] - s).abs();
            eprintln!("Σ[{j}][{k}]: error {err:.2e}, tolerance {tol:.2e} (SE {se:.2e})");
            assert!(
                err <= tol,
                "Σ[{j}][{k}] = {} vs {s}: error {err:.2e} > {tol:.2e}",
                g.cov()[(j, k)]
            );
        }
    }
}

#[test]
fn linear_gaussian_diagonal_recovers_each_variance() {
    let mut rng = seeded(32, 0);
    let phi = inputs(&mut rng);
    let w = DMatrix::from_row_slice(2, 3, &[1.0, 0.0, -2.0, 0.0, 3.0, 0.5]);
    let sd = [0.2, 1.5];
    let mut a = DMatrix::zeros(N, 2);
    for t in 0..N {
        for j in 0..2 {
            let e: f64 = StandardNormal.sample(&mut rng);
            a[(t, j)] = (0..3).map(|k| w[(j, k)] * phi[(t, k)]).sum::<f64>() + sd[j] * e;
        }
    }
    let mut g = LinearGaussian::new(2, 3, CovarianceKind::Diagonal, 0.0, 1e-3, 1.0);
    g.fit(
        &phi,
        &Actions::Continuous(a),
        SampleWeights::new(&vec![1.0; N]),
    )
    .unwrap();
    for (j, s) in sd.iter().enumerate() {
        let v = s * s;
        // Var(σ̂²) = 2σ⁴/N for a Gaussian; bias −(d/N)σ².
        let tol = Z * (2.0 / N as f64).sqrt() * v + 3.0 / N as f64 * v;
        let err = (g.cov()[(j, j)] - v).abs();
        eprintln!("σ²[{j}]: error {err:.2e}, tolerance {tol:.2e}");
        assert!(err <= tol, "σ²[{j}] = {} vs {v}", g.cov()[(j, j)]);
    }
}

/// I(θ) of a multinomial logit (last class the reference) at θ, class-major coordinates.
fn fisher(phi: &DMatrix<f64>, probs: &DMatrix<f64>) -> DMatrix<f64> {
    let (n, d) = phi.shape();
    let r = probs.ncols() - 1;
    let mut info = DMatrix::zeros(r * d, r * d);
    for t in 0..n {
        for o in 0..r {
            for o2 in 0..r {
                let c = probs[(t, o)] * (if o == o2 { 1.0 } else { 0.0 } - probs[(t, o2)]);
                for i in 0..d {
                    for j in 0..d {
                        info[(o * d + i, o2 * d + j)] += c * phi[(t, i)] * phi[(t, j)];
                    }
                }
            }
        }
    }
    info
}

fn softmax_probs(phi: &DMatrix<f64>, theta: &DMatrix<f64>) -> DMatrix<f64> {
    let k = theta.nrows() + 1;
    let z = phi * theta.transpose();
    DMatrix::from_fn(phi.nrows(), k, |t, o| {
        let logits: Vec<f64> = (0..k)
            .map(|c| if c < k - 1 { z[(t, c)] } else { 0.0 })
            .collect();
        let m = logits.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let s: f64 = logits.iter().map(|v| (v - m).exp()).sum();
        (logits[o] - m).exp() / s
    })
}

fn check_against_fisher(
    name: &str,
    estimate: &[f64],
    truth: &DMatrix<f64>,
    info: &DMatrix<f64>,
    l2: f64,
) {
    let cov = info.clone().try_inverse().unwrap();
    let theta = DVector::from_iterator(truth.len(), truth.transpose().iter().copied());
    let bias = &cov * &theta * l2;
    for i in 0..estimate.len() {
        let se = cov[(i, i)].sqrt();
        let tol = Z * se + bias[i].abs();
        let err = (estimate[i] - theta[i]).abs();
        eprintln!("{name}[{i}]: error {err:.2e}, tolerance {tol:.2e} (SE {se:.2e})");
        assert!(
            err <= tol,
            "{name}[{i}] = {} vs {}: error {err:.2e} > {tol:.2e}",
            estimate[i],
            theta[i]
        );
    }
}

#[test]
fn logistic_regression_recovers_weights_and_bias() {
    let mut rng = seeded(33, 0);
    let x = inputs(&mut rng);
    let phi = x.columns(1, 2).into_owned(); // the termination's features: x_1, x_2
    // The augmented coordinates the fit uses: [w_1, w_2, b].
    let truth = DMatrix::from_row_slice(1, 3, &[1.5, -2.0, 0.5]);
    let aug = DMatrix::from_fn(N, 3, |t, j| if j < 2 { phi[(t, j)] } else { 1.0 });
    let probs = softmax_probs(&aug, &truth);
    let y: Vec<f64> = (0..N)
        .map(|t| {
            if rng.random::<f64>() < probs[(t, 0)] {
                1.0
            } else {
                0.0
            }
        })
        .collect();
    let l2 = 0.01;
    let solver = SolverSettings {
        l2,
        max_iterations: 100,
        tolerance: 1e-12,
        ..SolverSettings::default()
    };
    let mut term = LogisticTermination::new(2, 0.5, true, solver);
    assert!(
        term.fit(&phi, &y, SampleWeights::new(&vec![1.0; N]))
            .unwrap()
            .converged
    );
    let mut est = term.weights();
    est.push(term.bias());
    check_against_fisher("logistic θ", &est, &truth, &fisher(&aug, &probs), l2);
}

#[test]
fn softmax_recovers_the_weights_of_three_options() {
    let mut rng = seeded(34, 0);
    let phi = inputs(&mut rng);
    let truth = DMatrix::from_row_slice(2, 3, &[0.5, 2.0, -1.0, -0.5, -1.0, 1.5]);
    let probs = softmax_probs(&phi, &truth);
    let mut y = DMatrix::zeros(N, 3);
    for t in 0..N {
        let p: Vec<f64> = probs.row(t).iter().copied().collect();
        y[(t, sample_index(&p, &mut rng))] = 1.0;
    }
    let l2 = 0.01;
    let solver = SolverSettings {
        l2,
        max_iterations: 100,
        tolerance: 1e-12,
        ..SolverSettings::default()
    };
    let mut a = SoftmaxActivation::uniform(3, 3, solver);
    assert!(
        a.fit(&phi, &y, SampleWeights::new(&vec![1.0; N]))
            .unwrap()
            .converged
    );
    check_against_fisher(
        "softmax θ",
        &a.parameters(),
        &truth,
        &fisher(&phi, &probs),
        l2,
    );
}
