//! The REPS and HiREPS duals on synthetic data: analytic gradients against central differences,
//! the constraints at the optimum, the active-set rule for ξ, and a HiREPS reference case
//! (`docs/algorithms.md#hireps`) as a property test.

#![allow(clippy::unwrap_used)]

use nalgebra::DMatrix;
use optinf_framework::rng::seeded;
use optinf_rl::dual::{DualOptions, DualSolver, HiRepsProblem, RepsProblem};
use proptest::prelude::*;
use rand::RngExt;
use rand_distr::{Distribution, StandardNormal};

/// N samples with m value features and K options: Δφ ~ N(0, 1), rewards correlated with Δφ plus
/// noise, responsibilities softmax(sharpness · N(0, 1)).
struct Synthetic {
    rewards: Vec<f64>,
    dphi: DMatrix<f64>,
    log_resp: DMatrix<f64>,
}

fn synthetic(seed: u64, n: usize, m: usize, k: usize, sharpness: f64) -> Synthetic {
    let mut rng = seeded(seed, 77);
    let mut normal = || -> f64 { StandardNormal.sample(&mut rng) };
    let dphi = DMatrix::from_fn(n, m, |_, _| normal());
    let coef: Vec<f64> = (0..m).map(|_| normal()).collect();
    let rewards: Vec<f64> = (0..n)
        .map(|i| (0..m).map(|j| coef[j] * dphi[(i, j)]).sum::<f64>() + normal())
        .collect();
    let mut log_resp = DMatrix::from_fn(n, k, |_, _| sharpness * normal());
    for i in 0..n {
        let mx = log_resp.row(i).max();
        let lse = mx
            + log_resp
                .row(i)
                .iter()
                .map(|v| (v - mx).exp())
                .sum::<f64>()
                .ln();
        for o in 0..k {
            log_resp[(i, o)] -= lse;
        }
    }
    Synthetic {
        rewards,
        dphi,
        log_resp,
    }
}

fn mean_entropy(log_resp: &DMatrix<f64>) -> f64 {
    log_resp
        .row_iter()
        .map(|r| r.iter().map(|l| -l.exp() * l).sum::<f64>())
        .sum::<f64>()
        / log_resp.nrows() as f64
}

/// Relative error ‖g_num − g‖₂ / ‖g‖₂ of central differences (step h = 1e-5 · max(1, |x_j|)) of
/// f: R^d → R against its analytic gradient g at x.
/// A function with its gradient.
type Objective<'a> = dyn Fn(&[f64]) -> (f64, Vec<f64>) + 'a;

fn gradient_error(f: &Objective<'_>, x: &[f64]) -> f64 {
    let (_, g) = f(x);
    let mut num = vec![0.0; x.len()];
    for j in 0..x.len() {
        let h = 1e-5 * x[j].abs().max(1.0);
        let mut xp = x.to_vec();
        let mut xm = x.to_vec();
        xp[j] += h;
        xm[j] -= h;
        num[j] = (f(&xp).0 - f(&xm).0) / (2.0 * h);
    }
    let diff: f64 = num
        .iter()
        .zip(&g)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt();
    let norm: f64 = g.iter().map(|v| v * v).sum::<f64>().sqrt();
    diff / norm
}

fn reps_fn<'a>(p: &'a RepsProblem<'a>) -> impl Fn(&[f64]) -> (f64, Vec<f64>) + 'a {
    move |x: &[f64]| {
        let d = p.dual(x[0], &x[1..]);
        let mut g = vec![d.d_eta];
        g.extend(d.d_v.iter());
        (d.value, g)
    }
}

fn hireps_fn<'a>(p: &'a HiRepsProblem<'a>) -> impl Fn(&[f64]) -> (f64, Vec<f64>) + 'a {
    move |x: &[f64]| {
        let d = p.dual(x[0], x[1], &x[2..]);
        let mut g = vec![d.d_eta, d.d_xi];
        g.extend(d.d_v.iter());
        (d.value, g)
    }
}

