//! The settings structs of the grid-world kinds: [`GridWorldSettings`] for `grid` (a map and the
//! rules), and one wrapper of the rules ([`GridSettings`]) per built-in map — its own Rust type,
//! so that the typed builder and the registry tell the kinds apart while they share one shape.

use std::path::PathBuf;

use optinf_framework::error::SpecError;
use optinf_framework::settings::{KindSettings, family};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::world::GridSettings;

/// The settings of a `grid` environment, a grid world on any text map:
/// `{"type": "grid", "map": "file.txt"}` or `{"type": "grid", "map_text": "S..\n..G"}`, with
/// the rules of [`GridSettings`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct GridWorldSettings {
    /// The map file (`#` obstacle, `.` free, `S` start, `G` goal; one line per row), relative
    /// to the working directory. Give either `map` or `map_text`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map: Option<PathBuf>,
    /// The map itself, rows separated by newlines, in the format of a map file. Give either
    /// `map` or `map_text`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map_text: Option<String>,
    /// The probability that a move goes where intended (a failed move goes to one of the four
    /// adjacent cells uniformly): a probability in [0, 1]. Default 0.8 (the paper's).
    #[serde(default = "default_success_prob")]
    #[schemars(range(min = 0.0, max = 1.0))]
    pub success_prob: f64,
    /// The steps per episode T, an integer ≥ 1; reaching the goal at step t pays T − t. Default
    /// 500 (the paper's).
    #[serde(default = "default_steps")]
    #[schemars(range(min = 1))]
    pub steps: usize,
}

fn default_success_prob() -> f64 {
    GridSettings::default().success_prob
}

fn default_steps() -> usize {
    GridSettings::default().steps
}

impl GridWorldSettings {
    /// The map in file `path`, with the paper's rules.
    pub fn from_file(path: impl Into<PathBuf>) -> Self {
        GridWorldSettings {
            map: Some(path.into()),
            map_text: None,
            success_prob: default_success_prob(),
            steps: default_steps(),
        }
    }

    /// The map `text` (the format of a map file), with the paper's rules.
    pub fn from_text(text: impl Into<String>) -> Self {
        GridWorldSettings {
            map: None,
            map_text: Some(text.into()),
            success_prob: default_success_prob(),
            steps: default_steps(),
        }
    }

    /// The rules (`success_prob`, `steps`).
    pub fn rules(&self) -> GridSettings {
        GridSettings {
            success_prob: self.success_prob,
            steps: self.steps,
        }
    }
}

impl KindSettings for GridWorldSettings {
    type Family = family::Environment;
    const KIND: &'static str = super::GRID_KIND;

    /// The rules, and exactly one of `map` and `map_text`.
    fn check(&self, place: &str) -> Result<(), SpecError> {
        self.rules().validate(place)?;
        match (&self.map, &self.map_text) {
            (Some(_), Some(_)) => Err(SpecError::invalid(
                place,
                "give either `map` (a file) or `map_text`, not both",
            )),
            (None, None) => Err(SpecError::invalid(
                place,
                "kind `grid` needs `map` (a map file) or `map_text` (the map itself); the built-in maps are the kinds two_rooms, corridors and obstacles",
            )),
            _ => Ok(()),
        }
    }
}

/// Defines the settings struct of a built-in map's kind: the rules, as a distinct type.
macro_rules! named_map_settings {
    ($(#[$doc:meta])* $name:ident, $kind:literal) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
        #[serde(transparent)]
        pub struct $name(pub GridSettings);

        impl From<GridSettings> for $name {
            fn from(rules: GridSettings) -> Self {
                $name(rules)
            }
        }

        impl From<$name> for GridSettings {
            fn from(settings: $name) -> Self {
                settings.0
            }
        }

        impl KindSettings for $name {
            type Family = family::Environment;
            const KIND: &'static str = $kind;

            fn check(&self, place: &str) -> Result<(), SpecError> {
                self.0.validate(place)
            }
        }
    };
}

named_map_settings!(
    /// The settings of a `two_rooms` environment (the built-in 20×20 map of two rooms joined by
    /// one doorway): the rules of [`GridSettings`], `{"type": "two_rooms", ...}`.
    TwoRoomsSettings,
    "two_rooms"
);

named_map_settings!(
    /// The settings of a `corridors` environment (the built-in 20×20 map of two elongated
    /// corridors, then a big room with the goal): the rules of [`GridSettings`],
    /// `{"type": "corridors", ...}`.
    CorridorsSettings,
    "corridors"
);

named_map_settings!(
    /// The settings of an `obstacles` environment (the built-in 20×20 map of two obstacles in
    /// the open): the rules of [`GridSettings`], `{"type": "obstacles", ...}`.
    ObstaclesSettings,
    "obstacles"
);
