//! What the kinds' settings structs share: the checks that name the kind they run for, the
//! `KindSettings` implementation built on them, and the spec error of an invalid setting.
//!
//! Each kind's module defines its public settings struct (the spec object's fields besides
//! `"type"` and the graph link, see [`optinf_framework::settings`]); the registry parses a spec
//! object into it and runs its context-free checks before the factory, which adds the checks
//! that need the context (widths, the number of options, the action space).

use optinf_framework::error::SpecError;

/// The context-free checks of a kind's settings, naming the kind they were registered as: a
/// plugin may register a built-in factory under its own name (`ns/kind`), and its messages then
/// name that kind.
pub(crate) trait CheckAs {
    /// Checks the settings of the spec object at `place`, of kind `kind`.
    fn check_as(&self, place: &str, kind: &str) -> Result<(), SpecError> {
        let _ = (place, kind);
        Ok(())
    }
}

/// The spec error of an invalid setting of `kind` at `place`.
pub(crate) fn invalid(place: &str, kind: &str, message: String) -> SpecError {
    SpecError::InvalidParams {
        place: place.to_string(),
        kind: kind.to_string(),
        message,
    }
}

/// A pseudo-count c of a closed-form fit: finite and ≥ 0.
pub(crate) fn check_pseudo_count(place: &str, kind: &str, c: f64) -> Result<(), SpecError> {
    if c.is_finite() && c >= 0.0 {
        Ok(())
    } else {
        Err(invalid(
            place,
            kind,
            format!("`pseudo_count` {c} must be a finite number ≥ 0"),
        ))
    }
}

/// A probability in [0, 1], the setting `field`.
pub(crate) fn check_probability(
    place: &str,
    kind: &str,
    field: &str,
    p: f64,
) -> Result<(), SpecError> {
    if (0.0..=1.0).contains(&p) {
        Ok(())
    } else {
        Err(invalid(
            place,
            kind,
            format!("`{field}` {p} must be a probability in [0, 1]"),
        ))
    }
}

/// Implements [`KindSettings`](optinf_framework::settings::KindSettings) for a settings struct
/// of the family `$family` (a marker of [`optinf_framework::settings::family`]) registered as
/// `$kind`, checking it with its [`CheckAs`] implementation.
macro_rules! kind_settings {
    ($settings:ty, $family:ident, $kind:expr) => {
        impl optinf_framework::settings::KindSettings for $settings {
            type Family = optinf_framework::settings::family::$family;
            const KIND: &'static str = $kind;

            fn check(&self, place: &str) -> Result<(), optinf_framework::error::SpecError> {
                crate::kind_settings::CheckAs::check_as(self, place, $kind)
            }
        }
    };
}

pub(crate) use kind_settings;

/// Adds the factories of a kind to its component type, given its
/// `fn from_settings_as(settings, ctx, kind) -> Result<Self>` (which checks the settings, then
/// the context): the typed `from_settings`, the untyped registry factory `build`, and the boxed
/// typed factory `boxed` that `register` hands to the typed registrar.
macro_rules! factories {
    ($component:ident, $settings:ident, $ctx:ty, $family:ident) => {
        impl $component {
            #[doc = concat!(
                "The component that `settings` describe in the context `ctx`: the settings' own ",
                "checks ([`", stringify!($settings), "`]), then those against the context; spec ",
                "errors name the place and the field."
            )]
            pub fn from_settings(
                settings: $settings,
                ctx: &$ctx,
            ) -> optinf_framework::Result<Self> {
                Self::from_settings_as(
                    settings,
                    ctx,
                    <$settings as optinf_framework::settings::KindSettings>::KIND,
                )
            }

            #[doc = concat!(
                "The untyped registry factory: the spec object's fields parsed as [`",
                stringify!($settings), "`], then [`", stringify!($component),
                "::from_settings`]. For a registrar without settings types, e.g. a plugin that ",
                "registers this kind under its own name (its messages then name that kind)."
            )]
            pub fn build(
                params: &optinf_framework::registry::Params<'_>,
                ctx: &$ctx,
            ) -> optinf_framework::Result<Box<dyn optinf_framework::component::$family>> {
                Ok(Box::new(Self::from_settings_as(
                    params.parse()?,
                    ctx,
                    params.kind(),
                )?))
            }

            /// The typed registry factory: [`Self::from_settings`], boxed.
            pub(crate) fn boxed(
                settings: $settings,
                ctx: &$ctx,
            ) -> optinf_framework::Result<Box<dyn optinf_framework::component::$family>> {
                Ok(Box::new(Self::from_settings(settings, ctx)?))
            }
        }
    };
}

pub(crate) use factories;

/// Defines the settings struct of a kind without fields (`$name`, registered as `$kind` in the
/// family `$family`): its spec object is `{"type": kind}` and its graph link.
macro_rules! empty_settings {
    ($(#[$doc:meta])* $name:ident, $family:ident, $kind:literal) => {
        $(#[$doc])*
        #[derive(
            Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
        )]
        #[serde(deny_unknown_fields)]
        pub struct $name {}

        impl crate::kind_settings::CheckAs for $name {}

        crate::kind_settings::kind_settings!($name, $family, $kind);
    };
}

pub(crate) use empty_settings;
