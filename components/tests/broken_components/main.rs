//! The kit can fail: deliberately broken components, each a real kind with one contract broken,
//! fail the check that guards that contract, with a message that says what was expected — and
//! pass the checks they do not break. The components that break what EM really feeds a fit (one
//! row, zero weights on some rows, the generalised-EM property) and the density behind a
//! recovery failure are in `em_inputs.rs`.

// Test helpers as well as tests may unwrap: a failed unwrap is a failed test (clippy.toml's
// allow-unwrap-in-tests covers only #[test] functions).
#![allow(clippy::unwrap_used)]

use std::sync::atomic::{AtomicU64, Ordering};

use nalgebra::{DMatrix, DVector};
use optinf_components::{LinearGaussian, LogisticTermination, SoftmaxActivation, SoftmaxSubPolicy};
use optinf_framework::component::{
    Activation, ComponentContext, FitReport, Parametric, SampleWeights, SubPolicy, Termination,
};
use optinf_framework::conformance::{
    ConformanceReport, check_activation, check_sub_policy, check_termination, component_context,
};
use optinf_framework::data::{Action, Actions};
use optinf_framework::registry::{Origin, Params, Registry};
use optinf_framework::space::Space;
use optinf_framework::{Error, Result};
use rand::Rng;
use serde_json::{Value, json};

/// Delegates `Parametric` to the wrapped component, reporting the broken kind's name.
macro_rules! parametric_via_inner {
    ($ty:ty, $kind:literal) => {
        impl Parametric for $ty {
            fn kind(&self) -> &str {
                $kind
            }
            fn to_spec(&self) -> Value {
                self.0.to_spec()
            }
            fn parameters(&self) -> Vec<f64> {
                self.0.parameters()
            }
            fn set_parameters(&mut self, p: &[f64]) -> Result<()> {
                self.0.set_parameters(p)
            }
        }
    };
}

mod em_inputs;

// --- A softmax whose rows do not sum to one: it forgets part of the normaliser. -------------

#[derive(Debug)]
struct Unnormalised(Box<dyn Activation>);
parametric_via_inner!(Unnormalised, "unnormalised_softmax");

impl Activation for Unnormalised {
    fn options(&self) -> usize {
        self.0.options()
    }
    fn input_dim(&self) -> usize {
        self.0.input_dim()
    }
    fn log_probs(&self, phi: &DMatrix<f64>) -> Result<DMatrix<f64>> {
        Ok(self.0.log_probs(phi)?.add_scalar(0.3))
    }
    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        targets: &DMatrix<f64>,
        weights: SampleWeights<'_>,
    ) -> Result<FitReport> {
        self.0.fit(phi, targets, weights)
    }
    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        self.0.perturb(rng, scale)
    }
}

// --- A softmax whose fit does nothing (and says it succeeded). -------------------------------

#[derive(Debug)]
struct Lazy(Box<dyn Activation>);
parametric_via_inner!(Lazy, "lazy_softmax");

impl Activation for Lazy {
    fn options(&self) -> usize {
        self.0.options()
    }
    fn input_dim(&self) -> usize {
        self.0.input_dim()
    }
    fn log_probs(&self, phi: &DMatrix<f64>) -> Result<DMatrix<f64>> {
        self.0.log_probs(phi)
    }
    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        targets: &DMatrix<f64>,
        weights: SampleWeights<'_>,
    ) -> Result<FitReport> {
        // Validates everything (a fit with zero weights does), then learns nothing.
        weights.check("lazy", phi.nrows())?;
        let zeros = vec![0.0; phi.nrows()];
        self.0.fit(phi, targets, SampleWeights::new(&zeros))?;
        Ok(FitReport::closed_form())
    }
    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        self.0.perturb(rng, scale)
    }
}

// --- A linear Gaussian that panics on NaN features. ------------------------------------------

#[derive(Debug)]
struct PanicsOnNan(Box<dyn SubPolicy>);
parametric_via_inner!(PanicsOnNan, "panics_on_nan");

