//! Broken components that only what EM really feeds a fit reveals — a batch of one row, weight 0
//! on some rows, a start from the current parameters — and an unnormalised density behind a
//! recovery failure; each is caught by its check, which the kit did not have before.

use nalgebra::{DMatrix, DVector};
use optinf_components::{LinearGaussian, LogisticTermination};
use optinf_framework::component::{
    ComponentContext, FitReport, Parametric, SampleWeights, SubPolicy, Termination,
};
use optinf_framework::conformance::{check_sub_policy, check_termination};
use optinf_framework::data::{Action, Actions};
use optinf_framework::registry::{Params, Registrar};
use optinf_framework::space::Space;
use optinf_framework::{Error, Result};
use rand::Rng;
use serde_json::{Value, json};

use super::{assert_fails_only, ctx, registry};

// --- A linear Gaussian whose fit reads a second row: it panics on a batch of one row. ---------

#[derive(Debug)]
struct SecondRow(Box<dyn SubPolicy>, f64);
parametric_via_inner!(SecondRow, "second_row");

impl SubPolicy for SecondRow {
    fn input_dim(&self) -> usize {
        self.0.input_dim()
    }
    fn log_prob(&self, phi: &DMatrix<f64>, actions: &Actions) -> Result<DVector<f64>> {
        self.0.log_prob(phi, actions)
    }
    fn sample(&self, phi_row: &[f64], rng: &mut dyn Rng) -> Result<Action> {
        self.0.sample(phi_row, rng)
    }
    fn mean_action(&self, phi_row: &[f64]) -> Result<Action> {
        self.0.mean_action(phi_row)
    }
    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        actions: &Actions,
        weights: SampleWeights<'_>,
    ) -> Result<FitReport> {
        let report = self.0.fit(phi, actions, weights)?;
        // Wrong: a step size for the next perturbation from the first two rows, read without
        // asking whether there are two.
        self.1 = (phi[(1, 0)] - phi[(0, 0)]).abs();
        Ok(report)
    }
    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        self.0.perturb(rng, scale)
    }
}

// --- A one-dimensional linear Gaussian that estimates its variance as Σ (w r)² / w / Σ w: the
// --- weighted mean square on paper, but 0/0 = NaN on a row of weight 0. -----------------------

/// The wrapped `linear_gaussian` holds the mean (its variance is kept at 1); the variance is
/// this object's own, and the parameters are the mean's weights followed by it.
#[derive(Debug)]
struct NanScale {
    inner: Box<dyn SubPolicy>,
    var: f64,
}

const LN_2PI: f64 = 1.837_877_066_409_345_5;

impl NanScale {
    fn new(mut inner: Box<dyn SubPolicy>) -> Result<Self> {
        let mut p = inner.parameters();
        let var = p.pop().unwrap();
        p.push(1.0);
        inner.set_parameters(&p)?;
        Ok(NanScale { inner, var })
    }
    /// The mean's weights (the wrapped parameters without its unit variance).
    fn weights(&self) -> Vec<f64> {
        let mut p = self.inner.parameters();
        p.pop();
        p
    }
}

impl Parametric for NanScale {
    fn kind(&self) -> &str {
        "nan_scale"
    }
    fn to_spec(&self) -> Value {
        let mut spec = self.inner.to_spec();
        spec["cov"] = json!([[self.var]]);
        spec
    }
    fn parameters(&self) -> Vec<f64> {
        let mut p = self.weights();
        p.push(self.var);
        p
    }
    fn set_parameters(&mut self, p: &[f64]) -> Result<()> {
        let var = *p.last().unwrap_or(&f64::NAN);
        if p.len() != self.inner.parameters().len() || !(var > 0.0 && var.is_finite()) {
            return Err(Error::input("nan_scale", "bad parameters"));
        }
        let mut q = p.to_vec();
        q.pop();
        q.push(1.0);
        self.inner.set_parameters(&q)?;
        self.var = var;
        Ok(())
    }
}

