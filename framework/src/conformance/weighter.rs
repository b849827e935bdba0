//! Conformance checks for RL weighters: every weighter kind, built-in or plugin, must give finite,
//! non-negative weights of the right lengths, deterministically for a fixed seed, and must refuse
//! bad input with an error, never a panic.
//!
//! | check | what must hold |
//! |---|---|
//! | `builds` | the factory returns a weighter (no error, no panic) |
//! | `weights` | `weights` on the sample batch returns `Ok` (no panic) |
//! | `lengths` | one log-weight vector per trajectory, one entry per step |
//! | `finite` | no NaN and no +∞ log-weight (−∞ is a weight of 0); `posterior_power` finite and > 0; every diagnostic finite |
//! | `second_call` | a second call on the same (possibly stateful) weighter also passes `lengths` and `finite` |
//! | `deterministic` | two weighters fresh from the factory, called with the same seed, give identical results |
//! | `no_rewards_is_an_error` | the batch with its rewards removed gives `Err`, not `Ok` and not a panic |
//!
//! ```no_run
//! # use optinf_framework::{conformance::check_weighter, Dataset, OptionModel, Weighter, Result};
//! # fn make() -> Result<Box<dyn Weighter>> { unimplemented!() }
//! # let (batch, model): (Dataset, optinf_framework::OptionModel) = unimplemented!();
//! let report = check_weighter(&make, &batch, &model, 7);
//! assert!(report.passed(), "{report}");
//! ```

use std::fmt;

use serde_json::Value;

use super::guard::{catch_quietly, caught_message, progress};
use crate::data::{Dataset, Trajectory};
use crate::error::Result;
use crate::registry::{Registry, WeighterContext};
use crate::rng::seeded;
use crate::weighter::ModelView;
use crate::weighter::{RlWeights, Weighter};

/// The RNG stream the kit hands to `weights` (with the caller's seed).
pub const WEIGHTER_STREAM: u64 = 2;

/// The outcome of one check.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WeighterCheck {
    /// The check's name (see the module table).
    pub name: &'static str,
    /// Whether it held.
    pub passed: bool,
    /// What was expected and what happened.
    pub message: String,
}

/// The outcome of every check on one weighter kind.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WeighterReport {
    /// The kind checked (as reported by the weighter, or the name given).
    pub kind: String,
    /// Every check, in order.
    pub checks: Vec<WeighterCheck>,
}

impl WeighterReport {
    /// True when every check passed.
    pub fn passed(&self) -> bool {
        self.checks.iter().all(|c| c.passed)
    }

    /// The checks that failed.
    pub fn failures(&self) -> Vec<&WeighterCheck> {
        self.checks.iter().filter(|c| !c.passed).collect()
    }

    fn push(&mut self, name: &'static str, passed: bool, message: impl Into<String>) {
        self.checks.push(WeighterCheck {
            name,
            passed,
            message: message.into(),
        });
    }
}

impl fmt::Display for WeighterReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "weighter `{}`: {} of {} checks passed",
            self.kind,
            self.checks.iter().filter(|c| c.passed).count(),
            self.checks.len()
        )?;
        for c in &self.checks {
            writeln!(
                f,
                "  [{}] {}: {}",
                if c.passed { "ok" } else { "FAIL" },
                c.name,
                c.message
            )?;
        }
        Ok(())
    }
}

/// Calls `weights` with the kit's seeded RNG, turning a panic into an `Err(String)`.
fn call(
    w: &mut dyn Weighter,
    batch: &Dataset,
    model: &dyn ModelView,
    seed: u64,
) -> std::result::Result<Result<RlWeights>, String> {
    let mut rng = seeded(seed, WEIGHTER_STREAM);
    progress("call", "weights");
    catch_quietly(|| w.weights(batch, model, &mut rng)).map_err(caught_message)
}

/// Lengths check: one vector per trajectory, one entry per step.
fn lengths(w: &RlWeights, batch: &Dataset) -> std::result::Result<(), String> {
    if w.log_weights.len() != batch.len() {
        return Err(format!(
            "{} weight vectors for {} trajectories",
            w.log_weights.len(),
            batch.len()
        ));
    }
    for (i, (v, t)) in w.log_weights.iter().zip(batch.trajectories()).enumerate() {
        if v.len() != t.len() {
            return Err(format!(
                "trajectory {i}: {} weights for {} steps",
                v.len(),
                t.len()
            ));
        }
    }
    Ok(())
}

/// Finiteness check: no NaN or +∞ log-weight, a positive finite power, finite diagnostics.
fn finite(w: &RlWeights) -> std::result::Result<(), String> {
    for (i, v) in w.log_weights.iter().enumerate() {
        if let Some(s) = v.iter().position(|x| x.is_nan() || *x == f64::INFINITY) {
            return Err(format!(
                "trajectory {i}, step {s}: log-weight {} (must be finite, or −∞ for a weight of 0)",
                v[s]
            ));
        }
    }
    if !(w.posterior_power.is_finite() && w.posterior_power > 0.0) {
        return Err(format!(
            "posterior_power = {} (must be finite and > 0)",
            w.posterior_power
        ));
    }
    if let Some((k, v)) = w.diagnostics.iter().find(|(_, v)| !v.is_finite()) {
        return Err(format!("diagnostic `{k}` = {v} (must be finite)"));
    }
    Ok(())
}