#[test]
fn analytic_gradients_match_central_differences() {
    let mut worst_reps: f64 = 0.0;
    let mut worst_hireps: f64 = 0.0;
    for seed in 0..10u64 {
        let s = synthetic(seed, 200, 4, 3, 1.5);
        let mut rng = seeded(seed, 5);
        let reps = RepsProblem {
            rewards: &s.rewards,
            dphi: &s.dphi,
            epsilon: 0.5,
            lambda_v: 1e-3,
        };
        let hi = HiRepsProblem {
            rewards: &s.rewards,
            dphi: &s.dphi,
            log_resp: &s.log_resp,
            epsilon: 0.5,
            kappa: 0.4,
            lambda_v: 1e-3,
        };
        let eta = rng.random_range(0.3..3.0);
        let xi = rng.random_range(0.0..2.0);
        let v: Vec<f64> = (0..4).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut x = vec![eta];
        x.extend(&v);
        worst_reps = worst_reps.max(gradient_error(&reps_fn(&reps), &x));
        let mut x = vec![eta, xi];
        x.extend(&v);
        worst_hireps = worst_hireps.max(gradient_error(&hireps_fn(&hi), &x));
    }
    println!("relative gradient error: REPS {worst_reps:.2e}, HiREPS {worst_hireps:.2e}");
    assert!(worst_reps < 1e-6, "REPS {worst_reps}");
    assert!(worst_hireps < 1e-6, "HiREPS {worst_hireps}");
}

#[test]
fn a_zero_responsibility_is_a_zero_weight_not_a_nan() {
    let mut s = synthetic(3, 50, 2, 3, 1.0);
    s.log_resp[(0, 1)] = f64::NEG_INFINITY;
    let hi = HiRepsProblem {
        rewards: &s.rewards,
        dphi: &s.dphi,
        log_resp: &s.log_resp,
        epsilon: 0.5,
        kappa: 0.2,
        lambda_v: 1e-6,
    };
    let d = hi.dual(1.0, 0.5, &[0.1, -0.2]);
    assert!(d.value.is_finite() && d.d_eta.is_finite() && d.d_xi.is_finite());
    let sol = hi.solve(&DualOptions::default()).unwrap();
    assert_eq!(sol.normalized[(0, 1)], 0.0);
    assert!(sol.log_weights.iter().all(|w| w.is_finite()));
}

#[test]
fn reps_meets_its_constraints_at_the_optimum() {
    let cases = [(0u64, 0.5), (1, 0.1), (2, 1.0)];
    for ((seed, epsilon), solver) in cases
        .into_iter()
        .flat_map(|c| [(c, DualSolver::Newton), (c, DualSolver::Lbfgs)])
    {
        let s = synthetic(seed, 400, 5, 1, 0.0);
        let p = RepsProblem {
            rewards: &s.rewards,
            dphi: &s.dphi,
            epsilon,
            lambda_v: 1e-6,
        };
        let opts = DualOptions {
            solver,
            ..DualOptions::default()
        };
        let sol = p.solve(&opts).unwrap();
        // The stop rule bounds |∂g/∂η| = |ε − KL| and |Σ ŵ Δφ + 2 λ_v v| by the tolerance.
        let residual_bound = opts.tolerance + 2.0 * 1e-6 * sol.v.amax();
        println!(
            "REPS ({solver:?}) ε = {epsilon}: KL = {:.7}, η = {:.4}, feature residual {:.2e}, {} iterations",
            sol.kl, sol.eta, sol.feature_residual, sol.iterations
        );
        assert!(sol.converged);
        assert!(
            (sol.kl - epsilon).abs() < 1e-3,
            "KL {} vs ε {epsilon}",
            sol.kl
        );
        assert!(
            sol.feature_residual <= residual_bound,
            "{} > {residual_bound}",
            sol.feature_residual
        );
    }
}

