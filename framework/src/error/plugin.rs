//! Plugin errors: a library that cannot be loaded, and a call into a loaded plugin that fails,
//! panics or returns something malformed. They live in the error layer, beside the framework's
//! other errors, so that this layer depends on no module above it; the plugin module re-exports
//! [`PluginError`] under its old path, `plugin::PluginError`.

use std::path::PathBuf;

use super::Error;

/// Why a plugin could not be loaded or a call into it failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PluginError {
    /// The file is missing or not a loadable library.
    #[error("{}: cannot load the plugin library: {message}; give the path of a .so/.dylib/.dll built as a cdylib", path.display())]
    Open {
        /// The file.
        path: PathBuf,
        /// The loader's message.
        message: String,
    },
    /// The library lacks an entry point.
    #[error("{}: not an optinf plugin: it has no `{symbol}` entry point; build it with optinf_framework::export_plugin!", path.display())]
    MissingEntryPoint {
        /// The file.
        path: PathBuf,
        /// The missing symbol.
        symbol: String,
    },
    /// The plugin speaks another ABI version.
    #[error("{}: plugin ABI version {plugin}, but this program speaks version {host}; rebuild the plugin against optinf-framework {}", path.display(), crate::VERSION)]
    AbiMismatch {
        /// The file.
        path: PathBuf,
        /// The plugin's version.
        plugin: u32,
        /// The host's version.
        host: u32,
    },
    /// The plugin was built against an incompatible framework version.
    #[error("{}: plugin `{name}` was built against optinf-framework {plugin}, incompatible with this program's {host}; rebuild it", path.display())]
    FrameworkMismatch {
        /// The file.
        path: PathBuf,
        /// The plugin's name.
        name: String,
        /// The plugin's framework version.
        plugin: String,
        /// The host's framework version.
        host: String,
    },
    /// The plugin's declaration or description is unusable.
    #[error("{}: {message}", path.display())]
    BadPlugin {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A plugin with this name is already loaded.
    #[error("a plugin named `{name}` is already loaded from {}; plugin names are namespaces and must be unique", existing.display())]
    AlreadyLoaded {
        /// The name.
        name: String,
        /// Where the first one came from.
        existing: PathBuf,
    },
    /// A call into the plugin failed.
    #[error("plugin `{plugin}`, {kind}: {method} failed: {message}")]
    Call {
        /// The plugin.
        plugin: String,
        /// The kind (namespaced).
        kind: String,
        /// The method.
        method: String,
        /// The plugin's message.
        message: String,
    },
    /// The plugin panicked (the panic was caught in the plugin).
    #[error("plugin `{plugin}`, {kind}: {method} panicked: {message}")]
    Panic {
        /// The plugin.
        plugin: String,
        /// The kind (namespaced).
        kind: String,
        /// The method.
        method: String,
        /// The panic message.
        message: String,
    },
    /// The plugin returned something malformed (wrong length, NaN where a number is needed).
    #[error("plugin `{plugin}`, {kind}: {method} returned {message}")]
    BadOutput {
        /// The plugin.
        plugin: String,
        /// The kind (namespaced).
        kind: String,
        /// The method.
        method: String,
        /// What is wrong.
        message: String,
    },
}

impl From<PluginError> for Error {
    fn from(e: PluginError) -> Self {
        Error::Plugin(Box::new(e))
    }
}
