//! Fits checked against exact answers: weighted least squares against the normal equations,
//! Newton/IRLS against a brute-force (central-difference) gradient and known optima, and the
//! softmax and logistic fits on one-hot features against closed-form weighted counts.

// Test helpers as well as tests may unwrap: a failed unwrap is a failed test (clippy.toml's
// allow-unwrap-in-tests covers only #[test] functions).
#![allow(clippy::unwrap_used)]
// The reference computations index several arrays at once, spelling out the sums they check.
#![allow(clippy::needless_range_loop)]

use nalgebra::{DMatrix, DVector};
use optinf_components::glm::SolverSettings;
use optinf_components::{
    CovarianceKind, LinearGaussian, LogisticTermination, SoftmaxActivation, SoftmaxSubPolicy,
    TabularActivation, TabularTermination,
};
use optinf_framework::component::{Activation, Parametric, SampleWeights, SubPolicy, Termination};
use optinf_framework::data::Actions;
use optinf_framework::rng::seeded;
use rand::{Rng, RngExt};

fn uniform(rng: &mut dyn Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

/// N × d features: a constant column, then uniform [−1, 1] columns.
fn features(rng: &mut dyn Rng, n: usize, d: usize) -> DMatrix<f64> {
    DMatrix::from_fn(
        n,
        d,
        |_, j| if j == 0 { 1.0 } else { uniform(rng, -1.0, 1.0) },
    )
}

fn soft_targets(rng: &mut dyn Rng, n: usize, k: usize) -> DMatrix<f64> {
    let mut y = DMatrix::from_fn(n, k, |_, _| rng.random::<f64>() + 0.05);
    for t in 0..n {
        let s: f64 = y.row(t).sum();
        y.row_mut(t).scale_mut(1.0 / s);
    }
    y
}

fn solver(l2: f64) -> SolverSettings {
    SolverSettings {
        l2,
        max_iterations: 100,
        tolerance: 1e-14,
        // The exact optimum: the rule made for EM is off.
        gain_tolerance: 0.0,
    }
}

/// The weights as the fits see them: rescaled to sum to the mass.
fn normalized(w: &[f64], mass: f64) -> Vec<f64> {
    SampleWeights::with_mass(w, mass).normalized()
}

fn max_abs_diff(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).abs().max()
}

// ---------------------------------------------------------------------------------------------
// Weighted least squares.

struct WlsCase {
    phi: DMatrix<f64>,
    actions: DMatrix<f64>,
    w: Vec<f64>,
    mass: f64,
}

fn wls_case(seed: u64) -> WlsCase {
    let mut rng = seeded(seed, 0);
    let (n, d) = (60, 4);
    let phi = features(&mut rng, n, d);
    let actions = DMatrix::from_fn(n, 2, |t, j| {
        phi[(t, 1)] * (1.0 + j as f64) - 0.5 * phi[(t, 2)] + uniform(&mut rng, -0.7, 0.7)
    });
    let mut w: Vec<f64> = (0..n).map(|_| uniform(&mut rng, 0.1, 3.0)).collect();
    w[3] = 0.0;
    w[17] = 0.0;
    WlsCase {
        phi,
        actions,
        w,
        mass: 17.0,
    }
}

/// The normal equations solved independently: (Σ w̃ φφᵀ + ρI) Wᵀ = Σ w̃ φ aᵀ by LU, and the
/// weighted residual covariance Σ w̃ r rᵀ / Σ w̃.
fn normal_equations(c: &WlsCase, ridge: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let w = normalized(&c.w, c.mass);
    let (n, d) = c.phi.shape();
    let da = c.actions.ncols();
    let mut g = DMatrix::<f64>::zeros(d, d);
    let mut b = DMatrix::<f64>::zeros(d, da);
    for t in 0..n {
        for i in 0..d {
            for j in 0..d {
                g[(i, j)] += w[t] * c.phi[(t, i)] * c.phi[(t, j)];
            }
            for j in 0..da {
                b[(i, j)] += w[t] * c.phi[(t, i)] * c.actions[(t, j)];
            }
        }
    }
    for i in 0..d {
        g[(i, i)] += ridge;
    }
    let wt = g.lu().solve(&b).expect("regular system");
    let mut s = DMatrix::<f64>::zeros(da, da);
    let total: f64 = w.iter().sum();
    for t in 0..n {
        let r: Vec<f64> = (0..da)
            .map(|j| c.actions[(t, j)] - (0..d).map(|i| c.phi[(t, i)] * wt[(i, j)]).sum::<f64>())
            .collect();
        for i in 0..da {
            for j in 0..da {
                s[(i, j)] += w[t] * r[i] * r[j] / total;
            }
        }
    }
    (wt.transpose(), s)
}

