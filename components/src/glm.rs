//! Multinomial logistic regression on weighted soft targets, fitted by Newton's method (IRLS):
//! the shared core of the `softmax` activation (Eq. 15), the `logistic` termination (Eq. 14, two
//! classes) and the `softmax` sub-policy (Eq. 16 with one-hot targets).
//!
//! # Model
//! K classes over a feature row φ ∈ R^d. Class o < K − 1 has the logit z_o = θ_oᵀφ; the last
//! class is the reference, z_{K−1} ≡ 0. This fixes the redundancy of the softmax (adding one
//! vector to every θ_o changes nothing), so the (K − 1) × d free weights are identified whenever
//! the data are not separable, even without a penalty. π(o | φ) = exp(z_o − lse(z)).
//!
//! # Objective
//! With weights w̃_t rescaled to the sample mass ([`SampleWeights::normalized`]),
//!
//! ```text
//! J(θ) = Σ_t w̃_t Σ_o y_t(o) log π(o | φ_t)  −  (λ/2) ‖θ‖²
//! ```
//!
//! where λ (`l2`) is measured in samples: it weighs as much as λ observations, whatever the
//! scale of the relative weights, so multiplying all weights by a constant changes nothing. The
//! penalty acts on every free weight, including the weight of a constant feature; it is a
//! Gaussian prior on the log-odds against the reference class.
//!
//! # Solver
//! Newton steps s = H⁻¹ g with the gradient g_o = Σ_t φ_t (w̃_t y_t(o) − u_t π_t(o)) − λ θ_o,
//! u_t = w̃_t Σ_o y_t(o), and the negative Hessian
//! H_{o,o'} = Σ_t u_t π_t(o) (δ_{oo'} − π_t(o')) φ_t φ_tᵀ + λ I δ_{oo'} (positive semi-definite: J is
//! concave). A backtracking line search (Armijo, factor ½) makes every accepted step increase J,
//! so a fit started from the current parameters never lowers the M-step objective (a
//! generalised EM step). When H is singular (λ = 0 and a class or a feature without data) a
//! multiple of the identity is added until its Cholesky factor exists (Levenberg). The fit stops
//! when the Newton decrement gᵀH⁻¹g / 2 — the predicted gain still available — is at most
//! `tolerance · max(1, mass)` (after taking that last small step, which squares the remaining
//! error), or after `max_iterations` steps.

use nalgebra::{DMatrix, DVector};
use optinf_framework::component::{FitReport, SampleWeights};
use optinf_framework::error::{Error, Result, SpecError};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// Solver settings shared by the kinds built on [`Multinomial`] (each kind reads them from its
/// spec fields `l2`, `max_iterations` and `tolerance`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverSettings {
    /// The L2 strength λ, in samples (≥ 0).
    pub l2: f64,
    /// The most Newton steps per fit.
    pub max_iterations: usize,
    /// Stop when the Newton decrement is at most `tolerance · max(1, mass)`.
    pub tolerance: f64,
}

/// Default λ: 0.01 samples.
pub fn default_l2() -> f64 {
    0.01
}
/// Default iteration cap: 100.
pub fn default_max_iterations() -> usize {
    100
}
/// Default tolerance: 1e-12 (relative to the mass).
pub fn default_tolerance() -> f64 {
    1e-12
}

impl Default for SolverSettings {
    fn default() -> Self {
        SolverSettings {
            l2: default_l2(),
            max_iterations: default_max_iterations(),
            tolerance: default_tolerance(),
        }
    }
}

impl SolverSettings {
    /// Checks the settings; errors name `place` and `kind`.
    pub fn validate(&self, place: &str, kind: &str) -> Result<()> {
        Ok(self.check(place, kind)?)
    }

    /// The checks of [`SolverSettings::validate`], as a spec error: `l2` and `tolerance` finite
    /// and ≥ 0.
    pub(crate) fn check(&self, place: &str, kind: &str) -> Result<(), SpecError> {
        let bad = |message: String| crate::kind_settings::invalid(place, kind, message);
        if !(self.l2.is_finite() && self.l2 >= 0.0) {
            return Err(bad(format!("`l2` {} must be a finite number ≥ 0", self.l2)));
        }
        if !(self.tolerance.is_finite() && self.tolerance >= 0.0) {
            return Err(bad(format!(
                "`tolerance` {} must be a finite number ≥ 0",
                self.tolerance
            )));
        }
        Ok(())
    }
}

