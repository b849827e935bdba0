//! A small bound-constrained L-BFGS and a damped Newton method for the REPS / HiREPS duals
//! (`docs/algorithms.md#dual-solvers`).
//!
//! Why our own and not `argmin`: argmin-math 0.5 supports nalgebra only up to 0.34 (this workspace
//! uses 0.35), its L-BFGS has no bounds (the duals need η ∈ [1e-8, 1e8], i.e. bounds on log η),
//! its errors are `anyhow` (callers could not match on them), and it would pull a second `rand`.
//! The duals are smooth and convex with at most a few dozen variables, where a plain L-BFGS with
//! an Armijo backtracking line search and a projection onto the box is enough.
//!
//! Variables at a bound whose gradient points out of the box are held fixed for the step (a
//! projected-gradient active set); the memory keeps the last `memory` pairs (s, y) with sᵀy > 0.
//! The stopping test is on the projected gradient, each component divided by `scale(x)_j`, so that
//! a caller optimising log η can stop on the gradient in η itself.
//!
//! [`newton`] is a damped Newton method on the same box for duals whose Hessian is cheap (the
//! REPS/HiREPS duals, whose Hessian is a weighted covariance): it converges where L-BFGS stalls
//! on ill-conditioned value features.

use nalgebra::{DMatrix, DVector};

/// [`minimize`] gives up after this many iterations in a row without a decrease of f above
/// rounding (1e-15 relative).
pub const STALL_ITERATIONS: usize = 10;

/// Options of [`minimize`].
#[derive(Debug, Clone, PartialEq)]
pub struct LbfgsOptions {
    /// Stop when ‖projected gradient / scale‖∞ < tolerance.
    pub tolerance: f64,
    /// At most this many iterations.
    pub max_iterations: usize,
    /// Number of (s, y) pairs kept.
    pub memory: usize,
}

impl Default for LbfgsOptions {
    fn default() -> Self {
        LbfgsOptions {
            tolerance: 1e-6,
            max_iterations: 1000,
            memory: 10,
        }
    }
}

/// The result of [`minimize`].
#[derive(Debug, Clone, PartialEq)]
pub struct LbfgsResult {
    /// The minimiser found.
    pub x: Vec<f64>,
    /// f(x).
    pub value: f64,
    /// ∇f(x).
    pub gradient: Vec<f64>,
    /// Iterations taken.
    pub iterations: usize,
    /// True when the gradient test passed (false: iteration cap, a stall, or no further decrease
    /// possible).
    pub converged: bool,
    /// The final ‖projected gradient / scale‖∞.
    pub stationarity: f64,
}

fn project(x: &mut [f64], lower: &[f64], upper: &[f64]) {
    for ((v, l), u) in x.iter_mut().zip(lower).zip(upper) {
        *v = v.clamp(*l, *u);
    }
}

/// Components held at a bound: at the lower bound with g > 0, or at the upper with g < 0.
fn held(x: &[f64], g: &[f64], lower: &[f64], upper: &[f64]) -> Vec<bool> {
    x.iter()
        .zip(g)
        .zip(lower.iter().zip(upper))
        .map(|((xi, gi), (l, u))| (*xi <= *l && *gi > 0.0) || (*xi >= *u && *gi < 0.0))
        .collect()
}