fn assert_finite(phi: &DMatrix<f64>) {
    assert!(
        phi.iter().all(|v| !v.is_nan()),
        "NaN reached the dot product"
    );
}

impl SubPolicy for PanicsOnNan {
    fn input_dim(&self) -> usize {
        self.0.input_dim()
    }
    fn log_prob(&self, phi: &DMatrix<f64>, actions: &Actions) -> Result<DVector<f64>> {
        assert_finite(phi);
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
        assert_finite(phi);
        self.0.fit(phi, actions, weights)
    }
    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        self.0.perturb(rng, scale)
    }
}

// --- A linear Gaussian whose sampler draws twice the noise its density describes. -------------

#[derive(Debug)]
struct WideSampler(Box<dyn SubPolicy>);
parametric_via_inner!(WideSampler, "wide_sampler");

impl SubPolicy for WideSampler {
    fn input_dim(&self) -> usize {
        self.0.input_dim()
    }
    fn log_prob(&self, phi: &DMatrix<f64>, actions: &Actions) -> Result<DVector<f64>> {
        self.0.log_prob(phi, actions)
    }
    fn sample(&self, phi_row: &[f64], rng: &mut dyn Rng) -> Result<Action> {
        let (Action::Continuous(a), Action::Continuous(m)) =
            (self.0.sample(phi_row, rng)?, self.0.mean_action(phi_row)?)
        else {
            return Err(Error::input("wide", "continuous only"));
        };
        Ok(Action::Continuous(
            a.iter().zip(&m).map(|(a, m)| m + 2.0 * (a - m)).collect(),
        ))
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

// --- A softmax sub-policy that samples its most probable action a tenth of the time too often.

#[derive(Debug)]
struct GreedySampler(Box<dyn SubPolicy>);
parametric_via_inner!(GreedySampler, "greedy_sampler");

impl SubPolicy for GreedySampler {
    fn input_dim(&self) -> usize {
        self.0.input_dim()
    }
    fn log_prob(&self, phi: &DMatrix<f64>, actions: &Actions) -> Result<DVector<f64>> {
        self.0.log_prob(phi, actions)
    }
    fn sample(&self, phi_row: &[f64], rng: &mut dyn Rng) -> Result<Action> {
        use rand::RngExt;
        if rng.random::<f64>() < 0.1 {
            self.0.mean_action(phi_row)
        } else {
            self.0.sample(phi_row, rng)
        }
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

// --- A logistic termination that measures its L2 term against the raw weights, not the mass,
// --- and one whose perturb ignores the seed (a hidden global counter). -----------------------

#[derive(Debug)]
struct RawWeights(Box<dyn Termination>);
parametric_via_inner!(RawWeights, "raw_weights_logistic");

impl Termination for RawWeights {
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
        // Wrong: the mass is recomputed from the relative weights, so the L2 term's weight
        // against the data depends on the weights' scale (× 1e-3 turns 4000 samples into 4).
        self.0
            .fit(phi, targets, SampleWeights::new(weights.values()))
    }
    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        self.0.perturb(rng, scale)
    }
}

static CALLS: AtomicU64 = AtomicU64::new(0);

#[derive(Debug)]
struct Unseeded(Box<dyn Termination>);
parametric_via_inner!(Unseeded, "unseeded_logistic");

impl Termination for Unseeded {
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
        self.0.fit(phi, targets, weights)
    }
    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        self.0.perturb(rng, scale)?;
        // Wrong: state shared between calls makes two seeded runs differ.
        let k = CALLS.fetch_add(1, Ordering::Relaxed) as f64;
        let mut p = self.0.parameters();
        p[0] += 1e-3 * k;
        self.0.set_parameters(&p)
    }
}

