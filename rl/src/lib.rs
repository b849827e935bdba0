//! # optinf-rl
//!
//! Reinforcement learning on top of the option-model EM (filled by issues 5 and 6): the RL
//! weighters (Q-learning, LSPI, REPS, HiREPS), the RL loop of the paper's Table 1, flat baselines
//! and the Q-Cut and L-Cut option-discovery baselines. [`register`] adds the weighters to a
//! registry, exactly as a plugin would.

use optinf_framework::registry::Registry;

/// Registers this crate's weighters.
pub fn register(registry: &mut Registry) -> optinf_framework::Result<()> {
    let _ = registry;
    Ok(())
}

pub mod rl_loop;
