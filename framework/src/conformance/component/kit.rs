//! The kit over the three learned families (activation, termination, sub-policy): one trait,
//! [`FamilyKit`], so that the checks every learned component shares are written once; the
//! kit's settings and seeded streams ([`Kit`], [`stream`]); the perturbed reference and its
//! training data; and the steps every family's check function starts with.

use nalgebra::DMatrix;
use rand::{Rng, RngExt};
use serde_json::Value;

use super::KitOptions;
use super::bad_input::{Args, Method, Probe, ProbeEnv, Rows, bad_input};
use super::compare::check_output_values;
use super::learned::learned_checks;
use crate::component::{ComponentContext, FitReport, Parametric, SampleWeights};
use crate::conformance::guard::{call, run};
use crate::conformance::report::ConformanceReport;
use crate::registry::Registry;
use crate::rng::{ChaCha8Rng, seeded};

/// One learned family seen by the kit. (Named apart from [`crate::registry::Family`], the
/// registry's list of families.)
pub(super) trait FamilyKit {
    /// The component trait object, e.g. `dyn Activation`.
    type C: ?Sized + Send + Sync + Parametric;
    /// Targets (activation, termination) or actions (sub-policy) for a batch of rows.
    type Data: Send + Sync + Rows + 'static;

    /// The family as the report's subject names it, e.g. `activation`.
    const FAMILY: &'static str;
    /// The method whose outputs `shape_and_finite` checks, e.g. `log_probs`.
    const OUTPUT: &'static str;
    /// The family's normalisation check, and why its failure biases `recovery` (whose
    /// divergence is computed from the component's own outputs).
    const NORMALISATION: (&'static str, &'static str);

    /// The kit this family runs in.
    fn kit(&self) -> &Kit<'_>;
    /// Builds the kind from `params` with the kit's context.
    fn build(&self, params: &Value) -> Result<Box<Self::C>, String>;
    fn input_dim(c: &Self::C) -> usize;
    /// `options()` for the families that have it (activation).
    fn options(_: &Self::C) -> Option<usize> {
        None
    }
    fn perturb(c: &mut Self::C, rng: &mut dyn Rng, scale: f64) -> crate::Result<()>;
    /// Flattened outputs for the rows `x` (with the matching `data` where outputs need it),
    /// after checking their shape: the values the round-trip and determinism checks compare.
    fn outputs(c: &Self::C, x: &DMatrix<f64>, data: &Self::Data) -> Result<Vec<f64>, String>;
    /// The outputs of [`FamilyKit::OUTPUT`] alone (by default all of [`FamilyKit::outputs`]).
    fn primary(c: &Self::C, x: &DMatrix<f64>, data: &Self::Data) -> Result<Vec<f64>, String> {
        Self::outputs(c, x, data)
    }
    fn fit(
        c: &mut Self::C,
        x: &DMatrix<f64>,
        data: &Self::Data,
        w: SampleWeights<'_>,
    ) -> crate::Result<FitReport>;
    /// Draws data for the rows `x` from the component itself.
    fn generate(
        &self,
        c: &Self::C,
        x: &DMatrix<f64>,
        rng: &mut dyn Rng,
    ) -> Result<Self::Data, String>;
    /// E_x KL(reference ‖ fitted) on the rows `x`, and its Monte Carlo standard error (0 when
    /// computed exactly).
    fn divergence(
        &self,
        reference: &Self::C,
        fitted: &Self::C,
        x: &DMatrix<f64>,
        rng: &mut dyn Rng,
    ) -> Result<(f64, f64), String>;
    /// The log-likelihood ℓ_t of each row's data (the term the fit's weighted objective sums:
    /// Σ_o y_t(o) log π(o|s_t), y_t log β(s_t) + (1 − y_t) log(1 − β(s_t)), log π(a_t|s_t)).
    fn log_likelihood(c: &Self::C, x: &DMatrix<f64>, data: &Self::Data)
    -> Result<Vec<f64>, String>;
    /// The family's validity check of outputs (rows sum to one, probabilities in [0, 1], ...).
    fn valid(&self, c: &Self::C, x: &DMatrix<f64>, data: &Self::Data) -> Result<String, String>;
    /// The family's bad-input table: every probe's call must return `Err`.
    fn probes() -> Vec<Probe<Method, Self::Data>>;
    /// The output method [`FamilyKit::OUTPUT`] itself, its outputs dropped (for the probes).
    fn evaluate(c: &Self::C, x: &DMatrix<f64>, data: &Self::Data) -> crate::Result<()>;
    /// `sample` or `mean_action` of one feature row, for the families that have them.
    fn call_row(c: &Self::C, method: Method, row: &[f64]) -> Option<crate::Result<()>> {
        let _ = (c, method, row);
        None
    }

