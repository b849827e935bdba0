//! `linear_gaussian` sub-policy: a ~ N(W φ(s), Σ) on a `Box(d_a)` action space — the paper's
//! linear-Gaussian sub-policies, "linear controllers" on the state plus a constant offset
//! (Sect. 2.2.2, 5.1, 5.3), fitted by weighted maximum likelihood (Eq. 16).
//!
//! # Fit (closed form)
//! With the weights w̃_t rescaled to their mass ([`SampleWeights::normalized`]):
//!
//! ```text
//! Wᵀ = (Σ_t w̃_t φ_t φ_tᵀ + ρ I)⁻¹ Σ_t w̃_t φ_t a_tᵀ                (weighted ridge least squares)
//! Σ  = Σ_t w̃_t r_t r_tᵀ / Σ_t w̃_t,   r_t = a_t − W φ_t             (weighted ML covariance)
//! ```
//!
//! ρ = `ridge` (default 1e-6) is measured in samples, so scaling all weights changes nothing; it
//! acts on every feature, the constant one included. `shrinkage` s (default 0) adds a relative
//! ridge s · diag(Σ_t w̃_t φ_t φ_tᵀ): the ridge of standardised features, which shrinks every
//! gain by about 1/(1 + s) (exactly, for orthogonal features) whatever the feature's scale. It
//! is meant to keep gains that the data do not support from drifting into deep torque
//! saturation; on the pendulum swing-up by RL (`experiments/pendulum-rl.json`) s = 0.02 and 0.05
//! made the results worse, so that spec leaves it at 0. If the regularised normal matrix is still
//! singular (ρ = 0 and a feature without data) the minimum-norm least-squares solution is used.
//! `"covariance": "diagonal"` keeps only the diagonal of Σ. The variance floor `min_std` (default
//! 1e-3, in action units) then raises every eigenvalue of Σ (every variance when diagonal) below
//! `min_std²` to `min_std²` — the closest covariance that respects the floor, and the constrained
//! maximum of the Gaussian likelihood. Zero total weight keeps the parameters.
//!
//! # Parameters and damping
//! `parameters()` is W row by row (d_a × d) followed by Σ row by row (d_a², full) or the d_a
//! variances (diagonal). Damping mixes both plainly: W̃ = α W_new + (1 − α) W_old and
//! Σ̃ = α Σ_new + (1 − α) Σ_old — a convex mixture of covariances that respect the floor respects
//! it too. (It is not the moment-matched mixture of the two Gaussians.)
//!
//! `perturb(scale)` adds scale · √Σ_jj · N(0, 1) to every entry of row j of W: a mean shift of
//! about `scale` standard deviations per unit of feature. Σ is kept.
//!
//! Spec: `{"type": "linear_gaussian", "features": node, "covariance": "full", "ridge": 1e-6,
//! "shrinkage": 0, "min_std": 1e-3, "init_std": 1.0, "weights": [[...]], "cov": [[...]]}` (`weights`: d_a rows
//! of d; `cov`: d_a rows of d_a, symmetric positive definite; both as saved). Unfitted, W = 0 and
//! Σ = init_std² I.

use std::f64::consts::PI;

use nalgebra::{DMatrix, DVector};
use optinf_framework::component::{
    ComponentContext, FitNote, FitReport, Parametric, SampleWeights, SubPolicy,
};
use optinf_framework::data::{Action, Actions};
use optinf_framework::error::{Error, Result, SpecError};
use optinf_framework::space::Space;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use crate::kind_settings::{CheckAs, invalid};
use crate::util::{check_input, check_row};

const PLACE: &str = "linear_gaussian sub-policy";

/// Full or diagonal covariance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema, Default)]
#[serde(rename_all = "snake_case")]
pub enum CovarianceKind {
    /// A full d_a × d_a covariance.
    #[default]
    Full,
    /// Independent action dimensions.
    Diagonal,
}

/// A linear-Gaussian sub-policy.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearGaussian {
    covariance: CovarianceKind,
    ridge: f64,
    shrinkage: f64,
    min_std: f64,
    init_std: f64,
    /// d_a × d.
    weights: DMatrix<f64>,
    /// d_a × d_a.
    cov: DMatrix<f64>,
    /// Lower Cholesky factor of `cov`.
    chol: DMatrix<f64>,
    /// log |2π Σ|.
    log_norm: f64,
}