impl SubPolicy for NanScale {
    fn input_dim(&self) -> usize {
        self.inner.input_dim()
    }
    fn log_prob(&self, phi: &DMatrix<f64>, actions: &Actions) -> Result<DVector<f64>> {
        // The wrapped density at variance 1 is −r²/2 − ln(2π)/2.
        let unit = self.inner.log_prob(phi, actions)?;
        Ok(unit.map(|l| (l + 0.5 * LN_2PI) / self.var - 0.5 * self.var.ln() - 0.5 * LN_2PI))
    }
    fn sample(&self, phi_row: &[f64], rng: &mut dyn Rng) -> Result<Action> {
        use rand_distr::{Distribution, StandardNormal};
        let Action::Continuous(mean) = self.inner.mean_action(phi_row)? else {
            return Err(Error::input("nan_scale", "continuous only"));
        };
        let z: f64 = StandardNormal.sample(rng);
        Ok(Action::Continuous(vec![mean[0] + self.var.sqrt() * z]))
    }
    fn mean_action(&self, phi_row: &[f64]) -> Result<Action> {
        self.inner.mean_action(phi_row)
    }
    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        actions: &Actions,
        weights: SampleWeights<'_>,
    ) -> Result<FitReport> {
        let report = self.inner.fit(phi, actions, weights)?;
        if report.kept_parameters {
            return Ok(report);
        }
        let mut p = self.inner.parameters();
        p.pop();
        p.push(1.0);
        self.inner.set_parameters(&p)?;
        let (Actions::Continuous(a), w) = (actions, weights.normalized()) else {
            return Err(Error::input("nan_scale", "continuous only"));
        };
        let beta = DVector::from_column_slice(&self.weights());
        let residuals = a.column(0) - phi * beta;
        // Wrong: (w r)² / w is 0/0 = NaN where w = 0; the sum must skip rows of weight 0.
        let total: f64 = w.iter().sum();
        let square: f64 = w
            .iter()
            .zip(residuals.iter())
            .map(|(w, r)| (w * r) * (w * r) / w)
            .sum();
        let var = square / total;
        self.var = if var < 1e-6 { 1e-6 } else { var };
        Ok(report)
    }
    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        self.inner.perturb(rng, scale)
    }
}

// --- A logistic termination whose fit forgets the relative weights (it keeps their mass): an
// --- M-step that can lower the weighted objective EM asks it to raise. ------------------------

#[derive(Debug)]
struct IgnoresWeights(Box<dyn Termination>);
parametric_via_inner!(IgnoresWeights, "ignores_weights");

impl Termination for IgnoresWeights {
    fn input_dim(&self) -> usize {
        self.0.input_dim()
    }
    fn prob_terminate(&self, phi: &DMatrix<f64>) -> Result<DVector<f64>> {
        self.0.prob_terminate(phi)
    }
    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        targets: &[f64],
        weights: SampleWeights<'_>,
    ) -> Result<FitReport> {
        weights.check("ignores_weights", phi.nrows())?;
        // Wrong: every row counts as much, whatever its weight.
        let ones = vec![1.0; phi.nrows()];
        self.0.fit(
            phi,
            targets,
            SampleWeights::with_mass(&ones, weights.mass()),
        )
    }
    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        self.0.perturb(rng, scale)
    }
}

// --- A diagonal linear Gaussian whose log_prob forgets the −ln σ_j of its normaliser: its
// --- density integrates to Π σ_j, and the recovery divergence computed from it is biased by
// --- ½ ln(|Σ_ref| / |Σ_fit|). ----------------------------------------------------------------

#[derive(Debug)]
struct ForgetsLnSigma(Box<dyn SubPolicy>);
parametric_via_inner!(ForgetsLnSigma, "forgets_ln_sigma");

impl SubPolicy for ForgetsLnSigma {
    fn input_dim(&self) -> usize {
        self.0.input_dim()
    }
    fn log_prob(&self, phi: &DMatrix<f64>, actions: &Actions) -> Result<DVector<f64>> {
        // The diagonal variances follow the d_a × d weights in the parameters.
        let p = self.0.parameters();
        let da = p.len() / (self.0.input_dim() + 1);
        let half_ln_det: f64 = p[p.len() - da..].iter().map(|v| 0.5 * v.ln()).sum();
        Ok(self.0.log_prob(phi, actions)?.add_scalar(half_ln_det))
    }
    fn sample(&self, phi_row: &[f64], rng: &mut dyn Rng) -> Result<Action> {
        self.0.sample(phi_row, rng)
    }
    fn mean_action(&self, phi_row: &[f64]) -> Result<Action> {
        self.0.mean_action(phi_row)
    }
    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        actions: &Actions,
        weights: SampleWeights<'_>,
    ) -> Result<FitReport> {
        self.0.fit(phi, actions, weights)
    }
    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        self.0.perturb(rng, scale)
    }
}

