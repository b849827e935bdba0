//! The host side of the boundary: loading a plugin library, checking its versions, registering
//! its kinds under its namespace, and the wrappers that make a foreign object implement the
//! ordinary traits, so that the EM engine cannot tell a plugin from a built-in.
//!
//! - `load`: [`load_plugin`] opens the library, checks the ABI and framework versions, reads the
//!   declaration and registers its kinds; a loaded library is never unloaded.
//! - `foreign`: a foreign object, the one place that calls into it, and the checks on replies.
//! - `components`, `environment`, `weighter`: the wrappers that implement the ordinary traits.

mod components;
mod environment;
mod foreign;
mod load;
mod weighter;

pub use crate::error::PluginError;
pub use crate::plugin::wire::weights_to_json;
pub use components::{ForeignActivation, ForeignFeatureMap, ForeignSubPolicy, ForeignTermination};
pub use environment::ForeignEnvironment;
pub use load::{LoadedPlugin, PluginKind, file_sha256, load_plugin, loaded_plugins};
pub use weighter::ForeignWeighter;
