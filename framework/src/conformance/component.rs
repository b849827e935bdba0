//! Conformance checks for component kinds (DESIGN §7): feature maps, activations, terminations
//! and sub-policies, built-in or plugin.
//!
//! Each `check_*` function builds the kind from the registry with a sample spec and a context
//! (the input space the component reads, the number of options, the action space), runs every
//! check and returns a [`ConformanceReport`]; nothing panics out of it — a component that panics
//! fails the check that called it. [`conformance_tests!`](crate::conformance_tests) turns a list
//! of kinds into `#[test]` functions.
//!
//! ```
//! use optinf_framework::conformance::{check_termination, component_context};
//! use optinf_framework::registry::{Origin, Registry};
//! use optinf_framework::Space;
//! let registry = Registry::new(); // a real test registers its kinds first
//! let ctx = component_context(Space::boxed(vec![-1.0], vec![1.0]), 2, Space::unbounded(1));
//! let report = check_termination(&registry, "logistic", &serde_json::json!({}), &ctx);
//! assert!(!report.passed()); // unknown kind: the `builds` check fails and says why
//! assert!(report.get("builds").unwrap().message.contains("unknown termination kind"));
//! ```
//!
//! # The checks
//! | check | families | passes when |
//! |---|---|---|
//! | `builds` | all | the factory accepts the sample spec (if not, nothing else runs) |
//! | `kind_name` | all | `kind()` is the registered name (a saved model writes it as `"type"`) |
//! | `dimensions` | all | `input_dim()` is the context's input width (and `options()` is K) |
//! | `shape_and_finite` | all | outputs have the documented shape and no NaN or +∞ (a log-probability may be −∞) |
//! | `rows_sum_to_one` | activation | Σ_o π(o\|s) = 1 within 1e-9 on every row, before and after perturbing and fitting |
//! | `probabilities_in_unit_interval` | termination | every β(s) lies in [0, 1] |
//! | `outputs_in_declared_space` | feature map | for inputs inside the input space, outputs lie in the declared output space |
//! | `sample_shape` | sub-policy | `sample` and `mean_action` give actions of the action space |
//! | `sampling_agrees_with_density` | sub-policy | discrete: Pearson χ² of draws against `exp(log_prob)` below the 1 − 1e-6 quantile, probabilities sum to 1, `mean_action` is the most probable action; continuous: sample mean equals `mean_action`, Stein's identities E[∇ log p] = 0 and E[(a − μ)_j ∂_k log p] = −δ_jk hold, and the density integrates to 1 (importance sampling), each within 5 standard errors |
//! | `batch_consistency` | all | a batch gives the same outputs as its rows one at a time (relative 1e-9) |
//! | `spec_round_trip` | all | build → perturb → fit → `to_spec` → JSON text → build gives bit-identical outputs and parameters |
//! | `parameters_round_trip` | learned | `set_parameters(parameters())` changes no output bit; a vector of the wrong length is an error |
//! | `damping_mixture` | learned | the convex mixture ½ p_fresh + ½ p_fitted is accepted and gives valid outputs |
//! | `zero_weights` | learned | a fit with every weight zero returns `Ok` and changes no parameter and no output bit |
//! | `weight_scale` | learned | multiplying every relative weight by 10³ or 10⁻³ (same mass) changes no output by more than 1e-6 relative |
//! | `recovery` | learned | fitting a fresh copy to N samples drawn from a perturbed reference gives E_x KL(ref ‖ fit) ≤ (p + 5√(2p)) / (2N) (p = `parameters().len()`; plus 5 standard errors when the KL is estimated by sampling) |
//! | `deterministic` | all | two seeded runs (perturb, fit, sample) give bit-identical results |
//! | `perturb_breaks_symmetry` | sub-policy | two copies perturbed with different seeds differ (unless there are no parameters) |
//! | `bad_input` | all | NaN features, a wrong width and an empty batch (and wrong targets, weights or actions) give `Err`, not a panic and not `Ok` |
//! | `send_sync` | all | the object moves to another thread and gives the same outputs there |
//!
//! `Send + Sync` itself is guaranteed statically: every component trait has `Send + Sync` as a
//! supertrait, so no object that is not both can be built. The macro's `send_sync` entry checks a
//! concrete type at compile time as well.
//!
//! # Thresholds
//! Every statistical check uses a fixed seed and a threshold derived from its sample size and a
//! fixed significance (5 standard errors, or the χ² quantile at 1e-6; see [`super::stats`]), so a
//! correct component fails with probability of order 1e-6 and a given seed always gives the same
//! verdict. The recovery bound is the asymptotic distribution of a maximum-likelihood fit:
//! 2N · E_x KL(p_true ‖ p_fit) → χ²_p. Inputs are drawn from the context's input space:
//! uniform in a bounded box, standard normal (shifted) on unbounded sides, uniform over a
//! discrete space.

use std::any::Any;
use std::panic::{AssertUnwindSafe, catch_unwind};

use nalgebra::{DMatrix, DVector};
use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};
use serde_json::Value;

use super::report::ConformanceReport;
use super::stats::{Z, chi_square_quantile, kl_bound, mean_se, pearson_chi_square};
use crate::component::{
    Activation, ComponentContext, FeatureContext, FeatureMap, SampleWeights, SubPolicy, Termination,
};
use crate::data::{Action, Actions};
use crate::policy::sample_index;
use crate::registry::Registry;
use crate::rng::seeded;
use crate::space::Space;

/// Settings of a conformance run.
#[derive(Debug, Clone, PartialEq)]
pub struct KitOptions {
    /// Seed of every random draw of the kit.
    pub seed: u64,
    /// Training samples N for the fits (recovery, weight checks).
    pub samples: usize,
    /// Evaluation rows for the recovery divergence.
    pub eval_samples: usize,
    /// Draws per feature row for the sampling checks.
    pub draws: usize,
    /// Rows of the small batches used by the shape, round-trip and bad-input checks.
    pub batch: usize,
    /// Scale passed to `perturb` to make the reference component non-trivial.
    pub perturb_scale: f64,
}

impl Default for KitOptions {
    fn default() -> Self {
        KitOptions {
            seed: 2016,
            samples: 4000,
            eval_samples: 20_000,
            draws: 20_000,
            batch: 32,
            perturb_scale: 1.0,
        }
    }
}

/// A component context for the kit: the component reads rows of `input_space`, the model has
/// `options` options and actions in `action_space`.
pub fn component_context(
    input_space: Space,
    options: usize,
    action_space: Space,
) -> ComponentContext {
    ComponentContext {
        place: "conformance".into(),
        options,
        option: Some(0),
        input_node: "input".into(),
        input_space,
        action_space,
    }
}

/// A feature-map context for the kit: the node reads rows of `input_space`.
pub fn feature_context(input_space: Space) -> FeatureContext {
    FeatureContext {
        place: "features.conformance".into(),
        input_node: "input".into(),
        input_space,
    }
}

/// Compiles only for `Send + Sync` types (the macro's static check).
pub fn assert_send_sync<T: Send + Sync + ?Sized>() {}

// ---------------------------------------------------------------------------------------------
// Helpers.

fn panic_message(payload: Box<dyn Any + Send>) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "a non-string panic payload".into()
    }
}

