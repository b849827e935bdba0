//! # optinf-components
//!
//! The option model's built-in components (Sect. 2.2.2, Sect. 5), each a registered kind usable
//! from a JSON spec:
//!
//! | family | kind | what it is | settings |
//! |---|---|---|---|
//! | feature map | `tabular` | one-hot of a `Discrete(n)` state ([`TabularFeatures`]) | [`TabularFeaturesSettings`] |
//! | feature map | `polynomial` | all monomials of degree ≤ n of inputs scaled to [−1, 1]; degree 2 is the paper's squared expansion ([`PolynomialFeatures`]) | [`PolynomialSettings`] |
//! | feature map | `fourier` | full coupled Fourier basis of order n, (n + 1)^d features ([`FourierFeatures`]) | [`FourierSettings`] |
//! | feature map | `periodic` | chosen angle dimensions → (sin, cos), others passed through ([`PeriodicFeatures`]) | [`PeriodicSettings`] |
//! | feature map | `bias` | the input with a constant 1 appended ([`BiasFeatures`]) | [`BiasSettings`] |
//! | feature map | `concat` | identity; names the concatenation of a list of inputs ([`ConcatFeatures`]) | [`ConcatSettings`] |
//! | activation | `tabular` | a categorical over options per discrete state ([`TabularActivation`]) | [`TabularActivationSettings`] |
//! | activation | `softmax` | multinomial logistic regression over features, Newton/IRLS ([`SoftmaxActivation`]) | [`SoftmaxActivationSettings`] |
//! | termination | `tabular` | a Bernoulli per discrete state ([`TabularTermination`]) | [`TabularTerminationSettings`] |
//! | termination | `logistic` | logistic regression over features, Newton/IRLS ([`LogisticTermination`]) | [`LogisticTerminationSettings`] |
//! | termination | `always` | β ≡ 1, terminations disabled (Fig. 7b) ([`FixedTermination`]) | [`AlwaysTerminationSettings`] |
//! | termination | `constant` | β ≡ p, a fixed termination prior (Fig. 7a) ([`FixedTermination`]) | [`ConstantTerminationSettings`] |
//! | sub-policy | `categorical` | a state-independent categorical over discrete actions ([`CategoricalSubPolicy`]) | [`CategoricalSettings`] |
//! | sub-policy | `softmax` | a categorical over discrete actions, logits linear in features ([`SoftmaxSubPolicy`]) | [`SoftmaxSubPolicySettings`] |
//! | sub-policy | `tabular` | a categorical over discrete actions per discrete state, closed form ([`TabularSubPolicy`]) | [`TabularSubPolicySettings`] |
//! | sub-policy | `linear_gaussian` | a ~ N(W φ, Σ), full or diagonal Σ, weighted ridge least squares ([`LinearGaussian`]) | [`LinearGaussianSettings`] |
//!
//! Each kind's module documents its spec fields, its fit (the equation it maximises), its
//! parameter vector (what damping mixes) and its `perturb`. Every kind passes the framework's
//! conformance kit ([`optinf_framework::conformance`]); `tests/conformance.rs` runs it.
//!
//! Each kind's settings struct holds the fields of its spec object (besides `"type"` and the
//! graph link), with the same names and defaults, its saved parameters included; its doc
//! comments are the descriptions of its JSON Schema. [`register`] adds the kinds to a registry,
//! exactly as a plugin's loader does; the registry parses each spec object into the kind's
//! settings and checks them before the factory runs. A Rust program builds a model spec from
//! them with the typed builder, which writes the JSON the command line reads:
//!
//! ```
//! use optinf_components::{
//!     BiasSettings, LinearGaussianSettings, LogisticTerminationSettings, PolynomialSettings,
//!     SoftmaxActivationSettings,
//! };
//! use optinf_framework::settings::KindSettingsExt;
//! use optinf_framework::spec::ModelSpec;
//!
//! let spec = ModelSpec::builder()
//!     .options(3)
//!     .feature("quad", PolynomialSettings::degree(2).on("state"))
//!     .feature("lin", BiasSettings::default().on("state"))
//!     .activation(SoftmaxActivationSettings::default().on("quad"))
//!     .termination(LogisticTerminationSettings { init_prob: 0.2, ..Default::default() }.on("quad"))
//!     .sub_policy(LinearGaussianSettings::default().on("lin"))
//!     .build()
//!     .unwrap();
//! assert_eq!(spec.termination["init_prob"], 0.2);
//! assert_eq!(spec.features["quad"]["degree"], 2);
//!
//! // The builder runs the settings' checks, with the registry's messages.
//! let err = ModelSpec::builder()
//!     .options(3)
//!     .activation(SoftmaxActivationSettings::l2(-1.0))
//!     .build()
//!     .unwrap_err();
//! assert_eq!(err.to_string(), "activation (kind `softmax`): `l2` -1 must be a finite number ≥ 0");
//!
//! let mut registry = optinf_framework::Registry::new();
//! optinf_components::register(&mut registry).unwrap();
//! assert!(registry.feature_maps().known().contains(&"polynomial".to_string()));
//! ```