#[test]
fn hireps_entropy_bound_binding_and_not_binding() {
    let s = synthetic(11, 400, 5, 3, 1.5);
    let h_old = mean_entropy(&s.log_resp);
    let opts = DualOptions::default();
    let make = |kappa: f64| HiRepsProblem {
        rewards: &s.rewards,
        dphi: &s.dphi,
        log_resp: &s.log_resp,
        epsilon: 0.5,
        kappa,
        lambda_v: 1e-6,
    };
    // Binding: κ well below the old entropy.
    let sol = make(0.7 * h_old).solve(&opts).unwrap();
    println!(
        "HiREPS binding: H̄_old {h_old:.4}, κ {:.4}, CE {:.7}, KL {:.7}, η {:.4}, ξ {:.4}, entropy {:.4}, residual {:.2e}",
        0.7 * h_old,
        sol.cross_entropy,
        sol.kl,
        sol.eta,
        sol.xi,
        sol.entropy,
        sol.feature_residual
    );
    assert!(sol.binding && sol.xi > 0.0 && sol.converged);
    assert!((sol.cross_entropy - 0.7 * h_old).abs() < 1e-3);
    assert!((sol.kl - 0.5).abs() < 1e-3);
    assert!(sol.entropy < h_old, "sharpening lowers the entropy");
    assert!((sol.posterior_power - (1.0 + sol.xi / sol.eta)).abs() < 1e-15);
    // Not binding: κ above the cross-entropy of the ξ = 0 solution.
    let free = make(10.0).solve(&opts).unwrap();
    println!(
        "HiREPS not binding: κ 10, CE {:.4}, ξ {}, KL {:.7}",
        free.cross_entropy, free.xi, free.kl
    );
    assert!(!free.binding);
    assert_eq!(free.xi, 0.0);
    assert_eq!(free.posterior_power, 1.0);
    assert!(free.cross_entropy <= 10.0);
    assert!((free.kl - 0.5).abs() < 1e-3);
}

#[test]
fn hireps_with_one_option_is_reps() {
    let s = synthetic(4, 300, 5, 1, 0.0);
    let zero = DMatrix::zeros(300, 1);
    for solver in [DualSolver::Newton, DualSolver::Lbfgs] {
        let opts = DualOptions {
            solver,
            ..DualOptions::default()
        };
        let reps = RepsProblem {
            rewards: &s.rewards,
            dphi: &s.dphi,
            epsilon: 0.5,
            lambda_v: 1e-6,
        }
        .solve(&opts)
        .unwrap();
        let hi = HiRepsProblem {
            rewards: &s.rewards,
            dphi: &s.dphi,
            log_resp: &zero,
            epsilon: 0.5,
            kappa: 0.0,
            lambda_v: 1e-6,
        }
        .solve(&opts)
        .unwrap();
        let diff = reps
            .log_weights
            .iter()
            .zip(&hi.log_weights)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        println!(
            "dual level ({solver:?}): max |log w_REPS − log w_HiREPS| = {diff:e}, η {} vs {}",
            reps.eta, hi.eta
        );
        assert!(reps.converged && hi.converged);
        assert!(diff < 1e-9);
        assert_eq!(hi.xi, 0.0);
    }
}

