//! # optinf
//!
//! Option discovery for reinforcement learning by probabilistic inference (Daniel, van Hoof,
//! Peters, Neumann 2016): the library. It re-exports the workspace's crates, builds and fits
//! models from typed specs with every built-in kind ([`build`], [`fit`]), and runs experiment
//! specs into run folders ([`experiment`]). The `optinf` program is the crate `optinf-cli`.
//!
//! The paper's pendulum imitation (Sect. 5.1) from Rust, with typed settings and no JSON:
//!
//! ```
//! use optinf::prelude::*;
//!
//! let physics = PendulumSettings::default();
//! let mut pendulum = Pendulum::new(physics.clone())?;
//! let mut expert = PendulumDemonstrator::new(&physics, PendulumDemoSettings::default())?;
//! let demonstrations = record(&mut pendulum, &mut expert, 5, 0)?;
//! let spec = ModelSpec::builder()
//!     .options(3)
//!     .feature("quad", PolynomialSettings::degree(2).on("state"))
//!     .feature("lin", BiasSettings::default().on("state"))
//!     .activation(SoftmaxActivationSettings::default().on("quad"))
//!     .termination(LogisticTerminationSettings::init_prob(0.5).on("quad"))
//!     .sub_policy(LinearGaussianSettings::default().on("lin"))
//!     .build()?;
//! let fitted = optinf::fit(&spec, &demonstrations)?;
//! let ll: Vec<f64> = fitted.outcome.history.iter().map(|r| r.log_likelihood).collect();
//! assert!(ll.windows(2).all(|w| w[1] >= w[0] - 1e-9 * w[0].abs())); // EM never descends
//! # Ok::<(), optinf::framework::Error>(())
//! ```
//!
//! [`experiment::Experiment`] runs a whole experiment spec the same way the program does.

pub use optinf_baselines as baselines;
pub use optinf_components as components;
pub use optinf_envs as envs;
pub use optinf_framework as framework;
pub use optinf_rl as rl;

use optinf_framework::em::EmOutcome;
use optinf_framework::registry::Registry;
use optinf_framework::{Dataset, ModelSpec, OptionModel, Result};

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
    Ok(registry_and_plugins(paths)?.0)
}

/// The built-in registry plus the kinds of the plugins at `paths`, and what was loaded (each
/// library's path and SHA-256: loading a plugin runs its code, so a program says what it ran).
pub fn registry_and_plugins<P: AsRef<std::path::Path>>(
    paths: &[P],
) -> optinf_framework::Result<(Registry, Vec<optinf_framework::plugin::LoadedPlugin>)> {
    let mut registry = registry()?;
    let mut loaded = Vec::with_capacity(paths.len());
    for p in paths {
        loaded.push(optinf_framework::plugin::load_plugin(
            p.as_ref(),
            &mut registry,
        )?);
    }
    Ok((registry, loaded))
}

/// Builds the model of `spec` over the spaces of `data` (unless the spec names its own), with
/// every built-in kind and the spec's plugins (paths relative to the working folder).
pub fn build(spec: &ModelSpec, data: &Dataset) -> Result<OptionModel> {
    let registry = registry_with_plugins(&spec.plugins)?;
    OptionModel::for_data(spec, &registry, data)
}

/// A model fitted by [`fit`], and how EM went.
#[derive(Debug)]
pub struct Fitted {
    /// The model, holding the fitted parameters.
    pub model: OptionModel,
    /// The EM run whose parameters it holds.
    pub outcome: EmOutcome,
}

/// Imitation learning in one call: [`build`], then [`OptionModel::fit`] with the spec's seed,
/// initialisation and EM settings.
pub fn fit(spec: &ModelSpec, data: &Dataset) -> Result<Fitted> {
    let mut model = build(spec, data)?;
    let outcome = model.fit(data)?;
    Ok(Fitted { model, outcome })
}

/// Plugin paths of a spec file resolved against the spec's folder (absolute paths are kept).
pub fn resolve_plugins(
    spec_file: &std::path::Path,
    plugins: &[std::path::PathBuf],
) -> Vec<std::path::PathBuf> {
    resolve_plugins_in(
        spec_file
            .parent()
            .unwrap_or_else(|| std::path::Path::new(".")),
        plugins,
    )
}

/// Plugin paths resolved against the folder `base` (absolute paths are kept).
pub fn resolve_plugins_in(
    base: &std::path::Path,
    plugins: &[std::path::PathBuf],
) -> Vec<std::path::PathBuf> {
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

/// What a program that builds and fits option models usually needs: the typed spec builder, the
/// built-in kinds' settings, the data types, the environments and their demonstrators.
pub mod prelude {
    pub use optinf_components::*;
    pub use optinf_envs::{
        GridDemoSettings, GridDemonstrator, GridWorld, GridWorldSettings, Pendulum,
        PendulumDemoSettings, PendulumDemonstrator, PendulumSettings, record,
    };
    pub use optinf_framework::em::{EmObserver, EmOutcome, Every, IterationReport};
    pub use optinf_framework::settings::KindSettingsExt;
    pub use optinf_framework::spec::{EmSpec, InitSpec, ModelSpec};
    pub use optinf_framework::{Dataset, Environment, OptionModel, Space, Trajectory};
}

pub mod experiment;
#[cfg(feature = "plots")]
pub mod plots;
pub mod plugin_check;
pub mod schema;