/// The settings of a `linear_gaussian` sub-policy over a `Box(d_a)` action space:
/// `{"type": "linear_gaussian", "features": node, ...}`. Give it features with a constant
/// column (e.g. a `bias` node) for an offset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LinearGaussianSettings {
    /// The covariance Σ: `"full"` (d_a × d_a) or `"diagonal"` (independent action dimensions).
    /// Default `"full"`.
    #[serde(default)]
    pub covariance: CovarianceKind,
    /// The ridge ρ of the weighted least-squares fit of W, in samples: a finite number ≥ 0.
    /// Default 1e-6.
    #[serde(default = "default_ridge")]
    #[schemars(range(min = 0.0))]
    pub ridge: f64,
    /// The relative ridge s (the ridge of standardised features; it shrinks every gain by about
    /// 1/(1 + s) per fit): a finite number ≥ 0. Default 0 (none).
    #[serde(default)]
    #[schemars(range(min = 0.0))]
    pub shrinkage: f64,
    /// The floor of every standard deviation of Σ, in action units: a finite number > 0.
    /// Default 1e-3.
    #[serde(default = "default_min_std")]
    pub min_std: f64,
    /// The standard deviation of the unfitted Σ = init_std² I, in action units: finite and at
    /// least `min_std`. Default 1.
    #[serde(default = "default_init_std")]
    pub init_std: f64,
    /// The saved mean weights W: d_a rows (one per action dimension) of d numbers, d the width
    /// of the feature node, as a fitted model saves them. Optional: unfitted, W = 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights: Option<Vec<Vec<f64>>>,
    /// The saved covariance Σ: d_a rows of d_a numbers, symmetric positive definite (diagonal
    /// when `covariance` is `"diagonal"`), as a fitted model saves it. Optional: unfitted,
    /// Σ = init_std² I.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cov: Option<Vec<Vec<f64>>>,
}

fn default_ridge() -> f64 {
    1e-6
}
fn default_min_std() -> f64 {
    1e-3
}
fn default_init_std() -> f64 {
    1.0
}

impl Default for LinearGaussianSettings {
    fn default() -> Self {
        LinearGaussianSettings {
            covariance: CovarianceKind::default(),
            ridge: default_ridge(),
            shrinkage: 0.0,
            min_std: default_min_std(),
            init_std: default_init_std(),
            weights: None,
            cov: None,
        }
    }
}

impl LinearGaussianSettings {
    /// The default settings with a diagonal covariance.
    pub fn diagonal() -> Self {
        LinearGaussianSettings {
            covariance: CovarianceKind::Diagonal,
            ..Self::default()
        }
    }
}

impl CheckAs for LinearGaussianSettings {
    fn check_as(&self, place: &str, kind: &str) -> Result<(), SpecError> {
        let bad = |message: String| invalid(place, kind, message);
        if !(self.ridge.is_finite() && self.ridge >= 0.0) {
            return Err(bad(format!(
                "`ridge` {} must be a finite number ≥ 0",
                self.ridge
            )));
        }
        if !(self.shrinkage.is_finite() && self.shrinkage >= 0.0) {
            return Err(bad(format!(
                "`shrinkage` {} must be a finite number ≥ 0 (0: none; 0.02 shrinks unsupported gains by about 2 % per fit)",
                self.shrinkage
            )));
        }
        if !(self.min_std.is_finite() && self.min_std > 0.0) {
            return Err(bad(format!(
                "`min_std` {} must be a finite number > 0",
                self.min_std
            )));
        }
        if !(self.init_std.is_finite() && self.init_std >= self.min_std) {
            return Err(bad(format!(
                "`init_std` {} must be finite and at least `min_std` ({})",
                self.init_std, self.min_std
            )));
        }
        Ok(())
    }
}

crate::kind_settings::kind_settings!(LinearGaussianSettings, SubPolicy, "linear_gaussian");

