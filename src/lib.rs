//! # optinf
//!
//! Option discovery for reinforcement learning by probabilistic inference: the facade over the
//! workspace's crates and the `optinf` command-line program.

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

pub mod experiment;
pub mod plots;