/// Identity of two results, −∞ equal to −∞.
fn same(a: &RlWeights, b: &RlWeights) -> bool {
    a == b
}

/// `batch` with the rewards of every trajectory removed.
pub fn without_rewards(batch: &Dataset) -> Result<Dataset> {
    let trajectories = batch
        .trajectories()
        .iter()
        .map(|t| {
            let mut n = Trajectory::new(t.states().clone(), t.actions().clone())?;
            if let Some(f) = t.final_state() {
                n = n.with_final_state(f.to_vec(), t.terminated());
            }
            if let Some(l) = t.latent() {
                n = n.with_latent(l.clone())?;
            }
            Ok(n)
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Dataset::new(
        batch.observation_space().clone(),
        batch.action_space().clone(),
        trajectories,
    )?)
}

/// Runs every check on the weighters made by `make` (called afresh for each check that needs a
/// new one), with a batch that carries rewards and a model of its spaces.
pub fn check_weighter(
    make: &dyn Fn() -> Result<Box<dyn Weighter>>,
    batch: &Dataset,
    model: &dyn ModelView,
    seed: u64,
) -> WeighterReport {
    let mut report = WeighterReport {
        kind: String::from("(unbuilt)"),
        checks: Vec::new(),
    };
    let build = || -> std::result::Result<Box<dyn Weighter>, String> {
        match catch_quietly(make) {
            Ok(Ok(w)) => Ok(w),
            Ok(Err(e)) => Err(format!("the factory failed: {e}")),
            Err(p) => Err(format!("the factory panicked: {}", caught_message(p))),
        }
    };
    let mut first = match build() {
        Ok(w) => {
            report.kind = w.kind().to_string();
            report.push("builds", true, "the factory returned a weighter");
            w
        }
        Err(m) => {
            report.push("builds", false, m);
            return report;
        }
    };
    let weights = match call(first.as_mut(), batch, model, seed) {
        Ok(Ok(w)) => {
            report.push("weights", true, "weights returned Ok");
            Some(w)
        }
        Ok(Err(e)) => {
            report.push(
                "weights",
                false,
                format!("weights failed on a valid batch: {e}"),
            );
            None
        }
        Err(p) => {
            report.push("weights", false, format!("weights panicked: {p}"));
            None
        }
    };
    if let Some(w) = &weights {
        match lengths(w, batch) {
            Ok(()) => report.push("lengths", true, "one log-weight per step per trajectory"),
            Err(m) => report.push("lengths", false, m),
        }
        match finite(w) {
            Ok(()) => report.push("finite", true, "no NaN or +∞; power and diagnostics finite"),
            Err(m) => report.push("finite", false, m),
        }
        match call(first.as_mut(), batch, model, seed) {
            Ok(Ok(w2)) => match lengths(&w2, batch).and_then(|_| finite(&w2)) {
                Ok(()) => report.push("second_call", true, "a second call is valid too"),
                Err(m) => report.push("second_call", false, format!("second call: {m}")),
            },
            Ok(Err(e)) => report.push("second_call", false, format!("second call failed: {e}")),
            Err(p) => report.push("second_call", false, format!("second call panicked: {p}")),
        }
        match build().and_then(|mut w2| match call(w2.as_mut(), batch, model, seed) {
            Ok(Ok(r)) => Ok(r),
            Ok(Err(e)) => Err(format!("failed: {e}")),
            Err(p) => Err(format!("panicked: {p}")),
        }) {
            Ok(r) if same(w, &r) => report.push(
                "deterministic",
                true,
                "a fresh weighter with the same seed gave identical weights",
            ),
            Ok(_) => report.push(
                "deterministic",
                false,
                "a fresh weighter with the same seed gave different weights or diagnostics",
            ),
            Err(m) => report.push("deterministic", false, format!("the repeat run {m}")),
        }
    }
    match without_rewards(batch) {
        Err(e) => report.push(
            "no_rewards_is_an_error",
            false,
            format!("could not strip the rewards of the batch: {e}"),
        ),
        Ok(bare) => match build() {
            Err(m) => report.push("no_rewards_is_an_error", false, m),
            Ok(mut w) => match call(w.as_mut(), &bare, model, seed) {
                Ok(Err(_)) => report.push(
                    "no_rewards_is_an_error",
                    true,
                    "a batch without rewards gave an error",
                ),
                Ok(Ok(_)) => report.push(
                    "no_rewards_is_an_error",
                    false,
                    "a batch without rewards gave weights; it must give an error",
                ),
                Err(p) => report.push(
                    "no_rewards_is_an_error",
                    false,
                    format!("a batch without rewards panicked: {p}"),
                ),
            },
        },
    }
    report
}

/// [`check_weighter`] for a registered kind built from `params` in `ctx`.
pub fn check_registered_weighter(
    registry: &Registry,
    kind: &str,
    params: &Value,
    ctx: &WeighterContext,
    batch: &Dataset,
    model: &dyn ModelView,
    seed: u64,
) -> WeighterReport {
    let make = || registry.build_weighter(kind, params, ctx);
    let mut report = check_weighter(&make, batch, model, seed);
    if report.kind == "(unbuilt)" {
        report.kind = kind.to_string();
    }
    report
}
