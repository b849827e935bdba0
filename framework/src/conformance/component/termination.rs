//! The termination family π(b|s,ō): its view for the kit, its bad-input table and
//! [`check_termination`].

use nalgebra::DMatrix;
use rand::{Rng, RngExt};
use serde_json::Value;

use super::KitOptions;
use super::bad_input::{
    Args, Method, Probe, ProbeEnv, Reads, feature_probes, probe, weight_probes,
};
use super::kit::{FamilyKit, Kit, check_target_family, family_basics};
use crate::component::{ComponentContext, FitReport, SampleWeights, Termination};
use crate::conformance::guard::call;
use crate::conformance::report::ConformanceReport;
use crate::registry::Registry;

struct TerminationFamily<'a>(&'a Kit<'a>);

impl FamilyKit for TerminationFamily<'_> {
    type C = dyn Termination;
    type Data = Vec<f64>;
    const FAMILY: &'static str = "termination";
    const OUTPUT: &'static str = "prob_terminate";
    const NORMALISATION: (&'static str, &'static str) = (
        "probabilities_in_unit_interval",
        "the divergence is computed from the component's own prob_terminate, so values outside [0, 1] bias it",
    );

    family_basics!(Termination, build_termination);

    fn outputs(c: &dyn Termination, x: &DMatrix<f64>, _: &Vec<f64>) -> Result<Vec<f64>, String> {
        let p = call("prob_terminate", || c.prob_terminate(x))?;
        if p.len() != x.nrows() {
            return Err(format!(
                "prob_terminate gave {} values for {} rows",
                p.len(),
                x.nrows()
            ));
        }
        Ok(p.iter().copied().collect())
    }
    fn generate(
        &self,
        c: &dyn Termination,
        x: &DMatrix<f64>,
        rng: &mut dyn Rng,
    ) -> Result<Vec<f64>, String> {
        let p = call("prob_terminate", || c.prob_terminate(x))?;
        Ok(p.iter()
            .map(|p| if rng.random::<f64>() < *p { 1.0 } else { 0.0 })
            .collect())
    }
    fn divergence(
        &self,
        r: &dyn Termination,
        f: &dyn Termination,
        x: &DMatrix<f64>,
        _: &mut dyn Rng,
    ) -> Result<(f64, f64), String> {
        let a = call("prob_terminate", || r.prob_terminate(x))?;
        let b = call("prob_terminate", || f.prob_terminate(x))?;
        let mut total = 0.0;
        for (p, q) in a.iter().zip(b.iter()) {
            for (p, q) in [(*p, *q), (1.0 - p, 1.0 - q)] {
                if p > 0.0 {
                    total += p * (p.ln() - q.ln());
                }
            }
        }
        Ok((total / a.len().max(1) as f64, 0.0))
    }
    fn log_likelihood(
        c: &dyn Termination,
        x: &DMatrix<f64>,
        y: &Vec<f64>,
    ) -> Result<Vec<f64>, String> {
        let p = call("prob_terminate", || c.prob_terminate(x))?;
        Ok(p.iter()
            .zip(y)
            .map(|(p, y)| {
                let mut l = 0.0;
                if *y > 0.0 {
                    l += y * p.ln();
                }
                if *y < 1.0 {
                    l += (1.0 - y) * (1.0 - p).ln();
                }
                l
            })
            .collect())
    }
    fn valid(&self, c: &dyn Termination, x: &DMatrix<f64>, _: &Vec<f64>) -> Result<String, String> {
        let p = call("prob_terminate", || c.prob_terminate(x))?;
        if let Some(t) = p.iter().position(|v| !(0.0..=1.0).contains(v)) {
            return Err(format!(
                "prob_terminate of row {t} is {}; expected a probability in [0, 1]",
                p[t]
            ));
        }
        Ok("every probability lies in [0, 1]".into())
    }
    fn evaluate(c: &Self::C, x: &DMatrix<f64>, _: &Vec<f64>) -> crate::Result<()> {
        c.prob_terminate(x).map(drop)
    }
    fn probes() -> Vec<Probe<Method, Vec<f64>>> {
        let mut table = feature_probes("prob_terminate", Method::Evaluate, Reads::Batch);
        table.extend(feature_probes("fit", Method::Fit, Reads::Batch));
        table.extend(weight_probes("fit", Method::Fit));
        table.push(probe(
            "fit with one target too few",
            Method::Fit,
            one_target_too_few,
        ));
        table.push(probe(
            "fit with a target of 1.5",
            Method::Fit,
            target_above_one,
        ));
        table
    }
}

/// One target fewer than there are rows.
fn one_target_too_few(a: &mut Args<Vec<f64>>, _: &ProbeEnv) -> bool {
    a.data.pop();
    true
}

/// Target 0 is 1.5, outside [0, 1].
fn target_above_one(a: &mut Args<Vec<f64>>, _: &ProbeEnv) -> bool {
    a.data[0] = 1.5;
    true
}

/// Checks a termination kind with the default [`KitOptions`].
pub fn check_termination(
    registry: &Registry,
    kind: &str,
    params: &Value,
    ctx: &ComponentContext,
) -> ConformanceReport {
    check_termination_with(registry, kind, params, ctx, &KitOptions::default())
}

/// Checks a termination kind.
pub fn check_termination_with(
    registry: &Registry,
    kind: &str,
    params: &Value,
    ctx: &ComponentContext,
    opts: &KitOptions,
) -> ConformanceReport {
    let kit = Kit::new(registry, kind, params, ctx, opts);
    check_target_family(
        &TerminationFamily(&kit),
        |n| vec![0.5; n],
        "probabilities_in_unit_interval",
        |n| format!("prob_terminate gives {n} finite values for {n} rows"),
    )
}
