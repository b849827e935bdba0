//! A small bound-constrained L-BFGS for the REPS / HiREPS duals (ALGORITHMS §4, §9).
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
}
