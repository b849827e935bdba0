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
//! `tolerance · max(1, mass)`, or, after at least one step, at most `gain_tolerance` times the
//! gain J − J_start this fit has made (the stopping rule made for EM:
//! `docs/algorithms.md#em-newton-stop`), after taking that last small step, which squares the
//! remaining error; or after `max_iterations` steps (a small cap is a generalised-EM M-step:
//! `docs/algorithms.md#gem-cap`).
//!
//! # Cost
//! A Newton step is one pass over the samples (`Pass`: logits, log-normalisers, probabilities
//! and J, with the vectorised exp and ln of `vmath`), made at the line search's accepted point,
//! then the gradient Φᵀ E and the Hessian as one matrix product (`Derivatives`: the weighted
//! Φᵀ D Φ form). `docs/algorithms.md#softmax-fit` describes both.

use nalgebra::{DMatrix, DVector};
use optinf_framework::component::{FitReport, SampleWeights};
use optinf_framework::error::{Error, Result, SpecError};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

mod hessian;
mod pool;

use crate::vmath::avx2_method;
use crate::vmath::{exp_clamped, ln_positive};

/// Logits up to this bound are exponentiated without the max shift of the log-sum-exp (e^700 and
/// a sum of a few such terms are finite), which saves one exponential per sample; a row with a
/// larger logit takes the shifted form.
const UNSHIFTED_LIMIT: f64 = 700.0;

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
    /// Stop, after at least one Newton step, when the predicted remaining gain (half the
    /// Newton decrement) is at most `gain_tolerance` times the gain of J this fit has made: the
    /// stopping rule made for EM (`docs/algorithms.md#em-newton-stop`). 0 turns it off.
    pub gain_tolerance: f64,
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
/// Default gain tolerance: 0, the exact rule. 1e-3 (relative to the fit's own gain) is the
/// setting `docs/algorithms.md#em-newton-stop` measures; it stays opt-in until its effect on RL
/// results has been checked over ten seeds.
pub fn default_gain_tolerance() -> f64 {
    0.0
}

/// Whether `v` is the default gain tolerance (saved specs leave the default out, so that saved
/// models keep their form).
pub(crate) fn is_default_gain_tolerance(v: &f64) -> bool {
    v.to_bits() == default_gain_tolerance().to_bits()
}

impl Default for SolverSettings {
    fn default() -> Self {
        SolverSettings {
            l2: default_l2(),
            max_iterations: default_max_iterations(),
            tolerance: default_tolerance(),
            gain_tolerance: default_gain_tolerance(),
        }
    }
}

/// Adds `gain_tolerance` to a saved spec object when it is not the default.
pub(crate) fn insert_gain_tolerance(spec: &mut serde_json::Value, solver: &SolverSettings) {
    if let (false, serde_json::Value::Object(o)) =
        (is_default_gain_tolerance(&solver.gain_tolerance), spec)
    {
        o.insert(
            "gain_tolerance".into(),
            serde_json::json!(solver.gain_tolerance),
        );
    }
}

impl SolverSettings {
    /// Checks the settings; errors name `place` and `kind`.
    pub fn validate(&self, place: &str, kind: &str) -> Result<()> {
        Ok(self.check(place, kind)?)
    }

