//! The learned-component checks of what EM really feeds a fit, beyond the kit's large,
//! positively weighted training set: a batch of one row (`one_row_fit`), weights that are
//! exactly zero on some rows (`zero_weights_on_some_rows`, as a k-means initialisation gives),
//! and the generalised-EM property (`generalised_em`): an M-step started from the current
//! parameters does not lower its weighted objective — all a generalised EM step needs for the
//! likelihood not to decrease (Dempster, Laird and Rubin 1977).

use nalgebra::DMatrix;
use rand::RngExt;

use super::bad_input::Rows;
use super::compare::check_output_values;
use super::kit::{FamilyKit, Training, need, perturbed, stream, unit_weights};
use crate::component::{FitReport, SampleWeights};
use crate::conformance::guard::{call, guard, run};
use crate::conformance::report::ConformanceReport;

/// Data sets of `generalised_em`: a fit that lowers its objective only on some data (a Newton
/// step without a line search, say) is caught on one of them.
const DATA_SETS: u64 = 10;

/// Runs `one_row_fit`, `zero_weights_on_some_rows` and `generalised_em`; outputs are judged on
/// the batch `x` (with its `data`).
pub(super) fn em_input_checks<F: FamilyKit>(
    f: &F,
    report: &mut ConformanceReport,
    x: &DMatrix<f64>,
    data: &F::Data,
    train: &Result<Training<F::Data>, String>,
) {
    run(report, "one_row_fit", || {
        let train = need(train)?;
        let what = "a fit on a batch of one row";
        let mut c = perturbed(f, stream::PERTURB_OTHER)?;
        let (x1, d1, w1) = (
            train.x.rows(0, 1).into_owned(),
            train.data.slice_rows(0, 1),
            [train.weights[0]],
        );
        match guard("fit on a batch of one row", || {
            F::fit(&mut c, &x1, &d1, SampleWeights::new(&w1))
        })? {
            // A panic that a plugin boundary caught and turned into an error is still a panic.
            Err(crate::Error::Plugin(p))
                if matches!(*p, crate::error::PluginError::Panic { .. }) =>
            {
                Err(format!(
                    "fit on a batch of one row panicked ({p}); it must return an error instead"
                ))
            }
            Err(e) => Ok(format!(
                "{what} returns an error, as it may (EM reports it): {e}"
            )),
            Ok(_) => {
                finite_after::<F>(&c, x, data, what)?;
                Ok(format!(
                    "{what} returns Ok with finite parameters and outputs"
                ))
            }
        }
    });

    run(report, "zero_weights_on_some_rows", || {
        let train = need(train)?;
        let weights = hard_assignment(&train.x, &train.weights);
        let (zeros, n) = (weights.iter().filter(|w| **w == 0.0).count(), weights.len());
        let what = format!("a fit with weight 0 on {zeros} of {n} rows");
        let mut c = perturbed(f, stream::PERTURB_OTHER)?;
        call(&format!("fit with weight 0 on {zeros} of {n} rows"), || {
            F::fit(&mut c, &train.x, &train.data, SampleWeights::new(&weights))
        })?;
        finite_after::<F>(&c, x, data, &what).map_err(|e| {
            format!(
                "{e}; a row of weight 0 must count as no row — e.g. a scale Σ w (a − μ)² / Σ w summed over the rows with w > 0 — never as 0/0 (a k-means initialisation gives each option weight 0 on the other options' rows)"
            )
        })?;
        Ok(format!(
            "{what} (those whose first input lies below its median, as a k-means initialisation assigns them to another option) gives finite parameters and outputs"
        ))
    });

    run(report, "generalised_em", || generalised_em(f));
}

