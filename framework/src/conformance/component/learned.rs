//! The checks every learned family shares (see the table in the module docs): batch
//! consistency, the spec and parameter round trips, damping, the weight checks, recovery,
//! determinism and thread safety.

use nalgebra::DMatrix;

use super::bad_input::Rows;
use super::compare::{bits_equal, close, reloaded_spec, row_of};
use super::em_inputs::em_input_checks;
use super::kit::{FamilyKit, Training, fitted, need, perturbed, stream};
use crate::component::SampleWeights;
use crate::conformance::guard::{call, guard, on_another_thread, run};
use crate::conformance::report::ConformanceReport;
use crate::conformance::stats::{Z, kl_bound};

/// Runs the shared learned-component checks on the batch `x` (with its `data`) and the
/// training data `train`.
pub(super) fn learned_checks<F: FamilyKit>(
    f: &F,
    report: &mut ConformanceReport,
    x: &DMatrix<f64>,
    data: &F::Data,
    train: &Result<Training<F::Data>, String>,
) {
    let kit = f.kit();
    let need = || need(train);

    run(report, "batch_consistency", || {
        let c = perturbed(f, stream::PERTURB)?;
        let batch = F::outputs(&c, x, data)?;
        let mut single = Vec::new();
        for t in 0..x.nrows() {
            single.extend(F::outputs(&c, &row_of(x, t), &data.slice_rows(t, 1))?);
        }
        let worst = close("batch vs row-by-row outputs", &batch, &single, 1e-9)?;
        Ok(format!(
            "a batch of {} rows gives its rows' outputs (largest relative difference {worst:.1e} ≤ 1e-9)",
            x.nrows()
        ))
    });

    run(report, "spec_round_trip", || {
        let train = need()?;
        let c = fitted(f, train)?;
        let spec = reloaded_spec(&F::to_spec(&c), "features")?;
        let c2 = f
            .build(&spec)
            .map_err(|e| format!("the factory refused the component's own to_spec: {e}"))?;
        bits_equal(
            "parameters after the round trip",
            &F::parameters(&c),
            &F::parameters(&c2),
        )?;
        bits_equal(
            "outputs after the round trip",
            &F::outputs(&c, x, data)?,
            &F::outputs(&c2, x, data)?,
        )?;
        if F::kind_of(&c2) != F::kind_of(&c) {
            return Err(format!(
                "the rebuilt object reports kind `{}`, the original `{}`",
                F::kind_of(&c2),
                F::kind_of(&c)
            ));
        }
        Ok("a perturbed and fitted component, saved by to_spec as JSON text and built again, gives bit-identical parameters and outputs".into())
    });

    run(report, "parameters_finite", || {
        let fresh = f.build(kit.params)?;
        let stages = [
            ("as built from the sample spec", F::parameters(&*fresh)),
            (
                "after perturb",
                F::parameters(&*perturbed(f, stream::PERTURB)?),
            ),
            ("after fit", F::parameters(&*fitted(f, need()?)?)),
        ];
        for (stage, p) in &stages {
            if let Some(i) = p.iter().position(|v| !v.is_finite()) {
                return Err(format!(
                    "parameters() gives parameter {i} = {} (of {}) {stage}; every parameter must be finite — damping mixes them, a saved model stores them — so check `parameters`{}",
                    p[i],
                    p.len(),
                    if stage.starts_with("as built") {
                        ""
                    } else {
                        " and the method before it"
                    }
                ));
            }
        }
        Ok(format!(
            "parameters() is finite as built, after perturb and after fit ({} parameters)",
            stages[0].1.len()
        ))
    });

    run(report, "parameters_round_trip", || {
        let train = need()?;
        let mut c = fitted(f, train)?;
        let p = F::parameters(&c);
        let before = F::outputs(&c, x, data)?;
        call("set_parameters(parameters())", || {
            F::set_parameters(&mut c, &p)
        })?;
        bits_equal(
            "outputs after set_parameters(parameters())",
            &before,
            &F::outputs(&c, x, data)?,
        )?;
        let mut longer = p.clone();
        longer.push(0.0);
        match guard("set_parameters with one value too many", || {
            F::set_parameters(&mut c, &longer)
        })? {
            Ok(()) => Err(format!(
                "set_parameters accepted {} values where parameters() has {}; expected an error",
                longer.len(),
                p.len()
            )),
            Err(_) => Ok(format!(
                "set_parameters(parameters()) keeps every output bit ({} parameters); a vector of the wrong length is an error",
                p.len()
            )),
        }
    });

    run(report, "damping_mixture", || {
        let train = need()?;
        let fresh = f.build(kit.params)?;
        let mut c = fitted(f, train)?;
        let (p0, p1) = (F::parameters(&fresh), F::parameters(&c));
        if p0.len() != p1.len() {
            return Err(format!(
                "a fit changed the parameter vector's length ({} → {}); damping needs a fixed length",
                p0.len(),
                p1.len()
            ));
        }
        let mixed: Vec<f64> = p0.iter().zip(&p1).map(|(a, b)| 0.5 * a + 0.5 * b).collect();
        call("set_parameters of the mixture ½ fresh + ½ fitted", || {
            F::set_parameters(&mut c, &mixed)
        })?;
        let v = f.valid(&c, x, data)?;
        Ok(format!(
            "the convex mixture of a fresh and a fitted parameter vector is a valid component ({v})"
        ))
    });

    run(report, "zero_weights", || {
        let train = need()?;
        let mut c = perturbed(f, stream::PERTURB)?;
        let (p, out) = (F::parameters(&c), F::outputs(&c, x, data)?);
        let zeros = vec![0.0; train.x.nrows()];
        call("fit with all weights zero", || {
            F::fit(&mut c, &train.x, &train.data, SampleWeights::new(&zeros))
        })?;
        bits_equal(
            "parameters after a fit with zero weights",
            &p,
            &F::parameters(&c),
        )
        .map_err(|e| format!("{e}; a fit without data must keep the parameters"))?;
        bits_equal(
            "outputs after a fit with zero weights",
            &out,
            &F::outputs(&c, x, data)?,
        )
        .map_err(|e| format!("{e}; a fit without data must keep the parameters"))?;
        Ok(
            "a fit with every weight zero returns Ok and keeps every parameter and output bit"
                .into(),
        )
    });

    run(report, "weight_scale", || {
        let train = need()?;
        let mass: f64 = train.weights.iter().sum();
        let mut base = perturbed(f, stream::PERTURB)?;
        call("fit", || {
            F::fit(
                &mut base,
                &train.x,
                &train.data,
                SampleWeights::with_mass(&train.weights, mass),
            )
        })?;
        let reference = F::outputs(&base, x, data)?;
        let mut worst: f64 = 0.0;
        for factor in [1e3, 1e-3] {
            let scaled: Vec<f64> = train.weights.iter().map(|w| w * factor).collect();
            let mut c = perturbed(f, stream::PERTURB)?;
            call("fit with scaled weights", || {
                F::fit(
                    &mut c,
                    &train.x,
                    &train.data,
                    SampleWeights::with_mass(&scaled, mass),
                )
            })?;
            let w = close(
                &format!("outputs after a fit with every weight × {factor:e} (same mass)"),
                &reference,
                &F::outputs(&c, x, data)?,
                1e-6,
            )
            .map_err(|e| {
                format!("{e}; a fit must depend on the relative weights and the mass only")
            })?;
            worst = worst.max(w);
        }
        Ok(format!(
            "multiplying every weight by 1e3 or 1e-3 at the same mass moves no output by more than {worst:.1e} relative (≤ 1e-6)"
        ))
    });

    em_input_checks(f, report, x, data, train);

    // A failed normalisation check (it ran before) is the likelier cause of a recovery failure.
    let (normalisation, why) = F::NORMALISATION;
    let unnormalised = report.get(normalisation).is_some_and(|c| !c.passed);
    run(report, "recovery", || {
        let train = need()?;
        let reference = perturbed(f, stream::PERTURB)?;
        let mut c = perturbed(f, stream::PERTURB_OTHER)?;
        let ones = vec![1.0; train.x.nrows()];
        call("fit", || {
            F::fit(&mut c, &train.x, &train.data, SampleWeights::new(&ones))
        })?;
        let eval = super::random_rows(
            &kit.ctx.input_space,
            kit.opts.eval_samples,
            &mut kit.rng(stream::EVAL),
        );
        let (kl, se) = f.divergence(&reference, &c, &eval, &mut kit.rng(stream::DIVERGENCE))?;
        let p = F::parameters(&c).len();
        let n = train.x.nrows();
        let bound = kl_bound(p, n) + Z * se + 1e-12;
        if kl.is_finite() && kl <= bound {
            Ok(format!(
                "fitted to N = {n} samples drawn from a perturbed reference, E_x KL(ref ‖ fit) = {kl:.3e} ≤ {bound:.3e} = (p + 5√(2p))/(2N) + 5·SE with p = {p}, SE = {se:.1e}"
            ))
        } else {
            let cause = if unnormalised {
                format!(
                    " — but `{normalisation}` failed too and is the likelier cause: {why}; fix `{normalisation}` first"
                )
            } else {
                String::new()
            };
            Err(format!(
                "fitted to N = {n} samples drawn from a perturbed reference, E_x KL(ref ‖ fit) = {kl:.3e}; expected at most {bound:.3e} = (p + 5√(2p))/(2N) + 5·SE (p = {p}, SE = {se:.1e}): the fit does not recover the parameters that generated the data{cause}"
            ))
        }
    });

    run(report, "deterministic", || {
        let train = need()?;
        // After perturb alone as well: a fit that converges exactly would erase a perturbation
        // that ignores its seed.
        let (pa, pb) = (
            perturbed(f, stream::PERTURB)?,
            perturbed(f, stream::PERTURB)?,
        );
        bits_equal(
            "parameters of two seeded runs after perturb",
            &F::parameters(&pa),
            &F::parameters(&pb),
        )?;
        let a = fitted(f, train)?;
        let b = fitted(f, train)?;
        bits_equal(
            "parameters of two seeded runs",
            &F::parameters(&a),
            &F::parameters(&b),
        )?;
        bits_equal(
            "outputs of two seeded runs",
            &F::outputs(&a, x, data)?,
            &F::outputs(&b, x, data)?,
        )?;
        Ok(
            "two runs with the same seed (perturb, fit) give bit-identical parameters and outputs"
                .into(),
        )
    });

    run(report, "send_sync", || {
        let c = perturbed(f, stream::PERTURB)?;
        let here = F::outputs(&c, x, data)?;
        let there = on_another_thread("the other thread", || F::outputs(&c, x, data))??;
        bits_equal("outputs computed on another thread", &here, &there)?;
        let moved = on_another_thread("moving the object", move || c)?;
        bits_equal(
            "outputs after moving the object to another thread",
            &here,
            &F::outputs(&moved, x, data)?,
        )?;
        Ok("Send + Sync by the trait bounds; the object gives the same outputs from another thread and after a move".into())
    });
}