    /// The checks of [`SolverSettings::validate`], as a spec error: `l2`, `tolerance` and
    /// `gain_tolerance` finite and ≥ 0.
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
        if !(self.gain_tolerance.is_finite() && self.gain_tolerance >= 0.0) {
            return Err(bad(format!(
                "`gain_tolerance` {} must be a finite number ≥ 0 (0 turns the rule off)",
                self.gain_tolerance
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

    /// log π(o | φ_t) for every row: `T × K`, with the max-shifted log-sum-exp and the library's
    /// `exp` and `ln`, so that the component tables of the E-step (and the saved models' scores)
    /// keep their bits; the fit's own passes use the vectorised `Pass`. The caller has checked
    /// `phi`.
    pub fn log_probs(&self, phi: &DMatrix<f64>) -> DMatrix<f64> {
        let n = phi.nrows();
        let classes = self.classes;
        let mut out = DMatrix::zeros(n, classes);
        if classes <= 1 {
            return out;
        }
        // T × (K − 1) logits.
        let z = phi * self.weights.transpose();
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
        if self.classes <= 1 {
            return 0.0;
        }
        let data = FitData::new(phi, targets, weights, self.classes);
        let mut pass = Pass::new(phi.nrows(), self.classes - 1);
        pass.evaluate(&self.weights, phi);
        pass.objective(&data, &self.weights, l2)
    }

    /// The gradient ∂J/∂θ, class-major like [`Multinomial::flat`].
    pub fn gradient(
        &self,
        phi: &DMatrix<f64>,
        targets: &DMatrix<f64>,
        weights: &[f64],
        l2: f64,
    ) -> Vec<f64> {
        if self.classes <= 1 {
            return Vec::new();
        }
        let data = FitData::new(phi, targets, weights, self.classes);
        let mut pass = Pass::new(phi.nrows(), self.classes - 1);
        pass.evaluate(&self.weights, phi);
        let mut work = Derivatives::new(phi, self.classes - 1);
        work.evaluate(&data, &pass, &self.weights, l2)
            .0
            .iter()
            .copied()
            .collect()
    }

    /// Newton's method from the current weights (see the module docs). `weights` are the
    /// normalised sample weights w̃ (summing to the mass); the caller has checked every input.
    /// Zero total weight keeps the weights.
    ///
    /// Every Newton step costs one pass over the samples: the pass at the accepted trial point of
    /// the line search (`Pass::evaluate`: logits, probabilities, log-normalisers and J) is the
    /// pass at which the next gradient and Hessian are formed.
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
        let n = phi.nrows();
        let r = self.classes - 1;
        let l2 = solver.l2;
        let threshold = solver.tolerance * mass.max(1.0);
        let data = FitData::new(phi, targets, weights, self.classes);
        let mut work = Derivatives::new(phi, r);
        let mut pass = Pass::new(n, r);
        let mut trial_pass = Pass::new(n, r);
        pass.evaluate(&self.weights, phi);
        let mut objective = pass.objective(&data, &self.weights, l2);
        let start = objective;
        let mut converged = false;
        let mut iterations = 0;
        while iterations < solver.max_iterations {
            let (g, h) = work.evaluate(&data, &pass, &self.weights, l2);
            let Some(step) = solve_psd(h, &g) else {
                break;
            };
            let decrement = g.dot(&step);
            if !decrement.is_finite() {
                break;
            }
            // The exact rule (the remaining gain is rounding) or the rule made for EM (the
            // remaining gain is a small fraction of the gain this fit has made).
            let remaining = decrement / 2.0;
            if remaining <= threshold
                || (iterations > 0 && remaining <= solver.gain_tolerance * (objective - start))
            {
                // Take the last Newton step too: the parameter error then falls from
                // O(√decrement) to O(decrement) (quadratic convergence). Its gain is at most the
                // small remaining gain, so it is accepted unless J drops by more than rounding.
                let trial = self.stepped(&step, 1.0);
                trial_pass.evaluate(&trial, phi);
                let value = trial_pass.objective(&data, &trial, l2);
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
                trial_pass.evaluate(&trial, phi);
                let value = trial_pass.objective(&data, &trial, l2);
                if value.is_finite() && value >= objective + 1e-4 * t * decrement {
                    self.weights = trial;
                    objective = value;
                    std::mem::swap(&mut pass, &mut trial_pass);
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

/// The data of one fit in the form every pass reads: with r = K − 1 free classes,
/// wy_t(o) = w̃_t y_t(o) for o < r and u_t = w̃_t Σ_o y_t(o) over all K classes.
struct FitData<'a> {
    phi: &'a DMatrix<f64>,
    /// T × r.
    wy: DMatrix<f64>,
    /// T.
    u: Vec<f64>,
}

impl<'a> FitData<'a> {
    fn new(phi: &'a DMatrix<f64>, targets: &DMatrix<f64>, weights: &[f64], classes: usize) -> Self {
        let n = phi.nrows();
        let r = classes - 1;
        let mut wy = pool::matrix(n, r);
        for o in 0..r {
            for t in 0..n {
                wy[(t, o)] = weights[t] * targets[(t, o)];
            }
        }
        let mut u = pool::empty(n);
        u.extend((0..n).map(|t| weights[t] * (0..classes).map(|o| targets[(t, o)]).sum::<f64>()));
        FitData { phi, wy, u }
    }
}

impl Drop for FitData<'_> {
    fn drop(&mut self) {
        pool::give_matrix(&mut self.wy);
        pool::give(std::mem::take(&mut self.u));
    }
}

/// One pass over the samples at one θ (r = K − 1 free classes, the reference's logit 0): the
/// logits z = Φ θᵀ, the log-normalisers lse_t = log(1 + Σ_{o<r} e^{z_t(o)}) and the
/// probabilities π_t(o) = e^{z_t(o)} / (1 + Σ_{o'} e^{z_t(o')}) — directly in a row whose logits are
/// at most [`UNSHIFTED_LIMIT`], otherwise as m_t + log Σ e^{z − m_t} with m_t = max_o z_t(o) —
/// with the vectorised exp and ln of `vmath`. Every loop runs down a column (contiguous in
/// column-major storage), so it is vector code, and every value is computed by the same
/// operations wherever it sits in the batch.
struct Pass {
    /// T × r logits.
    z: DMatrix<f64>,
    /// T × r probabilities of the free classes.
    probs: DMatrix<f64>,
    /// T log-normalisers.
    lse: Vec<f64>,
    /// T row maxima m_t.
    max: Vec<f64>,
    /// T sums Σ_o e^{z_t(o) − m_t}, the reference class included.
    sum: Vec<f64>,
}

impl Pass {
    fn new(n: usize, r: usize) -> Self {
        Pass {
            z: pool::matrix(n, r),
            probs: pool::matrix(n, r),
            lse: pool::zeros(n),
            max: pool::zeros(n),
            sum: pool::zeros(n),
        }
    }

    avx2_method!(
        /// The logits, log-normalisers and probabilities at the (K − 1) × d weights `theta`.
        fn evaluate / evaluate_avx2(&mut self, theta: &DMatrix<f64>, phi: &DMatrix<f64>) -> () = evaluate_body;
    );

    #[inline(always)]
    fn evaluate_body(&mut self, theta: &DMatrix<f64>, phi: &DMatrix<f64>) {
        let n = phi.nrows();
        let r = theta.nrows();
        logits(theta, phi, &mut self.z);
        // m_t = max(0, max_o z_t(o)), kept only where it exceeds the unshifted range: the choice
        // is made per row, so that a row's bits do not depend on the other rows of its batch.
        self.max.fill(0.0);
        for o in 0..r {
            let z = &self.z.as_slice()[o * n..(o + 1) * n];
            for (m, v) in self.max.iter_mut().zip(z) {
                *m = if *v > *m { *v } else { *m };
            }
        }
        for m in self.max.iter_mut() {
            *m = if *m > UNSHIFTED_LIMIT { *m } else { 0.0 };
        }
        // The reference class: e^{0 − m_t}, 1 in the unshifted range.
        for (s, m) in self.sum.iter_mut().zip(&self.max) {
            *s = if *m == 0.0 { 1.0 } else { exp_clamped(-*m) };
        }
        for o in 0..r {
            let z = &self.z.as_slice()[o * n..(o + 1) * n];
            let p = &mut self.probs.as_mut_slice()[o * n..(o + 1) * n];
            for (((p, v), m), s) in p.iter_mut().zip(z).zip(&self.max).zip(self.sum.iter_mut()) {
                *p = exp_clamped(*v - *m);
                *s += *p;
            }
        }
        for ((l, m), s) in self.lse.iter_mut().zip(&self.max).zip(&self.sum) {
            *l = *m + ln_positive(*s);
        }
        for o in 0..r {
            let p = &mut self.probs.as_mut_slice()[o * n..(o + 1) * n];
            for (p, s) in p.iter_mut().zip(&self.sum) {
                *p /= *s;
            }
        }
    }

    avx2_method!(
        /// J(θ) = Σ_t (Σ_{o<r} w̃_t y_t(o) z_t(o) − u_t lse_t) − (λ/2)‖θ‖², summed in the order
        /// of t (rows without weight skipped, so that they cannot make J undefined).
        fn objective / objective_avx2(&self, data: &FitData<'_>, theta: &DMatrix<f64>, l2: f64) -> f64 = objective_body;
    );

    #[inline(always)]
    fn objective_body(&self, data: &FitData<'_>, theta: &DMatrix<f64>, l2: f64) -> f64 {
        let (n, r) = self.z.shape();
        let (z, wy) = (self.z.as_slice(), data.wy.as_slice());
        // Each row's term is computed a block at a time (vector code); the terms are then added
        // in the order of t. A row without weight adds +0 instead of being skipped, which gives
        // the same bits: the sum starts at +0 and so is never −0.
        let mut terms = [0.0; LOGIT_BLOCK];
        let mut j = 0.0;
        for start in (0..n).step_by(LOGIT_BLOCK) {
            let end = (start + LOGIT_BLOCK).min(n);
            let terms = &mut terms[..end - start];
            for ((term, u), lse) in terms
                .iter_mut()
                .zip(&data.u[start..end])
                .zip(&self.lse[start..end])
            {
                *term = -u * lse;
            }
            for o in 0..r {
                let (wy, z) = (
                    &wy[o * n + start..o * n + end],
                    &z[o * n + start..o * n + end],
                );
                for ((term, wy), z) in terms.iter_mut().zip(wy).zip(z) {
                    *term += wy * z;
                }
            }
            for (term, u) in terms.iter().zip(&data.u[start..end]) {
                j += if *u == 0.0 { 0.0 } else { *term };
            }
        }
        j - 0.5 * l2 * theta.iter().map(|v| v * v).sum::<f64>()
    }
}

impl Drop for Pass {
    fn drop(&mut self) {
        pool::give_matrix(&mut self.z);
        pool::give_matrix(&mut self.probs);
        for v in [&mut self.lse, &mut self.max, &mut self.sum] {
            pool::give(std::mem::take(v));
        }
    }
}

/// Rows of the logits Φ θᵀ computed together (see [`logits`]).
const LOGIT_BLOCK: usize = 256;

/// The logits z = Φ θᵀ (T × r) into `z`, with the bits of nalgebra's `Φ * θᵀ`: where nalgebra
/// multiplies by columns (r ≤ 5, or d or T ≤ 5), each logit is (…(φ_0 θ_0 + φ_1 θ_1) + …) + φ_{d−1}
/// θ_{d−1}, one rounding per product and per sum, which this computes a block of
/// [`LOGIT_BLOCK`] rows at a time (the block stays in cache while Φ's columns stream past);
/// elsewhere it calls nalgebra.
#[inline(always)]
fn logits(theta: &DMatrix<f64>, phi: &DMatrix<f64>, z: &mut DMatrix<f64>) {
    let (n, d) = phi.shape();
    let r = theta.nrows();
    if n > 5 && r > 5 && d > 5 {
        phi.mul_to(&theta.transpose(), z);
        return;
    }
    let phi = phi.as_slice();
    let z = z.as_mut_slice();
    for start in (0..n).step_by(LOGIT_BLOCK) {
        let end = (start + LOGIT_BLOCK).min(n);
        for o in 0..r {
            let z = &mut z[o * n + start..o * n + end];
            if d == 0 {
                z.fill(0.0);
                continue;
            }
            let (th, x) = (theta[(o, 0)], &phi[start..end]);
            for (z, x) in z.iter_mut().zip(x) {
                *z = x * th;
            }
            for j in 1..d {
                let (th, x) = (theta[(o, j)], &phi[j * n + start..j * n + end]);
                for (z, x) in z.iter_mut().zip(x) {
                    *z += x * th;
                }
            }
        }
    }
}

/// The gradient and the negative Hessian at one pass (see [`Derivatives::evaluate`]); its buffers
/// are reused by every Newton step of a fit.
struct Derivatives {
    /// T × r: the residuals E = W̃Y − U P.
    residuals: DMatrix<f64>,
    /// d × r: Φᵀ E.
    gradient: DMatrix<f64>,
    /// d × P·d, P = r(r + 1)/2 pairs o ≤ o': the curvature blocks Φᵀ diag(c_{oo'}) Φ side by side,
    /// c_{oo'} = u π(o) (δ_{oo'} − π(o')).
    product: DMatrix<f64>,
    curvature: Curvature,
}

/// How [`Derivatives`] forms the curvature blocks (both give the same bits where the tiles apply:
/// `glm/hessian.rs`).
enum Curvature {
    /// Tile by tile from Φ by rows and every pair's c (one after the other), without forming
    /// c ∘ Φ.
    Tiles { rows: hessian::Rows, c: Vec<f64> },
    /// As one matrix product Φᵀ [c_{00} ∘ Φ | c_{01} ∘ Φ | …] (d × T by T × P·d): Φᵀ is copied once
    /// per fit so that the product reads it in place.
    Gemm {
        phi_t: DMatrix<f64>,
        columns: DMatrix<f64>,
    },
}

impl Derivatives {
    fn new(phi: &DMatrix<f64>, r: usize) -> Self {
        let (n, d) = phi.shape();
        let width = r * (r + 1) / 2 * d;
        let curvature = if hessian::applies(n, d) {
            Curvature::Tiles {
                rows: hessian::Rows::new(phi.as_slice(), n, d, pool::empty),
                c: pool::zeros(n * r * (r + 1) / 2),
            }
        } else {
            Curvature::Gemm {
                phi_t: phi.transpose(),
                columns: pool::matrix(n, width),
            }
        };
        Derivatives {
            residuals: pool::matrix(n, r),
            gradient: DMatrix::zeros(d, r),
            product: DMatrix::zeros(d, width),
            curvature,
        }
    }

    avx2_method!(
        /// The gradient g_o = Φᵀ (w̃ y(o) − u π(o)) − λ θ_o (class-major) and the negative
        /// Hessian H_{o,o'} = Φᵀ diag(u π(o) (δ_{oo'} − π(o'))) Φ + λ I δ_{oo'} at `pass`: g from
        /// Φᵀ E (dot products down Φ's columns), H from the weighted products Φᵀ diag(c_{oo'}) Φ
        /// ([`Curvature`]) instead of a sum of T outer products. H is filled from the upper
        /// triangle of each diagonal block, so it is exactly symmetric.
        fn evaluate / evaluate_avx2(
            &mut self,
            data: &FitData<'_>,
            pass: &Pass,
            theta: &DMatrix<f64>,
            l2: f64
        ) -> (DVector<f64>, DMatrix<f64>) = evaluate_body;
    );

    #[inline(always)]
    fn evaluate_body(
        &mut self,
        data: &FitData<'_>,
        pass: &Pass,
        theta: &DMatrix<f64>,
        l2: f64,
    ) -> (DVector<f64>, DMatrix<f64>) {
        let (r, d) = theta.shape();
        let n = data.u.len();
        let (wy, p) = (data.wy.as_slice(), pass.probs.as_slice());
        let phi = data.phi.as_slice();
        let residuals = self.residuals.as_mut_slice();
        for o in 0..r {
            let rows = o * n..(o + 1) * n;
            for ((e, (wy, p)), u) in residuals[rows.clone()]
                .iter_mut()
                .zip(wy[rows.clone()].iter().zip(&p[rows]))
                .zip(&data.u)
            {
                *e = wy - u * p;
            }
        }
        // c_{oo'} = u π(o) (δ_{oo'} − π(o')) into `c`, one pair (o, o') at a time.
        let curvature = |c: &mut [f64], o: usize, o2: usize| {
            let (po, po2) = (&p[o * n..(o + 1) * n], &p[o2 * n..(o2 + 1) * n]);
            let delta = if o == o2 { 1.0 } else { 0.0 };
            for (((c, u), a), b) in c.iter_mut().zip(&data.u).zip(po).zip(po2) {
                *c = u * a * (delta - b);
            }
        };
        match &mut self.curvature {
            Curvature::Tiles { rows, c } => {
                let mut upper = Vec::with_capacity(c.len() / n.max(1));
                let mut blocks = c.chunks_exact_mut(n);
                for o in 0..r {
                    for o2 in o..r {
                        let Some(block) = blocks.next() else { break };
                        curvature(block, o, o2);
                        upper.push(o == o2);
                    }
                }
                hessian::weighted_grams(rows, c, &upper, self.product.as_mut_slice());
            }
            Curvature::Gemm { phi_t, columns } => {
                let mut block = columns.as_mut_slice().chunks_exact_mut(d * n);
                for o in 0..r {
                    for o2 in o..r {
                        let Some(block) = block.next() else { break };
                        let (c, rest) = block.split_at_mut(n);
                        curvature(c, o, o2);
                        for (j, col) in rest.chunks_exact_mut(n).enumerate() {
                            let x = &phi[(j + 1) * n..(j + 2) * n];
                            for ((s, c), x) in col.iter_mut().zip(c.iter()).zip(x) {
                                *s = c * x;
                            }
                        }
                        // Column 0 last: it held c until now.
                        for (c, x) in c.iter_mut().zip(&phi[..n]) {
                            *c *= x;
                        }
                    }
                }
                self.product.gemm(1.0, phi_t, columns, 0.0);
            }
        }
        // The gradient's columns by dot products down Φ's columns (`tr_mul`).
        data.phi.tr_mul_to(&self.residuals, &mut self.gradient);
        let g = DVector::from_fn(r * d, |i, _| {
            let (o, j) = (i / d, i % d);
            self.gradient[(j, o)] - l2 * theta[(o, j)]
        });
        let mut h = DMatrix::zeros(r * d, r * d);
        let mut pair = 0;
        for o in 0..r {
            for o2 in o..r {
                let base = pair * d;
                for j2 in 0..d {
                    for j in 0..d {
                        let v = if o == o2 && j > j2 {
                            self.product[(j2, base + j)]
                        } else {
                            self.product[(j, base + j2)]
                        };
                        h[(o * d + j, o2 * d + j2)] = v;
                        h[(o2 * d + j2, o * d + j)] = v;
                    }
                }
                pair += 1;
            }
        }
        for i in 0..r * d {
            h[(i, i)] += l2;
        }
        (g, h)
    }
}

impl Drop for Derivatives {
    fn drop(&mut self) {
        pool::give_matrix(&mut self.residuals);
        match &mut self.curvature {
            Curvature::Tiles { rows, c } => {
                pool::give(rows.take());
                pool::give(std::mem::take(c));
            }
            Curvature::Gemm { columns, .. } => pool::give_matrix(columns),
        }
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn model(scale: f64) -> (Multinomial, DMatrix<f64>) {
        let (k, d, n) = (4, 3, 37);
        let rows: Vec<Vec<f64>> = (0..k - 1)
            .map(|o| {
                (0..d)
                    .map(|j| scale * ((o * d + j) as f64 * 0.7).sin())
                    .collect()
            })
            .collect();
        let m = Multinomial::from_rows(k, d, &rows).unwrap();
        let phi = DMatrix::from_fn(n, d, |t, j| ((t * d + j) as f64 * 1.3).cos());
        (m, phi)
    }

    /// log π(o | φ) from the fit's vectorised pass.
    fn pass_log_probs(m: &Multinomial, phi: &DMatrix<f64>) -> DMatrix<f64> {
        let k = m.classes();
        let mut pass = Pass::new(phi.nrows(), k - 1);
        pass.evaluate(m.weights(), phi);
        DMatrix::from_fn(phi.nrows(), k, |t, o| {
            let z = if o + 1 < k { pass.z[(t, o)] } else { 0.0 };
            z - pass.lse[t]
        })
    }

    #[test]
    fn the_pass_matches_the_library_log_probs_in_both_forms() {
        // Scale 1: every logit is small (the unshifted form); 1000: some rows exceed 700 (shifted).
        for scale in [1.0, 1000.0] {
            let (m, phi) = model(scale);
            let (ours, reference) = (pass_log_probs(&m, &phi), m.log_probs(&phi));
            for (a, b) in ours.iter().zip(reference.iter()) {
                assert!(
                    (a - b).abs() <= 1e-12 * b.abs().max(1.0),
                    "scale {scale}: {a} vs {b}"
                );
            }
        }
    }

    #[test]
    fn the_blocked_logits_have_the_bits_of_the_library_product() {
        // Across the block boundary, at nalgebra's small-matrix threshold on every side, and
        // where nalgebra hands the product to its GEMM (r, d, T > 5).
        for (n, r, d) in [
            (300, 1, 11),
            (600, 2, 10),
            (257, 3, 6),
            (6, 6, 6),
            (40, 6, 7),
            (9, 7, 3),
            (5, 2, 1),
            (7, 2, 0),
        ] {
            let theta = DMatrix::from_fn(r, d, |o, j| ((o * 7 + j) as f64 * 0.37).sin());
            let phi = DMatrix::from_fn(n, d, |t, j| ((t * 3 + j * 11) as f64 * 0.13).cos() * 3.0);
            let want = &phi * theta.transpose();
            let mut z = DMatrix::from_element(n, r, f64::NAN);
            logits(&theta, &phi, &mut z);
            for (a, b) in z.iter().zip(want.iter()) {
                assert_eq!(a.to_bits(), b.to_bits(), "n {n}, r {r}, d {d}");
            }
        }
    }

    #[test]
    fn each_row_of_the_pass_gets_the_same_bits_in_any_batch() {
        for scale in [1.0, 1000.0] {
            let (m, phi) = model(scale);
            let whole = pass_log_probs(&m, &phi);
            for (start, len) in [(0, 1), (3, 5), (10, 27), (36, 1)] {
                let part = pass_log_probs(&m, &phi.rows(start, len).into_owned());
                for t in 0..len {
                    for o in 0..m.classes() {
                        assert_eq!(part[(t, o)].to_bits(), whole[(start + t, o)].to_bits());
                    }
                }
            }
        }
    }

    /// A soft-target fit problem from a non-trivial start: (model at zero, features, targets,
    /// weights).
    fn fit_problem() -> (Multinomial, DMatrix<f64>, DMatrix<f64>, Vec<f64>) {
        let (truth, phi) = model(2.0);
        let p = truth.log_probs(&phi).map(f64::exp);
        let n = phi.nrows();
        let weights: Vec<f64> = (0..n)
            .map(|t| 0.5 + (t as f64 * 0.37).sin().abs())
            .collect();
        (
            Multinomial::zeros(truth.classes(), truth.dim()),
            phi,
            p,
            weights,
        )
    }

    #[test]
    fn the_gain_rule_stops_earlier_with_a_higher_objective_and_close_to_the_exact_optimum() {
        let (start, phi, y, w) = fit_problem();
        let exact_solver = SolverSettings {
            gain_tolerance: 0.0,
            ..SolverSettings::default()
        };
        let mut exact = start.clone();
        let e = exact.fit(&phi, &y, &w, &exact_solver);
        let j0 = start.objective(&phi, &y, &w, exact_solver.l2);
        for kappa in [1e-3, 1e-1] {
            let solver = SolverSettings {
                gain_tolerance: kappa,
                ..SolverSettings::default()
            };
            let mut fast = start.clone();
            let f = fast.fit(&phi, &y, &w, &solver);
            assert!(f.converged && e.converged);
            assert!(f.iterations < e.iterations, "κ {kappa}: {f:?} vs {e:?}");
            let (jf, je) = (f.objective.unwrap(), e.objective.unwrap());
            // Every accepted step increases J (a generalised EM step) ...
            assert!(jf > j0, "κ {kappa}: {jf} ≤ {j0}");
            // ... and the gain left on the table is at most κ times the gain made (the final
            // Newton step makes it far smaller still).
            assert!(
                je - jf <= kappa * (jf - j0),
                "κ {kappa}: {je} − {jf} vs {}",
                jf - j0
            );
        }
    }

    #[test]
    fn a_zero_gain_tolerance_keeps_the_exact_rule() {
        // With κ = 0 the fit runs until the decrement is rounding: its optimum is a fixed point,
        // a second fit from it takes no step.
        let (mut m, phi, y, w) = fit_problem();
        let solver = SolverSettings {
            gain_tolerance: 0.0,
            ..SolverSettings::default()
        };
        assert!(m.fit(&phi, &y, &w, &solver).converged);
        let again = m.fit(&phi, &y, &w, &solver);
        assert_eq!(again.iterations, 0, "{again:?}");
    }
}