fn registry() -> Registry {
    let mut r = Registry::new();
    optinf_components::register(&mut r).unwrap();
    let mut reg = r.registrar(Origin::built_in("broken-components test"));
    reg.activation(
        "unnormalised_softmax",
        "rows sum to e^0.3",
        |p: &Params<'_>, c: &ComponentContext| {
            Ok(Box::new(Unnormalised(SoftmaxActivation::build(p, c)?)) as Box<dyn Activation>)
        },
    )
    .unwrap();
    reg.activation(
        "lazy_softmax",
        "fit does nothing",
        |p: &Params<'_>, c: &ComponentContext| {
            Ok(Box::new(Lazy(SoftmaxActivation::build(p, c)?)) as Box<dyn Activation>)
        },
    )
    .unwrap();
    reg.sub_policy(
        "panics_on_nan",
        "asserts finite features",
        |p: &Params<'_>, c: &ComponentContext| {
            Ok(Box::new(PanicsOnNan(LinearGaussian::build(p, c)?)) as Box<dyn SubPolicy>)
        },
    )
    .unwrap();
    reg.sub_policy(
        "wide_sampler",
        "samples twice the noise",
        |p: &Params<'_>, c: &ComponentContext| {
            Ok(Box::new(WideSampler(LinearGaussian::build(p, c)?)) as Box<dyn SubPolicy>)
        },
    )
    .unwrap();
    reg.sub_policy(
        "greedy_sampler",
        "over-samples the mode",
        |p: &Params<'_>, c: &ComponentContext| {
            Ok(Box::new(GreedySampler(SoftmaxSubPolicy::build(p, c)?)) as Box<dyn SubPolicy>)
        },
    )
    .unwrap();
    reg.termination(
        "raw_weights_logistic",
        "L2 against raw weights",
        |p: &Params<'_>, c: &ComponentContext| {
            Ok(Box::new(RawWeights(LogisticTermination::build(p, c)?)) as Box<dyn Termination>)
        },
    )
    .unwrap();
    reg.termination(
        "unseeded_logistic",
        "perturb ignores the seed",
        |p: &Params<'_>, c: &ComponentContext| {
            Ok(Box::new(Unseeded(LogisticTermination::build(p, c)?)) as Box<dyn Termination>)
        },
    )
    .unwrap();
    em_inputs::register(&mut reg);
    r
}

fn ctx(input: usize, options: usize, actions: Space) -> ComponentContext {
    component_context(
        Space::boxed(vec![-1.0; input], vec![1.0; input]),
        options,
        actions,
    )
}

/// Asserts that exactly the checks `failing` failed, each message containing its fragments.
fn assert_fails_only(report: &ConformanceReport, failing: &[(&str, &[&str])]) {
    assert!(!report.passed(), "expected failures:\n{report}");
    for (name, fragments) in failing {
        let check = report
            .get(name)
            .unwrap_or_else(|| panic!("check {name} did not run:\n{report}"));
        assert!(!check.passed, "{name} should fail:\n{report}");
        for f in *fragments {
            assert!(
                check.message.contains(f),
                "{name}'s message lacks {f:?}: {}",
                check.message
            );
        }
    }
    for c in &report.checks {
        if !failing.iter().any(|(n, _)| *n == c.name) {
            assert!(c.passed, "{} should pass:\n{report}", c.name);
        }
    }
}

#[test]
fn a_softmax_whose_rows_do_not_sum_to_one_fails_rows_sum_to_one() {
    let report = check_activation(
        &registry(),
        "unnormalised_softmax",
        &json!({}),
        &ctx(3, 3, Space::unbounded(1)),
    );
    // The rows sum to e^0.3 = 1.3499, and a mixture of such parameter vectors is just as
    // unnormalised. (The fit itself is the real softmax's, so recovery passes.)
    let sum = format!("{}", 0.3f64.exp());
    assert_fails_only(
        &report,
        &[
            (
                "rows_sum_to_one",
                &[
                    "row 0 of exp(log_probs) sums to",
                    &sum[..5],
                    "expected 1 (within 1e-9)",
                ],
            ),
            ("damping_mixture", &["sums to", "expected 1"]),
        ],
    );
}

#[test]
fn a_sub_policy_that_panics_on_nan_fails_bad_input() {
    let report = check_sub_policy(
        &registry(),
        "panics_on_nan",
        &json!({}),
        &ctx(3, 2, Space::unbounded(2)),
    );
    assert_fails_only(
        &report,
        &[(
            "bad_input",
            &[
                "log_prob with a NaN feature panicked (NaN reached the dot product, at ",
                "broken_components/main.rs:",
                "); it must return an error instead",
                "fit with a NaN feature panicked",
            ],
        )],
    );
}

