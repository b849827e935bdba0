//! # optinf-envs
//!
//! Environments of the paper's experiments (filled by issue 4): the under-powered pendulum
//! swing-up (Sect. 5.1), grid worlds read from text maps (Sect. 5.2.1) and their demonstration
//! policies. [`register`] adds them to a registry, exactly as a plugin would.

use optinf_framework::registry::Registry;

/// Registers this crate's environments.
pub fn register(registry: &mut Registry) -> optinf_framework::Result<()> {
    let _ = registry;
    Ok(())
}
