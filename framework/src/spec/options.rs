//! The `"options"` field of a model spec: a number K, or `{"auto": {...}}` for a number chosen
//! from the data (`docs/algorithms.md#auto-options`).

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::MAX_OPTIONS;

/// The number of options of a model spec.
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
#[serde(untagged)]
pub enum OptionCount {
    /// K options.
    Fixed(#[schemars(range(min = 1, max = 1000))] usize),
    /// A number chosen from the data, at most `auto.max`.
    Auto {
        /// How the number is chosen.
        auto: AutoOptions,
    },
}

impl OptionCount {
    /// The number of options a model is built with: K, or the largest number an automatic choice
    /// may give (what the prune-and-merge strategy starts from).
    pub fn max(&self) -> usize {
        match self {
            OptionCount::Fixed(k) => *k,
            OptionCount::Auto { auto } => auto.max,
        }
    }

    /// The automatic choice, if the spec asks for one.
    pub fn auto(&self) -> Option<&AutoOptions> {
        match self {
            OptionCount::Fixed(_) => None,
            OptionCount::Auto { auto } => Some(auto),
        }
    }
}

impl From<usize> for OptionCount {
    fn from(k: usize) -> Self {
        OptionCount::Fixed(k)
    }
}

impl PartialEq<usize> for OptionCount {
    fn eq(&self, other: &usize) -> bool {
        matches!(self, OptionCount::Fixed(k) if k == other)
    }
}

// By hand rather than `untagged`, so that a wrong value is told what the two forms are.
impl<'de> Deserialize<'de> for OptionCount {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error as _;
        let value = Value::deserialize(d)?;
        let wrong = || {
            D::Error::custom(format!(
                "expected a whole number of options from 1 to {MAX_OPTIONS}, or {{\"auto\": {{\"max\": K_max, \"strategy\": \"select\" or \"prune_merge\"}}}}, found {value}"
            ))
        };
        match &value {
            Value::Number(n) => n
                .as_u64()
                .map(|k| OptionCount::Fixed(k as usize))
                .ok_or_else(wrong),
            Value::Object(o) if o.len() == 1 && o.contains_key("auto") => {
                let auto = AutoOptions::deserialize(&o["auto"])
                    .map_err(|e| D::Error::custom(format!("auto: {e}")))?;
                Ok(OptionCount::Auto { auto })
            }
            _ => Err(wrong()),
        }
    }
}

/// How the number of options is chosen from the data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum AutoStrategy {
    /// Fit K = `min` … `max` and choose by a criterion (`docs/algorithms.md#option-selection`).
    #[default]
    Select,
    /// Start EM with `max` options, remove options without posterior mass and merge options that
    /// act alike on the data, continuing EM after each change (`docs/algorithms.md#prune-merge`).
    PruneMerge,
}

/// The criterion of the `select` strategy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum AutoCriterion {
    /// The Bayesian information criterion −2 log p(D) + p ln N (N steps, p free parameters).
    #[default]
    Bic,
    /// Held-out log-likelihood, cross-validated over trajectories: the smallest K within one
    /// standard error of the best.
    HeldOut,
}

/// `"options": {"auto": {...}}`: choose the number of options from the data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AutoOptions {
    /// The most options K_max: an integer ≥ 1 (and ≥ `min`).
    #[schemars(range(min = 1, max = 1000))]
    pub max: usize,
    /// The fewest options: an integer ≥ 1. Default 1.
    #[serde(default = "one")]
    #[schemars(range(min = 1))]
    pub min: usize,
    /// `select` (fit every K, choose by `criterion`) or `prune_merge` (from `max` down).
    /// Default `select`.
    #[serde(default)]
    pub strategy: AutoStrategy,
    /// The criterion of `select`: `bic` or `held_out`. Default `bic`. Both are computed and
    /// reported; this one decides.
    #[serde(default)]
    pub criterion: AutoCriterion,
    /// Cross-validation folds over trajectories for `held_out`: an integer ≥ 2 (at most the
    /// number of trajectories). Default 5.
    #[serde(default = "five")]
    #[schemars(range(min = 2))]
    pub folds: usize,
    /// `prune_merge`: an option whose posterior mass is below this fraction of the steps is
    /// removed, in (0, 1). Default 0.02.
    #[serde(default = "default_prune_mass")]
    #[schemars(range(min = 0.0, max = 1.0))]
    pub prune_mass: f64,
    /// `prune_merge`: two options whose sub-policies and terminations differ on the data by a
    /// symmetric KL divergence below this (nats per step, averaged over the steps either option
    /// explains) are merged: a number ≥ 0. Default 0.05.
    #[serde(default = "default_merge_kl")]
    #[schemars(range(min = 0.0))]
    pub merge_kl: f64,
    /// `prune_merge` in reinforcement learning: an option is removed once its share of the
    /// steps was below `prune_mass` in each of this many iterations in a row since the model
    /// last changed: an integer ≥ 1. Default 1. (Imitation does not read it.)
    #[serde(default = "default_patience")]
    #[schemars(range(min = 1))]
    pub patience: usize,
}

fn one() -> usize {
    1
}
fn five() -> usize {
    5
}
fn default_prune_mass() -> f64 {
    0.02
}
fn default_merge_kl() -> f64 {
    0.05
}
fn default_patience() -> usize {
    1
}

impl AutoOptions {
    /// Automatic selection from `min = 1` to `max` with every other setting at its default.
    pub fn up_to(max: usize, strategy: AutoStrategy) -> Self {
        AutoOptions {
            max,
            min: 1,
            strategy,
            criterion: AutoCriterion::default(),
            folds: five(),
            prune_mass: default_prune_mass(),
            merge_kl: default_merge_kl(),
            patience: default_patience(),
        }
    }

    /// Checks the ranges serde cannot; errors name the field and the fix.
    pub fn validate(&self) -> Result<(), crate::error::SpecError> {
        let bad = |m: String| crate::error::SpecError::invalid("options.auto", m);
        if self.max == 0 || self.max > MAX_OPTIONS {
            return Err(bad(format!(
                "`max` {} must be a whole number from 1 to {MAX_OPTIONS}",
                self.max
            )));
        }
        if self.min == 0 || self.min > self.max {
            return Err(bad(format!(
                "`min` {} must be a whole number from 1 to `max` ({})",
                self.min, self.max
            )));
        }
        if self.folds < 2 {
            return Err(bad(format!(
                "`folds` {} must be at least 2 (default 5)",
                self.folds
            )));
        }
        if !(self.prune_mass > 0.0 && self.prune_mass < 1.0) {
            return Err(bad(format!(
                "`prune_mass` {} must be in (0, 1) (default 0.02)",
                self.prune_mass
            )));
        }
        if self.patience == 0 {
            return Err(bad(
                "`patience` 0 must be a whole number ≥ 1 (default 1: iterations in a row below `prune_mass`)"
                    .into(),
            ));
        }
        if !(self.merge_kl >= 0.0 && self.merge_kl.is_finite()) {
            return Err(bad(format!(
                "`merge_kl` {} must be a finite number ≥ 0 (default 0.05)",
                self.merge_kl
            )));
        }
        Ok(())
    }
}