impl LinearGaussian {
    /// W = 0, Σ = init_std² I, for `actions` action dimensions and `dim` features.
    pub fn new(
        actions: usize,
        dim: usize,
        covariance: CovarianceKind,
        ridge: f64,
        min_std: f64,
        init_std: f64,
    ) -> Self {
        let cov = DMatrix::identity(actions, actions) * (init_std * init_std);
        let mut g = LinearGaussian {
            covariance,
            ridge,
            shrinkage: 0.0,
            min_std,
            init_std,
            weights: DMatrix::zeros(actions, dim),
            cov: cov.clone(),
            chol: cov.clone(),
            log_norm: 0.0,
        };
        // init_std > 0 (checked by the factory) makes the identity multiple positive definite.
        let _ = g.set_cov(cov);
        g
    }

    /// The same sub-policy with the relative ridge `shrinkage` s ≥ 0 (see the module docs).
    pub fn with_shrinkage(mut self, shrinkage: f64) -> Self {
        self.shrinkage = shrinkage;
        self
    }

    /// The mean weights W (d_a × d).
    pub fn weights(&self) -> &DMatrix<f64> {
        &self.weights
    }

    /// The covariance Σ.
    pub fn cov(&self) -> &DMatrix<f64> {
        &self.cov
    }

    /// Installs a symmetric positive definite covariance (symmetrised first).
    fn set_cov(&mut self, cov: DMatrix<f64>) -> Result<()> {
        let sym = (&cov + cov.transpose()) * 0.5;
        let chol = sym.clone().cholesky().ok_or_else(|| {
            Error::numerical(PLACE, "the covariance is not positive definite".to_string())
        })?;
        let l = chol.l();
        let d = sym.nrows() as f64;
        let log_det: f64 = 2.0 * l.diagonal().iter().map(|v| v.ln()).sum::<f64>();
        self.log_norm = d * (2.0 * PI).ln() + log_det;
        self.cov = sym;
        self.chol = l;
        Ok(())
    }

    fn from_settings_as(
        s: LinearGaussianSettings,
        ctx: &ComponentContext,
        kind: &str,
    ) -> Result<Self> {
        s.check_as(&ctx.place, kind)?;
        let da = match ctx.action_space {
            Space::Box { ref low, .. } => low.len(),
            ref other => {
                return Err(SpecError::SpaceMismatch {
                    place: ctx.place.clone(),
                    message: format!(
                        "a linear_gaussian sub-policy needs a Box action space, but the actions are {}; use categorical or softmax for discrete actions",
                        other.describe()
                    ),
                }
                .into());
            }
        };
        let bad = |message: String| -> Error { invalid(&ctx.place, kind, message).into() };
        let d = ctx.input_space.dim();
        let mut g = LinearGaussian::new(da, d, s.covariance, s.ridge, s.min_std, s.init_std)
            .with_shrinkage(s.shrinkage);
        if let Some(w) = s.weights {
            if w.len() != da
                || w.iter()
                    .any(|r| r.len() != d || r.iter().any(|v| !v.is_finite()))
            {
                return Err(bad(format!(
                    "`weights` must be {da} rows (one per action dimension) of {d} finite numbers (the width of node `{}`)",
                    ctx.input_node
                )));
            }
            g.weights = DMatrix::from_fn(da, d, |i, j| w[i][j]);
        }
        if let Some(c) = s.cov {
            if c.len() != da
                || c.iter()
                    .any(|r| r.len() != da || r.iter().any(|v| !v.is_finite()))
            {
                return Err(bad(format!(
                    "`cov` must be {da} rows of {da} finite numbers"
                )));
            }
            let m = DMatrix::from_fn(da, da, |i, j| c[i][j]);
            for i in 0..da {
                for j in 0..da {
                    let scale = (m[(i, i)].abs() * m[(j, j)].abs()).sqrt().max(1e-300);
                    if (m[(i, j)] - m[(j, i)]).abs() > 1e-9 * scale {
                        return Err(bad(format!(
                            "`cov` is not symmetric at ({i}, {j}): {} vs {}",
                            m[(i, j)],
                            m[(j, i)]
                        )));
                    }
                    if i != j && s.covariance == CovarianceKind::Diagonal && m[(i, j)] != 0.0 {
                        return Err(bad(format!(
                            "`cov` has the off-diagonal entry ({i}, {j}) = {} but \"covariance\" is \"diagonal\"",
                            m[(i, j)]
                        )));
                    }
                }
            }
            g.set_cov(m)
                .map_err(|_| bad("`cov` is not positive definite".into()))?;
        }
        Ok(g)
    }

