//! The sub-policy family π(a|s,o): its view for the kit, its bad-input table and
//! [`check_sub_policy`] (the sampling checks are in `sampling.rs`).

use nalgebra::DMatrix;
use rand::Rng;
use serde_json::Value;

use super::KitOptions;
use super::bad_input::{
    Args, Method, Probe, ProbeEnv, Reads, feature_probes, probe, weight_probes,
};
use super::compare::{check_output_values, discrete_kl, rows_sum_to_one, rows_vec};
use super::kit::{
    FamilyKit, Kit, begin, family_bad_input, family_basics, perturbed, shape_and_finite, stream,
    training,
};
use super::learned::learned_checks;
use super::sampling::{sampling_continuous, sampling_discrete};
use crate::component::{ComponentContext, FitReport, SampleWeights, SubPolicy};
use crate::conformance::guard::{call, run};
use crate::conformance::report::ConformanceReport;
use crate::conformance::stats::mean_se;
use crate::data::{Action, Actions};
use crate::registry::Registry;
use crate::rng::seeded;
use crate::space::Space;

struct SubPolicyFamily<'a>(&'a Kit<'a>);

/// The draws `samples` as a batch of actions of `space`, or what is wrong with them.
fn actions_from(samples: Vec<Action>, space: &Space) -> Result<Actions, String> {
    match space {
        Space::Discrete { n } => samples
            .into_iter()
            .map(|a| match a {
                Action::Discrete(i) if i < *n => Ok(i),
                other => Err(format!(
                    "sample gave {other:?}; expected a discrete action in 0..{n}"
                )),
            })
            .collect::<Result<Vec<_>, _>>()
            .map(Actions::Discrete),
        Space::Box { low, .. } => {
            let d = low.len();
            let rows = samples
                .into_iter()
                .map(|a| match a {
                    Action::Continuous(v) if v.len() == d && v.iter().all(|x| x.is_finite()) => {
                        Ok(v)
                    }
                    other => Err(format!(
                        "sample gave {other:?}; expected {d} finite numbers"
                    )),
                })
                .collect::<Result<Vec<_>, _>>()?;
            Ok(Actions::from_rows(&rows, d))
        }
    }
}

impl SubPolicyFamily<'_> {
    fn space(&self) -> &Space {
        &self.0.ctx.action_space
    }
}

/// log π(a_t | s_t) for every row, one value a row.
fn log_prob(c: &dyn SubPolicy, x: &DMatrix<f64>, a: &Actions) -> Result<Vec<f64>, String> {
    let lp = call("log_prob", || c.log_prob(x, a))?;
    if lp.len() != x.nrows() {
        return Err(format!(
            "log_prob gave {} values for {} rows; expected {}",
            lp.len(),
            x.nrows(),
            x.nrows()
        ));
    }
    Ok(lp.iter().copied().collect())
}

/// One draw from `c` for every row of `x`.
fn draw(
    c: &dyn SubPolicy,
    x: &DMatrix<f64>,
    space: &Space,
    rng: &mut dyn Rng,
) -> Result<Actions, String> {
    let mut samples = Vec::with_capacity(x.nrows());
    for t in 0..x.nrows() {
        let row = rows_vec(x, t);
        samples.push(call("sample", || c.sample(&row, rng))?);
    }
    actions_from(samples, space)
}