/// The weights `w` with those rows set to 0 whose first input lies below its median: the hard
/// assignment of a k-means initialisation, which gives an option no weight on a whole region.
/// (Every other row, when no row lies below the median.)
fn hard_assignment(x: &DMatrix<f64>, w: &[f64]) -> Vec<f64> {
    let mut first: Vec<f64> = x.column(0).iter().copied().collect();
    first.sort_by(f64::total_cmp);
    let median = first[first.len() / 2];
    let mut out: Vec<f64> = (0..x.nrows())
        .map(|t| if x[(t, 0)] < median { 0.0 } else { w[t] })
        .collect();
    if !out.contains(&0.0) {
        for (t, v) in out.iter_mut().enumerate() {
            if t % 2 == 0 {
                *v = 0.0;
            }
        }
    }
    out
}

/// After `what`: finite parameters, and outputs without NaN or +∞ on the batch `x`.
fn finite_after<F: FamilyKit>(
    c: &F::C,
    x: &DMatrix<f64>,
    data: &F::Data,
    what: &str,
) -> Result<(), String> {
    let p = F::parameters(c);
    if let Some(i) = p.iter().position(|v| !v.is_finite()) {
        return Err(format!(
            "after {what}, parameter {i} is {}; a fit must give finite parameters",
            p[i]
        ));
    }
    check_output_values(&format!("outputs after {what}"), &F::outputs(c, x, data)?)
}

/// Σ_t w̃_t ℓ_t over the rows of positive weight, and Σ_t |w̃_t ℓ_t| (the scale of its rounding).
fn weighted_sum(ll: &[f64], w: &[f64]) -> (f64, f64) {
    let (mut sum, mut magnitude) = (0.0, 0.0);
    for (l, w) in ll.iter().zip(w) {
        if *w > 0.0 {
            sum += w * l;
            magnitude += (w * l).abs();
        }
    }
    (sum, magnitude)
}

/// One fit of `generalised_em`: the objective at the start and after the fit, and the rounding
/// tolerance of their comparison.
struct Step {
    before: f64,
    after: f64,
    tolerance: f64,
    reported: bool,
}

/// `w` rescaled to sum to `mass`: every fit of `generalised_em` then has the same mass (up to
/// rounding) and reads its weights as they are.
fn to_mass(w: &[f64], mass: f64) -> Vec<f64> {
    SampleWeights::with_mass(w, mass).normalized()
}

/// From the parameters θ₀ of a fit to `(data_b, w_b)`, a fit to `(data_a, w_a)` (same rows
/// `x`; weights of the same sum, their mass): the objective J_a at θ₀ and at the fit's result θ₁. When both fits report an
/// objective, it is taken as the weighted log-likelihood minus a regulariser R(θ) of the
/// parameters (and the mass) alone, so J_a(θ₀) = LL_a(θ₀) − R(θ₀) with R(θ₀) = LL_b(θ₀) − J_b(θ₀);
/// otherwise J is the weighted log-likelihood itself.
///
/// Tolerance: each of the m-term sums compared carries a rounding error of at most
/// m·ε·Σ_t |term_t| (recursive summation, Higham 2002 §4.2), the evaluation of each term a few ε
/// of its size more; `2 m ε Σ_sums Σ_t |term_t|` bounds both.
fn step<F: FamilyKit>(
    c: &mut F::C,
    x: &DMatrix<f64>,
    data_b: &F::Data,
    w_b: &[f64],
    data_a: &F::Data,
    w_a: &[f64],
) -> Result<Step, String> {
    let fit = |c: &mut F::C, data: &F::Data, w: &[f64]| -> Result<FitReport, String> {
        call("fit", || F::fit(c, x, data, SampleWeights::new(w)))
    };
    let start = fit(c, data_b, w_b)?;
    let (ll_b0, mag_b0) = weighted_sum(&F::log_likelihood(c, x, data_b)?, w_b);
    let (ll_a0, mag_a0) = weighted_sum(&F::log_likelihood(c, x, data_a)?, w_a);
    let end = fit(c, data_a, w_a)?;
    let (ll_a1, mag_a1) = weighted_sum(&F::log_likelihood(c, x, data_a)?, w_a);
    let m = x.nrows() as f64;
    let tol = |magnitude: f64| 2.0 * m * f64::EPSILON * magnitude;
    Ok(match (start.objective, end.objective) {
        (Some(j_b0), Some(j_a1)) => {
            let (r0, r1) = (ll_b0 - j_b0, ll_a1 - j_a1);
            Step {
                before: ll_a0 - r0,
                after: j_a1,
                tolerance: tol(mag_a0 + 2.0 * (mag_b0 + r0.abs()) + mag_a1 + r1.abs()),
                reported: true,
            }
        }
        _ => Step {
            before: ll_a0,
            after: ll_a1,
            tolerance: tol(mag_a0 + mag_a1),
            reported: false,
        },
    })
}