    fn continuous<'a>(&self, actions: &'a Actions, rows: usize) -> Result<&'a DMatrix<f64>> {
        match actions {
            Actions::Continuous(m) => {
                if m.ncols() != self.weights.nrows() {
                    return Err(Error::input(
                        PLACE,
                        format!(
                            "actions have width {}, expected {}",
                            m.ncols(),
                            self.weights.nrows()
                        ),
                    ));
                }
                if m.nrows() != rows {
                    return Err(Error::input(
                        PLACE,
                        format!("{} actions for {rows} feature rows", m.nrows()),
                    ));
                }
                if let Some(i) = m.iter().position(|v| !v.is_finite()) {
                    return Err(Error::input(
                        PLACE,
                        format!(
                            "action row {} is not finite ({}); actions must be finite",
                            i % rows.max(1),
                            m[i]
                        ),
                    ));
                }
                Ok(m)
            }
            Actions::Discrete(_) => Err(Error::input(
                PLACE,
                "expects continuous actions, got discrete ones",
            )),
        }
    }

    /// The floored covariance of the weighted residual scatter `s` (see the module docs) and the
    /// number of variances (eigenvalues) that were raised to the floor.
    ///
    /// When every eigenvalue is below the floor (identical actions: zero residual scatter) the
    /// result is exactly `min_std² I`, not V·min_std²·Vᵀ with the rounding of the eigenvectors,
    /// so the documented floor is what the model holds and saves. A non-finite scatter (residuals beyond ~1e154 square to infinity) is a
    /// typed numerical error rather than a NaN covariance.
    fn floored(&self, mut s: DMatrix<f64>) -> Result<(DMatrix<f64>, usize)> {
        if s.iter().any(|v| !v.is_finite()) {
            return Err(Error::numerical(
                PLACE,
                "the residual scatter overflowed (actions or features beyond 1e150); scale the actions or the inputs",
            ));
        }
        let floor = self.min_std * self.min_std;
        let da = s.nrows();
        match self.covariance {
            CovarianceKind::Diagonal => {
                let mut raised = 0;
                for i in 0..da {
                    for j in 0..da {
                        if i != j {
                            s[(i, j)] = 0.0;
                        }
                    }
                    if s[(i, i)] < floor {
                        s[(i, i)] = floor;
                        raised += 1;
                    }
                }
                Ok((s, raised))
            }
            CovarianceKind::Full => {
                let s = (&s + s.transpose()) * 0.5;
                let eig = s.clone().symmetric_eigen();
                let raised = eig.eigenvalues.iter().filter(|l| **l < floor).count();
                if raised == 0 {
                    return Ok((s, 0));
                }
                if raised == da {
                    return Ok((DMatrix::identity(da, da) * floor, raised));
                }
                let lam = DMatrix::from_diagonal(&eig.eigenvalues.map(|l| l.max(floor)));
                let m = &eig.eigenvectors * lam * eig.eigenvectors.transpose();
                Ok(((&m + m.transpose()) * 0.5, raised))
            }
        }
    }
}

crate::kind_settings::factories!(
    LinearGaussian,
    LinearGaussianSettings,
    ComponentContext,
    SubPolicy
);

impl Parametric for LinearGaussian {
    fn kind(&self) -> &str {
        "linear_gaussian"
    }

    fn to_spec(&self) -> Value {
        let rows = |m: &DMatrix<f64>| -> Vec<Vec<f64>> {
            (0..m.nrows())
                .map(|i| m.row(i).iter().copied().collect())
                .collect()
        };
        let mut spec = json!({
            "covariance": self.covariance,
            "ridge": self.ridge,
            "min_std": self.min_std,
            "init_std": self.init_std,
            "weights": rows(&self.weights),
            "cov": rows(&self.cov),
        });
        // Written only when set, so that models without it read and print as before.
        if self.shrinkage != 0.0 {
            spec["shrinkage"] = json!(self.shrinkage);
        }
        spec
    }

