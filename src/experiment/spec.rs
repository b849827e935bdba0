//! The experiment spec: an environment, a data source, a model, seeds, an optional sweep over one
//! setting, and the evaluation. `optinf run SPEC` runs it into a new run folder.
//!
//! ```json
//! {
//!   "name": "pendulum-imitation",
//!   "environment": {"type": "pendulum"},
//!   "data": {"type": "demonstrator", "episodes": 5},
//!   "model": { "options": 3, "...": "a model spec" },
//!   "seeds": 10,
//!   "sweep": {"name": "options", "path": "/model/options", "values": [3, 1, 2, 4]},
//!   "evaluation": {"rollouts": 100, "success": {"type": "pendulum_upright", "threshold": 0.3, "last_steps": 10}},
//!   "quick": {"seeds": 2, "evaluation": {"rollouts": 10}}
//! }
//! ```
//!
//! `quick` is a JSON merge patch (RFC 7386) applied by `optinf run --quick`: the variant the tests
//! run.

use std::path::PathBuf;

use optinf_framework::error::{Error, Result, SpecError};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::Value;

/// What an experiment does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ExperimentKind {
    /// Fit demonstrations by EM (Sect. 2, 5.1).
    #[default]
    Imitation,
    /// The RL loop of Table 1 (Sect. 3, 5.2).
    Reinforcement,
    /// Steps to goal over episodes of several methods on a grid world (Fig. 5): the proposed
    /// method and the option-discovery baselines.
    Comparison,
}

/// An experiment.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ExperimentSpec {
    /// Name (the run folder is named after it).
    pub name: String,
    /// What the experiment reproduces.
    #[serde(default)]
    pub description: String,
    /// Imitation (default) or reinforcement.
    #[serde(default)]
    pub kind: ExperimentKind,
    /// The environment, `{"type": kind, ...}`.
    pub environment: Value,
    /// Where the demonstrations come from (imitation).
    #[serde(default)]
    pub data: Option<DataSource>,
    /// The reinforcement learner, `{"type": kind, ...}` (reinforcement).
    #[serde(default)]
    pub weighter: Option<Value>,
    /// The RL loop's settings (reinforcement).
    #[serde(default)]
    pub rl: Option<optinf_rl::rl_loop::RlSettings>,
    /// The methods compared (comparison).
    #[serde(default)]
    pub methods: Option<Vec<Method>>,
    /// Episodes per method and seed (comparison).
    #[serde(default)]
    pub episodes: Option<usize>,
    /// Episode counts at which the comparison table reports steps to goal (comparison).
    #[serde(default)]
    pub checkpoints: Option<Vec<usize>>,
    /// The model spec (imitation and reinforcement; a comparison gives one per method).
    #[serde(default)]
    pub model: Value,
    /// The seeds: a count (seeds 0..n) or a list.
    #[serde(default = "default_seeds")]
    pub seeds: Seeds,
    /// Optional sweeps over settings (one, or a list whose combinations are all run).
    #[serde(default)]
    pub sweep: Option<Sweeps>,
    /// How the fitted models are evaluated.
    #[serde(default)]
    pub evaluation: Evaluation,
    /// The quick variant's merge patch (applied by `--quick`).
    #[serde(default)]
    pub quick: Option<Value>,
    /// Plugin libraries to load.
    #[serde(default)]
    pub plugins: Vec<PathBuf>,
}

fn default_seeds() -> Seeds {
    Seeds::Count(1)
}

/// The seeds of an experiment.
#[derive(Debug, Clone, Serialize, JsonSchema)]
#[serde(untagged)]
pub enum Seeds {
    /// Seeds `0..n`.
    Count(u64),
    /// These seeds.
    List(Vec<u64>),
}

