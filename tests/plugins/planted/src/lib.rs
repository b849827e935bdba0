//! Planted bugs: one sub-policy kind per bug a plugin author makes that only EM's real inputs
//! reveal, each a state-independent Gaussian over one action dimension, a ~ N(μ, σ²), correct
//! but for its one bug. The conformance kit must catch every one, in process
//! (`tests/kit.rs`) and through the boundary (`optinf plugin check`, `tests/plugins.rs`):
//!
//! | kind | the bug | caught by |
//! |---|---|---|
//! | `one_row` | `fit` reads a second row, so it panics on a batch of one row | `one_row_fit` |
//! | `nan_scale` | `fit` computes σ² from Σ (w r)²/w, which is 0/0 at a zero weight | `zero_weights_on_some_rows` |
//! | `overshoot` | `fit` steps the mean 2.5× past the weighted mean: the M-step lowers its objective | `generalised_em` |
//! | `nan_parameters` | `parameters()` has a reserved slot left NaN | `parameters_finite` |
//! | `segfault` | `log_prob` writes through a null pointer | the isolated run: SIGSEGV |
//! | `hang` | `fit` never returns | the isolated run: the timeout |

#![allow(unsafe_code)]

use optinf_framework::component::{
    ComponentContext, FitReport, Parametric, SampleWeights, SubPolicy,
};
use optinf_framework::data::{Action, Actions};
use optinf_framework::nalgebra::{DMatrix, DVector};
use optinf_framework::plugin::PluginDeclaration;
use optinf_framework::rand::Rng;
use optinf_framework::rand_distr::{Distribution, StandardNormal};
use optinf_framework::registry::Params;
use optinf_framework::serde_json::{Value, json};
use optinf_framework::space::Space;
use optinf_framework::{Error, Result};

/// The planted bug of a kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Bug {
    OneRow,
    NanScale,
    Overshoot,
    NanParameters,
    Segfault,
    Hang,
}

impl Bug {
    fn kind(self) -> &'static str {
        match self {
            Bug::OneRow => "one_row",
            Bug::NanScale => "nan_scale",
            Bug::Overshoot => "overshoot",
            Bug::NanParameters => "nan_parameters",
            Bug::Segfault => "segfault",
            Bug::Hang => "hang",
        }
    }
}

const ALL: [Bug; 6] = [
    Bug::OneRow,
    Bug::NanScale,
    Bug::Overshoot,
    Bug::NanParameters,
    Bug::Segfault,
    Bug::Hang,
];

/// The smallest standard deviation a fit gives.
const MIN_STD: f64 = 1e-3;

#[derive(Debug, Clone)]
struct Planted {
    bug: Bug,
    kind: String,
    d: usize,
    mean: f64,
    std: f64,
}

impl Planted {
    fn build(bug: Bug, params: &Params<'_>, ctx: &ComponentContext) -> Result<Self> {
        if ctx.action_space.dim() != 1 || ctx.action_space.is_discrete() {
            return Err(Error::input(
                params.place(),
                "this sub-policy needs a one-dimensional Box action space",
            ));
        }
        let get = |f: &str, default: f64| {
            params
                .json()
                .get(f)
                .and_then(Value::as_f64)
                .unwrap_or(default)
        };
        Ok(Planted {
            bug,
            kind: format!("planted/{}", bug.kind()),
            d: ctx.input_space.dim(),
            mean: get("mean", 0.0),
            std: get("std", 1.0).max(MIN_STD),
        })
    }

    fn actions<'a>(&self, actions: &'a Actions) -> Result<&'a DMatrix<f64>> {
        match actions {
            Actions::Continuous(a) if a.ncols() == 1 && a.iter().all(|x| x.is_finite()) => Ok(a),
            _ => Err(Error::input(
                &self.kind,
                "expected one finite continuous action per row",
            )),
        }
    }

    fn check_rows(&self, phi: &DMatrix<f64>, rows: usize) -> Result<()> {
        if rows == 0
            || phi.ncols() != self.d
            || phi.nrows() != rows
            || phi.iter().any(|v| !v.is_finite())
        {
            return Err(Error::input(
                &self.kind,
                format!("expected {rows} finite rows of width {}", self.d),
            ));
        }
        Ok(())
    }
}

