//! The framework's error type.
//!
//! Every failure a user can cause — a malformed file, an unknown kind, a spec that does not fit its
//! spaces, data the model cannot explain — is a variant here that names the place and, where there is
//! one, the fix. Library code returns these; it never panics on user input.

use std::path::PathBuf;

mod plugin;

pub use plugin::PluginError;

/// Result with the framework's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Every error of the framework.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        #[source]
        source: std::io::Error,
    },
    /// A file exists where a new one was to be written.
    #[error("{} already exists; choose another path or remove it first (the CLI takes --force)", path.display())]
    AlreadyExists {
        /// The file that would have been overwritten.
        path: PathBuf,
    },
    /// Text that is not valid JSON, or JSON of the wrong shape for a file format.
    #[error("{place}: {}{message}", position(*line, *column))]
    Json {
        /// The file or the part of a spec being read.
        place: String,
        /// 1-based line of the error (0 if unknown).
        line: usize,
        /// 1-based column of the error (0 if unknown).
        column: usize,
        /// What was wrong.
        message: String,
    },
    /// Bad trajectory data.
    #[error(transparent)]
    Data(#[from] DataError),
    /// A spec that cannot be built.
    #[error(transparent)]
    Spec(#[from] SpecError),
    /// A kind that is not registered, or registered twice.
    #[error(transparent)]
    Registry(#[from] RegistryError),
    /// Inference failed on data the model cannot explain.
    #[error(transparent)]
    Inference(#[from] InferenceError),
    /// A component was called with input it cannot use (wrong width, NaN, empty batch, ...).
    #[error("{place}: {message}")]
    Input {
        /// The component or function called, e.g. `softmax activation`.
        place: String,
        /// What was wrong and what was expected.
        message: String,
    },
    /// A stop was asked for (Ctrl-C); the work up to `at` is complete and checkpointed.
    #[error("interrupted after {at}; the completed work is kept (resume with --resume)")]
    Interrupted {
        /// The last completed unit of work.
        at: String,
    },
    /// A plugin could not be loaded, or a call into it failed.
    #[error(transparent)]
    Plugin(Box<PluginError>),
    /// A component could not complete a computation (a singular system, a failed line search, ...).
    #[error("{place}: {message}")]
    Numerical {
        /// The component or function.
        place: String,
        /// What went wrong.
        message: String,
    },
    /// An error in a named input: the file (or run folder, or sweep variant) it came from, then
    /// the error itself. [`Error::root`] looks through it.
    #[error("{place}: {source}")]
    In {
        /// The file or input, e.g. `spec.json`.
        place: String,
        /// The error found in it.
        #[source]
        source: Box<Error>,
    },
}

impl Error {
    /// A bad-input error for `place`.
    pub fn input(place: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Input {
            place: place.into(),
            message: message.into(),
        }
    }

    /// A numerical failure in `place`.
    pub fn numerical(place: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Numerical {
            place: place.into(),
            message: message.into(),
        }
    }

    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }

    /// The error placed in the input `place` (a file, usually), so that a message names where to
    /// look. An error whose message already starts with `place` is kept as it is, and so is
    /// [`Error::Interrupted`] (which is not a fault of any input).
    pub fn within(self, place: impl std::fmt::Display) -> Self {
        let place = place.to_string();
        if matches!(self, Error::Interrupted { .. }) || self.to_string().starts_with(&place) {
            return self;
        }
        Error::In {
            place,
            source: Box::new(self),
        }
    }

    /// The error itself, looking through the places [`Error::within`] added.
    pub fn root(&self) -> &Error {
        match self {
            Error::In { source, .. } => source.root(),
            other => other,
        }
    }

    /// A JSON error from serde_json, placed in `place`.
    pub fn json(place: impl Into<String>, err: &serde_json::Error) -> Self {
        Error::Json {
            place: place.into(),
            line: err.line(),
            column: err.column(),
            message: strip_position(&err.to_string()),
        }
    }
}

/// `line L, column C: `, or nothing when the position is unknown (0).
fn position(line: usize, column: usize) -> String {
    if line == 0 {
        String::new()
    } else {
        format!("line {line}, column {column}: ")
    }
}

/// serde_json appends " at line L column C" to its messages; we report the position separately.
fn strip_position(message: &str) -> String {
    match message.rfind(" at line ") {
        Some(i) => message[..i].to_string(),
        None => message.to_string(),
    }
}

/// Bad trajectory data: each variant names the trajectory (0-based) and, where it applies, the step.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DataError {
    /// The data set holds no trajectory.
    #[error("the data set holds no trajectories; give at least one")]
    NoTrajectories,
    /// A trajectory of length zero.
    #[error("trajectory {trajectory} has no steps (T = 0); remove it or record at least one step")]
    EmptyTrajectory {
        /// Index of the trajectory.
        trajectory: usize,
    },
    /// A row of the wrong width.
    #[error(
        "trajectory {trajectory}, step {step}: {field} has {found} values, expected {expected} (the {space_name} space's dimension)"
    )]
    Ragged {
        /// Index of the trajectory.
        trajectory: usize,
        /// Index of the step.
        step: usize,
        /// `states` or `actions`.
        field: &'static str,
        /// Expected width.
        expected: usize,
        /// Width found.
        found: usize,
        /// `observation` or `action`.
        space_name: &'static str,
    },
    /// A NaN or infinite value.
    #[error(
        "trajectory {trajectory}, step {step}: {field}[{column}] is {value}; all values must be finite numbers"
    )]
    NonFinite {
        /// Index of the trajectory.
        trajectory: usize,
        /// Index of the step.
        step: usize,
        /// `states`, `actions`, `rewards` or `final_state`.
        field: &'static str,
        /// Column within the row.
        column: usize,
        /// The offending value.
        value: f64,
    },
    /// Discrete actions where continuous ones were expected, or the reverse.
    #[error("trajectory {trajectory}, step {step}: expected a {expected} action, found {found}")]
    ActionKind {
        /// Index of the trajectory.
        trajectory: usize,
        /// Index of the step.
        step: usize,
        /// What the action space needs.
        expected: &'static str,
        /// What was found.
        found: String,
    },
    /// A state (or final state) in a demonstrations file that is not a row of numbers.
    #[error(
        "trajectory {trajectory}, step {step}: the {field} value must be {expected}; found {found}"
    )]
    NotARow {
        /// Index of the trajectory.
        trajectory: usize,
        /// Index of the step (the trajectory's length for `final_state`).
        step: usize,
        /// `states` or `final_state`.
        field: &'static str,
        /// What the observation space needs, with an example.
        expected: String,
        /// What was found.
        found: String,
    },
    /// A latent option label (a trajectory's `options`) outside the model's options `0..K`.
    #[error(
        "trajectory {trajectory}, step {step}: latent option {value} is outside 0..{options}: the model has {options} options, numbered 0 to {}; fix the label, or remove the trajectory's \"options\" and \"terminations\" (the recorded latent path, which fitting does not need)",
        .options.saturating_sub(1)
    )]
    LatentOutOfRange {
        /// Index of the trajectory.
        trajectory: usize,
        /// Index of the step.
        step: usize,
        /// The label found.
        value: usize,
        /// The model's number of options K.
        options: usize,
    },
    /// A discrete action or state outside `0..n`.
    #[error(
        "trajectory {trajectory}, step {step}: {field} value {value} is outside Discrete({n}); it must be an integer in 0..{n}"
    )]
    OutOfSpace {
        /// Index of the trajectory.
        trajectory: usize,
        /// Index of the step.
        step: usize,
        /// `states` or `actions`.
        field: &'static str,
        /// The value found.
        value: f64,
        /// Size of the discrete space.
        n: usize,
    },
    /// Two per-step fields of different lengths.
    #[error("trajectory {trajectory}: {field} has {found} entries but there are {expected} states")]
    LengthMismatch {
        /// Index of the trajectory.
        trajectory: usize,
        /// `actions` or `rewards`.
        field: &'static str,
        /// Number of states.
        expected: usize,
        /// Entries found.
        found: usize,
    },
    /// Data and model (or environment) disagree about a space.
    #[error("{what}: the data's {space_name} space is {data} but {other_name} expects {other}")]
    SpaceMismatch {
        /// What was being matched.
        what: String,
        /// `observation` or `action`.
        space_name: &'static str,
        /// The data's space.
        data: String,
        /// Who disagrees (`the model`, `the environment`).
        other_name: String,
        /// Their space.
        other: String,
    },
    /// An invalid space description.
    #[error("invalid {space_name} space: {message}")]
    InvalidSpace {
        /// `observation` or `action`.
        space_name: &'static str,
        /// What is wrong.
        message: String,
    },
}