/// Registers the kinds above.
pub fn register(reg: &mut Registrar<'_>) {
    reg.sub_policy(
        "second_row",
        "fit reads row 1",
        |p: &Params<'_>, c: &ComponentContext| {
            Ok(Box::new(SecondRow(LinearGaussian::build(p, c)?, 0.0)) as Box<dyn SubPolicy>)
        },
    )
    .unwrap();
    reg.sub_policy(
        "nan_scale",
        "0/0 at a zero weight",
        |p: &Params<'_>, c: &ComponentContext| {
            Ok(Box::new(NanScale::new(LinearGaussian::build(p, c)?)?) as Box<dyn SubPolicy>)
        },
    )
    .unwrap();
    reg.termination(
        "ignores_weights",
        "fit forgets the weights",
        |p: &Params<'_>, c: &ComponentContext| {
            Ok(Box::new(IgnoresWeights(LogisticTermination::build(p, c)?)) as Box<dyn Termination>)
        },
    )
    .unwrap();
    reg.sub_policy(
        "forgets_ln_sigma",
        "normaliser without ln σ",
        |p: &Params<'_>, c: &ComponentContext| {
            Ok(Box::new(ForgetsLnSigma(LinearGaussian::build(p, c)?)) as Box<dyn SubPolicy>)
        },
    )
    .unwrap();
}

#[test]
fn a_fit_that_panics_on_one_row_fails_one_row_fit() {
    let report = check_sub_policy(
        &registry(),
        "second_row",
        &json!({}),
        &ctx(3, 2, Space::unbounded(2)),
    );
    // Every other fit of the kit has hundreds of rows; only the new check gives it one.
    assert_fails_only(
        &report,
        &[(
            "one_row_fit",
            &[
                "fit on a batch of one row panicked (",
                "broken_components/em_inputs.rs:",
                "it must return an error instead",
            ],
        )],
    );
}

#[test]
fn a_nan_scale_from_a_zero_weight_fails_zero_weights_on_some_rows() {
    let report = check_sub_policy(
        &registry(),
        "nan_scale",
        &json!({}),
        &ctx(3, 2, Space::unbounded(1)),
    );
    // The kit's other weights are all positive, or all zero (where the fit keeps its
    // parameters): neither reaches the 0/0.
    assert_fails_only(
        &report,
        &[(
            "zero_weights_on_some_rows",
            &[
                "after a fit with weight 0 on 2000 of 4000 rows, parameter 3 is NaN",
                "a fit must give finite parameters",
                "a row of weight 0 must count as no row",
            ],
        )],
    );
}

#[test]
fn a_fit_that_ignores_the_weights_fails_generalised_em() {
    let report = check_termination(
        &registry(),
        "ignores_weights",
        &json!({}),
        &ctx(3, 2, Space::unbounded(1)),
    );
    // Unit weights in recovery and a common factor in weight_scale hide it; from the fit to
    // slightly different weights (EM's next iteration) it lowers the objective on some data sets.
    assert_fails_only(
        &report,
        &[(
            "generalised_em",
            &[
                "fits lowered the objective they maximise",
                "started from the parameters of the fit to slightly different weights",
                "the fit moved its reported objective from",
                "rounding allows",
                "must not lower its weighted objective (generalised EM",
            ],
        )],
    );
}

#[test]
fn a_recovery_failure_from_an_unnormalised_density_names_the_density_check() {
    let report = check_sub_policy(
        &registry(),
        "forgets_ln_sigma",
        &json!({"covariance": "diagonal", "init_std": 0.5}),
        &ctx(3, 2, Space::unbounded(2)),
    );
    // The fit is right, but the divergence is computed from the broken log_prob: it is off by
    // ½ ln(|Σ_ref| / |Σ_fit|), whose sign is that of the fit's sampling error (positive at the
    // kit's seed, and larger than the recovery bound).
    assert_fails_only(
        &report,
        &[
            (
                "sampling_agrees_with_density",
                &["the density integrates to 0.2500", "expected 1"],
            ),
            (
                "recovery",
                &[
                    "the fit does not recover the parameters",
                    "but `sampling_agrees_with_density` failed too and is the likelier cause",
                    "a density that does not integrate to one",
                    "fix `sampling_agrees_with_density` first",
                ],
            ),
        ],
    );
}
