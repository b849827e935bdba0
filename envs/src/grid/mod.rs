//! Grid worlds of the paper's Sect. 5.2.1 (ALGORITHMS §7.2): [`map`] reads text maps,
//! [`world`] is the environment, [`value_iteration`] solves the known model.
//!
//! Registered kinds:
//!
//! | kind | map |
//! |---|---|
//! | `two_rooms` | `maps/two_rooms.txt`: a wall with one doorway (McGovern & Barto 2001) |
//! | `corridors` | `maps/corridors.txt`: two elongated obstacles, then a big room with the goal |
//! | `obstacles` | `maps/obstacles.txt`: two blocks in the open, no bottleneck states |
//! | `grid` | any map: `{"map": "path/to/file.txt"}` or `{"map_text": "S..\n..G"}` |
//!
//! Every kind also takes `success_prob` (0.8) and `steps` (500). A `map` path is read relative to
//! the working directory.

pub mod map;
pub mod value_iteration;
pub mod world;

use std::path::PathBuf;

use optinf_framework::env::Environment;
use optinf_framework::error::{Error, Result, SpecError};
use optinf_framework::registry::{EnvironmentContext, Params};
use serde::Deserialize;
use serde_json::Value;

pub use map::{Direction, GridMap, MapError};
pub use value_iteration::{Solution, solve};
pub use world::{GridSettings, GridWorld, MapSource, SLIP_DIRECTIONS};

/// The kind that reads any map.
pub const GRID_KIND: &str = "grid";

/// The built-in maps: (kind, summary, text).
pub const NAMED_MAPS: [(&str, &str, &str); 3] = [
    (
        "two_rooms",
        "grid world, 20×20: two rooms joined by one doorway (paper Sect. 5.2.1)",
        include_str!("../../maps/two_rooms.txt"),
    ),
    (
        "corridors",
        "grid world, 20×20: two elongated corridors, then a big room with the goal (paper Sect. 5.2.1)",
        include_str!("../../maps/corridors.txt"),
    ),
    (
        "obstacles",
        "grid world, 20×20: two obstacles in the open, no bottleneck (paper Sect. 5.2.1)",
        include_str!("../../maps/obstacles.txt"),
    ),
];

/// The text of a built-in map.
pub fn named_map_text(kind: &str) -> Option<&'static str> {
    NAMED_MAPS
        .iter()
        .find(|(k, _, _)| *k == kind)
        .map(|(_, _, text)| *text)
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GridParams {
    #[serde(default)]
    map: Option<PathBuf>,
    #[serde(default)]
    map_text: Option<String>,
    #[serde(default = "default_success_prob")]
    success_prob: f64,
    #[serde(default = "default_steps")]
    steps: usize,
}

fn default_success_prob() -> f64 {
    GridSettings::default().success_prob
}

fn default_steps() -> usize {
    GridSettings::default().steps
}

fn map_error(place: &str, source: &str, err: &MapError) -> Error {
    SpecError::invalid(place, format!("{source}: {err}")).into()
}

impl GridWorld {
    /// Builds the grid world of `kind` (`grid` or a built-in map) from spec parameters.
    pub fn from_kind(kind: &str, params: &Value, place: &str) -> Result<GridWorld> {
        if kind == GRID_KIND {
            let p: GridParams = Params::new(kind, place, params).parse()?;
            let settings = GridSettings {
                success_prob: p.success_prob,
                steps: p.steps,
            };
            settings.validate(place)?;
            let (map, source) = match (p.map, p.map_text) {
                (Some(path), None) => {
                    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
                    let shown = format!("map file {}", path.display());
                    let map = GridMap::parse(&text).map_err(|e| map_error(place, &shown, &e))?;
                    (map, MapSource::File(path))
                }
                (None, Some(text)) => {
                    let map =
                        GridMap::parse(&text).map_err(|e| map_error(place, "map_text", &e))?;
                    (map, MapSource::Text)
                }
                (Some(_), Some(_)) => {
                    return Err(SpecError::invalid(
                        place,
                        "give either `map` (a file) or `map_text`, not both",
                    )
                    .into());
                }
                (None, None) => {
                    return Err(SpecError::invalid(
                        place,
                        "kind `grid` needs `map` (a map file) or `map_text` (the map itself); the built-in maps are the kinds two_rooms, corridors and obstacles",
                    )
                    .into());
                }
            };
            return GridWorld::new(kind, map, source, settings);
        }
        let text = named_map_text(kind).ok_or_else(|| {
            SpecError::invalid(
                place,
                format!("`{kind}` is not a grid-world kind; known: grid, two_rooms, corridors, obstacles"),
            )
        })?;
        let settings: GridSettings = Params::new(kind, place, params).parse()?;
        settings.validate(place)?;
        let map = GridMap::parse(text).map_err(|e| map_error(place, kind, &e))?;
        GridWorld::new(kind, map, MapSource::Named, settings)
    }

    /// A registry factory for `kind`.
    pub fn factory(
        kind: &'static str,
    ) -> impl Fn(&Params<'_>, &EnvironmentContext) -> Result<Box<dyn Environment>> + Send + Sync + 'static
    {
        move |params, ctx| {
            Ok(
                Box::new(GridWorld::from_kind(kind, params.json(), &ctx.place)?)
                    as Box<dyn Environment>,
            )
        }
    }

    /// One of the built-in maps with the paper's settings.
    pub fn named(kind: &str) -> Result<GridWorld> {
        GridWorld::from_kind(kind, &Value::Null, kind)
    }
}