fn fit_gaussian(c: &WlsCase, kind: CovarianceKind, ridge: f64, min_std: f64) -> LinearGaussian {
    let mut g = LinearGaussian::new(c.actions.ncols(), c.phi.ncols(), kind, ridge, min_std, 1.0);
    g.fit(
        &c.phi,
        &Actions::Continuous(c.actions.clone()),
        SampleWeights::with_mass(&c.w, c.mass),
    )
    .unwrap();
    g
}

#[test]
fn weighted_least_squares_solves_the_normal_equations() {
    let c = wls_case(1);
    for ridge in [0.0, 0.3, 5.0] {
        let (w_ref, s_ref) = normal_equations(&c, ridge);
        let g = fit_gaussian(&c, CovarianceKind::Full, ridge, 1e-6);
        assert!(
            max_abs_diff(g.weights(), &w_ref) < 1e-10,
            "ridge {ridge}: W {} vs normal equations {w_ref}",
            g.weights()
        );
        assert!(
            max_abs_diff(g.cov(), &s_ref) < 1e-10,
            "ridge {ridge}: Σ {} vs {s_ref}",
            g.cov()
        );
        let d = fit_gaussian(&c, CovarianceKind::Diagonal, ridge, 1e-6);
        assert!(max_abs_diff(d.weights(), &w_ref) < 1e-10);
        for i in 0..2 {
            assert!((d.cov()[(i, i)] - s_ref[(i, i)]).abs() < 1e-10);
        }
        assert_eq!(d.cov()[(0, 1)], 0.0);
        assert_eq!(d.cov()[(1, 0)], 0.0);
    }
}

#[test]
fn without_ridge_the_residuals_are_weighted_orthogonal_to_the_features() {
    // The normal equations themselves: Φᵀ W̃ (A − Φ Wᵀ) = 0.
    let c = wls_case(2);
    let g = fit_gaussian(&c, CovarianceKind::Full, 0.0, 1e-6);
    let w = normalized(&c.w, c.mass);
    let r = &c.actions - &c.phi * g.weights().transpose();
    let mut lhs = DMatrix::<f64>::zeros(c.phi.ncols(), 2);
    let mut scale: f64 = 0.0;
    for t in 0..c.phi.nrows() {
        for i in 0..c.phi.ncols() {
            for j in 0..2 {
                lhs[(i, j)] += w[t] * c.phi[(t, i)] * r[(t, j)];
                scale = scale.max((w[t] * c.phi[(t, i)] * c.actions[(t, j)]).abs());
            }
        }
    }
    assert!(
        lhs.abs().max() < 1e-12 * scale * c.phi.nrows() as f64,
        "{lhs}"
    );
}

