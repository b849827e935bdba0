//! Grid worlds of the paper's Sect. 5.2.1 (`docs/algorithms.md#grid-worlds`): [`map`] reads text maps,
//! [`world`] is the environment, [`value_iteration`] solves the known model, [`kinds`] holds the
//! settings of the registered kinds.
//!
//! Registered kinds:
//!
//! | kind | map | settings |
//! |---|---|---|
//! | `two_rooms` | `maps/two_rooms.txt`: a wall with one doorway (McGovern & Barto 2001) | [`TwoRoomsSettings`] |
//! | `corridors` | `maps/corridors.txt`: two elongated obstacles, then a big room with the goal | [`CorridorsSettings`] |
//! | `obstacles` | `maps/obstacles.txt`: two blocks in the open, no bottleneck states | [`ObstaclesSettings`] |
//! | `grid` | any map: `{"map": "path/to/file.txt"}` or `{"map_text": "S..\n..G"}` | [`GridWorldSettings`] |
//!
//! Every kind also takes the rules of [`GridSettings`]: `success_prob` (0.8) and `steps` (500). A
//! `map` path is read relative to the working directory.

pub mod kinds;
pub mod map;
pub mod value_iteration;
pub mod world;

use optinf_framework::env::Environment;
use optinf_framework::error::{Error, Result, SpecError};
use optinf_framework::registry::{EnvironmentContext, Params};
use optinf_framework::settings::KindSettings;
use serde_json::Value;

pub use kinds::{CorridorsSettings, GridWorldSettings, ObstaclesSettings, TwoRoomsSettings};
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

fn map_error(place: &str, source: &str, err: &MapError) -> Error {
    SpecError::invalid(place, format!("{source}: {err}")).into()
}

impl GridWorld {
    /// Builds the grid world of `kind` (`grid` or a built-in map) from spec parameters: the
    /// fields of [`GridWorldSettings`] for `grid`, of [`GridSettings`] for a built-in map.
    pub fn from_kind(kind: &str, params: &Value, place: &str) -> Result<GridWorld> {
        if kind == GRID_KIND {
            let settings: GridWorldSettings = Params::new(kind, place, params).parse()?;
            return GridWorld::from_settings(settings, place);
        }
        if named_map_text(kind).is_none() {
            return Err(SpecError::invalid(
                place,
                format!("`{kind}` is not a grid-world kind; known: grid, two_rooms, corridors, obstacles"),
            )
            .into());
        }
        let settings: GridSettings = Params::new(kind, place, params).parse()?;
        GridWorld::on_named_map(kind, settings, place)
    }

    /// The `grid` world that `settings` describe (the map file is read relative to the working
    /// directory); errors name `place`.
    pub fn from_settings(settings: GridWorldSettings, place: &str) -> Result<GridWorld> {
        settings.check(place)?;
        let rules = settings.rules();
        let (map, source) = match (settings.map, settings.map_text) {
            (Some(path), _) => {
                let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
                let shown = format!("map file {}", path.display());
                let map = GridMap::parse(&text).map_err(|e| map_error(place, &shown, &e))?;
                (map, MapSource::File(path))
            }
            (None, text) => {
                let text = text.unwrap_or_default();
                let map = GridMap::parse(&text).map_err(|e| map_error(place, "map_text", &e))?;
                (map, MapSource::Text)
            }
        };
        GridWorld::new(GRID_KIND, map, source, rules)
    }

    /// The built-in map of `kind` (`two_rooms`, `corridors` or `obstacles`) with the rules
    /// `settings`; errors name `place`.
    pub fn on_named_map(kind: &str, settings: GridSettings, place: &str) -> Result<GridWorld> {
        let text = named_map_text(kind).ok_or_else(|| {
            SpecError::invalid(
                place,
                format!("`{kind}` is not a built-in map; known: two_rooms, corridors, obstacles"),
            )
        })?;
        settings.validate(place)?;
        let map = GridMap::parse(text).map_err(|e| map_error(place, kind, &e))?;
        GridWorld::new(kind, map, MapSource::Named, settings)
    }

    /// A registry factory for `kind`, reading untyped parameters ([`GridWorld::from_kind`]).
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

/// The typed registry factory of the `grid` kind.
pub(crate) fn boxed_grid(
    settings: GridWorldSettings,
    ctx: &EnvironmentContext,
) -> Result<Box<dyn Environment>> {
    Ok(Box::new(GridWorld::from_settings(settings, &ctx.place)?))
}

/// The typed registry factory of a built-in map's kind `S::KIND`.
pub(crate) fn boxed_named<S>(settings: S, ctx: &EnvironmentContext) -> Result<Box<dyn Environment>>
where
    S: KindSettings + Into<GridSettings>,
{
    Ok(Box::new(GridWorld::on_named_map(
        S::KIND,
        settings.into(),
        &ctx.place,
    )?))
}
