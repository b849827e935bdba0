//! # optinf example plugin: `bounded/squashed_gaussian`
//!
//! A sub-policy for bounded actions (torques with a limit): a = low + (high − low) σ(z) with
//! z ~ N(W φ(s), diag(σ²)) and σ the logistic function, so every sample lies inside
//! (low, high). Its density follows by the change of variables
//! log π(a|s) = Σ_j [log N(z_j; (Wφ)_j, σ_j²) − log((high_j − low_j) σ(z_j)(1 − σ(z_j)))],
//! z = logit((a − low)/(high − low)), and its weighted maximum-likelihood fit (Eq. 16) is weighted
//! least squares on z with a ridge term and a variance floor — closed form, like the built-in
//! `linear_gaussian`. Actions at or beyond a bound are moved 1e-9 of the range inside it.
//!
//! Spec: `{"type": "bounded/squashed_gaussian", "features": node, "low": [-30], "high": [30],
//! "init_std": 1.0, "min_std": 1e-3, "ridge": 1e-6}` (`low`/`high` default to the action space's
//! finite bounds). Parameters (for damping): W row by row, then the d_a standard deviations.
//!
//! This crate depends on `optinf-framework` alone; [`declare`] lists its kind and
//! `export_plugin!` exports it.

use optinf_framework::component::{
    ComponentContext, FitReport, Parametric, SampleWeights, SubPolicy,
};
use optinf_framework::data::{Action, Actions};
use optinf_framework::error::{Error, Result, SpecError};
use optinf_framework::nalgebra::{DMatrix, DVector};
use optinf_framework::plugin::PluginDeclaration;
use optinf_framework::rand::Rng;
use optinf_framework::rand_distr::{Distribution, StandardNormal};
use optinf_framework::registry::Params;
use optinf_framework::schemars::JsonSchema;
use optinf_framework::serde::{Deserialize, Serialize};
use optinf_framework::serde_json::{Value, json};
use optinf_framework::settings::{KindSettings, family};
use optinf_framework::space::Space;

const PLACE: &str = "bounded/squashed_gaussian";

/// The squashed-Gaussian sub-policy.
#[derive(Debug, Clone, PartialEq)]
pub struct SquashedGaussian {
    low: Vec<f64>,
    high: Vec<f64>,
    /// d_a × d.
    weights: DMatrix<f64>,
    std: Vec<f64>,
    min_std: f64,
    ridge: f64,
}

/// The spec fields of `bounded/squashed_gaussian`. The same struct parses a spec object and
/// gives the kind's JSON Schema (published with `PluginDeclaration::settings`).
#[derive(Serialize, Deserialize, JsonSchema)]
#[serde(crate = "optinf_framework::serde", deny_unknown_fields)]
#[schemars(crate = "optinf_framework::schemars")]
pub struct Settings {
    /// Lower bounds of the actions (default: the action space's).
    #[serde(default)]
    low: Option<Vec<f64>>,
    /// Upper bounds of the actions (default: the action space's).
    #[serde(default)]
    high: Option<Vec<f64>>,
    /// Initial standard deviation of the pre-squash Gaussian.
    #[serde(default = "one")]
    #[schemars(range(min = 0.0))]
    init_std: f64,
    /// Floor of the fitted standard deviation.
    #[serde(default = "default_min_std")]
    #[schemars(range(min = 0.0))]
    min_std: f64,
    /// Ridge term of the weighted least-squares fit.
    #[serde(default = "default_ridge")]
    #[schemars(range(min = 0.0))]
    ridge: f64,
    /// Saved weights (one row per action dimension).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    weights: Option<Vec<Vec<f64>>>,
    /// Saved standard deviations.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    std: Option<Vec<f64>>,
}

impl KindSettings for Settings {
    type Family = family::SubPolicy;
    const KIND: &'static str = "squashed_gaussian";
}

fn one() -> f64 {
    1.0
}
fn default_min_std() -> f64 {
    1e-3
}
fn default_ridge() -> f64 {
    1e-6
}

fn sigmoid(z: f64) -> f64 {
    1.0 / (1.0 + (-z).exp())
}