proptest! {
    // A fixed seed keeps CI reproducible; no regression files are written.
    #![proptest_config(ProptestConfig {
        cases: 12,
        rng_seed: proptest::test_runner::RngSeed::Fixed(1012),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    /// The reference case: N = 400, 3 options, 5 value features, ε = 0.5, κ = 0.8 · H̄_old. The
    /// gradient matches central differences (relative error < 1e-6); at the optimum KL = ε and
    /// (when ξ > 0) the cross-entropy = κ within 1e-3, the feature constraint holds to the stop
    /// tolerance, and the sharpened responsibilities have a lower mean entropy than the old ones.
    #[test]
    fn hireps_dual_reference_case(seed in 0u64..1_000_000, sharpness in 0.5f64..2.0) {
        let s = synthetic(seed, 400, 5, 3, sharpness);
        let h_old = mean_entropy(&s.log_resp);
        let kappa = 0.8 * h_old;
        let p = HiRepsProblem {
            rewards: &s.rewards,
            dphi: &s.dphi,
            log_resp: &s.log_resp,
            epsilon: 0.5,
            kappa,
            lambda_v: 1e-6,
        };
        let opts = DualOptions::default();
        let sol = p.solve(&opts).unwrap();
        prop_assert!(sol.converged);
        // The gradient is ≈ 0 at the optimum, so check it at a point away from it.
        let mut x = vec![1.3 * sol.eta, sol.xi + 0.2];
        x.extend(sol.v.iter().map(|v| v + 0.1));
        let err = gradient_error(&hireps_fn(&p), &x);
        println!(
            "reference case, seed {seed}: H̄_old {h_old:.3}, κ {kappa:.4}, η {:.4}, ξ {:.4}, KL {:.7}, CE {:.7}, entropy {:.4}, residual {:.1e}, grad err {err:.1e}",
            sol.eta, sol.xi, sol.kl, sol.cross_entropy, sol.entropy, sol.feature_residual
        );
        prop_assert!(err < 1e-6, "gradient error {}", err);
        prop_assert!((sol.kl - 0.5).abs() < 1e-3, "KL {}", sol.kl);
        if sol.xi > 0.0 {
            prop_assert!((sol.cross_entropy - kappa).abs() < 1e-3, "CE {} vs κ {}", sol.cross_entropy, kappa);
            prop_assert!(sol.entropy < h_old);
        } else {
            prop_assert!(sol.cross_entropy <= kappa + 1e-9);
        }
        prop_assert!(sol.feature_residual <= opts.tolerance + 2e-6 * sol.v.amax(), "residual {}", sol.feature_residual);
    }
}

#[test]
fn when_the_value_function_explains_the_rewards_the_kl_bound_does_not_bind() {
    // r_i = −Δφ_i · v* exactly: δ ≡ 0 at v = v*, so every weight can be equal and the best
    // (largest-KL-allowed) tilt is not needed. The solution must stay finite with KL ≤ ε.
    let s = synthetic(8, 100, 3, 1, 0.0);
    let rewards: Vec<f64> = (0..100)
        .map(|i| -(0.5 * s.dphi[(i, 0)] - 0.2 * s.dphi[(i, 1)]))
        .collect();
    let sol = RepsProblem {
        rewards: &rewards,
        dphi: &s.dphi,
        epsilon: 0.5,
        lambda_v: 1e-6,
    }
    .solve(&DualOptions::default())
    .unwrap();
    println!(
        "explained rewards: KL {}, η {}, converged {}",
        sol.kl, sol.eta, sol.converged
    );
    assert!(sol.kl <= 0.5 + 1e-6);
    assert!(sol.log_weights.iter().all(|w| w.is_finite()));
}

#[test]
fn an_infeasible_entropy_bound_ends_at_the_xi_bound_with_finite_weights() {
    let s = synthetic(5, 200, 3, 3, 0.5);
    let p = HiRepsProblem {
        rewards: &s.rewards,
        dphi: &s.dphi,
        log_resp: &s.log_resp,
        epsilon: 0.5,
        kappa: 0.0,
        lambda_v: 1e-6,
    };
    let sol = p.solve(&DualOptions::default()).unwrap();
    println!(
        "κ = 0: ξ {:e}, CE {}, KL {}, converged {}",
        sol.xi, sol.cross_entropy, sol.kl, sol.converged
    );
    assert!(sol.binding && sol.cross_entropy > 0.0);
    assert!(!sol.converged || sol.xi >= 0.99 * optinf_rl::dual::XI_MAX);
    assert!(sol.log_weights.iter().all(|w| w.is_finite()));
}