impl FamilyKit for SubPolicyFamily<'_> {
    type C = dyn SubPolicy;
    type Data = Actions;
    const FAMILY: &'static str = "sub_policy";
    const OUTPUT: &'static str = "log_prob";
    const NORMALISATION: (&'static str, &'static str) = (
        "sampling_agrees_with_density",
        "the divergence is estimated from the component's own samples and log_prob, so a density that does not integrate to one (or a sampler that does not draw from it) biases it",
    );

    family_basics!(SubPolicy, build_sub_policy);

    fn primary(c: &dyn SubPolicy, x: &DMatrix<f64>, a: &Actions) -> Result<Vec<f64>, String> {
        log_prob(c, x, a)
    }
    /// Row by row: log π(a_t | s_t), the mean action, and one draw seeded by the row's values (so
    /// a row gives the same outputs wherever it sits in a batch).
    fn outputs(c: &dyn SubPolicy, x: &DMatrix<f64>, a: &Actions) -> Result<Vec<f64>, String> {
        let lp = log_prob(c, x, a)?;
        let mut out = Vec::new();
        for (t, lp) in lp.iter().enumerate() {
            let row = rows_vec(x, t);
            out.push(*lp);
            out.extend(call("mean_action", || c.mean_action(&row))?.to_row());
            let seed = row.iter().fold(0x9e37_79b9_7f4a_7c15u64, |h, v| {
                (h ^ v.to_bits()).wrapping_mul(0x100_0000_01b3)
            });
            let mut rng = seeded(seed, 99);
            out.extend(call("sample", || c.sample(&row, &mut rng))?.to_row());
        }
        Ok(out)
    }
    fn generate(
        &self,
        c: &dyn SubPolicy,
        x: &DMatrix<f64>,
        rng: &mut dyn Rng,
    ) -> Result<Actions, String> {
        draw(c, x, self.space(), rng)
    }
    fn divergence(
        &self,
        r: &dyn SubPolicy,
        f: &dyn SubPolicy,
        x: &DMatrix<f64>,
        rng: &mut dyn Rng,
    ) -> Result<(f64, f64), String> {
        match self.space() {
            Space::Discrete { n: m } => {
                // Exact: enumerate the actions.
                let (lp, lq) = (action_table(r, x, *m)?, action_table(f, x, *m)?);
                Ok((discrete_kl(&lp, &lq), 0.0))
            }
            Space::Box { .. } => {
                // One draw per row: the mean log-ratio and its standard error.
                let a = draw(r, x, self.space(), rng)?;
                let lp = call("log_prob", || r.log_prob(x, &a))?;
                let lq = call("log_prob", || f.log_prob(x, &a))?;
                let ratios: Vec<f64> = lp.iter().zip(lq.iter()).map(|(p, q)| p - q).collect();
                Ok(mean_se(&ratios))
            }
        }
    }
    fn log_likelihood(
        c: &dyn SubPolicy,
        x: &DMatrix<f64>,
        a: &Actions,
    ) -> Result<Vec<f64>, String> {
        log_prob(c, x, a)
    }
    fn valid(&self, c: &dyn SubPolicy, x: &DMatrix<f64>, a: &Actions) -> Result<String, String> {
        let lp = call("log_prob", || c.log_prob(x, a))?;
        check_output_values("log_prob", lp.as_slice())?;
        match self.space() {
            Space::Discrete { n: m } => rows_sum_to_one(&action_table(c, x, *m)?)
                .map(|s| format!("action probabilities: {s}")),
            Space::Box { .. } => Ok("finite log-densities".into()),
        }
    }
    fn evaluate(c: &Self::C, x: &DMatrix<f64>, a: &Actions) -> crate::Result<()> {
        c.log_prob(x, a).map(drop)
    }
    fn call_row(c: &dyn SubPolicy, method: Method, row: &[f64]) -> Option<crate::Result<()>> {
        match method {
            Method::Sample => Some(c.sample(row, &mut seeded(0, 0)).map(drop)),
            Method::MeanAction => Some(c.mean_action(row).map(drop)),
            Method::Evaluate | Method::Fit => None,
        }
    }
    fn probes() -> Vec<Probe<Method, Actions>> {
        let mut table = feature_probes("log_prob", Method::Evaluate, Reads::Batch);
        table.push(probe(
            "log_prob with one action too few",
            Method::Evaluate,
            one_action_too_few,
        ));
        table.push(probe(
            "log_prob with actions of the wrong kind",
            Method::Evaluate,
            actions_of_the_wrong_kind,
        ));
        table.push(probe(
            "log_prob with an action outside the space (or NaN)",
            Method::Evaluate,
            action_outside_the_space,
        ));
        table.extend(feature_probes("sample", Method::Sample, Reads::Row));
        table.extend(feature_probes(
            "mean_action",
            Method::MeanAction,
            Reads::Row,
        ));
        table.extend(feature_probes("fit", Method::Fit, Reads::Batch));
        table.push(probe(
            "fit with an action outside the space (or NaN)",
            Method::Fit,
            action_outside_the_space,
        ));
        table.extend(weight_probes("fit", Method::Fit));
        table
    }
}

/// log π(a | x_t) for every row and every action a < m: `T × m`.
pub(super) fn action_table(
    c: &dyn SubPolicy,
    x: &DMatrix<f64>,
    m: usize,
) -> Result<DMatrix<f64>, String> {
    let n = x.nrows();
    let mut rep = DMatrix::zeros(n * m, x.ncols());
    let mut acts = Vec::with_capacity(n * m);
    for t in 0..n {
        for a in 0..m {
            rep.row_mut(t * m + a).copy_from(&x.row(t));
            acts.push(a);
        }
    }
    let lp = call("log_prob", || c.log_prob(&rep, &Actions::Discrete(acts)))?;
    Ok(DMatrix::from_fn(n, m, |t, a| lp[t * m + a]))
}

/// One action fewer than there are rows.
fn one_action_too_few(a: &mut Args<Actions>, _: &ProbeEnv) -> bool {
    a.data = a.data.slice(0, a.data.len() - 1);
    true
}

