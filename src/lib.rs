//! # optinf
//!
//! Option discovery for reinforcement learning by probabilistic inference: the facade over the
//! workspace's crates and the `optinf` command-line program.

pub use optinf_baselines as baselines;
pub use optinf_components as components;
pub use optinf_envs as envs;
pub use optinf_framework as framework;
pub use optinf_rl as rl;

use optinf_framework::registry::Registry;

/// A registry holding every built-in kind: components, environments and weighters.
pub fn registry() -> optinf_framework::Result<Registry> {
    let mut registry = Registry::new();
    optinf_components::register(&mut registry)?;
    optinf_envs::register(&mut registry)?;
    optinf_rl::register(&mut registry)?;
    Ok(registry)
}

/// The built-in registry plus the kinds of the plugins at `paths`.
pub fn registry_with_plugins<P: AsRef<std::path::Path>>(
    paths: &[P],
) -> optinf_framework::Result<Registry> {
    let mut registry = registry()?;
    for p in paths {
        optinf_framework::plugin::load_plugin(p.as_ref(), &mut registry)?;
    }
    Ok(registry)
}

/// Plugin paths of a spec file resolved against the spec's folder (absolute paths are kept).
pub fn resolve_plugins(
    spec_file: &std::path::Path,
    plugins: &[std::path::PathBuf],
) -> Vec<std::path::PathBuf> {
    let base = spec_file
        .parent()
        .unwrap_or_else(|| std::path::Path::new("."));
    plugins
        .iter()
        .map(|p| {
            if p.is_absolute() {
                p.clone()
            } else {
                base.join(p)
            }
        })
        .collect()
}

pub mod experiment;
#[cfg(feature = "plots")]
pub mod plots;
pub mod plugin_check;
