//! The activation family π(o|s): its view for the kit, its bad-input table and
//! [`check_activation`].

use nalgebra::DMatrix;
use rand::Rng;
use serde_json::Value;

use super::KitOptions;
use super::bad_input::{
    Args, Method, Probe, ProbeEnv, Reads, feature_probes, probe, weight_probes,
};
use super::compare::{discrete_kl, rows_sum_to_one};
use super::kit::{FamilyKit, Kit, check_target_family, family_basics};
use crate::component::{Activation, ComponentContext, FitReport, SampleWeights};
use crate::conformance::guard::call;
use crate::conformance::report::ConformanceReport;
use crate::policy::sample_index;
use crate::registry::Registry;

struct ActivationFamily<'a>(&'a Kit<'a>);

impl FamilyKit for ActivationFamily<'_> {
    type C = dyn Activation;
    type Data = DMatrix<f64>;
    const FAMILY: &'static str = "activation";
    const OUTPUT: &'static str = "log_probs";
    const NORMALISATION: (&'static str, &'static str) = (
        "rows_sum_to_one",
        "the divergence is computed from the component's own log_probs, so rows that do not sum to one bias it",
    );

    family_basics!(Activation, build_activation);

    fn options(c: &dyn Activation) -> Option<usize> {
        Some(c.options())
    }
    fn outputs(c: &dyn Activation, x: &DMatrix<f64>, _: &DMatrix<f64>) -> Result<Vec<f64>, String> {
        let lp = call("log_probs", || c.log_probs(x))?;
        if lp.nrows() != x.nrows() || lp.ncols() != c.options() {
            return Err(format!(
                "log_probs gave a {}×{} table for {} rows; expected {}×{}",
                lp.nrows(),
                lp.ncols(),
                x.nrows(),
                x.nrows(),
                c.options()
            ));
        }
        Ok(lp.transpose().iter().copied().collect())
    }
    fn generate(
        &self,
        c: &dyn Activation,
        x: &DMatrix<f64>,
        rng: &mut dyn Rng,
    ) -> Result<DMatrix<f64>, String> {
        let lp = call("log_probs", || c.log_probs(x))?;
        let k = lp.ncols();
        let mut y = DMatrix::zeros(x.nrows(), k);
        for t in 0..x.nrows() {
            let p: Vec<f64> = lp.row(t).iter().map(|v| v.exp()).collect();
            y[(t, sample_index(&p, rng))] = 1.0;
        }
        Ok(y)
    }
    fn divergence(
        &self,
        r: &dyn Activation,
        f: &dyn Activation,
        x: &DMatrix<f64>,
        _: &mut dyn Rng,
    ) -> Result<(f64, f64), String> {
        let a = call("log_probs", || r.log_probs(x))?;
        let b = call("log_probs", || f.log_probs(x))?;
        Ok((discrete_kl(&a, &b), 0.0))
    }
    fn log_likelihood(
        c: &dyn Activation,
        x: &DMatrix<f64>,
        y: &DMatrix<f64>,
    ) -> Result<Vec<f64>, String> {
        let lp = call("log_probs", || c.log_probs(x))?;
        Ok((0..x.nrows())
            .map(|t| {
                (0..lp.ncols())
                    .filter(|&o| y[(t, o)] > 0.0)
                    .map(|o| y[(t, o)] * lp[(t, o)])
                    .sum()
            })
            .collect())
    }
    fn valid(
        &self,
        c: &dyn Activation,
        x: &DMatrix<f64>,
        _: &DMatrix<f64>,
    ) -> Result<String, String> {
        rows_sum_to_one(&call("log_probs", || c.log_probs(x))?)
    }
    fn evaluate(c: &Self::C, x: &DMatrix<f64>, _: &DMatrix<f64>) -> crate::Result<()> {
        c.log_probs(x).map(drop)
    }
    fn probes() -> Vec<Probe<Method, DMatrix<f64>>> {
        let mut table = feature_probes("log_probs", Method::Evaluate, Reads::Batch);
        table.extend(feature_probes("fit", Method::Fit, Reads::Batch));
        table.extend(weight_probes("fit", Method::Fit));
        table.push(probe(
            "fit with targets of the wrong shape",
            Method::Fit,
            wrong_target_shape,
        ));
        table.push(probe("fit with a NaN target", Method::Fit, nan_target));
        table
    }
}

/// Targets with K + 1 columns.
fn wrong_target_shape(a: &mut Args<DMatrix<f64>>, env: &ProbeEnv) -> bool {
    let k = env.options + 1;
    a.data = DMatrix::from_element(a.x.nrows(), k, 1.0 / k as f64);
    true
}

/// A NaN in target row 0.
fn nan_target(a: &mut Args<DMatrix<f64>>, _: &ProbeEnv) -> bool {
    a.data[(0, 0)] = f64::NAN;
    true
}

/// Checks an activation kind with the default [`KitOptions`].
pub fn check_activation(
    registry: &Registry,
    kind: &str,
    params: &Value,
    ctx: &ComponentContext,
) -> ConformanceReport {
    check_activation_with(registry, kind, params, ctx, &KitOptions::default())
}

/// Checks an activation kind.
pub fn check_activation_with(
    registry: &Registry,
    kind: &str,
    params: &Value,
    ctx: &ComponentContext,
    opts: &KitOptions,
) -> ConformanceReport {
    let kit = Kit::new(registry, kind, params, ctx, opts);
    let k = ctx.options;
    check_target_family(
        &ActivationFamily(&kit),
        |n| DMatrix::from_element(n, k, 1.0 / k.max(1) as f64),
        "rows_sum_to_one",
        |n| format!("log_probs gives a {n}×{k} table of finite log-probabilities"),
    )
}