// By hand rather than `untagged`, whose error ("did not match any variant") says nothing of the
// fix.
impl<'de> Deserialize<'de> for Seeds {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let v = Value::deserialize(d)?;
        let list: Option<Vec<u64>> = v
            .as_array()
            .and_then(|a| a.iter().map(Value::as_u64).collect());
        match (v.as_u64(), list) {
            (Some(n), _) => Ok(Seeds::Count(n)),
            (None, Some(l)) => Ok(Seeds::List(l)),
            _ => Err(serde::de::Error::custom(format!(
                "{v} is neither a number of seeds nor a list of seeds; give a whole number n ≥ 1 (seeds 0..n) or a list of whole numbers ≥ 0, e.g. [0, 7, 42]"
            ))),
        }
    }
}

/// The most seeds an experiment may run (a count or a list); each seed is a whole job per
/// variant.
pub const MAX_SEEDS: u64 = 10_000;

/// The most variants the sweeps of an experiment may give (the product of their value counts).
pub const MAX_VARIANTS: usize = 10_000;

impl Seeds {
    /// Number of seeds, without listing them.
    pub fn len(&self) -> u64 {
        match self {
            Seeds::Count(n) => *n,
            Seeds::List(v) => v.len() as u64,
        }
    }

    /// True when there is no seed.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The seeds.
    pub fn list(&self) -> Vec<u64> {
        match self {
            Seeds::Count(n) => (0..*n).collect(),
            Seeds::List(v) => v.clone(),
        }
    }
}

/// Where demonstrations come from.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum DataSource {
    /// The environment's demonstration policy, `episodes` episodes per seed.
    Demonstrator {
        /// Episodes per seed.
        episodes: usize,
        /// The demonstrator's settings (its defaults when absent).
        #[serde(default)]
        settings: Value,
    },
    /// A demonstrations file (the same data for every seed).
    File {
        /// The file.
        path: PathBuf,
    },
}

/// A sweep over one setting of the experiment spec, or over whole patches of it.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Sweep {
    /// The setting's short name, used in variant names (`options-3`).
    pub name: String,
    /// A JSON pointer into the experiment spec, e.g. `/model/options`. Without a path, each value
    /// is a JSON merge patch of the whole spec (to change several settings together).
    #[serde(default)]
    pub path: Option<String>,
    /// The values; the first is the main variant.
    pub values: Vec<Value>,
    /// Names of the values in variant names (default: the values themselves).
    #[serde(default)]
    pub labels: Option<Vec<String>>,
}

impl Sweep {
    /// The label of value `i`.
    pub fn label(&self, i: usize) -> String {
        match &self.labels {
            Some(l) => l.get(i).cloned().unwrap_or_else(|| i.to_string()),
            None => self.values[i].to_string().trim_matches('"').to_string(),
        }
    }

    /// Applies value `i` to an experiment spec.
    pub fn apply(&self, i: usize, spec: &mut Value) -> Result<()> {
        match &self.path {
            Some(p) => set_pointer(spec, p, self.values[i].clone()),
            None => {
                merge_patch(spec, &self.values[i]);
                Ok(())
            }
        }
    }
}

/// One sweep, or several whose variants are all combinations.
#[derive(Debug, Clone, Serialize, JsonSchema)]
#[serde(untagged)]
pub enum Sweeps {
    /// One sweep.
    One(Sweep),
    /// Several sweeps (their cartesian product).
    Many(Vec<Sweep>),
}

// By hand rather than `untagged`, so that the error of a malformed sweep (a misspelt field, a
// missing `values`) comes through instead of "did not match any variant".
impl<'de> Deserialize<'de> for Sweeps {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let v = Value::deserialize(d)?;
        if v.is_array() {
            serde_json::from_value(v).map(Sweeps::Many)
        } else {
            serde_json::from_value(v).map(Sweeps::One)
        }
        .map_err(serde::de::Error::custom)
    }
}

impl Sweeps {
    /// The sweeps as a list.
    pub fn list(&self) -> Vec<&Sweep> {
        match self {
            Sweeps::One(s) => vec![s],
            Sweeps::Many(v) => v.iter().collect(),
        }
    }
}