    fn kind_of(c: &Self::C) -> String {
        c.kind().to_string()
    }
    fn to_spec(c: &Self::C) -> Value {
        c.to_spec()
    }
    fn parameters(c: &Self::C) -> Vec<f64> {
        c.parameters()
    }
    fn set_parameters(c: &mut Self::C, p: &[f64]) -> crate::Result<()> {
        c.set_parameters(p)
    }
}

/// The items of a [`FamilyKit`] impl that differ between the families only by the component
/// trait `$tr` and the registry's builder `$build`: `kit`, `build`, `input_dim`, `perturb` and
/// `fit`.
macro_rules! family_basics {
    ($tr:ident, $build:ident) => {
        fn kit(&self) -> &Kit<'_> {
            self.0
        }
        fn build(&self, params: &Value) -> Result<Box<dyn $tr>, String> {
            call("the factory", || {
                self.0.registry.$build(self.0.kind, params, self.0.ctx)
            })
        }
        fn input_dim(c: &dyn $tr) -> usize {
            c.input_dim()
        }
        fn perturb(
            c: &mut (dyn $tr + 'static),
            rng: &mut dyn Rng,
            scale: f64,
        ) -> crate::Result<()> {
            c.perturb(rng, scale)
        }
        fn fit(
            c: &mut (dyn $tr + 'static),
            x: &DMatrix<f64>,
            data: &Self::Data,
            w: SampleWeights<'_>,
        ) -> crate::Result<FitReport> {
            c.fit(x, data, w)
        }
    };
}
pub(super) use family_basics;

/// What one conformance run checks, and how.
pub(super) struct Kit<'a> {
    pub registry: &'a Registry,
    pub kind: &'a str,
    pub params: &'a Value,
    pub ctx: &'a ComponentContext,
    pub opts: &'a KitOptions,
}

impl<'a> Kit<'a> {
    /// A run of the kind `kind` with the sample `params` in the context `ctx`.
    pub fn new(
        registry: &'a Registry,
        kind: &'a str,
        params: &'a Value,
        ctx: &'a ComponentContext,
        opts: &'a KitOptions,
    ) -> Self {
        Kit {
            registry,
            kind,
            params,
            ctx,
            opts,
        }
    }

    /// The kit's random stream `stream` (see [`stream`]).
    pub fn rng(&self, stream: u64) -> ChaCha8Rng {
        seeded(self.opts.seed, stream)
    }
}

/// Stream numbers of the kit's draws.
pub(super) mod stream {
    pub const INPUTS: u64 = 1;
    pub const PERTURB: u64 = 2;
    pub const PERTURB_OTHER: u64 = 3;
    pub const TRAIN: u64 = 4;
    pub const DATA: u64 = 5;
    pub const WEIGHTS: u64 = 6;
    pub const EVAL: u64 = 7;
    pub const SAMPLING: u64 = 8;
    pub const DIVERGENCE: u64 = 9;
    /// The first of the streams of `generalised_em` (16 per data set).
    pub const GENERALISED_EM: u64 = 100;
}

/// The sample spec built and perturbed with the stream `stream`.
pub(super) fn perturbed<F: FamilyKit>(f: &F, stream: u64) -> Result<Box<F::C>, String> {
    let kit = f.kit();
    let mut c = f.build(kit.params)?;
    let mut rng = kit.rng(stream);
    call("perturb", || {
        F::perturb(&mut c, &mut rng, kit.opts.perturb_scale)
    })?;
    Ok(c)
}