    fn parameters(&self) -> Vec<f64> {
        let (da, d) = self.weights.shape();
        let mut p = Vec::with_capacity(da * d + da * da);
        for i in 0..da {
            p.extend(self.weights.row(i).iter());
        }
        match self.covariance {
            CovarianceKind::Full => {
                for i in 0..da {
                    p.extend(self.cov.row(i).iter());
                }
            }
            CovarianceKind::Diagonal => p.extend(self.cov.diagonal().iter()),
        }
        p
    }

    fn set_parameters(&mut self, parameters: &[f64]) -> Result<()> {
        let (da, d) = self.weights.shape();
        let nc = match self.covariance {
            CovarianceKind::Full => da * da,
            CovarianceKind::Diagonal => da,
        };
        if parameters.len() != da * d + nc {
            return Err(Error::input(
                PLACE,
                format!(
                    "{} parameters given, expected {} (W: {da}×{d}, covariance: {nc})",
                    parameters.len(),
                    da * d + nc
                ),
            ));
        }
        if let Some(i) = parameters.iter().position(|v| !v.is_finite()) {
            return Err(Error::input(
                PLACE,
                format!(
                    "parameter {i} is {}; parameters must be finite",
                    parameters[i]
                ),
            ));
        }
        let w = DMatrix::from_row_slice(da, d, &parameters[..da * d]);
        let c = match self.covariance {
            CovarianceKind::Full => DMatrix::from_row_slice(da, da, &parameters[da * d..]),
            CovarianceKind::Diagonal => {
                DMatrix::from_diagonal(&DVector::from_column_slice(&parameters[da * d..]))
            }
        };
        let mut next = self.clone();
        next.weights = w;
        next.set_cov(c).map_err(|_| {
            Error::input(PLACE, "the covariance parameters are not positive definite")
        })?;
        *self = next;
        Ok(())
    }

    /// d_a d weights plus d_a (d_a + 1)/2 for a full covariance (it is symmetric), d_a for a
    /// diagonal one.
    fn free_parameters(&self) -> usize {
        let (da, d) = self.weights.shape();
        da * d
            + match self.covariance {
                CovarianceKind::Full => da * (da + 1) / 2,
                CovarianceKind::Diagonal => da,
            }
    }
}

impl SubPolicy for LinearGaussian {
    fn input_dim(&self) -> usize {
        self.weights.ncols()
    }

    /// log N(a_t; W φ_t, Σ) = −½ r_tᵀ Σ⁻¹ r_t − ½ log |2π Σ|, r_t = a_t − W φ_t.
    fn log_prob(&self, phi: &DMatrix<f64>, actions: &Actions) -> Result<DVector<f64>> {
        check_input(PLACE, phi, self.input_dim())?;
        let a = self.continuous(actions, phi.nrows())?;
        let r = a - phi * self.weights.transpose(); // T × d_a
        let z = self
            .chol
            .solve_lower_triangular(&r.transpose())
            .ok_or_else(|| Error::numerical(PLACE, "singular covariance factor"))?;
        Ok(DVector::from_iterator(
            phi.nrows(),
            z.column_iter()
                .map(|c| -0.5 * (c.norm_squared() + self.log_norm)),
        ))
    }

    fn sample(&self, phi_row: &[f64], rng: &mut dyn Rng) -> Result<Action> {
        let mean = self.mean(phi_row)?;
        let e = DVector::from_fn(self.weights.nrows(), |_, _| {
            let v: f64 = StandardNormal.sample(rng);
            v
        });
        Ok(Action::Continuous(
            (mean + &self.chol * e).iter().copied().collect(),
        ))
    }