/// A spec that cannot be built. `place` is the path inside the spec, e.g. `features.quad` or
/// `sub_policy[1]`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SpecError {
    /// A component or feature node reads a node that does not exist.
    #[error("{place}: reads feature node `{node}`, which is not defined; known nodes: {}", known.join(", "))]
    UnknownNode {
        /// Where the reference is.
        place: String,
        /// The missing node.
        node: String,
        /// Nodes that exist (`state` always does).
        known: Vec<String>,
    },
    /// Feature nodes that read each other in a cycle.
    #[error("features: nodes {} form a cycle; every node must lead back to `state`", cycle.join(" -> "))]
    Cycle {
        /// The nodes on the cycle, in order, first repeated at the end.
        cycle: Vec<String>,
    },
    /// A node or component whose input width does not match its input node.
    #[error("{place}: expects input of width {expected} but node `{node}` gives width {found}")]
    WidthMismatch {
        /// The node or component.
        place: String,
        /// The node it reads.
        node: String,
        /// Width it expects.
        expected: usize,
        /// Width the node gives.
        found: usize,
    },
    /// A component that cannot work with its space (e.g. a categorical sub-policy on a `Box` action
    /// space).
    #[error("{place}: {message}")]
    SpaceMismatch {
        /// The component.
        place: String,
        /// What does not fit and what would.
        message: String,
    },
    /// Parameters that do not parse for a kind: a missing, unknown or wrongly typed field.
    #[error("{place} (kind `{kind}`): {message}")]
    InvalidParams {
        /// The component or node.
        place: String,
        /// Its kind.
        kind: String,
        /// serde's description, with the field path.
        message: String,
    },
    /// Any other invalid setting, with what to change.
    #[error("{place}: {message}")]
    Invalid {
        /// The setting.
        place: String,
        /// What is wrong and what would be right.
        message: String,
    },
}

