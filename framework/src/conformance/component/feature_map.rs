//! The feature-map family φ(s): its bad-input table and [`check_feature_map`].

use nalgebra::DMatrix;
use serde_json::Value;

use super::KitOptions;
use super::bad_input::{Args, ProbeEnv, Reads, bad_input, feature_probes};
use super::compare::{bits_equal, close, reloaded_spec, row_of, rows_vec};
use super::kit::{built, kind_and_dims, stream};
use crate::component::{FeatureContext, FeatureMap};
use crate::conformance::guard::{call, on_another_thread, run};
use crate::conformance::report::ConformanceReport;
use crate::registry::Registry;
use crate::rng::seeded;
use crate::space::Space;

/// The one method the bad-input probes call.
#[derive(Debug, Clone, Copy)]
struct Transform;

/// Checks a feature-map kind with the default [`KitOptions`].
pub fn check_feature_map(
    registry: &Registry,
    kind: &str,
    params: &Value,
    ctx: &FeatureContext,
) -> ConformanceReport {
    check_feature_map_with(registry, kind, params, ctx, &KitOptions::default())
}

/// `transform` of `x`, its shape checked, flattened row by row.
fn transform(c: &dyn FeatureMap, x: &DMatrix<f64>) -> Result<Vec<f64>, String> {
    let out = call("transform", || c.transform(x))?;
    if out.nrows() != x.nrows() || out.ncols() != c.output_dim() {
        return Err(format!(
            "transform gave {}×{} for {} rows; expected {}×{} (output_dim)",
            out.nrows(),
            out.ncols(),
            x.nrows(),
            x.nrows(),
            c.output_dim()
        ));
    }
    Ok(out.transpose().iter().copied().collect())
}

/// Checks a feature-map kind.
pub fn check_feature_map_with(
    registry: &Registry,
    kind: &str,
    params: &Value,
    ctx: &FeatureContext,
    opts: &KitOptions,
) -> ConformanceReport {
    let mut report = ConformanceReport::new(format!("feature map kind `{kind}`"));
    let build = |p: &Value| call("the factory", || registry.build_feature_map(kind, p, ctx));
    let Some(base) = built(&mut report, build(params)) else {
        return report;
    };
    kind_and_dims(
        &mut report,
        kind,
        base.kind(),
        base.input_dim(),
        ctx.input_space.dim(),
        None,
    );
    let x = super::random_rows(
        &ctx.input_space,
        opts.batch.max(opts.samples / 10),
        &mut seeded(opts.seed, stream::INPUTS),
    );
    let n = x.nrows();

    run(&mut report, "shape_and_finite", || {
        let space = base.output_space();
        space
            .validate("output")
            .map_err(|e| format!("output_space() is invalid: {e}"))?;
        if space.dim() != base.output_dim() {
            return Err(format!(
                "output_dim() is {} but output_space() has dimension {}",
                base.output_dim(),
                space.dim()
            ));
        }
        let out = transform(base.as_ref(), &x)?;
        if let Some(i) = out.iter().position(|v| !v.is_finite()) {
            return Err(format!(
                "transform gave {} at value {i}; expected finite features",
                out[i]
            ));
        }
        Ok(format!(
            "transform gives {n}×{} finite features",
            base.output_dim()
        ))
    });
    run(&mut report, "outputs_in_declared_space", || {
        let out = call("transform", || base.transform(&x))?;
        let space = base.output_space();
        for t in 0..out.nrows() {
            let row = rows_vec(&out, t);
            match &space {
                Space::Discrete { n } => {
                    let v = row[0];
                    if !(v >= 0.0 && v.fract() == 0.0 && v < *n as f64) {
                        return Err(format!(
                            "row {t}: output {v} is not in the declared Discrete({n})"
                        ));
                    }
                }
                Space::Box { low, high } => {
                    for j in 0..row.len() {
                        let tol = 1e-9 * (1.0 + row[j].abs());
                        if row[j] < low[j] - tol || row[j] > high[j] + tol {
                            return Err(format!(
                                "row {t}, column {j}: output {} lies outside the declared bounds [{}, {}] for an input inside the input space",
                                row[j], low[j], high[j]
                            ));
                        }
                    }
                }
            }
        }
        Ok(format!(
            "for {n} inputs inside {}, every output lies in the declared {}",
            ctx.input_space.describe(),
            space.describe()
        ))
    });
    run(&mut report, "batch_consistency", || {
        let batch = transform(base.as_ref(), &x)?;
        let mut single = Vec::new();
        for t in 0..n {
            single.extend(transform(base.as_ref(), &row_of(&x, t))?);
        }
        let worst = close("batch vs row-by-row outputs", &batch, &single, 1e-9)?;
        Ok(format!(
            "a batch gives its rows' outputs (largest relative difference {worst:.1e})"
        ))
    });
    run(&mut report, "spec_round_trip", || {
        let spec = reloaded_spec(&base.to_spec(), "input")?;
        let c2 =
            build(&spec).map_err(|e| format!("the factory refused the map's own to_spec: {e}"))?;
        if c2.output_space() != base.output_space() {
            return Err("the rebuilt map declares another output space".into());
        }
        bits_equal(
            "outputs after the round trip",
            &transform(base.as_ref(), &x)?,
            &transform(c2.as_ref(), &x)?,
        )?;
        Ok("to_spec as JSON text builds a map with the same output space and bit-identical outputs".into())
    });
    run(&mut report, "deterministic", || {
        let c2 = build(params)?;
        bits_equal(
            "outputs of two builds",
            &transform(base.as_ref(), &x)?,
            &transform(c2.as_ref(), &x)?,
        )?;
        bits_equal(
            "outputs of two calls",
            &transform(base.as_ref(), &x)?,
            &transform(base.as_ref(), &x)?,
        )?;
        Ok("two builds and two calls give bit-identical outputs".into())
    });
    let good = Args {
        x: x.clone(),
        data: (),
        weights: Vec::new(),
    };
    let env = ProbeEnv {
        options: 0,
        discrete_actions: None,
    };
    let table = feature_probes("transform", Transform, Reads::Batch);
    bad_input(&mut report, &table, &good, &env, |Transform, a| {
        Ok(base.transform(&a.x).map(drop))
    });
    run(&mut report, "send_sync", || {
        let here = transform(base.as_ref(), &x)?;
        let there = on_another_thread("the other thread", || transform(base.as_ref(), &x))??;
        bits_equal("outputs computed on another thread", &here, &there)?;
        Ok(
            "Send + Sync by the trait bounds; the map gives the same outputs from another thread"
                .into(),
        )
    });
    report
}