/// Implements `Parametric` for a kind whose saved form and parameter vector are those of one
/// field (a per-state table or a multinomial logit): `kind` is the kind's name and `place` names
/// the kind in the input errors of `set_parameters`.
macro_rules! parametric_from_field {
    ($component:ty, $kind:literal, $field:ident, $place:expr) => {
        impl optinf_framework::component::Parametric for $component {
            fn kind(&self) -> &str {
                $kind
            }

            fn to_spec(&self) -> serde_json::Value {
                self.$field.to_spec()
            }

            fn parameters(&self) -> Vec<f64> {
                self.$field.parameters()
            }

            fn set_parameters(&mut self, parameters: &[f64]) -> optinf_framework::Result<()> {
                self.$field.set_parameters($place, parameters)
            }

            fn free_parameters(&self) -> usize {
                self.$field.free_parameters()
            }
        }
    };
}

pub mod activation;
pub mod features;
pub mod glm;
mod kind_settings;
mod logit;
pub mod sub_policy;
mod table;
pub mod termination;
mod util;
mod vmath;

pub use util::{MAX_PARAMETERS, ScaleSpec};

use optinf_framework::registry::{Origin, Registry};

pub use activation::softmax::{SoftmaxActivation, SoftmaxActivationSettings};
pub use activation::tabular::{TabularActivation, TabularActivationSettings};
pub use features::bias::{BiasFeatures, BiasSettings};
pub use features::concat::{ConcatFeatures, ConcatSettings};
pub use features::fourier::{FourierFeatures, FourierSettings};
pub use features::periodic::{PeriodicFeatures, PeriodicSettings};
pub use features::polynomial::{PolynomialFeatures, PolynomialSettings};
pub use features::tabular::{TabularFeatures, TabularFeaturesSettings};
pub use sub_policy::categorical::{CategoricalSettings, CategoricalSubPolicy};
pub use sub_policy::linear_gaussian::{CovarianceKind, LinearGaussian, LinearGaussianSettings};
pub use sub_policy::softmax::{SoftmaxSubPolicy, SoftmaxSubPolicySettings};
pub use sub_policy::tabular::{TabularSubPolicy, TabularSubPolicySettings};
pub use termination::constant::{
    AlwaysTerminationSettings, ConstantTerminationSettings, FixedTermination,
};
pub use termination::logistic::{LogisticTermination, LogisticTerminationSettings};
pub use termination::tabular::{TabularTermination, TabularTerminationSettings};

/// Registers this crate's kinds, each with its settings struct (the registry parses and checks
/// a spec object into it before the factory runs, and publishes its JSON Schema).
pub fn register(registry: &mut Registry) -> optinf_framework::Result<()> {
    let mut r = registry.registrar(Origin::built_in("optinf-components"));
    r.typed_feature_map(
        "one-hot encoding of a Discrete state",
        TabularFeatures::boxed,
    )?;
    r.typed_feature_map(
        "all monomials of degree ≤ n of the inputs scaled to [-1, 1] (degree 2: squared expansion)",
        PolynomialFeatures::boxed,
    )?;
    r.typed_feature_map(
        "full Fourier basis of order n on inputs scaled to [0, 1] (Konidaris et al. 2011)",
        FourierFeatures::boxed,
    )?;
    r.typed_feature_map(
        "chosen angle dimensions as (sin, cos), the others passed through",
        PeriodicFeatures::boxed,
    )?;
    r.typed_feature_map(
        "the input with a constant 1 column appended",
        BiasFeatures::boxed,
    )?;
    r.typed_feature_map(
        "identity: names the concatenation of a list of input nodes",
        ConcatFeatures::boxed,
    )?;
    r.typed_activation(
        "a categorical over options for each discrete state",
        TabularActivation::boxed,
    )?;
    r.typed_activation(
        "multinomial logistic regression over features (Newton/IRLS, L2)",
        SoftmaxActivation::boxed,
    )?;
    r.typed_termination(
        "a Bernoulli termination probability for each discrete state",
        TabularTermination::boxed,
    )?;
    r.typed_termination(
        "logistic regression over features (Newton/IRLS, L2, init_prob)",
        LogisticTermination::boxed,
    )?;
    r.typed_termination(
        "terminate at every step (terminations disabled)",
        |s: AlwaysTerminationSettings, ctx| Ok(Box::new(FixedTermination::from_always(s, ctx)?)),
    )?;
    r.typed_termination(
        "a fixed termination probability p",
        |s: ConstantTerminationSettings, ctx| {
            Ok(Box::new(FixedTermination::from_constant(s, ctx)?))
        },
    )?;
    r.typed_sub_policy(
        "a state-independent categorical over discrete actions",
        CategoricalSubPolicy::boxed,
    )?;
    r.typed_sub_policy(
        "a categorical over discrete actions with logits linear in the features",
        SoftmaxSubPolicy::boxed,
    )?;
    r.typed_sub_policy(
        "a categorical over discrete actions for each discrete state (the flat tabular policy)",
        TabularSubPolicy::boxed,
    )?;
    r.typed_sub_policy(
        "a Gaussian over Box actions with mean W φ(s) and a full or diagonal covariance",
        LinearGaussian::boxed,
    )?;
    Ok(())
}