impl SpecError {
    /// An invalid setting at `place`.
    pub fn invalid(place: impl Into<String>, message: impl Into<String>) -> Self {
        SpecError::Invalid {
            place: place.into(),
            message: message.into(),
        }
    }
}

/// A kind that is not registered, or one registered twice.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RegistryError {
    /// No factory for this kind.
    #[error("{}unknown {family} kind `{kind}`; known kinds: {}", if place.is_empty() { String::new() } else { format!("{place}: ") }, if known.is_empty() { "(none registered)".to_string() } else { known.join(", ") })]
    UnknownKind {
        /// Where the kind is named, e.g. `termination[0]` (empty when not known).
        place: String,
        /// `activation`, `termination`, `sub_policy`, `feature map`, `environment` or `weighter`.
        family: &'static str,
        /// The kind asked for.
        kind: String,
        /// The kinds that are registered.
        known: Vec<String>,
    },
    /// A kind registered twice.
    #[error(
        "{family} kind `{kind}` is already registered by {existing}; a plugin must use its own namespace (`name/kind`)"
    )]
    DuplicateKind {
        /// The family.
        family: &'static str,
        /// The kind.
        kind: String,
        /// Who registered it first.
        existing: String,
    },
    /// A spec object without its `"type"` field.
    #[error("{place}: missing \"type\"; known {family} kinds: {}", known.join(", "))]
    MissingType {
        /// Where the object is.
        place: String,
        /// The family.
        family: &'static str,
        /// The kinds that are registered.
        known: Vec<String>,
    },
    /// An invalid kind name.
    #[error("`{kind}` is not a valid kind name: {reason}")]
    InvalidName {
        /// The name.
        kind: String,
        /// Why.
        reason: String,
    },
}

/// Inference failed on data the model cannot explain.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum InferenceError {
    /// Every (option, termination) path has probability zero at this step.
    #[error(
        "trajectory {trajectory}, step {step}: the observed action has probability zero under every option reachable at this step; use sub-policies with full support (e.g. a pseudo-count) or check the data"
    )]
    ZeroLikelihood {
        /// Index of the trajectory.
        trajectory: usize,
        /// Index of the step.
        step: usize,
    },
    /// A component produced a NaN or out-of-range value.
    #[error(
        "trajectory {trajectory}, step {step}, option {option}: {table} is {value}, expected {expected}"
    )]
    BadTable {
        /// Index of the trajectory.
        trajectory: usize,
        /// Index of the step.
        step: usize,
        /// Index of the option.
        option: usize,
        /// Which table: `log-likelihood`, `activation`, `termination`.
        table: &'static str,
        /// The value.
        value: f64,
        /// The allowed range.
        expected: &'static str,
    },
    /// Tables of inconsistent shapes.
    #[error("option tables: {message}")]
    Shape {
        /// What is inconsistent.
        message: String,
    },
}

impl InferenceError {
    /// The same error placed in trajectory `trajectory`.
    pub fn in_trajectory(self, trajectory: usize) -> Self {
        match self {
            InferenceError::ZeroLikelihood { step, .. } => {
                InferenceError::ZeroLikelihood { trajectory, step }
            }
            InferenceError::BadTable {
                step,
                option,
                table,
                value,
                expected,
                ..
            } => InferenceError::BadTable {
                trajectory,
                step,
                option,
                table,
                value,
                expected,
            },
            other => other,
        }
    }
}
