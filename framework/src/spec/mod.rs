//! The model spec (README.md, "Specs: composing a model"): the number of options, the feature
//! graph, the components, the initialisation and the EM settings, as JSON.
//!
//! ```json
//! {
//!   "options": 3,
//!   "seed": 7,
//!   "features": {
//!     "angle": {"type": "periodic", "input": "state", "dims": [0]},
//!     "quad":  {"type": "polynomial", "input": "angle", "degree": 2}
//!   },
//!   "activation":  {"type": "softmax", "features": "quad"},
//!   "termination": {"type": "logistic", "features": "quad", "init_prob": 0.5},
//!   "sub_policy":  {"type": "linear_gaussian", "features": "angle"},
//!   "init": {"type": "kmeans"},
//!   "em": {"iterations": 30, "tolerance": 1e-6}
//! }
//! ```
//!
//! `termination` and `sub_policy` are either one object (a template for every option) or a list
//! of K objects (one per option, as a fitted model saves them). A fitted model saves as this same
//! shape with `"format": "optinf-model"`, its spaces and every component's parameters filled in.

use std::collections::BTreeMap;
use std::path::PathBuf;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::error::SpecError;
use crate::space::Space;

mod builder;
mod options;
pub use builder::ModelSpecBuilder;
pub use options::{AutoCriterion, AutoOptions, AutoStrategy, OptionCount};

/// Name of the saved-model file format.
pub const MODEL_FORMAT: &str = "optinf-model";
/// Version of the saved-model format written by this library.
pub const MODEL_VERSION: u32 = 1;
/// The most options a model may have. Every option holds its own termination and sub-policy, so
/// the model's size grows with K; a larger `options` is refused with a spec error when the model
/// is built.
pub const MAX_OPTIONS: usize = 1_000;

/// A model spec, or a saved model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ModelSpec {
    /// `"optinf-model"` in a saved model; absent in a hand-written spec.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub format: Option<String>,
    /// The saved-model format version.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub version: Option<u32>,
    /// Number of options K (at least 1, at most [`MAX_OPTIONS`]), or `{"auto": {...}}` to choose
    /// it from the data ([`AutoOptions`]).
    pub options: OptionCount,
    /// Seed of the initialisation (and of anything else random in fitting).
    #[serde(default)]
    pub seed: u64,
    /// The observation space (taken from the data or the environment when absent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub observation_space: Option<Space>,
    /// The action space (taken from the data or the environment when absent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_space: Option<Space>,
    /// Plugin libraries to load before building.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub plugins: Vec<PathBuf>,
    /// Named feature nodes: `{"type": kind, "input": node or [nodes], ...}`.
    #[serde(default)]
    pub features: BTreeMap<String, Value>,
    /// The activation policy: `{"type": kind, "features": node, ...}`.
    pub activation: Value,
    /// The termination policies: one template object or a list of K objects.
    pub termination: Value,
    /// The sub-policies: one template object or a list of K objects.
    pub sub_policy: Value,
    /// How to initialise before the first E-step.
    #[serde(default)]
    pub init: InitSpec,
    /// EM settings.
    #[serde(default)]
    pub em: EmSpec,
    /// In a saved model: how it was fitted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fitted: Option<Value>,
}

/// How options are initialised before the first E-step. Identical options stay identical under
/// EM, so something must break the symmetry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum InitSpec {
    /// Use the components as built (e.g. a saved model's parameters).
    None,
    /// Fit every sub-policy to all the data (when there is data), then perturb each option's
    /// components with seeded noise of the given scale.
    Perturb {
        /// Noise scale, in each kind's own units (documented per kind).
        #[serde(default = "default_perturb_scale")]
        scale: f64,
    },
    /// k-means on the standardised columns of (φ(s), a) — φ the features of the FIRST sub-policy's
    /// node (`sub_policy[0]`, also when the options' sub-policies read different nodes), a one-hot
    /// for discrete actions — then fit each option's sub-policy, on its own node, to its cluster
    /// (the approach of the paper's toolbox; `docs/algorithms.md#kmeans-init`). Needs data.
    Kmeans {
        /// Lloyd iterations.
        #[serde(default = "default_kmeans_iterations")]
        iterations: usize,
        /// Independent k-means++ restarts; the one with the lowest within-cluster sum is kept.
        #[serde(default = "default_kmeans_restarts")]
        restarts: usize,
    },
}