/// Continuous actions for a discrete space and discrete ones for a continuous space.
fn actions_of_the_wrong_kind(a: &mut Args<Actions>, _: &ProbeEnv) -> bool {
    a.data = match &a.data {
        Actions::Discrete(v) => {
            Actions::Continuous(DMatrix::from_fn(v.len(), 1, |t, _| v[t] as f64))
        }
        Actions::Continuous(m) => Actions::Discrete(vec![0; m.nrows()]),
    };
    true
}

/// Action 0 outside the space: the discrete action `n` of `Discrete(n)`, or a NaN.
fn action_outside_the_space(a: &mut Args<Actions>, env: &ProbeEnv) -> bool {
    match &mut a.data {
        Actions::Discrete(v) => v[0] = env.discrete_actions.unwrap_or(1),
        Actions::Continuous(m) => m[(0, 0)] = f64::NAN,
    }
    true
}

/// Checks a sub-policy kind with the default [`KitOptions`].
pub fn check_sub_policy(
    registry: &Registry,
    kind: &str,
    params: &Value,
    ctx: &ComponentContext,
) -> ConformanceReport {
    check_sub_policy_with(registry, kind, params, ctx, &KitOptions::default())
}

/// Checks a sub-policy kind.
pub fn check_sub_policy_with(
    registry: &Registry,
    kind: &str,
    params: &Value,
    ctx: &ComponentContext,
    opts: &KitOptions,
) -> ConformanceReport {
    let kit = Kit::new(registry, kind, params, ctx, opts);
    let f = SubPolicyFamily(&kit);
    let (mut report, base) = begin(&f);
    let Some(base) = base else { return report };
    let x = super::random_rows(&ctx.input_space, opts.batch, &mut kit.rng(stream::INPUTS));
    let n = x.nrows();
    let space = ctx.action_space.clone();

    // Actions for the small batch, drawn from the perturbed reference.
    let batch_actions = perturbed(&f, stream::PERTURB)
        .and_then(|c| draw(c.as_ref(), &x, &space, &mut kit.rng(stream::DATA)));
    run(&mut report, "sample_shape", || {
        let a = batch_actions.as_ref().map_err(Clone::clone)?;
        let c = perturbed(&f, stream::PERTURB)?;
        let means: Vec<Action> = (0..n)
            .map(|t| call("mean_action", || c.mean_action(&rows_vec(&x, t))))
            .collect::<Result<_, _>>()?;
        actions_from(means, &space).map_err(|e| e.replace("sample gave", "mean_action gave"))?;
        Ok(format!(
            "sample and mean_action give {} actions of {}",
            a.kind_name(),
            space.describe()
        ))
    });
    let Ok(batch_actions) = batch_actions else {
        report.fail(
            "sampling_agrees_with_density",
            "no valid samples to test (see sample_shape)",
        );
        return report;
    };
    let train = training(&f);

    shape_and_finite(
        &f,
        &mut report,
        base.as_ref(),
        &x,
        &batch_actions,
        &format!("log_prob gives {n} finite values for {n} rows"),
    );

    run(&mut report, "sampling_agrees_with_density", || {
        let c = perturbed(&f, stream::PERTURB)?;
        let mut rng = kit.rng(stream::SAMPLING);
        let mut msgs = Vec::new();
        for t in 0..n.min(3) {
            let row = rows_vec(&x, t);
            let msg = match &space {
                Space::Discrete { n: m } => {
                    sampling_discrete(c.as_ref(), &row, *m, opts.draws, &mut rng)?
                }
                Space::Box { low, .. } => {
                    sampling_continuous(c.as_ref(), &row, low.len(), opts.draws, &mut rng)?
                }
            };
            msgs.push(format!("row {t}: {msg}"));
        }
        Ok(msgs.join("; "))
    });

    run(&mut report, "perturb_breaks_symmetry", || {
        let a = perturbed(&f, stream::PERTURB)?;
        let b = perturbed(&f, stream::PERTURB_OTHER)?;
        if a.parameters().is_empty() {
            return Ok("no parameters: nothing to perturb".into());
        }
        let (pa, pb) = (a.parameters(), b.parameters());
        let oa = SubPolicyFamily::outputs(a.as_ref(), &x, &batch_actions)?;
        let ob = SubPolicyFamily::outputs(b.as_ref(), &x, &batch_actions)?;
        if pa == pb || oa == ob {
            return Err("two copies perturbed with different seeds are identical; EM's initialisation relies on perturb to break the symmetry between options".into());
        }
        Ok("two copies perturbed with different seeds differ".into())
    });

    learned_checks(&f, &mut report, &x, &batch_actions, &train);

    let good = Args {
        x,
        data: batch_actions,
        weights: vec![1.0; n],
    };
    family_bad_input(&f, &mut report, &good);
    report
}