/// The objective a fit reports is Σ w̃_t log N(a_t; W φ_t, Σ) of the fitted parameters, computed
/// here by summing the fitted model's own log-densities — with and without the variance floor,
/// full and diagonal.
#[test]
fn the_reported_objective_is_the_weighted_log_density_of_the_fit() {
    let c = wls_case(5);
    let w = normalized(&c.w, c.mass);
    let actions = Actions::Continuous(c.actions.clone());
    for kind in [CovarianceKind::Full, CovarianceKind::Diagonal] {
        for min_std in [1e-3, 2.0] {
            let mut g = LinearGaussian::new(2, c.phi.ncols(), kind, 1e-6, min_std, 1.0);
            let report = g
                .fit(&c.phi, &actions, SampleWeights::with_mass(&c.w, c.mass))
                .unwrap();
            let lp = g.log_prob(&c.phi, &actions).unwrap();
            let expected: f64 = lp.iter().zip(&w).map(|(l, w)| l * w).sum();
            let got = report.objective.unwrap();
            assert!(
                (got - expected).abs() < 1e-10 * expected.abs().max(1.0),
                "{kind:?}, min_std {min_std}: reported {got}, summed {expected}"
            );
        }
    }
}

#[test]
fn the_variance_floor_raises_only_the_small_eigenvalues() {
    let c = wls_case(3);
    let (_, s_ref) = normal_equations(&c, 0.0);
    let eig = s_ref.clone().symmetric_eigen();
    let (lo, hi) = (eig.eigenvalues.min(), eig.eigenvalues.max());
    // A floor between the two eigenvalues: the small one is raised, the large one kept.
    let floor = ((lo * hi).sqrt()).sqrt();
    let g = fit_gaussian(&c, CovarianceKind::Full, 0.0, floor);
    let expected = &eig.eigenvectors
        * DMatrix::from_diagonal(&eig.eigenvalues.map(|l| l.max(floor * floor)))
        * eig.eigenvectors.transpose();
    assert!(
        max_abs_diff(g.cov(), &expected) < 1e-12,
        "{} vs {expected}",
        g.cov()
    );
    let got = g.cov().clone().symmetric_eigen().eigenvalues;
    assert!((got.min() - floor * floor).abs() < 1e-12 && (got.max() - hi).abs() < 1e-12);
}

#[test]
fn scaling_the_weights_at_a_fixed_mass_changes_no_bit_of_the_least_squares_fit() {
    // Powers of two scale exactly in floating point, so the normalised weights are identical.
    let c = wls_case(4);
    let a = fit_gaussian(&c, CovarianceKind::Full, 0.3, 1e-6);
    let scaled = WlsCase {
        w: c.w.iter().map(|w| w * 1024.0).collect(),
        ..wls_case(4)
    };
    let b = fit_gaussian(&scaled, CovarianceKind::Full, 0.3, 1e-6);
    assert_eq!(a.parameters(), b.parameters());
}