/// Relative error of the analytic Hessian of `derivatives` against central differences of its
/// gradient at x = (η, [ξ,] v).
fn hessian_error(p: &HiRepsProblem<'_>, x: &[f64], with_xi: bool) -> f64 {
    let off = if with_xi { 2 } else { 1 };
    let eval = |x: &[f64], h: bool| {
        let xi = if with_xi { x[1] } else { 0.0 };
        p.derivatives(x[0], xi, &x[off..], with_xi, h)
    };
    let (_, _, h) = eval(x, true);
    let h = h.unwrap();
    let d = x.len();
    let mut num = DMatrix::zeros(d, d);
    for j in 0..d {
        let step = 1e-5 * x[j].abs().max(1.0);
        let mut xp = x.to_vec();
        let mut xm = x.to_vec();
        xp[j] += step;
        xm[j] -= step;
        let (gp, gm) = (eval(&xp, false).1, eval(&xm, false).1);
        for i in 0..d {
            num[(i, j)] = (gp[i] - gm[i]) / (2.0 * step);
        }
    }
    (&num - &h).norm() / h.norm()
}

#[test]
fn analytic_hessian_matches_central_differences_of_the_gradient() {
    let mut worst: f64 = 0.0;
    for seed in 0..6u64 {
        let s = synthetic(seed, 200, 4, 3, 1.5);
        let p = HiRepsProblem {
            rewards: &s.rewards,
            dphi: &s.dphi,
            log_resp: &s.log_resp,
            epsilon: 0.5,
            kappa: 0.4,
            lambda_v: 1e-3,
        };
        let mut rng = seeded(seed, 9);
        let eta = rng.random_range(0.3..3.0);
        let xi = rng.random_range(0.05..2.0);
        let v: Vec<f64> = (0..4).map(|_| rng.random_range(-1.0..1.0)).collect();
        // Value and gradient agree with `dual`.
        let d = p.dual(eta, xi, &v);
        let (value, grad, _) = p.derivatives(eta, xi, &v, true, false);
        assert!((value - d.value).abs() < 1e-12 * d.value.abs().max(1.0));
        assert!((grad[0] - d.d_eta).abs() < 1e-10 && (grad[1] - d.d_xi).abs() < 1e-10);
        let mut x = vec![eta, xi];
        x.extend(&v);
        worst = worst.max(hessian_error(&p, &x, true));
        let mut x = vec![eta];
        x.extend(&v);
        worst = worst.max(hessian_error(&p, &x, false));
    }
    println!("relative Hessian error: {worst:.2e}");
    assert!(worst < 1e-6, "{worst}");
}

#[test]
fn newton_and_lbfgs_reach_the_same_optimum() {
    let s = synthetic(21, 400, 5, 3, 1.5);
    let h_old = mean_entropy(&s.log_resp);
    for kappa in [0.7 * h_old, 10.0] {
        let p = HiRepsProblem {
            rewards: &s.rewards,
            dphi: &s.dphi,
            log_resp: &s.log_resp,
            epsilon: 0.5,
            kappa,
            lambda_v: 1e-6,
        };
        let tight = |solver| DualOptions {
            tolerance: 1e-9,
            max_iterations: 5000,
            solver,
        };
        let n = p.solve(&tight(DualSolver::Newton)).unwrap();
        let l = p.solve(&tight(DualSolver::Lbfgs)).unwrap();
        println!(
            "κ {kappa:.3}: Newton η {:.6} ξ {:.6} KL {:.8} ({} its) | L-BFGS η {:.6} ξ {:.6} KL {:.8} ({} its)",
            n.eta, n.xi, n.kl, n.iterations, l.eta, l.xi, l.kl, l.iterations
        );
        assert!(n.converged);
        assert!(
            (n.eta - l.eta).abs() < 1e-5 * n.eta,
            "{} vs {}",
            n.eta,
            l.eta
        );
        assert!((n.xi - l.xi).abs() < 1e-5 * n.xi.max(1.0));
        assert!((n.kl - 0.5).abs() < 1e-6);
        let diff = n
            .normalized
            .iter()
            .zip(l.normalized.iter())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(diff < 1e-6, "weights differ by {diff}");
    }
}