fn stationarity(g: &[f64], hold: &[bool], scale: &[f64]) -> f64 {
    g.iter()
        .zip(hold)
        .zip(scale)
        .map(|((gi, h), s)| if *h { 0.0 } else { (gi / s).abs() })
        .fold(0.0, f64::max)
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Minimises `f` (returning value and gradient) over the box [lower, upper] from `x0`.
/// `scale(x)` gives the per-component divisor of the gradient in the stopping test.
pub fn minimize(
    mut f: impl FnMut(&[f64]) -> (f64, Vec<f64>),
    scale: impl Fn(&[f64]) -> Vec<f64>,
    x0: &[f64],
    lower: &[f64],
    upper: &[f64],
    options: &LbfgsOptions,
) -> LbfgsResult {
    let mut x = x0.to_vec();
    project(&mut x, lower, upper);
    let (mut fx, mut g) = f(&x);
    let mut s_hist: Vec<Vec<f64>> = Vec::new();
    let mut y_hist: Vec<Vec<f64>> = Vec::new();
    let mut iterations = 0;
    let mut hold = held(&x, &g, lower, upper);
    let mut stat = stationarity(&g, &hold, &scale(&x));
    let mut converged = stat < options.tolerance;
    // Iterations in a row whose decrease of f was at rounding level (a stall, e.g. a dual whose
    // η sits on its lower bound, where it is nearly non-smooth).
    let mut stalled = 0;
    while !converged && iterations < options.max_iterations && stalled < STALL_ITERATIONS {
        iterations += 1;
        // Two-loop recursion on the free components.
        let mut q: Vec<f64> = g
            .iter()
            .zip(&hold)
            .map(|(gi, h)| if *h { 0.0 } else { *gi })
            .collect();
        let m = s_hist.len();
        let mut alpha = vec![0.0; m];
        for j in (0..m).rev() {
            let rho = 1.0 / dot(&y_hist[j], &s_hist[j]);
            alpha[j] = rho * dot(&s_hist[j], &q);
            for (qi, yi) in q.iter_mut().zip(&y_hist[j]) {
                *qi -= alpha[j] * yi;
            }
        }
        let gamma0 = if m > 0 {
            dot(&s_hist[m - 1], &y_hist[m - 1]) / dot(&y_hist[m - 1], &y_hist[m - 1])
        } else {
            let gn = q.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            if gn > 0.0 { 1.0 / gn.max(1.0) } else { 1.0 }
        };
        for qi in q.iter_mut() {
            *qi *= gamma0;
        }
        for j in 0..m {
            let rho = 1.0 / dot(&y_hist[j], &s_hist[j]);
            let beta = rho * dot(&y_hist[j], &q);
            for (qi, si) in q.iter_mut().zip(&s_hist[j]) {
                *qi += (alpha[j] - beta) * si;
            }
        }
        let mut d: Vec<f64> = q
            .iter()
            .zip(&hold)
            .map(|(v, h)| if *h { 0.0 } else { -v })
            .collect();
        if dot(&d, &g) >= 0.0 {
            // Not a descent direction: restart from steepest descent.
            s_hist.clear();
            y_hist.clear();
            d = g
                .iter()
                .zip(&hold)
                .map(|(gi, h)| if *h { 0.0 } else { -gi })
                .collect();
        }
        // Backtracking Armijo line search along the projected path.
        let mut step = 1.0;
        let mut accepted = None;
        for _ in 0..60 {
            let mut xn: Vec<f64> = x.iter().zip(&d).map(|(xi, di)| xi + step * di).collect();
            project(&mut xn, lower, upper);
            let moved: Vec<f64> = xn.iter().zip(&x).map(|(a, b)| a - b).collect();
            let decrease = dot(&g, &moved);
            let (fn_, gn) = f(&xn);
            if fn_.is_finite() && fn_ <= fx + 1e-4 * decrease {
                accepted = Some((xn, fn_, gn, moved));
                break;
            }
            step *= 0.5;
        }
        let Some((xn, fn_, gn, s)) = accepted else {
            // No decrease is possible in floating point along d: x is as good as it gets.
            if !s_hist.is_empty() {
                s_hist.clear();
                y_hist.clear();
                continue;
            }
            break;
        };
        let y: Vec<f64> = gn.iter().zip(&g).map(|(a, b)| a - b).collect();
        let sy = dot(&s, &y);
        if sy > 1e-12 * dot(&s, &s).sqrt() * dot(&y, &y).sqrt() && sy > 0.0 {
            if s_hist.len() == options.memory {
                s_hist.remove(0);
                y_hist.remove(0);
            }
            s_hist.push(s);
            y_hist.push(y);
        }
        let no_change = xn == x;
        if fx - fn_ <= 1e-15 * fx.abs().max(1.0) {
            stalled += 1;
        } else {
            stalled = 0;
        }
        x = xn;
        fx = fn_;
        g = gn;
        hold = held(&x, &g, lower, upper);
        stat = stationarity(&g, &hold, &scale(&x));
        converged = stat < options.tolerance;
        if no_change && !converged {
            break;
        }
    }
    LbfgsResult {
        x,
        value: fx,
        gradient: g,
        iterations,
        converged,
        stationarity: stat,
    }
}

/// Options of [`newton`].
#[derive(Debug, Clone, PartialEq)]
pub struct NewtonOptions {
    /// Stop when ‖projected gradient‖∞ < tolerance.
    pub tolerance: f64,
    /// At most this many Newton steps.
    pub max_iterations: usize,
    /// A component with a finite positive lower bound shrinks by at most this factor per step
    /// (a fraction-to-the-boundary rule for variables such as η that live on (0, ∞)).
    pub max_shrink: f64,
}

impl Default for NewtonOptions {
    fn default() -> Self {
        NewtonOptions {
            tolerance: 1e-6,
            max_iterations: 100,
            max_shrink: 10.0,
        }
    }
}

/// Solves (H + μ I) d = −g for the smallest μ ∈ {0, 1e-12·s, 1e-10·s, …} (s = max(1, max |H_jj|))
/// that makes the matrix numerically positive definite.
fn newton_direction(h: &DMatrix<f64>, g: &[f64]) -> Option<Vec<f64>> {
    let n = g.len();
    let size = (0..n).map(|j| h[(j, j)].abs()).fold(1.0f64, f64::max);
    let rhs = DVector::from_iterator(n, g.iter().map(|v| -v));
    let mut mu = 0.0;
    for _ in 0..12 {
        let mut m = h.clone();
        for j in 0..n {
            m[(j, j)] += mu;
        }
        if let Some(c) = m.cholesky() {
            let d = c.solve(&rhs);
            if d.iter().all(|v| v.is_finite()) {
                return Some(d.iter().copied().collect());
            }
        }
        mu = if mu == 0.0 { 1e-12 * size } else { mu * 100.0 };
    }
    None
}

/// Minimises a smooth convex `f` over the box [lower, upper] by damped Newton steps from `x0`.
///
/// `f(x, hessian)` returns the value, the gradient and, when `hessian` is true, the Hessian.
/// Each iteration takes the Newton step on the components not held at a bound (Levenberg damping
/// only if the Hessian is numerically singular), shortens it so that no component with a positive
/// lower bound shrinks by more than `max_shrink` and none leaves the box, and backtracks (Armijo,
/// c = 1e-4) until f decreases. It stops when the projected gradient is below the tolerance (∞-norm,
/// unscaled), after `max_iterations`, or when no step decreases f (reported as not converged).
pub fn newton(
    mut f: impl FnMut(&[f64], bool) -> (f64, Vec<f64>, Option<DMatrix<f64>>),
    x0: &[f64],
    lower: &[f64],
    upper: &[f64],
    options: &NewtonOptions,
) -> LbfgsResult {
    let n = x0.len();
    let ones = vec![1.0; n];
    let mut x = x0.to_vec();
    project(&mut x, lower, upper);
    let (mut fx, mut g, mut h) = f(&x, true);
    let mut iterations = 0;
    let mut stat;
    let mut converged;
    loop {
        let hold = held(&x, &g, lower, upper);
        stat = stationarity(&g, &hold, &ones);
        converged = stat < options.tolerance;
        if converged || iterations >= options.max_iterations {
            break;
        }
        let Some(hm) = h.take() else { break };
        iterations += 1;
        let free: Vec<usize> = (0..n).filter(|j| !hold[*j]).collect();
        let hf = DMatrix::from_fn(free.len(), free.len(), |a, b| hm[(free[a], free[b])]);
        let gf: Vec<f64> = free.iter().map(|j| g[*j]).collect();
        let Some(df) = newton_direction(&hf, &gf) else {
            break;
        };
        let mut d = vec![0.0; n];
        for (a, j) in free.iter().enumerate() {
            d[*j] = df[a];
        }
        let slope = dot(&g, &d);
        // Not a descent direction (or NaN): stop.
        if slope.is_nan() || slope >= 0.0 {
            break;
        }
        // The longest step that keeps positive variables from collapsing and stays in the box.
        let mut alpha_max: f64 = 1.0;
        for j in 0..n {
            if d[j] < 0.0 && lower[j].is_finite() {
                let floor = if lower[j] > 0.0 {
                    lower[j].max(x[j] / options.max_shrink)
                } else {
                    lower[j]
                };
                if x[j] + d[j] < floor {
                    alpha_max = alpha_max.min(((x[j] - floor) / -d[j]).max(0.0));
                }
            } else if d[j] > 0.0 && upper[j].is_finite() && x[j] + d[j] > upper[j] {
                alpha_max = alpha_max.min(((upper[j] - x[j]) / d[j]).max(0.0));
            }
        }
        let mut alpha = alpha_max;
        let mut accepted = None;
        for _ in 0..60 {
            if alpha <= 0.0 {
                break;
            }
            let mut xn: Vec<f64> = x.iter().zip(&d).map(|(xi, di)| xi + alpha * di).collect();
            // A step cut at a bound lands on it exactly (not an ulp inside).
            for j in 0..n {
                for b in [lower[j], upper[j]] {
                    if b.is_finite() && (xn[j] - b).abs() <= 1e-12 * b.abs().max(1.0) {
                        xn[j] = b;
                    }
                }
            }
            project(&mut xn, lower, upper);
            let (fn_, _, _) = f(&xn, false);
            if fn_.is_finite() && fn_ <= fx + 1e-4 * alpha * slope {
                accepted = Some(xn);
                break;
            }
            alpha *= 0.5;
        }
        let Some(xn) = accepted else { break };
        x = xn;
        let (v, gn, hn) = f(&x, true);
        fx = v;
        g = gn;
        h = hn;
    }
    LbfgsResult {
        x,
        value: fx,
        gradient: g,
        iterations,
        converged,
        stationarity: stat,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rosenbrock_and_bounds() {
        let f = |x: &[f64]| {
            let (a, b) = (x[0], x[1]);
            (
                (1.0 - a).powi(2) + 100.0 * (b - a * a).powi(2),
                vec![
                    -2.0 * (1.0 - a) - 400.0 * a * (b - a * a),
                    200.0 * (b - a * a),
                ],
            )
        };
        let inf = f64::INFINITY;
        let r = minimize(
            f,
            |_| vec![1.0, 1.0],
            &[-1.2, 1.0],
            &[-inf, -inf],
            &[inf, inf],
            &LbfgsOptions::default(),
        );
        assert!(r.converged, "{r:?}");
        assert!(
            (r.x[0] - 1.0).abs() < 1e-5 && (r.x[1] - 1.0).abs() < 1e-5,
            "{r:?}"
        );
        // A bound that cuts off the minimum: the solution sits on it.
        let r = minimize(
            f,
            |_| vec![1.0, 1.0],
            &[-1.2, 1.0],
            &[-inf, -inf],
            &[0.5, inf],
            &LbfgsOptions::default(),
        );
        assert!(r.converged, "{r:?}");
        assert!(
            (r.x[0] - 0.5).abs() < 1e-12 && (r.x[1] - 0.25).abs() < 1e-5,
            "{r:?}"
        );
    }

    #[test]
    fn newton_on_a_convex_function_with_a_positive_variable() {
        // f(x, y) = x − 2 ln x + (y − 3)² + x y / 10 on x > 0: convex, minimum inside the box.
        let f = |p: &[f64], hess: bool| {
            let (x, y) = (p[0], p[1]);
            let v = x - 2.0 * x.ln() + (y - 3.0).powi(2) + x * y / 10.0;
            let g = vec![1.0 - 2.0 / x + y / 10.0, 2.0 * (y - 3.0) + x / 10.0];
            let h = hess.then(|| DMatrix::from_row_slice(2, 2, &[2.0 / (x * x), 0.1, 0.1, 2.0]));
            (v, g, h)
        };
        let inf = f64::INFINITY;
        let r = newton(
            f,
            &[100.0, -5.0],
            &[1e-8, -inf],
            &[1e8, inf],
            &NewtonOptions::default(),
        );
        assert!(r.converged && r.iterations < 30, "{r:?}");
        assert!(r.gradient.iter().all(|g| g.abs() < 1e-6), "{r:?}");
        assert!(r.x[0] > 0.0);
        // An upper bound on x that cuts the minimum off: the solution sits on it.
        let r = newton(
            f,
            &[0.5, 0.0],
            &[1e-8, -inf],
            &[1.0, inf],
            &NewtonOptions::default(),
        );
        assert!(r.converged, "{r:?}");
        assert!((r.x[0] - 1.0).abs() < 1e-12 && r.gradient[0] < 0.0, "{r:?}");
    }
}