/// Runs `f`, turning a panic into `Err("panicked: ...")`.
fn guard<T>(what: &str, f: impl FnOnce() -> T) -> Result<T, String> {
    catch_unwind(AssertUnwindSafe(f)).map_err(|p| {
        format!(
            "{what} panicked ({}); it must return an error instead",
            panic_message(p)
        )
    })
}

/// Runs a fallible call under [`guard`], flattening its error.
fn call<T>(what: &str, f: impl FnOnce() -> crate::Result<T>) -> Result<T, String> {
    guard(what, f)?.map_err(|e| format!("{what} failed: {e}"))
}

/// Runs a check body, turning a panic anywhere in it into a failure.
fn run(report: &mut ConformanceReport, name: &str, f: impl FnOnce() -> Result<String, String>) {
    let outcome = match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(p) => Err(format!("the check panicked: {}", panic_message(p))),
    };
    report.record(name, outcome);
}

/// Rows drawn from a space: uniform in a bounded box, N(0,1) (shifted) on unbounded sides,
/// uniform over a discrete space.
pub fn random_rows(space: &Space, n: usize, rng: &mut dyn Rng) -> DMatrix<f64> {
    let d = space.dim();
    let mut m = DMatrix::zeros(n, d);
    for t in 0..n {
        for j in 0..d {
            m[(t, j)] = match space {
                Space::Discrete { n } => rng.random_range(0..(*n).max(1)) as f64,
                Space::Box { low, high } => {
                    let (l, h) = (low[j], high[j]);
                    let z: f64 = StandardNormal.sample(rng);
                    match (l.is_finite(), h.is_finite()) {
                        (true, true) => l + rng.random::<f64>() * (h - l),
                        (true, false) => l + z.abs(),
                        (false, true) => h - z.abs(),
                        (false, false) => z,
                    }
                }
            };
        }
    }
    m
}

fn bits_equal(what: &str, a: &[f64], b: &[f64]) -> Result<(), String> {
    if a.len() != b.len() {
        return Err(format!("{what}: {} values vs {}", a.len(), b.len()));
    }
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        if x.to_bits() != y.to_bits() {
            return Err(format!(
                "{what}: value {i} is {x:e} vs {y:e}; expected identical bits"
            ));
        }
    }
    Ok(())
}

fn close(what: &str, a: &[f64], b: &[f64], rel: f64) -> Result<f64, String> {
    if a.len() != b.len() {
        return Err(format!("{what}: {} values vs {}", a.len(), b.len()));
    }
    let mut worst: f64 = 0.0;
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        if x == y {
            continue;
        }
        let diff = (x - y).abs();
        let scale = x.abs().max(y.abs()).max(1.0);
        if diff.is_nan() || diff > rel * scale {
            return Err(format!(
                "{what}: value {i} is {x:e} vs {y:e} (difference {diff:e}); expected them within {rel:e} relative"
            ));
        }
        worst = worst.max(diff / scale);
    }
    Ok(worst)
}

fn row_of(x: &DMatrix<f64>, t: usize) -> DMatrix<f64> {
    x.rows(t, 1).into_owned()
}

fn rows_vec(x: &DMatrix<f64>, t: usize) -> Vec<f64> {
    x.row(t).iter().copied().collect()
}

/// The spec the factory receives when a saved model is read back: `to_spec` through JSON text,
/// without the `type` and graph-link fields the model adds and strips.
fn reloaded_spec(spec: &Value, link: &str) -> Result<Value, String> {
    let Value::Object(_) = spec else {
        return Err(format!(
            "to_spec gave {spec}; it must be a JSON object (the model adds \"type\" and \"{link}\" to it)"
        ));
    };
    let text =
        serde_json::to_string(spec).map_err(|e| format!("to_spec is not serialisable: {e}"))?;
    let mut value: Value = serde_json::from_str(&text)
        .map_err(|e| format!("to_spec's JSON text does not parse: {e}"))?;
    if let Value::Object(o) = &mut value {
        o.remove("type");
        o.remove(link);
    }
    Ok(value)
}

fn unit_weights(n: usize, rng: &mut dyn Rng) -> Vec<f64> {
    (0..n).map(|_| 0.5 + rng.random::<f64>()).collect()
}

// ---------------------------------------------------------------------------------------------
// The learned families behind one interface, so the fit checks are written once.

trait Family {
    type C: ?Sized + Send + Sync;
    /// Targets (activation, termination) or actions (sub-policy) for a batch of rows.
    type Data: Send + Sync;

    fn build(&self, params: &Value) -> Result<Box<Self::C>, String>;
    fn kind_of(c: &Self::C) -> String;
    fn to_spec(c: &Self::C) -> Value;
    fn parameters(c: &Self::C) -> Vec<f64>;
    fn set_parameters(c: &mut Self::C, p: &[f64]) -> crate::Result<()>;
    fn perturb(c: &mut Self::C, rng: &mut dyn Rng, scale: f64) -> crate::Result<()>;
    /// Flattened outputs for the rows `x` (with the matching `data` where outputs need it).
    fn outputs(c: &Self::C, x: &DMatrix<f64>, data: &Self::Data) -> Result<Vec<f64>, String>;
    fn fit(
        c: &mut Self::C,
        x: &DMatrix<f64>,
        data: &Self::Data,
        w: SampleWeights<'_>,
    ) -> crate::Result<()>;
    /// Draws data for the rows `x` from the component itself.
    fn generate(
        &self,
        c: &Self::C,
        x: &DMatrix<f64>,
        rng: &mut dyn Rng,
    ) -> Result<Self::Data, String>;
    /// The data of row `t` alone.
    fn row_data(data: &Self::Data, t: usize) -> Self::Data;
    /// E_x KL(reference ‖ fitted) on the rows `x`, and its Monte Carlo standard error (0 when
    /// computed exactly).
    fn divergence(
        &self,
        reference: &Self::C,
        fitted: &Self::C,
        x: &DMatrix<f64>,
        rng: &mut dyn Rng,
    ) -> Result<(f64, f64), String>;
    /// The family's validity check of outputs (rows sum to one, probabilities in [0, 1], ...).
    fn valid(&self, c: &Self::C, x: &DMatrix<f64>, data: &Self::Data) -> Result<String, String>;
}

struct Kit<'a> {
    registry: &'a Registry,
    kind: &'a str,
    params: &'a Value,
    ctx: &'a ComponentContext,
    opts: &'a KitOptions,
}

impl Kit<'_> {
    fn rng(&self, stream: u64) -> crate::rng::ChaCha8Rng {
        seeded(self.opts.seed, stream)
    }
}

/// Stream numbers of the kit's draws.
mod stream {
    pub const INPUTS: u64 = 1;
    pub const PERTURB: u64 = 2;
    pub const PERTURB_OTHER: u64 = 3;
    pub const TRAIN: u64 = 4;
    pub const DATA: u64 = 5;
    pub const WEIGHTS: u64 = 6;
    pub const EVAL: u64 = 7;
    pub const SAMPLING: u64 = 8;
    pub const DIVERGENCE: u64 = 9;
}