#[test]
fn newton_converges_on_nearly_collinear_value_features() {
    // Value features with a near-duplicate column and wildly different scales: an ill-conditioned
    // dual (the pendulum's Fourier features on (sin θ, cos θ, θ̇) are nearly collinear too).
    let s = synthetic(31, 2000, 6, 2, 1.0);
    let mut dphi = s.dphi.clone();
    for i in 0..dphi.nrows() {
        dphi[(i, 5)] = dphi[(i, 0)] + 1e-4 * dphi[(i, 5)];
        dphi[(i, 4)] *= 50.0;
    }
    let h_old = mean_entropy(&s.log_resp);
    let p = HiRepsProblem {
        rewards: &s.rewards,
        dphi: &dphi,
        log_resp: &s.log_resp,
        epsilon: 0.5,
        kappa: 0.8 * h_old,
        lambda_v: 1e-6,
    };
    let opts = DualOptions {
        tolerance: 1e-6,
        max_iterations: 300,
        solver: DualSolver::Newton,
    };
    let n = p.solve(&opts).unwrap();
    let l = p
        .solve(&DualOptions {
            solver: DualSolver::Lbfgs,
            ..opts.clone()
        })
        .unwrap();
    println!(
        "collinear: Newton KL {:.8}, residual {:.1e}, {} its, converged {} | L-BFGS KL {:.8}, residual {:.1e}, {} its, converged {}",
        n.kl,
        n.feature_residual,
        n.iterations,
        n.converged,
        l.kl,
        l.feature_residual,
        l.iterations,
        l.converged
    );
    assert!(n.converged && n.iterations < 100);
    assert!((n.kl - 0.5).abs() < 1e-5, "KL {}", n.kl);
    // The stop rule bounds |Σ ŵ Δφ + 2 λ_v v|; along the near-duplicate direction v is large, so
    // the ridge term is part of the bound (as in `reps_meets_its_constraints_at_the_optimum`).
    let bound = opts.tolerance + 2.0 * 1e-6 * n.v.amax();
    assert!(
        n.feature_residual <= bound,
        "{} > {bound}",
        n.feature_residual
    );
}

#[test]
fn bad_arrays_are_typed_errors_with_their_message() {
    use optinf_rl::dual::DualError;
    let s = synthetic(3, 4, 2, 2, 1.0);
    let opts = DualOptions::default();
    let reps = |rewards: &[f64], dphi: &DMatrix<f64>| {
        RepsProblem {
            rewards,
            dphi,
            epsilon: 0.5,
            lambda_v: 1e-6,
        }
        .solve(&opts)
        .unwrap_err()
    };
    let hireps = |log_resp: &DMatrix<f64>| {
        HiRepsProblem {
            rewards: &s.rewards,
            dphi: &s.dphi,
            log_resp,
            epsilon: 0.5,
            kappa: 0.5,
            lambda_v: 1e-6,
        }
        .solve(&opts)
        .unwrap_err()
    };
    let cases: Vec<(DualError, DualError, &str)> = vec![
        (
            reps(&[], &DMatrix::zeros(0, 2)),
            DualError::NoSamples,
            "no samples",
        ),
        (
            reps(&s.rewards[..3], &s.dphi),
            DualError::FeatureRows {
                rows: 4,
                rewards: 3,
            },
            "4 feature rows for 3 rewards",
        ),
        (
            reps(&[0.0, f64::INFINITY, 1.0, 2.0], &s.dphi),
            DualError::NonFinite {
                value: f64::INFINITY,
            },
            "rewards and features must be finite, found inf",
        ),
        (
            hireps(&DMatrix::zeros(4, 0)),
            DualError::ResponsibilityShape {
                rows: 4,
                cols: 0,
                samples: 4,
            },
            "responsibilities are 4×0, expected 4×K with K ≥ 1",
        ),
        (
            hireps(&DMatrix::from_element(4, 2, 0.5)),
            DualError::LogResponsibility { value: 0.5 },
            "log-responsibilities must be ≤ 0 (probabilities ≤ 1; −∞ for 0), found 0.5",
        ),
        (
            hireps(&DMatrix::from_fn(4, 2, |i, _| {
                if i == 2 {
                    f64::NEG_INFINITY
                } else {
                    -(2f64.ln())
                }
            })),
            DualError::ZeroResponsibility { sample: 2 },
            "sample 2 has zero responsibility for every option",
        ),
    ];
    for (got, want, message) in cases {
        assert_eq!(got, want);
        assert_eq!(got.to_string(), message);
        assert_eq!(String::from(got), message);
    }
}