impl Parametric for Planted {
    fn kind(&self) -> &str {
        &self.kind
    }
    fn to_spec(&self) -> Value {
        json!({"mean": self.mean, "std": self.std})
    }
    fn parameters(&self) -> Vec<f64> {
        if self.bug == Bug::NanParameters {
            // The bug: a reserved slot nobody sets.
            vec![self.mean, self.std.ln(), f64::NAN]
        } else {
            vec![self.mean, self.std.ln()]
        }
    }
    fn set_parameters(&mut self, p: &[f64]) -> Result<()> {
        let n = if self.bug == Bug::NanParameters { 3 } else { 2 };
        if p.len() != n || !p[0].is_finite() || !p[1].is_finite() {
            return Err(Error::input(
                &self.kind,
                format!("expected {n} finite parameters"),
            ));
        }
        self.mean = p[0];
        self.std = p[1].exp().max(MIN_STD);
        Ok(())
    }
}

impl SubPolicy for Planted {
    fn input_dim(&self) -> usize {
        self.d
    }

    fn log_prob(&self, phi: &DMatrix<f64>, actions: &Actions) -> Result<DVector<f64>> {
        if self.bug == Bug::Segfault {
            // The bug: a write through a null pointer (a memory error of the kind a plugin in
            // C or with a wrong `unsafe` block makes).
            unsafe { std::ptr::null_mut::<u64>().write_volatile(1) };
        }
        let a = self.actions(actions)?;
        self.check_rows(phi, a.nrows())?;
        let norm = -self.std.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
        Ok(DVector::from_iterator(
            a.nrows(),
            a.iter().map(|x| {
                let z = (x - self.mean) / self.std;
                norm - 0.5 * z * z
            }),
        ))
    }

    fn sample(&self, phi_row: &[f64], rng: &mut dyn Rng) -> Result<Action> {
        self.check_rows(&DMatrix::from_row_slice(1, phi_row.len(), phi_row), 1)?;
        let z: f64 = StandardNormal.sample(rng);
        Ok(Action::Continuous(vec![self.mean + self.std * z]))
    }

    fn mean_action(&self, phi_row: &[f64]) -> Result<Action> {
        self.check_rows(&DMatrix::from_row_slice(1, phi_row.len(), phi_row), 1)?;
        Ok(Action::Continuous(vec![self.mean]))
    }

    /// μ = Σ w a / Σ w and σ² = Σ w (a − μ)² / Σ w (floored), the weighted maximum-likelihood
    /// fit — except for each kind's bug.
    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        actions: &Actions,
        weights: SampleWeights<'_>,
    ) -> Result<FitReport> {
        let a = self.actions(actions)?;
        self.check_rows(phi, a.nrows())?;
        let w = weights.values();
        if w.len() != a.nrows() || w.iter().any(|v| !v.is_finite() || *v < 0.0) {
            return Err(Error::input(
                &self.kind,
                "expected one finite weight ≥ 0 per row",
            ));
        }
        match self.bug {
            Bug::Hang => loop {
                // The bug: an iteration that never meets its stopping rule.
                std::thread::sleep(std::time::Duration::from_millis(50));
            },
            Bug::OneRow => {
                // The bug: the fit reads the second row (say, for a finite difference).
                let _second = phi.row(1);
            }
            _ => {}
        }
        let total: f64 = w.iter().sum();
        if total <= 0.0 {
            return Ok(FitReport::kept());
        }
        let m = w.iter().zip(a.iter()).map(|(w, x)| w * x).sum::<f64>() / total;
        self.mean = if self.bug == Bug::Overshoot {
            // The bug: a step 2.5 times past the weighted mean.
            self.mean + 2.5 * (m - self.mean)
        } else {
            m
        };
        let var = if self.bug == Bug::NanScale {
            // The bug: Σ (w r)² / w, row by row — 0/0 where a weight is 0.
            w.iter()
                .zip(a.iter())
                .map(|(w, x)| (w * (x - self.mean)).powi(2) / w)
                .sum::<f64>()
                / total
        } else {
            w.iter()
                .zip(a.iter())
                .map(|(w, x)| w * (x - self.mean).powi(2))
                .sum::<f64>()
                / total
        };
        // The floor as a comparison (a NaN passes it unchanged, unlike `f64::max`).
        self.std = var.sqrt();
        if self.std < MIN_STD {
            self.std = MIN_STD;
        }
        Ok(FitReport::closed_form())
    }

    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        let z: f64 = StandardNormal.sample(rng);
        self.mean += scale * z;
        Ok(())
    }
}

/// The plugin's kinds: one per planted bug.
pub fn declare() -> PluginDeclaration {
    let mut d = PluginDeclaration::new("planted");
    for bug in ALL {
        d = d.sub_policy(
            bug.kind(),
            "a Gaussian over one action dimension with a planted bug",
            move |p, c| Ok(Box::new(Planted::build(bug, p, c)?)),
            json!({}),
            Space::boxed(vec![-1.0, -1.0], vec![1.0, 1.0]),
            Space::boxed(vec![-3.0], vec![3.0]),
        );
    }
    d
}

optinf_framework::export_plugin!(declare);