/// One method of a comparison.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Method {
    /// The proposed method: the RL loop of Table 1 with an option model and a weighter.
    Proposed {
        /// Name in tables and plots.
        name: String,
        /// The model spec.
        model: Value,
        /// The weighter, `{"type": kind, ...}`.
        weighter: Value,
        /// The RL loop (its `iterations` × `episodes` should cover the comparison's episodes).
        rl: optinf_rl::rl_loop::RlSettings,
    },
    /// A baseline of `optinf_baselines` (`q_learning`, `q_cut`, `l_cut`).
    Baseline {
        /// Name in tables and plots.
        name: String,
        /// The baseline spec, `{"type": "q_cut", ...}`.
        baseline: Value,
    },
}

impl Method {
    /// The method's name.
    pub fn name(&self) -> &str {
        match self {
            Method::Proposed { name, .. } | Method::Baseline { name, .. } => name,
        }
    }
}

/// How fitted models are evaluated.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Evaluation {
    /// Rollouts of the stochastic hierarchical policy per seed (and as many with mean actions).
    #[serde(default = "default_rollouts")]
    pub rollouts: usize,
    /// The success criterion of an episode.
    #[serde(default)]
    pub success: Option<Success>,
}

fn default_rollouts() -> usize {
    100
}

impl Default for Evaluation {
    fn default() -> Self {
        Evaluation {
            rollouts: default_rollouts(),
            success: None,
        }
    }
}

/// The success criterion of one episode.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Success {
    /// The pendulum swings up and holds: |wrap(θ)| < `threshold` at each of the last `last_steps`
    /// steps (reaching upright once is not success: a policy that spins the pendulum over the top
    /// would pass that).
    PendulumUpright {
        /// Largest |wrap(θ)| counted as upright (rad).
        #[serde(default = "default_threshold")]
        threshold: f64,
        /// Number of final steps that must all be upright.
        #[serde(default = "default_last_steps")]
        last_steps: usize,
    },
    /// The episode ends in a terminal state (a grid world's goal).
    Terminated,
}

fn default_threshold() -> f64 {
    0.3
}

fn default_last_steps() -> usize {
    10
}

/// RFC 7386 JSON merge patch: objects merge recursively, `null` deletes, anything else replaces.
/// (Ten lines; not worth a dependency.)
pub fn merge_patch(target: &mut Value, patch: &Value) {
    match patch {
        Value::Object(p) => {
            if !target.is_object() {
                *target = Value::Object(Default::default());
            }
            if let Value::Object(t) = target {
                for (k, v) in p {
                    if v.is_null() {
                        t.remove(k);
                    } else {
                        merge_patch(t.entry(k.clone()).or_insert(Value::Null), v);
                    }
                }
            }
        }
        other => *target = other.clone(),
    }
}

/// Sets the value at a JSON pointer, creating nothing: the parent must exist.
pub fn set_pointer(target: &mut Value, pointer: &str, value: Value) -> Result<()> {
    let slot = target.pointer_mut(pointer).ok_or_else(|| -> Error {
        SpecError::invalid(
            "sweep.path",
            format!("`{pointer}` does not name a setting of the experiment spec (write it as a JSON pointer such as /model/options, and give the setting a value in the spec)"),
        )
        .into()
    })?;
    *slot = value;
    Ok(())
}