/// The HiREPS problem of `s` with ε = 0.5 and an entropy bound that does not bind (κ = 10).
fn loose_entropy_bound(s: &Synthetic) -> HiRepsProblem<'_> {
    HiRepsProblem {
        rewards: &s.rewards,
        dphi: &s.dphi,
        log_resp: &s.log_resp,
        epsilon: 0.5,
        kappa: 10.0,
        lambda_v: 1e-6,
    }
}

/// `eta_for_kl` gives the minimiser of g over η for a fixed v: KL = ε there (∂g/∂η = ε − KL),
/// above ε just below it, and g is not smaller a little to either side.
#[test]
fn eta_for_kl_is_the_minimiser_of_the_dual_over_eta() {
    let s = synthetic(21, 300, 4, 3, 0.7);
    let p = loose_entropy_bound(&s);
    let v = [0.3, -0.2, 0.1, 0.0];
    let eta = p.eta_for_kl(1e-8, 0.0, &v);
    let kl = p.at(eta, 0.0, &v).kl;
    assert!(kl <= 0.5 && kl > 0.5 - 1e-9, "KL {kl} at η {eta}");
    assert!(p.at(eta * (1.0 - 1e-9), 0.0, &v).kl > 0.5);
    let g = |e: f64| p.dual(e, 0.0, &v).value;
    assert!(g(eta) <= g(eta * 1.01) && g(eta) <= g(eta * 0.99));
    assert!(p.dual(eta, 0.0, &v).d_eta.abs() < 1e-8);
    // Starting above the root keeps the start: its KL is already within the bound.
    assert_eq!(p.eta_for_kl(10.0 * eta, 0.0, &v), 10.0 * eta);
}

/// A solve that stopped without converging, with its weights on almost one sample (η near its
/// lower bound, KL near log N, as seen on the pendulum), comes back inside the KL bound: η
/// minimised for the better of the last v and v = 0. A converged solution is kept as it is.
#[test]
fn an_unconverged_solution_that_breaks_the_kl_bound_is_brought_back_inside_it() {
    let s = synthetic(22, 400, 3, 2, 0.5);
    let p = loose_entropy_bound(&s);
    let v = [2.0, -1.0, 0.5];
    let failed = p.at(1e-6, 0.0, &v);
    assert!(failed.kl > 5.0, "KL {}", failed.kl);
    let kept = p.within_kl_bound(failed.clone());
    assert!(kept.kl_fallback && !kept.converged);
    assert!(kept.kl <= 0.5 && kept.kl > 0.5 - 1e-9, "KL {}", kept.kl);
    let last_v = p.at(p.eta_for_kl(1e-6, 0.0, &v), 0.0, &v);
    let no_v = p.at(p.eta_for_kl(1e-6, 0.0, &[0.0; 3]), 0.0, &[0.0; 3]);
    assert_eq!(kept.value, last_v.value.min(no_v.value));
    assert!(kept.value < failed.value);
    // A converged solve is returned unchanged, and so is an unconverged one within the bound.
    let solved = p.solve(&DualOptions::default()).unwrap();
    assert!(solved.converged && !solved.kl_fallback);
    assert_eq!(p.within_kl_bound(solved.clone()), solved);
    let inside = p.at(10.0, 0.0, &v);
    assert!(inside.kl < 0.5);
    assert_eq!(p.within_kl_bound(inside.clone()), inside);
}