#[test]
fn shrinkage_is_a_ridge_relative_to_the_diagonal_of_the_normal_matrix() {
    // (G + s diag(G)) Wᵀ = B with G = Σ w̃ φφᵀ: checked against the normal equations with the
    // per-feature ridge written out, and on one-hot (orthogonal) features, where it divides every
    // gain by exactly 1 + s whatever the feature's scale.
    let c = wls_case(5);
    let w = normalized(&c.w, c.mass);
    let (n, d) = c.phi.shape();
    for s in [0.0, 0.02, 0.5] {
        let mut g = DMatrix::<f64>::zeros(d, d);
        let mut b = DMatrix::<f64>::zeros(d, c.actions.ncols());
        for t in 0..n {
            for i in 0..d {
                for j in 0..d {
                    g[(i, j)] += w[t] * c.phi[(t, i)] * c.phi[(t, j)];
                }
                for j in 0..c.actions.ncols() {
                    b[(i, j)] += w[t] * c.phi[(t, i)] * c.actions[(t, j)];
                }
            }
        }
        for i in 0..d {
            g[(i, i)] *= 1.0 + s;
        }
        let w_ref = g.lu().solve(&b).unwrap().transpose();
        let mut lg =
            LinearGaussian::new(2, d, CovarianceKind::Full, 0.0, 1e-6, 1.0).with_shrinkage(s);
        lg.fit(
            &c.phi,
            &Actions::Continuous(c.actions.clone()),
            SampleWeights::with_mass(&c.w, c.mass),
        )
        .unwrap();
        assert!(
            max_abs_diff(lg.weights(), &w_ref) < 1e-10,
            "shrinkage {s}: {} vs {w_ref}",
            lg.weights()
        );
    }
    // One-hot features of very different scales.
    let mut rng = seeded(6, 0);
    let scales = [1.0, 30.0, 0.01];
    let phi = DMatrix::from_fn(90, 3, |t, j| if t % 3 == j { scales[j] } else { 0.0 });
    let actions = DMatrix::from_fn(90, 1, |t, _| {
        (t % 3) as f64 - 1.0 + uniform(&mut rng, -0.3, 0.3)
    });
    let weights: Vec<f64> = (0..90).map(|_| uniform(&mut rng, 0.1, 2.0)).collect();
    let fit = |s: f64| {
        let mut lg =
            LinearGaussian::new(1, 3, CovarianceKind::Full, 0.0, 1e-6, 1.0).with_shrinkage(s);
        lg.fit(
            &phi,
            &Actions::Continuous(actions.clone()),
            SampleWeights::with_mass(&weights, 90.0),
        )
        .unwrap();
        lg.weights().clone()
    };
    let (plain, shrunk) = (fit(0.0), fit(0.25));
    for j in 0..3 {
        let ratio = shrunk[(0, j)] / plain[(0, j)];
        assert!(
            (ratio - 1.0 / 1.25).abs() < 1e-12,
            "feature {j}: ratio {ratio}"
        );
    }
    // Stored in the spec only when set.
    assert!(
        fit_gaussian(&c, CovarianceKind::Full, 0.0, 1e-6)
            .to_spec()
            .get("shrinkage")
            .is_none()
    );
    let lg = LinearGaussian::new(2, d, CovarianceKind::Full, 0.0, 1e-6, 1.0).with_shrinkage(0.05);
    assert_eq!(lg.to_spec()["shrinkage"], 0.05);
}

// ---------------------------------------------------------------------------------------------
// Newton / IRLS.

struct LogitCase {
    phi: DMatrix<f64>,
    targets: DMatrix<f64>,
    w: Vec<f64>,
    mass: f64,
}

fn logit_case(seed: u64, n: usize, d: usize, k: usize) -> LogitCase {
    let mut rng = seeded(seed, 0);
    LogitCase {
        phi: features(&mut rng, n, d),
        targets: soft_targets(&mut rng, n, k),
        w: (0..n).map(|_| uniform(&mut rng, 0.0, 2.0)).collect(),
        mass: 150.0,
    }
}

/// J(θ) computed from the component's public outputs only: Σ w̃ Σ_o y log π − λ/2 ‖θ‖².
fn objective_from_outputs(a: &dyn Activation, c: &LogitCase, l2: f64) -> f64 {
    let w = normalized(&c.w, c.mass);
    let lp = a.log_probs(&c.phi).unwrap();
    let mut j = 0.0;
    for t in 0..c.phi.nrows() {
        for o in 0..lp.ncols() {
            j += w[t] * c.targets[(t, o)] * lp[(t, o)];
        }
    }
    j - 0.5 * l2 * a.parameters().iter().map(|v| v * v).sum::<f64>()
}

/// Central differences of J, one parameter at a time.
fn brute_force_gradient(a: &mut SoftmaxActivation, c: &LogitCase, l2: f64) -> Vec<f64> {
    let theta = a.parameters();
    let h = 1e-5;
    (0..theta.len())
        .map(|i| {
            let mut p = theta.clone();
            p[i] += h;
            a.set_parameters(&p).unwrap();
            let up = objective_from_outputs(a, c, l2);
            p[i] -= 2.0 * h;
            a.set_parameters(&p).unwrap();
            let down = objective_from_outputs(a, c, l2);
            a.set_parameters(&theta).unwrap();
            (up - down) / (2.0 * h)
        })
        .collect()
}