fn default_perturb_scale() -> f64 {
    0.5
}
fn default_kmeans_iterations() -> usize {
    100
}
fn default_kmeans_restarts() -> usize {
    3
}

impl Default for InitSpec {
    fn default() -> Self {
        InitSpec::Kmeans {
            iterations: default_kmeans_iterations(),
            restarts: default_kmeans_restarts(),
        }
    }
}

/// EM settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EmSpec {
    /// The most M-steps to take.
    #[serde(default = "default_iterations")]
    pub iterations: usize,
    /// Stop when the relative change of the log-likelihood, |ΔL| / max(1, |L|), falls below this.
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// Damping α of each update, π̃ = α π_new + (1 − α) π_old (Sect. 5.2.1); 1 is no damping.
    #[serde(default = "default_damping")]
    pub damping: f64,
    /// An option whose unweighted posterior mass (expected number of steps) is below this keeps
    /// its sub-policy and termination parameters.
    #[serde(default = "default_min_option_mass")]
    pub min_option_mass: f64,
    /// Independent initialisations, each followed by EM; the run with the highest final
    /// log-likelihood is kept (EM finds a local maximum; like `n_init` of a mixture model).
    #[serde(default = "default_restarts")]
    pub restarts: usize,
}

fn default_restarts() -> usize {
    1
}

fn default_iterations() -> usize {
    30
}
fn default_tolerance() -> f64 {
    1e-6
}
fn default_damping() -> f64 {
    1.0
}
fn default_min_option_mass() -> f64 {
    1e-3
}

impl Default for EmSpec {
    fn default() -> Self {
        EmSpec {
            iterations: default_iterations(),
            tolerance: default_tolerance(),
            damping: default_damping(),
            min_option_mass: default_min_option_mass(),
            restarts: default_restarts(),
        }
    }
}

impl EmSpec {
    /// Checks the settings before any work starts.
    pub fn validate(&self) -> Result<(), SpecError> {
        if !(self.tolerance >= 0.0 && self.tolerance.is_finite()) {
            return Err(SpecError::invalid(
                "em.tolerance",
                format!("{} must be a finite number ≥ 0", self.tolerance),
            ));
        }
        if !(self.damping > 0.0 && self.damping <= 1.0) {
            return Err(SpecError::invalid(
                "em.damping",
                format!(
                    "{} must be in (0, 1]; 1 means no damping, the paper uses 0.1 in its discrete experiments",
                    self.damping
                ),
            ));
        }
        if self.restarts == 0 {
            return Err(SpecError::invalid(
                "em.restarts",
                "must be at least 1 (1: a single initialisation)",
            ));
        }
        if !(self.min_option_mass >= 0.0 && self.min_option_mass.is_finite()) {
            return Err(SpecError::invalid(
                "em.min_option_mass",
                format!("{} must be a finite number ≥ 0", self.min_option_mass),
            ));
        }
        Ok(())
    }
}

impl InitSpec {
    /// Checks the settings before any work starts.
    pub fn validate(&self) -> Result<(), SpecError> {
        match self {
            InitSpec::Perturb { scale } if !(scale.is_finite() && *scale >= 0.0) => Err(
                SpecError::invalid("init.scale", format!("{scale} must be a finite number ≥ 0")),
            ),
            InitSpec::Kmeans { restarts: 0, .. } => {
                Err(SpecError::invalid("init.restarts", "must be at least 1"))
            }
            _ => Ok(()),
        }
    }
}