#[test]
fn a_fit_that_does_nothing_fails_recovery() {
    let report = check_activation(
        &registry(),
        "lazy_softmax",
        &json!({}),
        &ctx(3, 3, Space::unbounded(1)),
    );
    assert_fails_only(
        &report,
        &[(
            "recovery",
            &["expected at most", "does not recover the parameters"],
        )],
    );
}

#[test]
fn a_sampler_that_disagrees_with_its_density_fails_the_sampling_check() {
    let report = check_sub_policy(
        &registry(),
        "wide_sampler",
        &json!({}),
        &ctx(3, 2, Space::unbounded(2)),
    );
    // Draws have four times the variance the density says: E[(a − μ) ∂ log p] = −4, not −1.
    assert_fails_only(
        &report,
        &[(
            "sampling_agrees_with_density",
            &[
                "Stein's identity",
                "expected -1",
                "does not match the density",
            ],
        )],
    );
}

#[test]
fn a_fit_that_depends_on_the_weight_scale_fails_weight_scale() {
    let report = check_termination(
        &registry(),
        "raw_weights_logistic",
        &json!({"l2": 1.0}),
        &ctx(3, 2, Space::unbounded(1)),
    );
    assert_fails_only(
        &report,
        &[(
            "weight_scale",
            &[
                "(same mass)",
                "expected them within 1e-6 relative",
                "relative weights and the mass only",
            ],
        )],
    );
}

#[test]
fn a_perturb_that_ignores_the_seed_fails_deterministic() {
    let report = check_termination(
        &registry(),
        "unseeded_logistic",
        &json!({}),
        &ctx(3, 2, Space::unbounded(1)),
    );
    let det = report.get("deterministic").expect("ran");
    assert!(!det.passed, "{report}");
    assert!(det.message.contains("two seeded runs"), "{}", det.message);
    assert!(
        det.message.contains("expected identical bits"),
        "{}",
        det.message
    );
}

#[test]
fn a_discrete_sampler_that_disagrees_with_its_probabilities_fails_the_chi_square_test() {
    let report = check_sub_policy(
        &registry(),
        "greedy_sampler",
        &json!({}),
        &ctx(3, 2, Space::discrete(4)),
    );
    let check = report.get("sampling_agrees_with_density").expect("ran");
    assert!(!check.passed, "{report}");
    for f in [
        "χ² =",
        "expected at most",
        "1 − 1e-6 quantile",
        "does not draw from exp(log_prob)",
    ] {
        assert!(check.message.contains(f), "lacks {f:?}: {}", check.message);
    }
}

/// Set in the child process of the test below.
const QUIET_CHILD: &str = "OPTINF_KIT_QUIET_CHILD";

#[test]
fn the_kit_keeps_the_panics_it_catches_off_stderr() {
    if std::env::var_os(QUIET_CHILD).is_some() {
        // In the child: the kit catches and reports the component's panics...
        let report = check_sub_policy(
            &registry(),
            "panics_on_nan",
            &json!({}),
            &ctx(3, 2, Space::unbounded(2)),
        );
        let bad = report.get("bad_input").unwrap();
        assert!(
            bad.message.contains("NaN reached the dot product"),
            "{report}"
        );
        // ... and a panic outside the kit still reaches the hook installed before it.
        let outside = std::panic::catch_unwind(|| panic!("a panic outside the kit"));
        assert!(outside.is_err());
        return;
    }
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "the_kit_keeps_the_panics_it_catches_off_stderr",
            "--exact",
            "--nocapture",
        ])
        .env(QUIET_CHILD, "1")
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "the child failed:\n{stderr}");
    assert!(
        !stderr.contains("NaN reached the dot product"),
        "a panic the kit caught was printed:\n{stderr}"
    );
    assert!(
        stderr.contains("a panic outside the kit"),
        "a panic outside the kit was not printed:\n{stderr}"
    );
}
