//! # optinf-framework
//!
//! The core of optinf, a framework that discovers options — temporally extended sub-policies —
//! by probabilistic inference (Daniel, van Hoof, Peters, Neumann, "Probabilistic inference for
//! determining options in reinforcement learning", Machine Learning 2016).
//!
//! An option model is an activation policy π(o|s), one termination policy π(b|s,ō) per option and
//! one sub-policy π(a|s,o) per option. It is a special hidden Markov model over (o_t, b_t); a
//! Baum–Welch EM infers every component from state–action trajectories, and multiplying the
//! M-step weights by RL weights turns imitation into reinforcement learning (the paper's Table 1).
//!
//! This crate holds:
//! * [`space`], [`data`]: spaces, trajectories, data sets and the demonstrations file format;
//! * [`component`], [`env`](mod@env), [`weighter`]: the traits every component, environment and RL weighter
//!   implements (built-in or plugin);
//! * [`registry`]: kind → factory tables; [`graph`], [`spec`], [`model`]: the JSON spec graph and
//!   the option model built from it;
//! * [`em`]: the structured forward–backward E-step, the M-step, initialisation and the loop;
//! * [`policy`]: the hierarchical policy and its rollouts.
//!
//! It depends on none of the other optinf crates: components, environments and learners register
//! themselves through [`registry::Registry`], exactly as plugins do.
//!
//! The E-step on its own: component tables for K = 2 options over T = 3 steps (activation
//! η_t(o), termination β_t(o), sub-policy log-likelihood log ℓ_t(o)), the structured
//! forward–backward recursion, and the posteriors it gives:
//!
//! ```
//! use optinf_framework::em::{OptionTables, forward_backward};
//! let (t, k) = (3, 2);
//! let log_lik = vec![-1.0, -3.0, -1.2, -2.5, -4.0, -0.5]; // log π(a_t | s_t, o), step-major
//! let activation = vec![0.5; t * k]; // π(o | s_t)
//! let termination = vec![0.1; t * k]; // π(b_t = 1 | s_t, o_{t-1} = o); row 0 unused (b_1 = 1)
//! let tables = OptionTables::new(t, k, log_lik, activation, termination)?;
//! let posterior = forward_backward(tables.as_ref())?;
//! let p: f64 = (0..k).map(|o| posterior.option_marginal(2, o)).sum();
//! assert!((p - 1.0).abs() < 1e-12); // p(o_3 | τ) sums to one
//! assert!(posterior.option_marginal(2, 1) > 0.5); // option 1 explains the last action best
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! The typed builder of a model spec is [`spec::ModelSpec::builder`]; the kinds' settings
//! structs that it takes live in the kind crates (`optinf-components`, `optinf-envs`,
//! `optinf-rl`), which implement [`settings::KindSettings`].

// The modules form layers that point one way; `tests/layers.rs` lists them, lowest first, and
// fails on any use of a higher layer (so there is no cycle). The core (always compiled) is what
// a component, environment, weighter or plugin crate implements against; the engine, the plugin
// host and the conformance kit are features.
pub mod component;
#[cfg(feature = "conformance")]
pub mod conformance;
pub mod data;
#[cfg(feature = "engine")]
pub mod em;
pub mod env;
pub mod error;
#[cfg(feature = "engine")]
pub mod graph;
pub mod interrupt;
pub mod io;
#[cfg(feature = "engine")]
pub mod model;
pub mod plugin;
#[cfg(feature = "engine")]
pub mod policy;
pub mod registry;
pub mod rng;
pub mod schema;
#[cfg(feature = "engine")]
pub mod select;
pub mod settings;
pub mod space;
pub mod spec;
#[cfg(feature = "engine")]
pub mod tables;
pub mod weighter;

pub use component::{
    Activation, FeatureMap, FitReport, Parametric, SampleWeights, SubPolicy, Termination,
};
pub use data::{Action, Actions, Dataset, Trajectory};
pub use env::{Environment, Step};
pub use error::{Error, Result};
#[cfg(feature = "engine")]
pub use model::OptionModel;
pub use registry::{Origin, Registry};
pub use space::Space;
pub use spec::ModelSpec;
pub use weighter::{RlWeights, Weighter};

// The crates of the public API, re-exported so that a plugin can depend on `optinf-framework`
// alone (`optinf_framework::nalgebra::DMatrix`, `#[serde(crate = "optinf_framework::serde")]`).
pub use nalgebra;
pub use rand;
pub use rand_distr;
pub use schemars;
pub use serde;
pub use serde_json;

/// The framework's version, checked by the plugin loader.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
