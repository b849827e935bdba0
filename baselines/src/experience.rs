//! Experience in a grid world: one primitive [`Transition`], the grid's dynamics driven directly
//! ([`GridDynamics`]) so that an episode can run to `T_max` = 10 000 steps
//! (`docs/algorithms.md#baselines`), and random walks for the cut checks of
//! `baselines/tests/cuts.rs`.
//!
//! Why drive the dynamics directly instead of calling [`optinf_framework::Environment::step`]:
//! the world's `steps` setting (T = 500 in the paper) is both the episode length *and* the `T` of
//! its goal reward `T − t`. The cut experiments run episodes until the goal or `T_max` steps,
//! so [`GridDynamics`] keeps the world's reward function with the world's own `T`
//! (identical rewards to the proposed method's up to step T; past it the goal pays
//! `max(0, T − t) = 0` and every other step still −1) and only lifts the step limit. The moves are
//! sampled exactly as [`GridWorld`]'s `step` does: with probability `success_prob` the intended
//! direction, otherwise one of [`SLIP_DIRECTIONS`] uniformly; a blocked move stays in place.

use optinf_envs::grid::{Direction, GridWorld, SLIP_DIRECTIONS};
use optinf_framework::error::{Error, Result};
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

/// One primitive step `(s, a, r, s', done)`. `done` is true only when `next` is the goal (a true
/// terminal state), never for a time-out (a time-out still bootstraps from `Q(s', ·)`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Transition {
    /// The cell `s` the step started in.
    pub state: usize,
    /// The primitive action `a` (0 up, 1 down, 2 left, 3 right).
    pub action: usize,
    /// The reward `r`.
    pub reward: f64,
    /// The cell `s'` reached.
    pub next: usize,
    /// Whether `s'` is the goal.
    pub done: bool,
}

/// Number of primitive actions of a grid world.
pub const N_ACTIONS: usize = 4;

/// A grid world's transition and reward functions, without its step limit (module docs).
#[derive(Debug, Clone, Copy)]
pub struct GridDynamics<'a> {
    world: &'a GridWorld,
}

impl<'a> GridDynamics<'a> {
    /// The dynamics of `world`.
    pub fn new(world: &'a GridWorld) -> Self {
        GridDynamics { world }
    }

    /// The world.
    pub fn world(&self) -> &'a GridWorld {
        self.world
    }

    /// Number of cells (the size of the state space, obstacles included).
    pub fn cells(&self) -> usize {
        self.world.map().cells()
    }

    /// The start cell.
    pub fn start(&self) -> usize {
        self.world.map().start()
    }

    /// The goal cell.
    pub fn goal(&self) -> usize {
        self.world.map().goal()
    }

    /// Samples the step of primitive `action` in `cell` at the 1-based step index `t` of the
    /// episode: `(s', r, done)`. `action` must be below [`N_ACTIONS`] (the callers in this module
    /// tree guarantee it; any other value is treated as action 0).
    pub fn step(
        &self,
        cell: usize,
        action: usize,
        t: usize,
        rng: &mut dyn Rng,
    ) -> (usize, f64, bool) {
        let p = self.world.settings().success_prob;
        let d = if rng.random::<f64>() < p {
            action
        } else {
            SLIP_DIRECTIONS[rng.random_range(0..SLIP_DIRECTIONS.len())].action()
        };
        let dir = Direction::from_action(d).unwrap_or(Direction::Up);
        let next = self.world.map().neighbour(cell, dir);
        let (reward, done) = self.world.reward(next, t);
        (next, reward, done)
    }

    /// Free cells other than the goal: the cells an episode may start in.
    pub fn start_cells(&self) -> Vec<usize> {
        let map = self.world.map();
        (0..map.cells())
            .filter(|&c| !map.is_blocked(c) && c != map.goal())
            .collect()
    }
}

/// A random walk of uniformly random primitive actions from `start`: at most `max_steps` steps,
/// ending early at the goal when `stop_at_goal` (otherwise the goal is walked through like any
/// other cell, its transitions still marked `done`). The step index for the reward restarts at 1.
pub fn random_walk(
    world: &GridWorld,
    start: usize,
    max_steps: usize,
    stop_at_goal: bool,
    rng: &mut dyn Rng,
) -> Result<Vec<Transition>> {
    let map = world.map();
    if start >= map.cells() || map.is_blocked(start) {
        return Err(Error::input(
            "random_walk",
            format!(
                "start cell {start} is not a free cell of the {}×{} map",
                map.rows(),
                map.cols()
            ),
        ));
    }
    let dynamics = GridDynamics::new(world);
    let mut out = Vec::new();
    let mut cell = start;
    for t in 1..=max_steps {
        let action = rng.random_range(0..N_ACTIONS);
        let (next, reward, done) = dynamics.step(cell, action, t, rng);
        out.push(Transition {
            state: cell,
            action,
            reward,
            next,
            done,
        });
        cell = next;
        if done && stop_at_goal {
            break;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use optinf_framework::rng::seeded;

    #[test]
    fn dynamics_match_the_worlds_transition_probabilities() {
        let world = GridWorld::named("two_rooms").unwrap();
        let dynamics = GridDynamics::new(&world);
        let cell = world.map().start();
        let mut rng = seeded(3, 0);
        let n = 40_000;
        let mut counts = std::collections::BTreeMap::new();
        for _ in 0..n {
            let (next, _, _) = dynamics.step(cell, 3, 1, &mut rng);
            *counts.entry(next).or_insert(0usize) += 1;
        }
        for (next, p) in world.transition(cell, 3) {
            let f = counts.get(&next).copied().unwrap_or(0) as f64 / n as f64;
            assert!((f - p).abs() < 0.01, "cell {next}: {f} vs {p}");
        }
    }

    #[test]
    fn random_walk_to_the_goal_ends_there() {
        let world = optinf_envs::GridWorld::new(
            "tiny",
            optinf_envs::GridMap::parse("S.\n.G").unwrap(),
            optinf_envs::grid::MapSource::Text,
            optinf_envs::grid::GridSettings::default(),
        )
        .unwrap();
        let walk = random_walk(&world, 0, 10_000, true, &mut seeded(1, 0)).unwrap();
        assert!(walk.last().unwrap().done);
        assert_eq!(walk.last().unwrap().next, world.map().goal());
        assert!(walk[..walk.len() - 1].iter().all(|t| !t.done));
        assert!(random_walk(&world, 99, 10, true, &mut seeded(1, 0)).is_err());
    }
}