/// `generalised_em` (see the module docs and the checks table).
fn generalised_em<F: FamilyKit>(f: &F) -> Result<String, String> {
    let kit = f.kit();
    let m = kit.opts.batch.max(kit.opts.samples / 10).max(2);
    let mass = m as f64;
    let mut failures = Vec::new();
    let (mut fits, mut reported, mut least_gain) = (0, 0, f64::INFINITY);
    for set in 0..DATA_SETS {
        let base = stream::GENERALISED_EM + 16 * set;
        let reference = perturbed(f, base)?;
        let other = perturbed(f, base + 1)?;
        let x = super::random_rows(&kit.ctx.input_space, m, &mut kit.rng(base + 2));
        let data = f.generate(&reference, &x, &mut kit.rng(base + 3))?;
        let other_data = f.generate(&other, &x, &mut kit.rng(base + 4))?;
        let w = unit_weights(m, &mut kit.rng(base + 5));
        // EM's next iteration: responsibilities that moved a little (±10 %).
        let mut rng = kit.rng(base + 6);
        let nearby: Vec<f64> = w
            .iter()
            .map(|v| v * (0.9 + 0.2 * rng.random::<f64>()))
            .collect();
        let other_w = unit_weights(m, &mut kit.rng(base + 7));
        let (w, nearby, other_w) = (
            to_mass(&w, mass),
            to_mass(&nearby, mass),
            to_mass(&other_w, mass),
        );
        let starts = [
            ("the fit to slightly different weights", &data, &nearby),
            (
                "the fit to data from another component",
                &other_data,
                &other_w,
            ),
        ];
        for (start, data_b, w_b) in starts {
            let mut c = perturbed(f, base + 8)?;
            let s = step::<F>(&mut c, &x, data_b, w_b, &data, &w)?;
            fits += 1;
            reported += usize::from(s.reported);
            let gain = s.after - s.before;
            least_gain = least_gain.min(gain);
            let kept = s.after >= s.before - s.tolerance; // false when either is NaN
            if !kept {
                let objective = if s.reported {
                    "reported objective"
                } else {
                    "weighted log-likelihood"
                };
                failures.push(format!(
                    "data set {set}, started from the parameters of {start}: the fit moved its {objective} from {:.9e} to {:.9e} (a change of {gain:+.2e}; rounding allows −{:.1e})",
                    s.before, s.after, s.tolerance
                ));
            }
        }
    }
    let objective = match reported {
        0 => "weighted log-likelihood".to_string(),
        r if r == fits => "reported objective".to_string(),
        r => format!("objective ({r} of {fits} fits reported one)"),
    };
    if failures.is_empty() {
        Ok(format!(
            "on {DATA_SETS} seeded data sets of m = {m} rows, no fit started from the current parameters lowered its {objective} (smallest gain {least_gain:+.2e}; tolerance 2mε·Σ|terms|, the rounding of the sums)"
        ))
    } else {
        let shown = failures.len().min(3);
        let more = if failures.len() > shown { "; …" } else { "" };
        Err(format!(
            "{} of {fits} fits lowered the objective they maximise — {}{more}. An M-step started from the current parameters must not lower its weighted objective (generalised EM; otherwise an EM iteration can lower the likelihood): check fit (a Newton or IRLS step needs a line search; every relative weight must enter the fit). The objective is the one FitReport reports (taken as the weighted log-likelihood minus a regulariser of the parameters alone), else the weighted log-likelihood",
            failures.len(),
            failures[..shown].join("; ")
        ))
    }
}
