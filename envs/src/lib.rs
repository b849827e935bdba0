//! # optinf-envs
//!
//! The environments of the paper's experiments and their demonstration policies:
//!
//! | kind | what | module | settings |
//! |---|---|---|---|
//! | `pendulum` | the under-powered pendulum swing-up (Sect. 5.1, `docs/algorithms.md#pendulum`) | [`pendulum`] | [`PendulumSettings`] |
//! | `two_rooms`, `corridors`, `obstacles` | the three grid worlds of Sect. 5.2.1 (`docs/algorithms.md#grid-worlds`) | [`grid`] | [`TwoRoomsSettings`], [`CorridorsSettings`], [`ObstaclesSettings`] (each the rules, [`GridSettings`]) |
//! | `grid` | a grid world on any text map | [`grid`] | [`GridWorldSettings`] |
//!
//! [`demos`] holds the demonstration policies ([`PendulumDemoSettings`], [`GridDemoSettings`])
//! and [`demos::record`], which turns their episodes into a data set;
//! [`grid::value_iteration`] solves a grid world's known model. [`register`] adds the kinds to a
//! registry, exactly as a plugin would; the registry parses and checks each environment object
//! into the kind's settings struct, whose doc comments are the descriptions of its JSON Schema.
//!
//! ```
//! use optinf_envs::{demos, Pendulum, PendulumSettings};
//! let mut env = Pendulum::new(PendulumSettings { steps: 50, ..PendulumSettings::default() }).unwrap();
//! let mut demo = demos::demonstrator_for(&env, &serde_json::Value::Null).unwrap();
//! let data = demos::record(&mut env, demo.as_mut(), 2, 7).unwrap();
//! assert_eq!(data.len(), 2);
//! assert_eq!(data.trajectories()[0].len(), 50);
//! ```

pub mod demos;
pub mod grid;
pub mod pendulum;

use optinf_framework::registry::{Origin, Registry};
use optinf_framework::settings::KindSettings;

pub use demos::{
    Demonstrator, GridDemoSettings, GridDemonstrator, PendulumDemoSettings, PendulumDemonstrator,
    demonstrator, demonstrator_for, record,
};
pub use grid::{
    CorridorsSettings, GridMap, GridSettings, GridWorld, GridWorldSettings, MapError,
    ObstaclesSettings, TwoRoomsSettings,
};
pub use pendulum::{Pendulum, PendulumSettings};

/// Registers this crate's environments, each with its settings struct: `pendulum`
/// ([`PendulumSettings`]), `grid` ([`GridWorldSettings`]), `two_rooms`, `corridors` and
/// `obstacles` ([`TwoRoomsSettings`], [`CorridorsSettings`], [`ObstaclesSettings`]).
pub fn register(registry: &mut Registry) -> optinf_framework::Result<()> {
    let mut r = registry.registrar(Origin::built_in("optinf-envs"));
    r.typed_environment(
        "under-powered pendulum swing-up: 10 kg, 0.5 m, 30 Nm cap, 100 steps at 33 Hz (paper Sect. 5.1)",
        Pendulum::boxed,
    )?;
    r.typed_environment(
        "grid world on a text map: {\"map\": \"file.txt\"} or {\"map_text\": \"...\"} (paper Sect. 5.2.1 rules)",
        grid::boxed_grid,
    )?;
    r.typed_environment(
        summary_of(TwoRoomsSettings::KIND),
        grid::boxed_named::<TwoRoomsSettings>,
    )?;
    r.typed_environment(
        summary_of(CorridorsSettings::KIND),
        grid::boxed_named::<CorridorsSettings>,
    )?;
    r.typed_environment(
        summary_of(ObstaclesSettings::KIND),
        grid::boxed_named::<ObstaclesSettings>,
    )?;
    Ok(())
}

/// The summary of a built-in map's kind.
fn summary_of(kind: &str) -> &'static str {
    grid::NAMED_MAPS
        .iter()
        .find(|(k, _, _)| *k == kind)
        .map_or("grid world on a built-in map", |(_, summary, _)| *summary)
}