/// A multinomial logit with the last class as reference (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Multinomial {
    /// (K − 1) × d weights; row o holds θ_o.
    weights: DMatrix<f64>,
    classes: usize,
}

/// Log-sum-exp of a slice (−∞ for an empty one).
fn lse(z: &[f64]) -> f64 {
    let m = z.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !m.is_finite() {
        return m;
    }
    m + z.iter().map(|v| (v - m).exp()).sum::<f64>().ln()
}

impl Multinomial {
    /// All weights zero (uniform probabilities) for `classes` ≥ 1 classes over `dim` features.
    pub fn zeros(classes: usize, dim: usize) -> Self {
        Multinomial {
            weights: DMatrix::zeros(classes.saturating_sub(1), dim),
            classes,
        }
    }

    /// From (K − 1) rows of d weights; `None` if the rows are ragged.
    pub fn from_rows(classes: usize, dim: usize, rows: &[Vec<f64>]) -> Option<Self> {
        if rows.len() + 1 != classes || rows.iter().any(|r| r.len() != dim) {
            return None;
        }
        Some(Multinomial {
            weights: DMatrix::from_fn(classes - 1, dim, |o, j| rows[o][j]),
            classes,
        })
    }

    /// Number of classes K.
    pub fn classes(&self) -> usize {
        self.classes
    }

    /// Feature width d.
    pub fn dim(&self) -> usize {
        self.weights.ncols()
    }

    /// The (K − 1) × d weight matrix.
    pub fn weights(&self) -> &DMatrix<f64> {
        &self.weights
    }

    /// The weights as rows (for specs).
    pub fn rows(&self) -> Vec<Vec<f64>> {
        (0..self.weights.nrows())
            .map(|o| self.weights.row(o).iter().copied().collect())
            .collect()
    }

    /// The weights flattened class-major: entry `o * d + j` is weight j of class o.
    pub fn flat(&self) -> Vec<f64> {
        self.rows().into_iter().flatten().collect()
    }