/// Relative weights in [0.5, 1.5): non-uniform, none zero.
pub(super) fn unit_weights(n: usize, rng: &mut dyn Rng) -> Vec<f64> {
    (0..n).map(|_| 0.5 + rng.random::<f64>()).collect()
}

/// Training rows, data drawn from the perturbed reference and non-uniform weights.
pub(super) struct Training<D> {
    pub x: DMatrix<f64>,
    pub data: D,
    pub weights: Vec<f64>,
}

/// `samples` rows with data drawn from the reference (perturbed with [`stream::PERTURB`]).
pub(super) fn training<F: FamilyKit>(f: &F) -> Result<Training<F::Data>, String> {
    let kit = f.kit();
    let reference = perturbed(f, stream::PERTURB)?;
    let x = super::random_rows(
        &kit.ctx.input_space,
        kit.opts.samples,
        &mut kit.rng(stream::TRAIN),
    );
    let data = f.generate(&reference, &x, &mut kit.rng(stream::DATA))?;
    let weights = unit_weights(x.nrows(), &mut kit.rng(stream::WEIGHTS));
    Ok(Training { x, data, weights })
}

/// The training data, or why there are none.
pub(super) fn need<D>(train: &Result<Training<D>, String>) -> Result<&Training<D>, String> {
    train
        .as_ref()
        .map_err(|e| format!("could not draw training data from the component: {e}"))
}

/// A copy perturbed with [`stream::PERTURB_OTHER`], fitted to the training data.
pub(super) fn fitted<F: FamilyKit>(f: &F, train: &Training<F::Data>) -> Result<Box<F::C>, String> {
    let mut c = perturbed(f, stream::PERTURB_OTHER)?;
    call("fit", || {
        F::fit(
            &mut c,
            &train.x,
            &train.data,
            SampleWeights::new(&train.weights),
        )
    })?;
    Ok(c)
}

/// Records `builds` for the factory's answer: the object, or `None` (and nothing else runs).
pub(super) fn built<T>(report: &mut ConformanceReport, built: Result<T, String>) -> Option<T> {
    match built {
        Ok(c) => {
            report.pass("builds", "the factory builds the sample spec");
            Some(c)
        }
        Err(e) => {
            report.fail(
                "builds",
                format!("the factory refused the sample spec: {e}"),
            );
            None
        }
    }
}

/// Records `kind_name` and `dimensions`.
pub(super) fn kind_and_dims(
    report: &mut ConformanceReport,
    kind: &str,
    found_kind: &str,
    input_dim: usize,
    ctx_dim: usize,
    extra: Option<(usize, usize)>,
) {
    report.record(
        "kind_name",
        if found_kind == kind {
            Ok(format!("kind() is `{kind}`"))
        } else {
            Err(format!(
                "kind() is `{found_kind}` but the kind is registered as `{kind}`; a saved model writes kind() as \"type\" and could not be read back"
            ))
        },
    );
    let mut problems = Vec::new();
    if input_dim != ctx_dim {
        problems.push(format!(
            "input_dim() is {input_dim} but the input node has width {ctx_dim}"
        ));
    }
    if let Some((options, k)) = extra
        && options != k
    {
        problems.push(format!("options() is {options} but the model has K = {k}"));
    }
    report.record(
        "dimensions",
        if problems.is_empty() {
            Ok(format!(
                "input_dim() = {input_dim}{}",
                extra.map_or(String::new(), |(o, _)| format!(", options() = {o}"))
            ))
        } else {
            Err(problems.join("; "))
        },
    );
}

/// A family's report, its subject named; the sample spec built (`builds`, `kind_name`,
/// `dimensions` recorded). `None` when the factory refused the spec.
pub(super) fn begin<F: FamilyKit>(f: &F) -> (ConformanceReport, Option<Box<F::C>>) {
    let kit = f.kit();
    let mut report = ConformanceReport::new(format!("{} kind `{}`", F::FAMILY, kit.kind));
    let Some(base) = built(&mut report, f.build(kit.params)) else {
        return (report, None);
    };
    kind_and_dims(
        &mut report,
        kit.kind,
        &F::kind_of(&base),
        F::input_dim(&base),
        kit.ctx.input_space.dim(),
        F::options(&base).map(|o| (o, kit.ctx.options)),
    );
    (report, Some(base))
}