#[test]
fn the_analytic_gradient_equals_central_differences_of_the_objective() {
    let c = logit_case(5, 200, 3, 3);
    let l2 = 0.5;
    let mut a = SoftmaxActivation::uniform(3, 3, solver(l2));
    a.perturb(&mut seeded(5, 1), 1.0).unwrap();
    let w = normalized(&c.w, c.mass);
    let analytic = a.model().gradient(&c.phi, &c.targets, &w, l2);
    let brute = brute_force_gradient(&mut a, &c, l2);
    let scale = brute.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    for (i, (x, y)) in analytic.iter().zip(&brute).enumerate() {
        assert!(
            (x - y).abs() < 1e-6 * scale,
            "parameter {i}: analytic {x} vs brute force {y}"
        );
    }
    // And the objective the solver reports is the one computed from the outputs.
    let j = a.model().objective(&c.phi, &c.targets, &w, l2);
    assert!((j - objective_from_outputs(&a, &c, l2)).abs() < 1e-10 * j.abs().max(1.0));
}

#[test]
fn irls_stops_where_the_brute_force_gradient_vanishes_and_no_nearby_point_is_better() {
    let c = logit_case(6, 300, 3, 3);
    let l2 = 0.2;
    let mut a = SoftmaxActivation::uniform(3, 3, solver(l2));
    a.perturb(&mut seeded(6, 1), 2.0).unwrap();
    let report = a
        .fit(&c.phi, &c.targets, SampleWeights::with_mass(&c.w, c.mass))
        .unwrap();
    assert!(report.converged, "{report:?}");
    assert!(
        report.iterations >= 2 && report.iterations < 30,
        "{report:?}"
    );
    let brute = brute_force_gradient(&mut a, &c, l2);
    let g = brute.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(g < 1e-6, "gradient at the optimum {brute:?}");
    let best = objective_from_outputs(&a, &c, l2);
    assert!((report.objective.unwrap() - best).abs() < 1e-9 * best.abs());
    let theta = a.parameters();
    let mut rng = seeded(6, 2);
    for _ in 0..50 {
        let p: Vec<f64> = theta
            .iter()
            .map(|v| v + uniform(&mut rng, -1e-2, 1e-2))
            .collect();
        a.set_parameters(&p).unwrap();
        assert!(objective_from_outputs(&a, &c, l2) < best);
    }
}

#[test]
fn a_constant_feature_softmax_recovers_the_log_odds_of_the_weighted_mean_target() {
    // One constant feature, no L2: π(o) = q(o) = Σ w̃ y(o) / Σ w̃, so θ_o = log(q_o / q_{K−1}).
    let mut c = logit_case(7, 80, 1, 3);
    c.phi = DMatrix::from_element(80, 1, 1.0);
    let mut a = SoftmaxActivation::uniform(3, 1, solver(0.0));
    a.fit(&c.phi, &c.targets, SampleWeights::with_mass(&c.w, c.mass))
        .unwrap();
    let w = normalized(&c.w, c.mass);
    let total: f64 = w.iter().sum();
    let q: Vec<f64> = (0..3)
        .map(|o| (0..80).map(|t| w[t] * c.targets[(t, o)]).sum::<f64>() / total)
        .collect();
    let theta = a.parameters();
    for o in 0..2 {
        let exact = (q[o] / q[2]).ln();
        assert!(
            (theta[o] - exact).abs() < 1e-10,
            "θ_{o} = {} vs {exact}",
            theta[o]
        );
    }
}

#[test]
fn a_single_parameter_logistic_with_l2_reaches_the_root_of_its_score_equation() {
    // Features [1], no intercept, λ > 0: the optimum solves M (q − σ(b)) = λ b, M the mass and q
    // the weighted mean target. Solved here by bisection.
    let mut rng = seeded(8, 0);
    let n = 50;
    let phi = DMatrix::from_element(n, 1, 1.0);
    let y: Vec<f64> = (0..n).map(|_| rng.random::<f64>().powi(3)).collect();
    let w: Vec<f64> = (0..n).map(|_| uniform(&mut rng, 0.5, 1.5)).collect();
    let (mass, l2) = (12.0, 3.0);
    let mut t = LogisticTermination::new(1, 0.5, false, solver(l2));
    t.fit(&phi, &y, SampleWeights::with_mass(&w, mass)).unwrap();
    let wn = normalized(&w, mass);
    let q = wn.iter().zip(&y).map(|(w, y)| w * y).sum::<f64>() / mass;
    let score = |b: f64| mass * (q - 1.0 / (1.0 + (-b).exp())) - l2 * b;
    let (mut lo, mut hi) = (-20.0, 20.0);
    for _ in 0..200 {
        let m = 0.5 * (lo + hi);
        if score(m) > 0.0 { lo = m } else { hi = m }
    }
    let b = t.weights()[0];
    assert!((b - 0.5 * (lo + hi)).abs() < 1e-10, "b = {b}, root = {lo}");
}