    /// Sets the weights from the class-major flat vector; `place` names the caller in errors.
    pub fn set_flat(&mut self, place: &str, values: &[f64]) -> Result<()> {
        let (r, d) = self.weights.shape();
        if values.len() != r * d {
            return Err(Error::input(
                place,
                format!(
                    "{} parameters given, expected {} ((K − 1) × d = {r} × {d})",
                    values.len(),
                    r * d
                ),
            ));
        }
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(Error::input(
                place,
                format!("parameter {i} is {}; parameters must be finite", values[i]),
            ));
        }
        self.weights = DMatrix::from_row_slice(r, d, values);
        Ok(())
    }

    /// Adds `scale · ε`, ε ~ N(0, 1), to every weight.
    pub fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) {
        for v in self.weights.iter_mut() {
            let e: f64 = StandardNormal.sample(rng);
            *v += scale * e;
        }
    }

    /// log π(o | φ_t) for every row: `T × K`. The caller has checked `phi`.
    pub fn log_probs(&self, phi: &DMatrix<f64>) -> DMatrix<f64> {
        Self::log_probs_with(&self.weights, self.classes, phi)
    }

    fn log_probs_with(weights: &DMatrix<f64>, classes: usize, phi: &DMatrix<f64>) -> DMatrix<f64> {
        let n = phi.nrows();
        let mut out = DMatrix::zeros(n, classes);
        if classes <= 1 {
            return out;
        }
        // T × (K − 1) logits.
        let z = phi * weights.transpose();
        let mut row = vec![0.0; classes];
        for t in 0..n {
            for (o, r) in row.iter_mut().enumerate().take(classes - 1) {
                *r = z[(t, o)];
            }
            row[classes - 1] = 0.0;
            let l = lse(&row);
            for o in 0..classes {
                out[(t, o)] = row[o] - l;
            }
        }
        out
    }

    /// The objective J(θ) at the current weights (see the module docs); `weights` are the
    /// normalised sample weights w̃.
    pub fn objective(
        &self,
        phi: &DMatrix<f64>,
        targets: &DMatrix<f64>,
        weights: &[f64],
        l2: f64,
    ) -> f64 {
        Self::objective_with(&self.weights, self.classes, phi, targets, weights, l2)
    }

    fn objective_with(
        theta: &DMatrix<f64>,
        classes: usize,
        phi: &DMatrix<f64>,
        targets: &DMatrix<f64>,
        weights: &[f64],
        l2: f64,
    ) -> f64 {
        let lp = Self::log_probs_with(theta, classes, phi);
        let mut j = 0.0;
        for (t, w) in weights.iter().enumerate() {
            if *w == 0.0 {
                continue;
            }
            for o in 0..classes {
                let y = targets[(t, o)];
                if y != 0.0 {
                    j += w * y * lp[(t, o)];
                }
            }
        }
        j - 0.5 * l2 * theta.iter().map(|v| v * v).sum::<f64>()
    }

    /// The gradient ∂J/∂θ, class-major like [`Multinomial::flat`].
    pub fn gradient(
        &self,
        phi: &DMatrix<f64>,
        targets: &DMatrix<f64>,
        weights: &[f64],
        l2: f64,
    ) -> Vec<f64> {
        let probs = self.log_probs(phi).map(f64::exp);
        self.gradient_at(phi, targets, weights, l2, &probs)
            .iter()
            .copied()
            .collect()
    }

    fn gradient_at(
        &self,
        phi: &DMatrix<f64>,
        targets: &DMatrix<f64>,
        weights: &[f64],
        l2: f64,
        probs: &DMatrix<f64>,
    ) -> DVector<f64> {
        let (n, d) = phi.shape();
        let r = self.classes - 1;
        // Residual matrix E = W̃Y − U P (T × (K − 1)); g_o = Φᵀ E_o − λ θ_o.
        let mut e = DMatrix::zeros(n, r);
        for t in 0..n {
            let w = weights[t];
            if w == 0.0 {
                continue;
            }
            let s: f64 = (0..self.classes).map(|o| targets[(t, o)]).sum();
            for o in 0..r {
                e[(t, o)] = w * (targets[(t, o)] - s * probs[(t, o)]);
            }
        }
        let g = phi.transpose() * e; // d × (K − 1)
        let mut out = DVector::zeros(r * d);
        for o in 0..r {
            for j in 0..d {
                out[o * d + j] = g[(j, o)] - l2 * self.weights[(o, j)];
            }
        }
        out
    }

    fn neg_hessian(
        &self,
        phi: &DMatrix<f64>,
        targets: &DMatrix<f64>,
        weights: &[f64],
        l2: f64,
        probs: &DMatrix<f64>,
    ) -> DMatrix<f64> {
        let (n, d) = phi.shape();
        let r = self.classes - 1;
        let u: Vec<f64> = (0..n)
            .map(|t| weights[t] * (0..self.classes).map(|o| targets[(t, o)]).sum::<f64>())
            .collect();
        let mut h = DMatrix::zeros(r * d, r * d);
        let mut scaled = DMatrix::zeros(n, d);
        for o in 0..r {
            for o2 in o..r {
                for t in 0..n {
                    let p = probs[(t, o)];
                    let c = u[t] * p * (if o == o2 { 1.0 } else { 0.0 } - probs[(t, o2)]);
                    for j in 0..d {
                        scaled[(t, j)] = c * phi[(t, j)];
                    }
                }
                let block = phi.transpose() * &scaled;
                h.view_mut((o * d, o2 * d), (d, d)).copy_from(&block);
                if o2 != o {
                    h.view_mut((o2 * d, o * d), (d, d))
                        .copy_from(&block.transpose());
                }
            }
        }
        for i in 0..r * d {
            h[(i, i)] += l2;
        }
        h
    }

    /// Newton's method from the current weights (see the module docs). `weights` are the
    /// normalised sample weights w̃ (summing to the mass); the caller has checked every input.
    /// Zero total weight keeps the weights.
    pub fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        targets: &DMatrix<f64>,
        weights: &[f64],
        solver: &SolverSettings,
    ) -> FitReport {
        let mass: f64 = weights.iter().sum();
        if mass <= 0.0 || self.classes <= 1 || self.weights.is_empty() {
            return FitReport::kept();
        }
        let l2 = solver.l2;
        let threshold = solver.tolerance * mass.max(1.0);
        let mut objective = self.objective(phi, targets, weights, l2);
        let mut converged = false;
        let mut iterations = 0;
        while iterations < solver.max_iterations {
            let probs = self.log_probs(phi).map(f64::exp);
            let g = self.gradient_at(phi, targets, weights, l2, &probs);
            let h = self.neg_hessian(phi, targets, weights, l2, &probs);
            let Some(step) = solve_psd(h, &g) else {
                break;
            };
            let decrement = g.dot(&step);
            if !decrement.is_finite() {
                break;
            }
            if decrement / 2.0 <= threshold {
                // Take the last, tiny Newton step too: the parameter error then falls from
                // O(√decrement) to O(decrement) (quadratic convergence). Its gain is below the
                // rounding of J, so it is accepted unless J drops by more than rounding.
                let trial = self.stepped(&step, 1.0);
                let value = Self::objective_with(&trial, self.classes, phi, targets, weights, l2);
                if value.is_finite() && value >= objective - 1e-12 * objective.abs().max(1.0) {
                    self.weights = trial;
                    objective = value;
                }
                converged = true;
                break;
            }
            iterations += 1;
            let mut t = 1.0;
            let mut accepted = false;
            while t > 1e-12 {
                let trial = self.stepped(&step, t);
                let value = Self::objective_with(&trial, self.classes, phi, targets, weights, l2);
                if value.is_finite() && value >= objective + 1e-4 * t * decrement {
                    self.weights = trial;
                    objective = value;
                    accepted = true;
                    break;
                }
                t *= 0.5;
            }
            if !accepted {
                // No step increases J any more: we are at the optimum up to rounding.
                converged = decrement / 2.0 <= threshold.max(1e-9 * mass.max(1.0));
                break;
            }
        }
        FitReport {
            iterations,
            converged,
            objective: Some(objective),
            kept_parameters: false,
            notes: Vec::new(),
        }
    }
}