impl SquashedGaussian {
    /// The registry factory.
    pub fn build(params: &Params<'_>, ctx: &ComponentContext) -> Result<Box<dyn SubPolicy>> {
        let s: Settings = params.parse()?;
        let bad = |message: String| -> Error {
            SpecError::InvalidParams {
                place: ctx.place.clone(),
                kind: params.kind().to_string(),
                message,
            }
            .into()
        };
        let (space_low, space_high) = match &ctx.action_space {
            Space::Box { low, high } => (low.clone(), high.clone()),
            other => {
                return Err(SpecError::SpaceMismatch {
                    place: ctx.place.clone(),
                    message: format!(
                        "a squashed Gaussian needs a Box action space, not {}",
                        other.describe()
                    ),
                }
                .into());
            }
        };
        let da = space_low.len();
        let low = s.low.unwrap_or(space_low);
        let high = s.high.unwrap_or(space_high);
        if low.len() != da || high.len() != da {
            return Err(bad(format!(
                "`low` and `high` need {da} entries, one per action dimension"
            )));
        }
        if low
            .iter()
            .zip(&high)
            .any(|(l, h)| !(l.is_finite() && h.is_finite() && l < h))
        {
            return Err(bad("`low` and `high` must be finite with low < high; give them when the action space is unbounded".into()));
        }
        if !(s.init_std > 0.0 && s.min_std > 0.0 && s.ridge >= 0.0) {
            return Err(bad(
                "`init_std` and `min_std` must be positive and `ridge` ≥ 0".into(),
            ));
        }
        let d = ctx.input_space.dim();
        let weights = match s.weights {
            Some(w) => {
                if w.len() != da || w.iter().any(|r| r.len() != d) {
                    return Err(bad(format!("`weights` must be {da} rows of {d}")));
                }
                DMatrix::from_fn(da, d, |i, j| w[i][j])
            }
            None => DMatrix::zeros(da, d),
        };
        let std = s.std.unwrap_or_else(|| vec![s.init_std; da]);
        if std.len() != da || std.iter().any(|v| !(*v > 0.0 && v.is_finite())) {
            return Err(bad(format!("`std` must be {da} positive numbers")));
        }
        Ok(Box::new(SquashedGaussian {
            low,
            high,
            weights,
            std,
            min_std: s.min_std,
            ridge: s.ridge,
        }))
    }

    /// z = logit((a − low)/(high − low)) of every action, kept 1e-9 of the range inside the bounds.
    fn latent(&self, actions: &Actions, rows: usize) -> Result<DMatrix<f64>> {
        let a = match actions {
            Actions::Continuous(m) if m.nrows() == rows && m.ncols() == self.low.len() => m,
            Actions::Continuous(m) => {
                return Err(Error::input(
                    PLACE,
                    format!(
                        "actions are {}×{}, expected {rows}×{}",
                        m.nrows(),
                        m.ncols(),
                        self.low.len()
                    ),
                ));
            }
            Actions::Discrete(_) => return Err(Error::input(PLACE, "expects continuous actions")),
        };
        let mut z = DMatrix::zeros(rows, self.low.len());
        for t in 0..rows {
            for j in 0..self.low.len() {
                let v = a[(t, j)];
                if !v.is_finite() {
                    return Err(Error::input(PLACE, format!("action row {t} is {v}")));
                }
                let u = ((v - self.low[j]) / (self.high[j] - self.low[j])).clamp(1e-9, 1.0 - 1e-9);
                z[(t, j)] = (u / (1.0 - u)).ln();
            }
        }
        Ok(z)
    }

    fn check(&self, phi: &DMatrix<f64>) -> Result<()> {
        if phi.ncols() != self.weights.ncols() {
            return Err(Error::input(
                PLACE,
                format!(
                    "feature rows have width {}, expected {}",
                    phi.ncols(),
                    self.weights.ncols()
                ),
            ));
        }
        if phi.nrows() == 0 {
            return Err(Error::input(PLACE, "empty batch: give at least one row"));
        }
        if let Some(v) = phi.iter().find(|v| !v.is_finite()) {
            return Err(Error::input(
                PLACE,
                format!("a feature is {v}; features must be finite"),
            ));
        }
        Ok(())
    }

    fn mean(&self, row: &[f64]) -> Result<DVector<f64>> {
        if row.len() != self.weights.ncols() || row.iter().any(|v| !v.is_finite()) {
            return Err(Error::input(
                PLACE,
                format!(
                    "a feature row of width {} with finite values is needed",
                    self.weights.ncols()
                ),
            ));
        }
        Ok(&self.weights * DVector::from_column_slice(row))
    }

    fn squash(&self, z: &DVector<f64>) -> Action {
        Action::Continuous(
            (0..z.len())
                .map(|j| self.low[j] + (self.high[j] - self.low[j]) * sigmoid(z[j]))
                .collect(),
        )
    }
}

impl Parametric for SquashedGaussian {
    fn kind(&self) -> &str {
        PLACE
    }

    fn to_spec(&self) -> Value {
        let w: Vec<Vec<f64>> = (0..self.weights.nrows())
            .map(|i| self.weights.row(i).iter().copied().collect())
            .collect();
        json!({"low": self.low, "high": self.high, "weights": w, "std": self.std, "min_std": self.min_std, "ridge": self.ridge})
    }

    fn parameters(&self) -> Vec<f64> {
        let mut p: Vec<f64> = (0..self.weights.nrows())
            .flat_map(|i| self.weights.row(i).iter().copied().collect::<Vec<_>>())
            .collect();
        p.extend(&self.std);
        p
    }

    fn set_parameters(&mut self, p: &[f64]) -> Result<()> {
        let (da, d) = self.weights.shape();
        if p.len() != da * d + da || p[da * d..].iter().any(|s| !(*s > 0.0 && s.is_finite())) {
            return Err(Error::input(
                PLACE,
                format!(
                    "expected {} weights and {da} positive standard deviations",
                    da * d
                ),
            ));
        }
        for i in 0..da {
            for j in 0..d {
                self.weights[(i, j)] = p[i * d + j];
            }
        }
        self.std = p[da * d..].to_vec();
        Ok(())
    }
}