// ---------------------------------------------------------------------------------------------
// One-hot features: closed-form weighted counts.

struct CountCase {
    states: Vec<usize>,
    onehot: DMatrix<f64>,
    index: DMatrix<f64>,
    w: Vec<f64>,
    mass: f64,
}

fn count_case(seed: u64, n_states: usize, n: usize) -> CountCase {
    let mut rng = seeded(seed, 0);
    let states: Vec<usize> = (0..n)
        .map(|t| {
            if t < n_states {
                t
            } else {
                rng.random_range(0..n_states)
            }
        })
        .collect();
    let onehot = DMatrix::from_fn(n, n_states, |t, s| if states[t] == s { 1.0 } else { 0.0 });
    let index = DMatrix::from_fn(n, 1, |t, _| states[t] as f64);
    CountCase {
        w: (0..n).map(|_| uniform(&mut rng, 0.2, 2.0)).collect(),
        states,
        onehot,
        index,
        mass: 33.0,
    }
}

#[test]
fn softmax_on_one_hot_features_is_the_weighted_frequency_of_each_state() {
    let (ns, k, n) = (4, 3, 120);
    let c = count_case(9, ns, n);
    let y = soft_targets(&mut seeded(9, 1), n, k);
    let w = normalized(&c.w, c.mass);
    let mut counts = DMatrix::<f64>::zeros(ns, k);
    for t in 0..n {
        for o in 0..k {
            counts[(c.states[t], o)] += w[t] * y[(t, o)];
        }
    }
    let mut a = SoftmaxActivation::uniform(k, ns, solver(0.0));
    let report = a
        .fit(&c.onehot, &y, SampleWeights::with_mass(&c.w, c.mass))
        .unwrap();
    assert!(report.converged);
    let eye = DMatrix::<f64>::identity(ns, ns);
    let lp = a.log_probs(&eye).unwrap();
    let mut tab = TabularActivation::uniform(ns, k, 0.0);
    tab.fit(&c.index, &y, SampleWeights::with_mass(&c.w, c.mass))
        .unwrap();
    for s in 0..ns {
        let total: f64 = counts.row(s).sum();
        for o in 0..k {
            let exact = counts[(s, o)] / total;
            assert!(
                (lp[(s, o)].exp() - exact).abs() < 1e-9,
                "state {s}, option {o}"
            );
            assert!((tab.probs()[s][o] - exact).abs() < 1e-12);
        }
    }
}

#[test]
fn logistic_on_one_hot_features_is_the_weighted_mean_target_of_each_state() {
    let (ns, n) = (5, 150);
    let c = count_case(10, ns, n);
    let mut rng = seeded(10, 1);
    let y: Vec<f64> = (0..n).map(|_| uniform(&mut rng, 0.05, 0.95)).collect();
    let w = normalized(&c.w, c.mass);
    let mut t = LogisticTermination::new(ns, 0.5, false, solver(0.0));
    assert!(
        t.fit(&c.onehot, &y, SampleWeights::with_mass(&c.w, c.mass))
            .unwrap()
            .converged
    );
    let p = t.prob_terminate(&DMatrix::identity(ns, ns)).unwrap();
    let mut tab = TabularTermination::constant(ns, 0.5, 0.0);
    tab.fit(&c.index, &y, SampleWeights::with_mass(&c.w, c.mass))
        .unwrap();
    for s in 0..ns {
        let (mut n1, mut total) = (0.0, 0.0);
        for i in 0..n {
            if c.states[i] == s {
                n1 += w[i] * y[i];
                total += w[i];
            }
        }
        assert!(
            (p[s] - n1 / total).abs() < 1e-9,
            "state {s}: {} vs {}",
            p[s],
            n1 / total
        );
        assert!((tab.probs()[s] - n1 / total).abs() < 1e-12);
    }
}

