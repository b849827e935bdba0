//! Plugins (`docs/plugins.md`): components, environments and weighters loaded at run time from
//! a cdylib that depends on `optinf-framework` alone.
//!
//! A plugin author implements the ordinary traits in ordinary Rust, lists the kinds in a
//! [`PluginDeclaration`], and exports it with [`export_plugin!`](crate::export_plugin), which
//! generates every shim; the author writes no unsafe code:
//!
//! ```ignore
//! use optinf_framework::plugin::PluginDeclaration;
//!
//! fn declare() -> PluginDeclaration {
//!     PluginDeclaration::new("bounded")
//!         .sub_policy("beta", "a Beta policy on a bounded action", Beta::build, json!({}), state_space, action_space)
//! }
//! optinf_framework::export_plugin!(declare);
//! ```
//!
//! The host loads it with [`load_plugin`], which checks the ABI and framework versions and
//! registers its kinds as `name/kind`; each foreign object is wrapped in a type that implements
//! the same traits. See [`abi`] for the boundary's rules.

pub mod abi;
pub mod buffers;
pub mod declare;
pub mod guest;
#[cfg(feature = "host")]
pub mod host;
mod wire;

pub use crate::error::PluginError;
pub use abi::ABI_VERSION;
pub use declare::{DeclaredKind, Factory, PluginDeclaration, Sample, family_name};
#[cfg(feature = "host")]
pub use host::{LoadedPlugin, PluginKind, file_sha256, load_plugin, loaded_plugins};

/// Exports a plugin: generates the two entry points a host looks for, from a function
/// `fn() -> PluginDeclaration`.
///
/// ```ignore
/// optinf_framework::export_plugin!(declare);
/// ```
#[macro_export]
macro_rules! export_plugin {
    ($declare:path) => {
        /// The plugin's ABI version (read by the host before anything else).
        #[allow(unsafe_code)]
        #[unsafe(no_mangle)]
        pub extern "C" fn optinf_plugin_abi_version() -> u32 {
            $crate::plugin::ABI_VERSION
        }

        /// The plugin's entry table.
        #[allow(unsafe_code)]
        #[unsafe(no_mangle)]
        pub extern "C" fn optinf_plugin_api() -> *const $crate::plugin::abi::PluginApi {
            static API: ::std::sync::OnceLock<usize> = ::std::sync::OnceLock::new();
            *API.get_or_init(|| $crate::plugin::guest::entry($declare) as usize)
                as *const $crate::plugin::abi::PluginApi
        }

        /// Why the entry table is null (the declaration's panic message), or null.
        #[allow(unsafe_code)]
        #[unsafe(no_mangle)]
        pub extern "C" fn optinf_plugin_declaration_error() -> *const ::std::ffi::c_char {
            $crate::plugin::guest::declaration_error()
        }
    };
}