impl SubPolicy for SquashedGaussian {
    fn input_dim(&self) -> usize {
        self.weights.ncols()
    }

    fn log_prob(&self, phi: &DMatrix<f64>, actions: &Actions) -> Result<DVector<f64>> {
        self.check(phi)?;
        let z = self.latent(actions, phi.nrows())?;
        let mu = phi * self.weights.transpose();
        let ln2pi = (2.0 * std::f64::consts::PI).ln();
        Ok(DVector::from_fn(phi.nrows(), |t, _| {
            (0..self.low.len())
                .map(|j| {
                    let (s, zt) = (self.std[j], z[(t, j)]);
                    let g = sigmoid(zt);
                    let r = (zt - mu[(t, j)]) / s;
                    -0.5 * (r * r + ln2pi)
                        - s.ln()
                        - ((self.high[j] - self.low[j]) * g * (1.0 - g)).ln()
                })
                .sum()
        }))
    }

    fn sample(&self, phi_row: &[f64], rng: &mut dyn Rng) -> Result<Action> {
        let mu = self.mean(phi_row)?;
        let z = DVector::from_fn(mu.len(), |j, _| {
            let e: f64 = StandardNormal.sample(rng);
            mu[j] + self.std[j] * e
        });
        Ok(self.squash(&z))
    }

    /// The mean action E(a) = low + (high − low) E(σ(z)), z ~ N(Wφ, σ²): the logistic-normal
    /// mean has no closed form, so it is integrated by Simpson's rule over μ ± 12σ (400 panels;
    /// the integrand is smooth and the tails beyond 12σ weigh less than 1e-32).
    fn mean_action(&self, phi_row: &[f64]) -> Result<Action> {
        let mu = self.mean(phi_row)?;
        let panels = 400;
        let a = (0..mu.len())
            .map(|j| {
                let (m, s) = (mu[j], self.std[j]);
                let (lo, hi) = (m - 12.0 * s, m + 12.0 * s);
                let h = (hi - lo) / panels as f64;
                let f = |z: f64| sigmoid(z) * (-0.5 * ((z - m) / s).powi(2)).exp();
                let mut acc = f(lo) + f(hi);
                for i in 1..panels {
                    acc += f(lo + i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
                }
                let expectation = acc * h / 3.0 / (s * (2.0 * std::f64::consts::PI).sqrt());
                self.low[j] + (self.high[j] - self.low[j]) * expectation
            })
            .collect();
        Ok(Action::Continuous(a))
    }

    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        actions: &Actions,
        weights: SampleWeights<'_>,
    ) -> Result<FitReport> {
        self.check(phi)?;
        let z = self.latent(actions, phi.nrows())?;
        weights.check(PLACE, phi.nrows())?;
        let w = weights.normalized();
        let total: f64 = w.iter().sum();
        if total <= 0.0 {
            return Ok(FitReport::kept());
        }
        let mut xw = phi.clone();
        for (t, wt) in w.iter().enumerate() {
            xw.row_mut(t).scale_mut(*wt);
        }
        let mut normal = phi.transpose() * &xw;
        for j in 0..normal.nrows() {
            normal[(j, j)] += self.ridge;
        }
        let rhs = xw.transpose() * &z;
        let wt = match normal.clone().cholesky() {
            Some(c) => c.solve(&rhs),
            None => normal
                .svd(true, true)
                .solve(&rhs, 1e-12)
                .map_err(|e| Error::numerical(PLACE, format!("least squares failed: {e}")))?,
        };
        let r = &z - phi * &wt;
        self.weights = wt.transpose();
        for j in 0..self.std.len() {
            let var: f64 = (0..phi.nrows())
                .map(|t| w[t] * r[(t, j)] * r[(t, j)])
                .sum::<f64>()
                / total;
            self.std[j] = var.sqrt().max(self.min_std);
        }
        Ok(FitReport::closed_form())
    }

    /// Adds scale · σ_j · N(0, 1) to every weight of row j.
    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        let (da, d) = self.weights.shape();
        for i in 0..da {
            for j in 0..d {
                let e: f64 = StandardNormal.sample(rng);
                self.weights[(i, j)] += scale * self.std[i] * e;
            }
        }
        Ok(())
    }
}

/// The plugin's kinds.
pub fn declare() -> PluginDeclaration {
    PluginDeclaration::new("bounded").sub_policy(
        "squashed_gaussian",
        "a Gaussian squashed into (low, high) by a logistic function: bounded actions such as torques",
        SquashedGaussian::build,
        json!({"init_std": 0.5}),
        Space::boxed(vec![-1.0, -1.0], vec![1.0, 1.0]),
        Space::boxed(vec![-2.0], vec![3.0]),
    )
    .settings::<Settings>()
}

optinf_framework::export_plugin!(declare);