    fn mean_action(&self, phi_row: &[f64]) -> Result<Action> {
        Ok(Action::Continuous(
            self.mean(phi_row)?.iter().copied().collect(),
        ))
    }

    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        actions: &Actions,
        weights: SampleWeights<'_>,
    ) -> Result<FitReport> {
        check_input(PLACE, phi, self.input_dim())?;
        let a = self.continuous(actions, phi.nrows())?;
        weights.check(PLACE, phi.nrows())?;
        let w = weights.normalized();
        let total: f64 = w.iter().sum();
        if total <= 0.0 {
            return Ok(FitReport::kept());
        }
        let (n, d) = phi.shape();
        let da = a.ncols();
        let wv = DVector::from_column_slice(&w);
        // The weighted scatter of Z = [Φ | A] is one product Zᵀ (w ∘ Z), whose blocks are the
        // normal matrix ΦᵀWΦ and the right-hand side ΦᵀWA. Rows are scaled by their weights
        // column by column (contiguous in column-major storage); `tr_mul` reads Z in place.
        let mut z = DMatrix::zeros(n, d + da);
        z.columns_mut(0, d).copy_from(phi);
        z.columns_mut(d, da).copy_from(a);
        let mut zw = z.clone();
        for mut col in zw.column_iter_mut() {
            col.component_mul_assign(&wv);
        }
        let scatter_z = z.tr_mul(&zw);
        let mut normal = scatter_z.view((0, 0), (d, d)).into_owned();
        for j in 0..d {
            normal[(j, j)] += self.ridge + self.shrinkage * normal[(j, j)];
        }
        let rhs = scatter_z.view((0, d), (d, da)).into_owned(); // d × d_a
        if !(normal.iter().all(|v| v.is_finite()) && rhs.iter().all(|v| v.is_finite())) {
            return Err(Error::numerical(
                PLACE,
                "the weighted normal equations are not finite (features or weights too large)",
            ));
        }
        let wt = match normal.clone().cholesky() {
            Some(c) => c.solve(&rhs),
            // An iteration cap: nalgebra's unbounded SVD can loop on degenerate input.
            None => normal
                .try_svd(true, true, f64::EPSILON, 10_000)
                .ok_or_else(|| Error::numerical(PLACE, "least squares: the SVD did not converge"))?
                .solve(&rhs, 1e-12)
                .map_err(|e| Error::numerical(PLACE, format!("least squares failed: {e}")))?,
        };
        let r = a - phi * &wt;
        let mut rw = r.clone();
        for mut col in rw.column_iter_mut() {
            col.component_mul_assign(&wv);
        }
        let scatter = r.tr_mul(&rw) / total;
        let (cov, raised) = self.floored(scatter.clone())?;
        let mut next = self.clone();
        next.weights = wt.transpose();
        next.set_cov(cov)?;
        *self = next;
        // Σ_t w_t log N(a_t; W φ_t, Σ) = −½ Σw (tr(Σ⁻¹ S) + log|2πΣ|) with S the weighted scatter
        // of the same residuals: the same number as summing `log_prob`, without a second pass
        // over the T samples (tr(Σ⁻¹ S) = tr(L⁻¹ S L⁻ᵀ), Σ = L Lᵀ).
        let whitened = self
            .chol
            .solve_lower_triangular(&scatter)
            .and_then(|z| self.chol.solve_lower_triangular(&z.transpose()))
            .ok_or_else(|| Error::numerical(PLACE, "singular covariance factor"))?;
        let objective = -0.5 * total * (whitened.trace() + self.log_norm);
        let notes = if raised > 0 {
            vec![FitNote::VarianceAtFloor {
                raised,
                dims: self.cov.nrows(),
                floor: self.min_std * self.min_std,
            }]
        } else {
            Vec::new()
        };
        Ok(FitReport {
            iterations: 0,
            converged: true,
            objective: Some(objective),
            kept_parameters: false,
            notes,
        })
    }

    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        let (da, d) = self.weights.shape();
        for i in 0..da {
            let sd = self.cov[(i, i)].sqrt();
            for j in 0..d {
                let e: f64 = StandardNormal.sample(rng);
                self.weights[(i, j)] += scale * sd * e;
            }
        }
        Ok(())
    }
}

impl LinearGaussian {
    fn mean(&self, phi_row: &[f64]) -> Result<DVector<f64>> {
        check_row(PLACE, phi_row, self.input_dim())?;
        Ok(&self.weights * DVector::from_column_slice(phi_row))
    }
}