impl ExperimentSpec {
    /// Checks the settings before any work starts.
    pub fn validate(&self) -> Result<()> {
        if self.name.is_empty() || self.name.contains(['/', '\\']) {
            return Err(SpecError::invalid(
                "name",
                "give a non-empty name without path separators",
            )
            .into());
        }
        if self.seeds.is_empty() {
            return Err(SpecError::invalid(
                "seeds",
                "no seeds: give a count ≥ 1 or a non-empty list",
            )
            .into());
        }
        if self.seeds.len() > MAX_SEEDS {
            return Err(SpecError::invalid(
                "seeds",
                format!("{} seeds exceed the limit of {MAX_SEEDS}", self.seeds.len()),
            )
            .into());
        }
        match self.kind {
            ExperimentKind::Imitation => match &self.data {
                None => {
                    return Err(SpecError::invalid(
                        "data",
                        "an imitation experiment needs \"data\": {\"type\": \"demonstrator\", \"episodes\": N} or {\"type\": \"file\", \"path\": ...}",
                    )
                    .into());
                }
                Some(DataSource::Demonstrator { episodes: 0, .. }) => {
                    return Err(SpecError::invalid(
                        "data.episodes",
                        "0 episodes: record at least one",
                    )
                    .into());
                }
                Some(_) => {}
            },
            ExperimentKind::Comparison => {
                let methods = self.methods.as_ref().map_or(0, Vec::len);
                if methods == 0 {
                    return Err(SpecError::invalid(
                        "methods",
                        "a comparison needs at least one method",
                    )
                    .into());
                }
                if self.episodes.unwrap_or(0) == 0 {
                    return Err(SpecError::invalid(
                        "episodes",
                        "a comparison needs \"episodes\": N ≥ 1",
                    )
                    .into());
                }
                for m in self.methods.iter().flatten() {
                    match m {
                        Method::Proposed { rl, .. } => rl.validate()?,
                        Method::Baseline { baseline, .. } => {
                            optinf_baselines::BaselineSpec::from_json(baseline)?;
                        }
                    }
                }
            }
            ExperimentKind::Reinforcement => {
                if self.weighter.is_none() {
                    return Err(SpecError::invalid(
                        "weighter",
                        "a reinforcement experiment needs a weighter, e.g. {\"type\": \"lspi\"}; `optinf list` shows the kinds",
                    )
                    .into());
                }
                match &self.rl {
                    None => {
                        return Err(SpecError::invalid(
                            "rl",
                            "a reinforcement experiment needs \"rl\": {\"iterations\": L, \"episodes\": M, ...}",
                        )
                        .into());
                    }
                    Some(rl) => {
                        rl.validate()?;
                        if rl.restarts.is_some() && self.model["options"].get("auto").is_some() {
                            return Err(SpecError::invalid(
                                "rl.restarts",
                                super::reinforcement::RESTARTS_WITH_PRUNING,
                            )
                            .into());
                        }
                    }
                }
            }
        }
        let combinations = self
            .sweep
            .iter()
            .flat_map(Sweeps::list)
            .try_fold(1usize, |c, s| c.checked_mul(s.values.len()));
        if combinations.is_none_or(|c| c > MAX_VARIANTS) {
            return Err(SpecError::invalid(
                "sweep",
                format!(
                    "the sweeps give more than {MAX_VARIANTS} variants (the product of their numbers of values); sweep fewer settings or values"
                ),
            )
            .into());
        }
        for s in self.sweep.iter().flat_map(Sweeps::list) {
            if s.values.is_empty() {
                return Err(SpecError::invalid(
                    format!("sweep {}", s.name),
                    "an empty sweep: give at least one value",
                )
                .into());
            }
            if let Some(l) = &s.labels
                && l.len() != s.values.len()
            {
                return Err(SpecError::invalid(
                    format!("sweep {}", s.name),
                    format!(
                        "{} labels for {} values; give one label per value",
                        l.len(),
                        s.values.len()
                    ),
                )
                .into());
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn merge_patch_follows_rfc_7386() {
        let mut t = json!({"a": 1, "b": {"c": 2, "d": 3}, "e": [1]});
        merge_patch(
            &mut t,
            &json!({"a": null, "b": {"c": 5}, "e": [2, 3], "f": {"g": 1}}),
        );
        assert_eq!(
            t,
            json!({"b": {"c": 5, "d": 3}, "e": [2, 3], "f": {"g": 1}})
        );
    }

    #[test]
    fn pointer_must_exist() {
        let mut t = json!({"model": {"options": 3}});
        set_pointer(&mut t, "/model/options", json!(4)).unwrap();
        assert_eq!(t["model"]["options"], 4);
        assert!(set_pointer(&mut t, "/model/optoins", json!(4)).is_err());
    }
}