/// `shape_and_finite`: the built and the perturbed component give outputs of the documented
/// shape with no NaN or +∞; `passed` describes what was found.
pub(super) fn shape_and_finite<F: FamilyKit>(
    f: &F,
    report: &mut ConformanceReport,
    base: &F::C,
    x: &DMatrix<f64>,
    data: &F::Data,
    passed: &str,
) {
    run(report, "shape_and_finite", || {
        let what = F::OUTPUT;
        check_output_values(
            &format!("{what} of the built component"),
            &F::primary(base, x, data)?,
        )?;
        let c = perturbed(f, stream::PERTURB)?;
        check_output_values(&format!("{what} after perturb"), &F::primary(&c, x, data)?)?;
        Ok(passed.to_string())
    });
}

/// The family's validity check `name` ([`FamilyKit::valid`]) on the built, the perturbed and
/// (when there is training data) the fitted component.
pub(super) fn validity<F: FamilyKit>(
    f: &F,
    report: &mut ConformanceReport,
    name: &str,
    base: &F::C,
    x: &DMatrix<f64>,
    data: &F::Data,
    train: &Result<Training<F::Data>, String>,
) {
    run(report, name, || {
        let mut msgs = vec![format!("built: {}", f.valid(base, x, data)?)];
        let c = perturbed(f, stream::PERTURB)?;
        msgs.push(format!("perturbed: {}", f.valid(&c, x, data)?));
        if let Ok(t) = train {
            let c = fitted(f, t)?;
            msgs.push(format!("fitted: {}", f.valid(&c, x, data)?));
        }
        Ok(msgs.join("; "))
    });
}

/// `bad_input`: the family's probe table ([`FamilyKit::probes`]) from the good arguments
/// `good`, each on a fresh perturbed copy.
pub(super) fn family_bad_input<F: FamilyKit>(
    f: &F,
    report: &mut ConformanceReport,
    good: &Args<F::Data>,
) {
    let ctx = f.kit().ctx;
    let env = ProbeEnv {
        options: ctx.options,
        discrete_actions: ctx.action_space.discrete_size(),
    };
    bad_input(report, &F::probes(), good, &env, |method, a| {
        let mut c = perturbed(f, stream::PERTURB)?;
        Ok(match method {
            Method::Evaluate => F::evaluate(&c, &a.x, &a.data),
            Method::Fit => F::fit(&mut c, &a.x, &a.data, SampleWeights::new(&a.weights)).map(drop),
            Method::Sample | Method::MeanAction => {
                F::call_row(&c, method, &a.row()).ok_or_else(|| {
                    format!(
                        "the kit's probe table calls {method:?}, which a {} lacks",
                        F::FAMILY
                    )
                })?
            }
        })
    });
}

/// Every check of a family fitted to targets (activation, termination): `dummy(n)` gives
/// targets for `n` rows (the outputs do not read them), `validity` names the family's validity
/// check and `shape(n)` describes correct outputs of `n` rows.
pub(super) fn check_target_family<F: FamilyKit>(
    f: &F,
    dummy: impl FnOnce(usize) -> F::Data,
    validity_name: &str,
    shape: impl FnOnce(usize) -> String,
) -> ConformanceReport {
    let (mut report, base) = begin(f);
    let Some(base) = base else { return report };
    let kit = f.kit();
    let x = super::random_rows(
        &kit.ctx.input_space,
        kit.opts.batch,
        &mut kit.rng(stream::INPUTS),
    );
    let n = x.nrows();
    let dummy = dummy(n);
    let train = training(f);

    shape_and_finite(f, &mut report, &base, &x, &dummy, &shape(n));
    validity(f, &mut report, validity_name, &base, &x, &dummy, &train);
    learned_checks(f, &mut report, &x, &dummy, &train);
    let good = Args {
        x,
        data: dummy,
        weights: vec![1.0; n],
    };
    family_bad_input(f, &mut report, &good);
    report
}