impl Multinomial {
    /// The weights moved by `t` times the class-major `step`.
    fn stepped(&self, step: &DVector<f64>, t: f64) -> DMatrix<f64> {
        let (r, d) = self.weights.shape();
        let mut trial = self.weights.clone();
        for o in 0..r {
            for j in 0..d {
                trial[(o, j)] += t * step[o * d + j];
            }
        }
        trial
    }
}

/// Solves H s = g for a positive semi-definite H, adding μ I (μ growing tenfold from a tiny
/// multiple of the largest diagonal entry) when H is singular.
fn solve_psd(h: DMatrix<f64>, g: &DVector<f64>) -> Option<DVector<f64>> {
    if let Some(c) = h.clone().cholesky() {
        return Some(c.solve(g));
    }
    let scale = h
        .diagonal()
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()))
        .max(1.0);
    let mut mu = 1e-12 * scale;
    for _ in 0..30 {
        let mut damped = h.clone();
        for i in 0..damped.nrows() {
            damped[(i, i)] += mu;
        }
        if let Some(c) = damped.cholesky() {
            return Some(c.solve(g));
        }
        mu *= 10.0;
    }
    None
}

/// Checks a soft-target matrix: `rows × classes`, finite non-negative entries, and every row
/// with positive weight summing to 1 (within 1e-6).
pub fn check_targets(
    place: &str,
    targets: &DMatrix<f64>,
    rows: usize,
    classes: usize,
    weights: &SampleWeights<'_>,
) -> Result<()> {
    if targets.nrows() != rows || targets.ncols() != classes {
        return Err(Error::input(
            place,
            format!(
                "targets are {}×{}, expected {rows}×{classes}",
                targets.nrows(),
                targets.ncols()
            ),
        ));
    }
    if let Some(i) = targets.iter().position(|v| !(v.is_finite() && *v >= 0.0)) {
        let (t, o) = (i % rows.max(1), i / rows.max(1));
        return Err(Error::input(
            place,
            format!(
                "target row {t}, column {o} is {}; targets must be probabilities",
                targets[(t, o)]
            ),
        ));
    }
    for t in 0..rows {
        if weights.values()[t] > 0.0 {
            let s: f64 = targets.row(t).iter().sum();
            if (s - 1.0).abs() > 1e-6 {
                return Err(Error::input(
                    place,
                    format!("target row {t} sums to {s}; each row must be a distribution"),
                ));
            }
        }
    }
    Ok(())
}