#[test]
fn softmax_sub_policy_on_one_hot_features_is_the_weighted_action_frequency_of_each_state() {
    let (ns, m, n) = (3, 4, 200);
    let c = count_case(11, ns, n);
    let mut rng = seeded(11, 1);
    // Every action occurs in every state (the first 12 rows), the rest at random.
    let actions: Vec<usize> = (0..n)
        .map(|t| {
            if t < ns * m {
                t / ns
            } else {
                rng.random_range(0..m)
            }
        })
        .collect();
    let states: Vec<usize> = (0..n)
        .map(|t| if t < ns * m { t % ns } else { c.states[t] })
        .collect();
    let onehot = DMatrix::from_fn(n, ns, |t, s| if states[t] == s { 1.0 } else { 0.0 });
    let w = normalized(&c.w, c.mass);
    let mut p = SoftmaxSubPolicy::uniform(m, ns, solver(0.0));
    p.fit(
        &onehot,
        &Actions::Discrete(actions.clone()),
        SampleWeights::with_mass(&c.w, c.mass),
    )
    .unwrap();
    for s in 0..ns {
        let total: f64 = (0..n).filter(|t| states[*t] == s).map(|t| w[t]).sum();
        let row = DMatrix::from_fn(m, ns, |_, j| if j == s { 1.0 } else { 0.0 });
        let lp = p
            .log_prob(&row, &Actions::Discrete((0..m).collect()))
            .unwrap();
        for a in 0..m {
            let count: f64 = (0..n)
                .filter(|t| states[*t] == s && actions[*t] == a)
                .map(|t| w[t])
                .sum();
            assert!(
                (lp[a].exp() - count / total).abs() < 1e-9,
                "state {s}, action {a}"
            );
        }
    }
}

#[test]
fn irls_with_a_singular_hessian_keeps_the_weights_of_a_state_without_data() {
    // λ = 0 and a one-hot column that never occurs: the Hessian is singular in that block; the
    // Levenberg fallback leaves those weights where they were.
    let (ns, n) = (4, 60);
    let c = count_case(12, 3, n); // states 0..3 only
    let onehot = DMatrix::from_fn(n, ns, |t, s| if c.states[t] == s { 1.0 } else { 0.0 });
    let y = soft_targets(&mut seeded(12, 1), n, 2);
    let mut a = SoftmaxActivation::uniform(2, ns, solver(0.0));
    a.perturb(&mut seeded(12, 2), 1.0).unwrap();
    let before = a.parameters()[3];
    a.fit(&onehot, &y, SampleWeights::new(&c.w)).unwrap();
    assert!((a.parameters()[3] - before).abs() < 1e-9);
    assert!(a.parameters().iter().all(|v| v.is_finite()));
    let _ = DVector::<f64>::zeros(1);
}

/// Features so large that the weighted normal equations overflow: a typed error, not a
/// least-squares solve on ∞ (nalgebra's unbounded SVD can loop forever on such input).
#[test]
fn overflowing_normal_equations_are_a_typed_error_not_a_hang() {
    let c = wls_case(5);
    let phi = c.phi.map(|x| x * 1e200);
    let mut g = LinearGaussian::new(
        c.actions.ncols(),
        phi.ncols(),
        CovarianceKind::Full,
        0.0,
        1e-6,
        1.0,
    );
    let err = g
        .fit(
            &phi,
            &Actions::Continuous(c.actions.clone()),
            SampleWeights::with_mass(&c.w, c.mass),
        )
        .unwrap_err();
    assert!(err.to_string().contains("not finite"), "{err}");
}
