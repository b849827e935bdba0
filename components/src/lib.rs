//! # optinf-components
//!
//! The option model's built-in components (Sect. 2.2.2, Sect. 5), each a registered kind usable
//! from a JSON spec:
//!
//! | family | kinds |
//! |---|---|
//! | feature maps | `tabular` |
//! | activations | `tabular` |
//! | terminations | `tabular` |
//! | sub-policies | `categorical` |
//!
//! [`register`] adds them to a registry, exactly as a plugin's loader does.

pub mod activation;
pub mod features;
pub mod sub_policy;
pub mod termination;
mod util;

use optinf_framework::registry::{Origin, Registry};

pub use activation::tabular::TabularActivation;
pub use features::tabular::TabularFeatures;
pub use sub_policy::categorical::CategoricalSubPolicy;
pub use termination::tabular::TabularTermination;

/// Registers this crate's kinds.
pub fn register(registry: &mut Registry) -> optinf_framework::Result<()> {
    let mut r = registry.registrar(Origin::built_in("optinf-components"));
    r.feature_map(
        "tabular",
        "one-hot encoding of a Discrete state",
        TabularFeatures::build,
    )?;
    r.activation(
        "tabular",
        "a categorical over options for each discrete state",
        TabularActivation::build,
    )?;
    r.termination(
        "tabular",
        "a Bernoulli termination probability for each discrete state",
        TabularTermination::build,
    )?;
    r.sub_policy(
        "categorical",
        "a state-independent categorical over discrete actions",
        CategoricalSubPolicy::build,
    )?;
    Ok(())
}