fn perturbed<F: Family>(f: &F, kit: &Kit<'_>, stream: u64) -> Result<Box<F::C>, String> {
    let mut c = f.build(kit.params)?;
    let mut rng = kit.rng(stream);
    call("perturb", || {
        F::perturb(&mut c, &mut rng, kit.opts.perturb_scale)
    })?;
    Ok(c)
}

/// Training rows, data drawn from the perturbed reference and non-uniform weights.
struct Training<D> {
    x: DMatrix<f64>,
    data: D,
    weights: Vec<f64>,
}

fn training<F: Family>(f: &F, kit: &Kit<'_>) -> Result<Training<F::Data>, String> {
    let reference = perturbed(f, kit, stream::PERTURB)?;
    let x = random_rows(
        &kit.ctx.input_space,
        kit.opts.samples,
        &mut kit.rng(stream::TRAIN),
    );
    let data = f.generate(&reference, &x, &mut kit.rng(stream::DATA))?;
    let weights = unit_weights(x.nrows(), &mut kit.rng(stream::WEIGHTS));
    Ok(Training { x, data, weights })
}

fn fitted<F: Family>(f: &F, kit: &Kit<'_>, train: &Training<F::Data>) -> Result<Box<F::C>, String> {
    let mut c = perturbed(f, kit, stream::PERTURB_OTHER)?;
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

fn learned_checks<F: Family>(
    f: &F,
    kit: &Kit<'_>,
    report: &mut ConformanceReport,
    x: &DMatrix<f64>,
    data: &F::Data,
    train: &Result<Training<F::Data>, String>,
) {
    let need = || -> Result<&Training<F::Data>, String> {
        train
            .as_ref()
            .map_err(|e| format!("could not draw training data from the component: {e}"))
    };

    run(report, "batch_consistency", || {
        let c = perturbed(f, kit, stream::PERTURB)?;
        let batch = F::outputs(&c, x, data)?;
        let mut single = Vec::new();
        for t in 0..x.nrows() {
            single.extend(F::outputs(&c, &row_of(x, t), &F::row_data(data, t))?);
        }
        let worst = close("batch vs row-by-row outputs", &batch, &single, 1e-9)?;
        Ok(format!(
            "a batch of {} rows gives its rows' outputs (largest relative difference {worst:.1e} ≤ 1e-9)",
            x.nrows()
        ))
    });

    run(report, "spec_round_trip", || {
        let train = need()?;
        let c = fitted(f, kit, train)?;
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

    run(report, "parameters_round_trip", || {
        let train = need()?;
        let mut c = fitted(f, kit, train)?;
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
        let mut c = fitted(f, kit, train)?;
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
        let mut c = perturbed(f, kit, stream::PERTURB)?;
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
        let mut base = perturbed(f, kit, stream::PERTURB)?;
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
            let mut c = perturbed(f, kit, stream::PERTURB)?;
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

    run(report, "recovery", || {
        let train = need()?;
        let reference = perturbed(f, kit, stream::PERTURB)?;
        let mut c = perturbed(f, kit, stream::PERTURB_OTHER)?;
        let ones = vec![1.0; train.x.nrows()];
        call("fit", || {
            F::fit(&mut c, &train.x, &train.data, SampleWeights::new(&ones))
        })?;
        let eval = random_rows(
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
            Err(format!(
                "fitted to N = {n} samples drawn from a perturbed reference, E_x KL(ref ‖ fit) = {kl:.3e}; expected at most {bound:.3e} = (p + 5√(2p))/(2N) + 5·SE (p = {p}, SE = {se:.1e}): the fit does not recover the parameters that generated the data"
            ))
        }
    });

    run(report, "deterministic", || {
        let train = need()?;
        let a = fitted(f, kit, train)?;
        let b = fitted(f, kit, train)?;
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
        let c = perturbed(f, kit, stream::PERTURB)?;
        let here = F::outputs(&c, x, data)?;
        let there = std::thread::scope(|s| {
            s.spawn(|| F::outputs(&c, x, data))
                .join()
                .map_err(|p| format!("the other thread panicked: {}", panic_message(p)))
        })??;
        bits_equal("outputs computed on another thread", &here, &there)?;
        let moved = std::thread::scope(|s| s.spawn(move || c).join())
            .map_err(|p| format!("moving the object panicked: {}", panic_message(p)))?;
        bits_equal(
            "outputs after moving the object to another thread",
            &here,
            &F::outputs(&moved, x, data)?,
        )?;
        Ok("Send + Sync by the trait bounds; the object gives the same outputs from another thread and after a move".into())
    });
}

/// Bad-input probes: a description and a call that returns `Ok(true)` when it gave an error.
type Probes<'a> = Vec<(&'static str, Box<dyn FnOnce() -> Result<bool, String> + 'a>)>;

/// True when `x` is a number no farther than `tol` from zero.
fn within(x: f64, tol: f64) -> bool {
    x.abs() <= tol
}

/// Runs the probes of `bad_input`: each must return `Err`.
fn bad_input(report: &mut ConformanceReport, probes: Probes<'_>) {
    run(report, "bad_input", || {
        let mut problems = Vec::new();
        let total = probes.len();
        for (what, probe) in probes {
            match guard(what, probe) {
                Ok(Ok(true)) => {}
                Ok(Ok(false)) => problems.push(format!("{what} returned Ok; expected an error")),
                Ok(Err(e)) | Err(e) => problems.push(e),
            }
        }
        if problems.is_empty() {
            Ok(format!(
                "all {total} bad inputs (NaN, wrong width, empty batch, mismatched lengths) give errors"
            ))
        } else {
            Err(problems.join("; "))
        }
    });
}

fn is_err<T>(r: crate::Result<T>) -> Result<bool, String> {
    Ok(r.is_err())
}

fn with_nan(x: &DMatrix<f64>) -> DMatrix<f64> {
    let mut y = x.clone();
    y[(0, 0)] = f64::NAN;
    y
}

fn wider(x: &DMatrix<f64>) -> DMatrix<f64> {
    let mut y = DMatrix::zeros(x.nrows(), x.ncols() + 1);
    y.columns_mut(0, x.ncols()).copy_from(x);
    y
}

fn check_output_values(what: &str, v: &[f64]) -> Result<(), String> {
    if let Some(i) = v.iter().position(|x| x.is_nan() || *x == f64::INFINITY) {
        return Err(format!(
            "{what}: value {i} is {}; expected a finite number (or −∞ for a log of 0)",
            v[i]
        ));
    }
    Ok(())
}

fn kind_and_dims(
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

// ---------------------------------------------------------------------------------------------
// Activations.

struct ActivationFamily<'a>(&'a Kit<'a>);

impl Family for ActivationFamily<'_> {
    type C = dyn Activation;
    type Data = DMatrix<f64>;

    fn build(&self, params: &Value) -> Result<Box<dyn Activation>, String> {
        call("the factory", || {
            self.0
                .registry
                .build_activation(self.0.kind, params, self.0.ctx)
        })
    }
    fn kind_of(c: &dyn Activation) -> String {
        c.kind().to_string()
    }
    fn to_spec(c: &dyn Activation) -> Value {
        c.to_spec()
    }
    fn parameters(c: &dyn Activation) -> Vec<f64> {
        c.parameters()
    }
    fn set_parameters(c: &mut (dyn Activation + 'static), p: &[f64]) -> crate::Result<()> {
        c.set_parameters(p)
    }
    fn perturb(
        c: &mut (dyn Activation + 'static),
        rng: &mut dyn Rng,
        scale: f64,
    ) -> crate::Result<()> {
        c.perturb(rng, scale)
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
    fn fit(
        c: &mut (dyn Activation + 'static),
        x: &DMatrix<f64>,
        y: &DMatrix<f64>,
        w: SampleWeights<'_>,
    ) -> crate::Result<()> {
        c.fit(x, y, w).map(|_| ())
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
    fn row_data(y: &DMatrix<f64>, t: usize) -> DMatrix<f64> {
        row_of(y, t)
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
    fn valid(
        &self,
        c: &dyn Activation,
        x: &DMatrix<f64>,
        _: &DMatrix<f64>,
    ) -> Result<String, String> {
        rows_sum_to_one(&call("log_probs", || c.log_probs(x))?)
    }
}

/// Mean over rows of Σ_o p_o (log p_o − log q_o), from log-probability tables.
fn discrete_kl(log_p: &DMatrix<f64>, log_q: &DMatrix<f64>) -> f64 {
    let mut total = 0.0;
    for t in 0..log_p.nrows() {
        for o in 0..log_p.ncols() {
            let lp = log_p[(t, o)];
            let p = lp.exp();
            if p > 0.0 {
                total += p * (lp - log_q[(t, o)]);
            }
        }
    }
    total / log_p.nrows().max(1) as f64
}

fn rows_sum_to_one(lp: &DMatrix<f64>) -> Result<String, String> {
    let mut worst: f64 = 0.0;
    for t in 0..lp.nrows() {
        let s: f64 = lp.row(t).iter().map(|v| v.exp()).sum();
        let e = (s - 1.0).abs();
        if e.is_nan() || e > 1e-9 {
            return Err(format!(
                "row {t} of exp(log_probs) sums to {s}; expected 1 (within 1e-9)"
            ));
        }
        worst = worst.max(e);
    }
    Ok(format!("every row sums to 1 (largest error {worst:.1e})"))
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
    let kit = Kit {
        registry,
        kind,
        params,
        ctx,
        opts,
    };
    let f = ActivationFamily(&kit);
    let mut report = ConformanceReport::new(format!("activation kind `{kind}`"));
    let base = match f.build(params) {
        Ok(c) => {
            report.pass("builds", "the factory builds the sample spec");
            c
        }
        Err(e) => {
            report.fail(
                "builds",
                format!("the factory refused the sample spec: {e}"),
            );
            return report;
        }
    };
    kind_and_dims(
        &mut report,
        kind,
        base.kind(),
        base.input_dim(),
        ctx.input_space.dim(),
        Some((base.options(), ctx.options)),
    );
    let x = random_rows(&ctx.input_space, opts.batch, &mut kit.rng(stream::INPUTS));
    let k = ctx.options;
    let dummy = DMatrix::from_element(x.nrows(), k, 1.0 / k.max(1) as f64);
    let train = training(&f, &kit);

    run(&mut report, "shape_and_finite", || {
        let fresh = ActivationFamily::outputs(base.as_ref(), &x, &dummy)?;
        check_output_values("log_probs of the built component", &fresh)?;
        let c = perturbed(&f, &kit, stream::PERTURB)?;
        check_output_values(
            "log_probs after perturb",
            &ActivationFamily::outputs(c.as_ref(), &x, &dummy)?,
        )?;
        Ok(format!(
            "log_probs gives a {}×{k} table of finite log-probabilities",
            x.nrows()
        ))
    });
    run(&mut report, "rows_sum_to_one", || {
        let mut msgs = vec![format!("built: {}", f.valid(base.as_ref(), &x, &dummy)?)];
        let c = perturbed(&f, &kit, stream::PERTURB)?;
        msgs.push(format!("perturbed: {}", f.valid(c.as_ref(), &x, &dummy)?));
        if let Ok(t) = &train {
            let c = fitted(&f, &kit, t)?;
            msgs.push(format!("fitted: {}", f.valid(c.as_ref(), &x, &dummy)?));
        }
        Ok(msgs.join("; "))
    });
    learned_checks(&f, &kit, &mut report, &x, &dummy, &train);

    let d = x.ncols();
    let n = x.nrows();
    let fresh = || perturbed(&f, &kit, stream::PERTURB);
    let ones = vec![1.0; n];
    let mut probes: Probes<'_> = Vec::new();
    probes.push((
        "log_probs with a NaN feature",
        Box::new(|| is_err(fresh()?.log_probs(&with_nan(&x)))),
    ));
    probes.push((
        "log_probs with one column too many",
        Box::new(|| is_err(fresh()?.log_probs(&wider(&x)))),
    ));
    probes.push((
        "log_probs of an empty batch",
        Box::new(|| is_err(fresh()?.log_probs(&DMatrix::zeros(0, d)))),
    ));
    probes.push((
        "fit with a NaN feature",
        Box::new(|| is_err(fresh()?.fit(&with_nan(&x), &dummy, SampleWeights::new(&ones)))),
    ));
    probes.push((
        "fit with one column too many",
        Box::new(|| is_err(fresh()?.fit(&wider(&x), &dummy, SampleWeights::new(&ones)))),
    ));
    probes.push((
        "fit on an empty batch",
        Box::new(|| {
            is_err(fresh()?.fit(
                &DMatrix::zeros(0, d),
                &DMatrix::zeros(0, k),
                SampleWeights::new(&[]),
            ))
        }),
    ));
    probes.push((
        "fit with targets of the wrong shape",
        Box::new(|| {
            is_err(fresh()?.fit(
                &x,
                &DMatrix::from_element(n, k + 1, 1.0 / (k + 1) as f64),
                SampleWeights::new(&ones),
            ))
        }),
    ));
    probes.push((
        "fit with a NaN target",
        Box::new(|| {
            let mut y = dummy.clone();
            y[(0, 0)] = f64::NAN;
            is_err(fresh()?.fit(&x, &y, SampleWeights::new(&ones)))
        }),
    ));
    probes.push((
        "fit with one weight too few",
        Box::new(|| is_err(fresh()?.fit(&x, &dummy, SampleWeights::new(&ones[1..])))),
    ));
    probes.push((
        "fit with a negative weight",
        Box::new(|| {
            let mut w = ones.clone();
            w[0] = -1.0;
            is_err(fresh()?.fit(&x, &dummy, SampleWeights::new(&w)))
        }),
    ));
    bad_input(&mut report, probes);
    report
}

// ---------------------------------------------------------------------------------------------
// Terminations.

struct TerminationFamily<'a>(&'a Kit<'a>);

impl Family for TerminationFamily<'_> {
    type C = dyn Termination;
    type Data = Vec<f64>;

    fn build(&self, params: &Value) -> Result<Box<dyn Termination>, String> {
        call("the factory", || {
            self.0
                .registry
                .build_termination(self.0.kind, params, self.0.ctx)
        })
    }
    fn kind_of(c: &dyn Termination) -> String {
        c.kind().to_string()
    }
    fn to_spec(c: &dyn Termination) -> Value {
        c.to_spec()
    }
    fn parameters(c: &dyn Termination) -> Vec<f64> {
        c.parameters()
    }
    fn set_parameters(c: &mut (dyn Termination + 'static), p: &[f64]) -> crate::Result<()> {
        c.set_parameters(p)
    }
    fn perturb(
        c: &mut (dyn Termination + 'static),
        rng: &mut dyn Rng,
        scale: f64,
    ) -> crate::Result<()> {
        c.perturb(rng, scale)
    }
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
    fn fit(
        c: &mut (dyn Termination + 'static),
        x: &DMatrix<f64>,
        y: &Vec<f64>,
        w: SampleWeights<'_>,
    ) -> crate::Result<()> {
        c.fit(x, y, w).map(|_| ())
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
    fn row_data(y: &Vec<f64>, t: usize) -> Vec<f64> {
        vec![y[t]]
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
    let kit = Kit {
        registry,
        kind,
        params,
        ctx,
        opts,
    };
    let f = TerminationFamily(&kit);
    let mut report = ConformanceReport::new(format!("termination kind `{kind}`"));
    let base = match f.build(params) {
        Ok(c) => {
            report.pass("builds", "the factory builds the sample spec");
            c
        }
        Err(e) => {
            report.fail(
                "builds",
                format!("the factory refused the sample spec: {e}"),
            );
            return report;
        }
    };
    kind_and_dims(
        &mut report,
        kind,
        base.kind(),
        base.input_dim(),
        ctx.input_space.dim(),
        None,
    );
    let x = random_rows(&ctx.input_space, opts.batch, &mut kit.rng(stream::INPUTS));
    let n = x.nrows();
    let dummy = vec![0.5; n];
    let train = training(&f, &kit);

    run(&mut report, "shape_and_finite", || {
        check_output_values(
            "prob_terminate of the built component",
            &TerminationFamily::outputs(base.as_ref(), &x, &dummy)?,
        )?;
        let c = perturbed(&f, &kit, stream::PERTURB)?;
        check_output_values(
            "prob_terminate after perturb",
            &TerminationFamily::outputs(c.as_ref(), &x, &dummy)?,
        )?;
        Ok(format!(
            "prob_terminate gives {n} finite values for {n} rows"
        ))
    });
    run(&mut report, "probabilities_in_unit_interval", || {
        let mut msgs = vec![format!("built: {}", f.valid(base.as_ref(), &x, &dummy)?)];
        let c = perturbed(&f, &kit, stream::PERTURB)?;
        msgs.push(format!("perturbed: {}", f.valid(c.as_ref(), &x, &dummy)?));
        if let Ok(t) = &train {
            let c = fitted(&f, &kit, t)?;
            msgs.push(format!("fitted: {}", f.valid(c.as_ref(), &x, &dummy)?));
        }
        Ok(msgs.join("; "))
    });
    learned_checks(&f, &kit, &mut report, &x, &dummy, &train);

    let d = x.ncols();
    let fresh = || perturbed(&f, &kit, stream::PERTURB);
    let ones = vec![1.0; n];
    let mut probes: Probes<'_> = Vec::new();
    probes.push((
        "prob_terminate with a NaN feature",
        Box::new(|| is_err(fresh()?.prob_terminate(&with_nan(&x)))),
    ));
    probes.push((
        "prob_terminate with one column too many",
        Box::new(|| is_err(fresh()?.prob_terminate(&wider(&x)))),
    ));
    probes.push((
        "prob_terminate of an empty batch",
        Box::new(|| is_err(fresh()?.prob_terminate(&DMatrix::zeros(0, d)))),
    ));
    probes.push((
        "fit with a NaN feature",
        Box::new(|| is_err(fresh()?.fit(&with_nan(&x), &dummy, SampleWeights::new(&ones)))),
    ));
    probes.push((
        "fit with one column too many",
        Box::new(|| is_err(fresh()?.fit(&wider(&x), &dummy, SampleWeights::new(&ones)))),
    ));
    probes.push((
        "fit on an empty batch",
        Box::new(|| is_err(fresh()?.fit(&DMatrix::zeros(0, d), &[], SampleWeights::new(&[])))),
    ));
    probes.push((
        "fit with one target too few",
        Box::new(|| is_err(fresh()?.fit(&x, &dummy[1..], SampleWeights::new(&ones)))),
    ));
    probes.push((
        "fit with a target of 1.5",
        Box::new(|| {
            let mut y = dummy.clone();
            y[0] = 1.5;
            is_err(fresh()?.fit(&x, &y, SampleWeights::new(&ones)))
        }),
    ));
    probes.push((
        "fit with one weight too few",
        Box::new(|| is_err(fresh()?.fit(&x, &dummy, SampleWeights::new(&ones[1..])))),
    ));
    probes.push((
        "fit with a NaN weight",
        Box::new(|| {
            let mut w = ones.clone();
            w[0] = f64::NAN;
            is_err(fresh()?.fit(&x, &dummy, SampleWeights::new(&w)))
        }),
    ));
    bad_input(&mut report, probes);
    report
}

// ---------------------------------------------------------------------------------------------
// Sub-policies.

struct SubPolicyFamily<'a>(&'a Kit<'a>);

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

impl Family for SubPolicyFamily<'_> {
    type C = dyn SubPolicy;
    type Data = Actions;

    fn build(&self, params: &Value) -> Result<Box<dyn SubPolicy>, String> {
        call("the factory", || {
            self.0
                .registry
                .build_sub_policy(self.0.kind, params, self.0.ctx)
        })
    }
    fn kind_of(c: &dyn SubPolicy) -> String {
        c.kind().to_string()
    }
    fn to_spec(c: &dyn SubPolicy) -> Value {
        c.to_spec()
    }
    fn parameters(c: &dyn SubPolicy) -> Vec<f64> {
        c.parameters()
    }
    fn set_parameters(c: &mut (dyn SubPolicy + 'static), p: &[f64]) -> crate::Result<()> {
        c.set_parameters(p)
    }
    fn perturb(
        c: &mut (dyn SubPolicy + 'static),
        rng: &mut dyn Rng,
        scale: f64,
    ) -> crate::Result<()> {
        c.perturb(rng, scale)
    }
    /// Row by row: log π(a_t | s_t), the mean action, and one draw seeded by the row's values (so
    /// a row gives the same outputs wherever it sits in a batch).
    fn outputs(c: &dyn SubPolicy, x: &DMatrix<f64>, a: &Actions) -> Result<Vec<f64>, String> {
        let lp = call("log_prob", || c.log_prob(x, a))?;
        if lp.len() != x.nrows() {
            return Err(format!(
                "log_prob gave {} values for {} rows",
                lp.len(),
                x.nrows()
            ));
        }
        let mut out = Vec::new();
        for t in 0..x.nrows() {
            let row = rows_vec(x, t);
            out.push(lp[t]);
            out.extend(call("mean_action", || c.mean_action(&row))?.to_row());
            let seed = row.iter().fold(0x9e37_79b9_7f4a_7c15u64, |h, v| {
                (h ^ v.to_bits()).wrapping_mul(0x100_0000_01b3)
            });
            let mut rng = seeded(seed, 99);
            out.extend(call("sample", || c.sample(&row, &mut rng))?.to_row());
        }
        Ok(out)
    }
    fn fit(
        c: &mut (dyn SubPolicy + 'static),
        x: &DMatrix<f64>,
        a: &Actions,
        w: SampleWeights<'_>,
    ) -> crate::Result<()> {
        c.fit(x, a, w).map(|_| ())
    }
    fn generate(
        &self,
        c: &dyn SubPolicy,
        x: &DMatrix<f64>,
        rng: &mut dyn Rng,
    ) -> Result<Actions, String> {
        draw(c, x, self.space(), rng)
    }
    fn row_data(a: &Actions, t: usize) -> Actions {
        a.slice(t, 1)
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
    fn valid(&self, c: &dyn SubPolicy, x: &DMatrix<f64>, a: &Actions) -> Result<String, String> {
        let lp = call("log_prob", || c.log_prob(x, a))?;
        check_output_values("log_prob", lp.as_slice())?;
        match self.space() {
            Space::Discrete { n: m } => rows_sum_to_one(&action_table(c, x, *m)?)
                .map(|s| format!("action probabilities: {s}")),
            Space::Box { .. } => Ok("finite log-densities".into()),
        }
    }
}

/// log π(a | x_t) for every row and every action a < m: `T × m`.
fn action_table(c: &dyn SubPolicy, x: &DMatrix<f64>, m: usize) -> Result<DMatrix<f64>, String> {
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
    let kit = Kit {
        registry,
        kind,
        params,
        ctx,
        opts,
    };
    let f = SubPolicyFamily(&kit);
    let mut report = ConformanceReport::new(format!("sub_policy kind `{kind}`"));
    let base = match f.build(params) {
        Ok(c) => {
            report.pass("builds", "the factory builds the sample spec");
            c
        }
        Err(e) => {
            report.fail(
                "builds",
                format!("the factory refused the sample spec: {e}"),
            );
            return report;
        }
    };
    kind_and_dims(
        &mut report,
        kind,
        base.kind(),
        base.input_dim(),
        ctx.input_space.dim(),
        None,
    );
    let x = random_rows(&ctx.input_space, opts.batch, &mut kit.rng(stream::INPUTS));
    let n = x.nrows();
    let space = ctx.action_space.clone();

    // Actions for the small batch, drawn from the perturbed reference.
    let batch_actions = perturbed(&f, &kit, stream::PERTURB)
        .and_then(|c| draw(c.as_ref(), &x, &space, &mut kit.rng(stream::DATA)));
    run(&mut report, "sample_shape", || {
        let a = batch_actions.as_ref().map_err(Clone::clone)?;
        let c = perturbed(&f, &kit, stream::PERTURB)?;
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
    let train = training(&f, &kit);

    run(&mut report, "shape_and_finite", || {
        let lp = call("log_prob", || base.log_prob(&x, &batch_actions))?;
        if lp.len() != n {
            return Err(format!(
                "log_prob gave {} values for {n} rows; expected {n}",
                lp.len()
            ));
        }
        check_output_values("log_prob of the built component", lp.as_slice())?;
        let c = perturbed(&f, &kit, stream::PERTURB)?;
        check_output_values(
            "log_prob after perturb",
            call("log_prob", || c.log_prob(&x, &batch_actions))?.as_slice(),
        )?;
        Ok(format!("log_prob gives {n} finite values for {n} rows"))
    });

    run(&mut report, "sampling_agrees_with_density", || {
        let c = perturbed(&f, &kit, stream::PERTURB)?;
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
        let a = perturbed(&f, &kit, stream::PERTURB)?;
        let b = perturbed(&f, &kit, stream::PERTURB_OTHER)?;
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

    learned_checks(&f, &kit, &mut report, &x, &batch_actions, &train);

    let d = x.ncols();
    let fresh = || perturbed(&f, &kit, stream::PERTURB);
    let ones = vec![1.0; n];
    let row = rows_vec(&x, 0);
    let a = &batch_actions;
    let wrong_actions = match a {
        Actions::Discrete(v) => {
            Actions::Continuous(DMatrix::from_fn(v.len(), 1, |t, _| v[t] as f64))
        }
        Actions::Continuous(m) => Actions::Discrete(vec![0; m.nrows()]),
    };
    let bad_action = match a {
        Actions::Discrete(v) => {
            let m = space.discrete_size().unwrap_or(1);
            let mut v = v.clone();
            v[0] = m;
            Actions::Discrete(v)
        }
        Actions::Continuous(m) => {
            let mut m = m.clone();
            m[(0, 0)] = f64::NAN;
            Actions::Continuous(m)
        }
    };
    let mut probes: Probes<'_> = Vec::new();
    probes.push((
        "log_prob with a NaN feature",
        Box::new(|| is_err(fresh()?.log_prob(&with_nan(&x), a))),
    ));
    probes.push((
        "log_prob with one column too many",
        Box::new(|| is_err(fresh()?.log_prob(&wider(&x), a))),
    ));
    probes.push((
        "log_prob of an empty batch",
        Box::new(|| is_err(fresh()?.log_prob(&DMatrix::zeros(0, d), &a.slice(0, 0)))),
    ));
    probes.push((
        "log_prob with one action too few",
        Box::new(|| is_err(fresh()?.log_prob(&x, &a.slice(0, n - 1)))),
    ));
    probes.push((
        "log_prob with actions of the wrong kind",
        Box::new(|| is_err(fresh()?.log_prob(&x, &wrong_actions))),
    ));
    probes.push((
        "log_prob with an action outside the space (or NaN)",
        Box::new(|| is_err(fresh()?.log_prob(&x, &bad_action))),
    ));
    probes.push((
        "sample with a NaN feature",
        Box::new(|| {
            let mut r = row.clone();
            r[0] = f64::NAN;
            is_err(fresh()?.sample(&r, &mut seeded(0, 0)))
        }),
    ));
    probes.push((
        "sample with one feature too many",
        Box::new(|| {
            let mut r = row.clone();
            r.push(0.0);
            is_err(fresh()?.sample(&r, &mut seeded(0, 0)))
        }),
    ));
    probes.push((
        "mean_action with a NaN feature",
        Box::new(|| {
            let mut r = row.clone();
            r[0] = f64::NAN;
            is_err(fresh()?.mean_action(&r))
        }),
    ));
    probes.push((
        "mean_action with one feature too few",
        Box::new(|| is_err(fresh()?.mean_action(&row[..row.len() - 1]))),
    ));
    probes.push((
        "fit with a NaN feature",
        Box::new(|| is_err(fresh()?.fit(&with_nan(&x), a, SampleWeights::new(&ones)))),
    ));
    probes.push((
        "fit with one column too many",
        Box::new(|| is_err(fresh()?.fit(&wider(&x), a, SampleWeights::new(&ones)))),
    ));
    probes.push((
        "fit on an empty batch",
        Box::new(|| {
            is_err(fresh()?.fit(
                &DMatrix::zeros(0, d),
                &a.slice(0, 0),
                SampleWeights::new(&[]),
            ))
        }),
    ));
    probes.push((
        "fit with an action outside the space (or NaN)",
        Box::new(|| is_err(fresh()?.fit(&x, &bad_action, SampleWeights::new(&ones)))),
    ));
    probes.push((
        "fit with one weight too few",
        Box::new(|| is_err(fresh()?.fit(&x, a, SampleWeights::new(&ones[1..])))),
    ));
    probes.push((
        "fit with a negative weight",
        Box::new(|| {
            let mut w = ones.clone();
            w[0] = -1.0;
            is_err(fresh()?.fit(&x, a, SampleWeights::new(&w)))
        }),
    ));
    bad_input(&mut report, probes);
    report
}

fn sampling_discrete(
    c: &dyn SubPolicy,
    row: &[f64],
    m: usize,
    draws: usize,
    rng: &mut dyn Rng,
) -> Result<String, String> {
    let x = DMatrix::from_row_slice(1, row.len(), row);
    let lp = action_table(c, &x, m)?;
    let probs: Vec<f64> = lp.row(0).iter().map(|v| v.exp()).collect();
    let total: f64 = probs.iter().sum();
    if (total - 1.0).abs() > 1e-9 {
        return Err(format!(
            "exp(log_prob) over the {m} actions sums to {total}; expected 1 (within 1e-9)"
        ));
    }
    let mut counts = vec![0usize; m];
    for _ in 0..draws {
        match call("sample", || c.sample(row, rng))? {
            Action::Discrete(a) if a < m => counts[a] += 1,
            other => {
                return Err(format!(
                    "sample gave {other:?}; expected an action in 0..{m}"
                ));
            }
        }
    }
    let mean = match call("mean_action", || c.mean_action(row))? {
        Action::Discrete(a) if a < m => a,
        other => {
            return Err(format!(
                "mean_action gave {other:?}; expected an action in 0..{m}"
            ));
        }
    };
    let best = probs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if probs[mean] < best - 1e-12 {
        return Err(format!(
            "mean_action is {mean} with probability {}, but the most probable action has {best}; expected the most probable action",
            probs[mean]
        ));
    }
    match pearson_chi_square(&counts, &probs, draws) {
        None => Ok(format!(
            "one action carries all the probability and all {draws} draws"
        )),
        Some((x2, df)) => {
            let q = chi_square_quantile(df);
            if x2 <= q {
                Ok(format!(
                    "χ² = {x2:.1} ≤ {q:.1} (df {df}, 1 − 1e-6 quantile) over {draws} draws"
                ))
            } else {
                Err(format!(
                    "{draws} draws have counts {counts:?} against probabilities {probs:.4?}: χ² = {x2:.1}, expected at most {q:.1} (df {df}, 1 − 1e-6 quantile); sample does not draw from exp(log_prob)"
                ))
            }
        }
    }
}

fn sampling_continuous(
    c: &dyn SubPolicy,
    row: &[f64],
    da: usize,
    draws: usize,
    rng: &mut dyn Rng,
) -> Result<String, String> {
    let mut samples = DMatrix::zeros(draws, da);
    for i in 0..draws {
        match call("sample", || c.sample(row, rng))? {
            Action::Continuous(v) if v.len() == da && v.iter().all(|x| x.is_finite()) => {
                for j in 0..da {
                    samples[(i, j)] = v[j];
                }
            }
            other => {
                return Err(format!(
                    "sample gave {other:?}; expected {da} finite numbers"
                ));
            }
        }
    }
    let mu = match call("mean_action", || c.mean_action(row))? {
        Action::Continuous(v) if v.len() == da => v,
        other => return Err(format!("mean_action gave {other:?}; expected {da} numbers")),
    };
    let mut msgs = Vec::new();
    // 1. The sample mean is the mean action.
    let mut sd = vec![0.0; da];
    for j in 0..da {
        let col: Vec<f64> = samples.column(j).iter().copied().collect();
        let (m, se) = mean_se(&col);
        sd[j] = se * (draws as f64).sqrt();
        if (m - mu[j]).abs() > Z * se {
            return Err(format!(
                "dimension {j}: the mean of {draws} draws is {m:.5} but mean_action is {:.5}; expected them within 5 standard errors ({:.2e})",
                mu[j],
                Z * se
            ));
        }
    }
    msgs.push("sample mean = mean_action".to_string());
    // 2. Stein's identities with the score by central differences of log_prob.
    let phi = DMatrix::from_fn(draws * 2 * da, row.len(), |_, j| row[j]);
    let mut acts = DMatrix::zeros(draws * 2 * da, da);
    let h: Vec<f64> = sd.iter().map(|s| 1e-4 * s.max(1e-8)).collect();
    for i in 0..draws {
        for k in 0..da {
            for (s, sign) in [(0, 1.0), (1, -1.0)] {
                let r = (i * da + k) * 2 + s;
                for j in 0..da {
                    acts[(r, j)] = samples[(i, j)];
                }
                acts[(r, k)] += sign * h[k];
            }
        }
    }
    let lp = call("log_prob", || c.log_prob(&phi, &Actions::Continuous(acts)))?;
    let score =
        |i: usize, k: usize| (lp[(i * da + k) * 2] - lp[(i * da + k) * 2 + 1]) / (2.0 * h[k]);
    for k in 0..da {
        let g: Vec<f64> = (0..draws).map(|i| score(i, k)).collect();
        let (m, se) = mean_se(&g);
        if !within(m, Z * se + 1e-6) {
            return Err(format!(
                "E[∂ log p/∂a_{k}] over {draws} draws is {m:.4}; expected 0 within 5 standard errors ({:.2e}): sample does not draw from the density of log_prob",
                Z * se
            ));
        }
        for j in 0..da {
            let v: Vec<f64> = (0..draws)
                .map(|i| (samples[(i, j)] - mu[j]) * score(i, k))
                .collect();
            let (m, se) = mean_se(&v);
            let target = if j == k { -1.0 } else { 0.0 };
            if !within(m - target, Z * se + 1e-6) {
                return Err(format!(
                    "E[(a_{j} − μ_{j}) ∂ log p/∂a_{k}] over {draws} draws is {m:.4}; expected {target} within 5 standard errors ({:.2e}) (Stein's identity): the spread of the samples does not match the density",
                    Z * se
                ));
            }
        }
    }
    msgs.push("Stein's identities hold".to_string());
    // 3. The density integrates to 1: importance sampling from a widened Gaussian fitted to the draws.
    let mean = DVector::from_fn(da, |j, _| samples.column(j).mean());
    let mut cov = DMatrix::zeros(da, da);
    for i in 0..draws {
        let r = samples.row(i).transpose() - &mean;
        cov += &r * r.transpose();
    }
    cov /= draws as f64;
    cov *= 2.25;
    for j in 0..da {
        cov[(j, j)] += 1e-12 * (1.0 + cov[(j, j)]);
    }
    let chol = cov.clone().cholesky().ok_or_else(|| {
        "the draws have a singular covariance; cannot test the density's normalisation".to_string()
    })?;
    let l = chol.l();
    let log_det: f64 = 2.0 * l.diagonal().iter().map(|v| v.ln()).sum::<f64>();
    let mut q_acts = DMatrix::zeros(draws, da);
    let mut log_q = vec![0.0; draws];
    for i in 0..draws {
        let e = DVector::from_fn(da, |_, _| {
            let v: f64 = StandardNormal.sample(rng);
            v
        });
        let a = &mean + &l * &e;
        for j in 0..da {
            q_acts[(i, j)] = a[j];
        }
        log_q[i] =
            -0.5 * (e.norm_squared() + da as f64 * (2.0 * std::f64::consts::PI).ln() + log_det);
    }
    let phi = DMatrix::from_fn(draws, row.len(), |_, j| row[j]);
    let lp = call("log_prob", || {
        c.log_prob(&phi, &Actions::Continuous(q_acts))
    })?;
    let w: Vec<f64> = (0..draws).map(|i| (lp[i] - log_q[i]).exp()).collect();
    let (z, se) = mean_se(&w);
    if !within(z - 1.0, Z * se + 1e-3) {
        return Err(format!(
            "the density integrates to {z:.4} (importance sampling, {draws} draws); expected 1 within 5 standard errors ({:.2e}) + 1e-3",
            Z * se
        ));
    }
    msgs.push(format!("∫ p = {z:.4}"));
    Ok(msgs.join(", "))
}

// ---------------------------------------------------------------------------------------------
// Feature maps.

/// Checks a feature-map kind with the default [`KitOptions`].
pub fn check_feature_map(
    registry: &Registry,
    kind: &str,
    params: &Value,
    ctx: &FeatureContext,
) -> ConformanceReport {
    check_feature_map_with(registry, kind, params, ctx, &KitOptions::default())
}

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
    let base = match build(params) {
        Ok(c) => {
            report.pass("builds", "the factory builds the sample spec");
            c
        }
        Err(e) => {
            report.fail(
                "builds",
                format!("the factory refused the sample spec: {e}"),
            );
            return report;
        }
    };
    kind_and_dims(
        &mut report,
        kind,
        base.kind(),
        base.input_dim(),
        ctx.input_space.dim(),
        None,
    );
    let x = random_rows(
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
    let d = x.ncols();
    let mut probes: Probes<'_> = Vec::new();
    probes.push((
        "transform with a NaN input",
        Box::new(|| is_err(base.transform(&with_nan(&x)))),
    ));
    probes.push((
        "transform with one column too many",
        Box::new(|| is_err(base.transform(&wider(&x)))),
    ));
    probes.push((
        "transform of an empty batch",
        Box::new(|| is_err(base.transform(&DMatrix::zeros(0, d)))),
    ));
    if d > 1 {
        probes.push((
            "transform with one column too few",
            Box::new(|| is_err(base.transform(&x.columns(0, d - 1).into_owned()))),
        ));
    }
    bad_input(&mut report, probes);
    run(&mut report, "send_sync", || {
        let here = transform(base.as_ref(), &x)?;
        let there = std::thread::scope(|s| {
            s.spawn(|| transform(base.as_ref(), &x))
                .join()
                .map_err(|p| format!("the other thread panicked: {}", panic_message(p)))
        })??;
        bits_equal("outputs computed on another thread", &here, &there)?;
        Ok(
            "Send + Sync by the trait bounds; the map gives the same outputs from another thread"
                .into(),
        )
    });
    report
}

/// Generates one `#[test]` per listed kind, each running the conformance kit and failing with the
/// whole report when a check fails. Plugin authors invoke it in a test file:
///
/// ```ignore
/// use optinf_framework::conformance::{component_context, feature_context};
/// use optinf_framework::Space;
/// use serde_json::json;
///
/// fn registry() -> optinf_framework::Registry {
///     let mut r = optinf_framework::Registry::new();
///     my_plugin::register(&mut r).unwrap();
///     r
/// }
///
/// optinf_framework::conformance_tests! {
///     registry = registry();
///     feature_map rbf_conforms("rbf", json!({"centres": 9}), feature_context(Space::boxed(vec![-1.0], vec![1.0])));
///     activation gating_conforms("gating", json!({}), component_context(Space::boxed(vec![-1.0; 3], vec![1.0; 3]), 3, Space::unbounded(1)));
///     termination hazard_conforms("hazard", json!({}), component_context(Space::boxed(vec![-1.0; 3], vec![1.0; 3]), 3, Space::unbounded(1)));
///     sub_policy vonmises_conforms("vonmises", json!({}), component_context(Space::boxed(vec![-1.0; 3], vec![1.0; 3]), 3, Space::unbounded(1)));
///     send_sync types_are_send_sync(my_plugin::Rbf, my_plugin::VonMises);
/// }
/// ```
///
/// Each entry is `family test_name(kind, sample_params_json, context);` with `family` one of
/// `feature_map` (a [`FeatureContext`]), `activation`, `termination`, `sub_policy` (a
/// [`ComponentContext`]), or `send_sync test_name(Type, ...);`, a compile-time check that the
/// concrete types are `Send + Sync`. An optional `options = expr;` after the registry sets the
/// [`KitOptions`] of every entry.
#[macro_export]
macro_rules! conformance_tests {
    (registry = $reg:expr; options = $opts:expr; $($rest:tt)*) => {
        $crate::conformance_tests!(@item [$reg] [$opts] $($rest)*);
    };
    (registry = $reg:expr; $($rest:tt)*) => {
        $crate::conformance_tests!(@item [$reg] [$crate::conformance::KitOptions::default()] $($rest)*);
    };
    (@item [$reg:expr] [$opts:expr]) => {};
    (@item [$reg:expr] [$opts:expr] feature_map $name:ident ($kind:expr, $params:expr, $ctx:expr $(,)?); $($rest:tt)*) => {
        #[test]
        fn $name() {
            let registry = $reg;
            $crate::conformance::check_feature_map_with(&registry, $kind, &$params, &$ctx, &$opts).assert_passed();
        }
        $crate::conformance_tests!(@item [$reg] [$opts] $($rest)*);
    };
    (@item [$reg:expr] [$opts:expr] activation $name:ident ($kind:expr, $params:expr, $ctx:expr $(,)?); $($rest:tt)*) => {
        #[test]
        fn $name() {
            let registry = $reg;
            $crate::conformance::check_activation_with(&registry, $kind, &$params, &$ctx, &$opts).assert_passed();
        }
        $crate::conformance_tests!(@item [$reg] [$opts] $($rest)*);
    };
    (@item [$reg:expr] [$opts:expr] termination $name:ident ($kind:expr, $params:expr, $ctx:expr $(,)?); $($rest:tt)*) => {
        #[test]
        fn $name() {
            let registry = $reg;
            $crate::conformance::check_termination_with(&registry, $kind, &$params, &$ctx, &$opts).assert_passed();
        }
        $crate::conformance_tests!(@item [$reg] [$opts] $($rest)*);
    };
    (@item [$reg:expr] [$opts:expr] sub_policy $name:ident ($kind:expr, $params:expr, $ctx:expr $(,)?); $($rest:tt)*) => {
        #[test]
        fn $name() {
            let registry = $reg;
            $crate::conformance::check_sub_policy_with(&registry, $kind, &$params, &$ctx, &$opts).assert_passed();
        }
        $crate::conformance_tests!(@item [$reg] [$opts] $($rest)*);
    };
    (@item [$reg:expr] [$opts:expr] send_sync $name:ident ($($ty:ty),+ $(,)?); $($rest:tt)*) => {
        #[test]
        fn $name() {
            // Compiles only if every type is Send + Sync.
            $( $crate::conformance::assert_send_sync::<$ty>(); )+
        }
        $crate::conformance_tests!(@item [$reg] [$opts] $($rest)*);
    };
}
