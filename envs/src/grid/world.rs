//! The grid world of the paper's Sect. 5.2.1, with the rules of `docs/algorithms.md#grid-worlds`.
//!
//! * Observation: `Discrete(rows · cols)`, the agent's cell index, row-major from the top-left
//!   ([`GridMap`]). Obstacle cells are indices the agent never occupies.
//! * Actions: `Discrete(4)` in the order 0 up, 1 down, 2 left, 3 right ([`Direction`]).
//! * Transitions: the move succeeds with probability `success_prob` (default 0.8). A failed move
//!   goes towards one of the [`SLIP_DIRECTIONS`] — all four adjacent cells — uniformly at random,
//!   so the intended cell is reached with probability 0.8 + 0.2/4 = 0.85 and each other
//!   adjacent cell with 0.05. A move into an obstacle or off the map, intended or slipped, leaves
//!   the agent where it is.
//! * Rewards: every step onto a cell other than the goal — staying in place included — gives −1.
//!   The step that reaches the goal ends the episode (`terminated`) and its reward is the number
//!   of steps left, `T − t` (T = `steps` = 500, t = 1-based index of the step): the paper's agent
//!   "receives +1 for every remaining step of the episode" once at the goal, and we pay those
//!   remaining +1s at once instead of simulating T − t idle steps at the goal. The transition
//!   onto the goal itself gives neither the −1 of other cells (the paper exempts the goal) nor a
//!   +1 (it is not a remaining step). Reaching the goal at step t therefore returns
//!   −(t − 1) + (T − t) = T + 1 − 2t, exactly the undiscounted return of the paper's 500-step
//!   episode, while the trajectory stops at the goal, so "steps to goal" is its length and learners
//!   see a true terminal state (`done` only at the goal, `docs/algorithms.md#transitions`). A discounted learner
//!   sees the lump sum undiscounted; this is the price of not simulating idle steps.
//! * Time limit: an episode that has not reached the goal after `steps` steps is `truncated`.
//!   Reaching the goal on the last step counts as `terminated` (reward 0), not truncated.
//! * After the end (terminated or truncated), and before the first reset, `step` is an error.

use std::path::PathBuf;
use std::sync::Arc;

use optinf_framework::data::Action;
use optinf_framework::env::{Environment, Step};
use optinf_framework::error::{Error, Result, SpecError};
use optinf_framework::space::Space;
use rand::{Rng, RngExt};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use super::map::{Direction, GridMap};

/// Where a failed move may go: the four adjacent cells, uniformly (our reading of the paper's
/// "neighbouring cells", `docs/algorithms.md#grid-worlds`). The intended direction is among them.
pub const SLIP_DIRECTIONS: [Direction; 4] = Direction::ALL;

/// The rules every grid world takes: the settings of the built-in maps' kinds
/// (`two_rooms`, `corridors`, `obstacles`) and, with a map, of `grid`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct GridSettings {
    /// The probability that a move goes where intended (a failed move goes to one of the four
    /// adjacent cells uniformly): a probability in [0, 1]. Default 0.8 (the paper's).
    #[schemars(range(min = 0.0, max = 1.0))]
    pub success_prob: f64,
    /// The steps per episode T, an integer ≥ 1; reaching the goal at step t pays T − t. Default
    /// 500 (the paper's).
    #[schemars(range(min = 1))]
    pub steps: usize,
}

impl Default for GridSettings {
    fn default() -> Self {
        GridSettings {
            success_prob: 0.8,
            steps: 500,
        }
    }
}

impl GridSettings {
    /// Checks the settings; errors name `place`.
    pub fn validate(&self, place: &str) -> Result<(), SpecError> {
        if !(0.0..=1.0).contains(&self.success_prob) {
            return Err(SpecError::invalid(
                place,
                format!(
                    "`success_prob` is {} but must be a probability in [0, 1]",
                    self.success_prob
                ),
            ));
        }
        if self.steps == 0 {
            return Err(SpecError::invalid(
                place,
                "`steps` is 0 but must be at least 1",
            ));
        }
        Ok(())
    }
}

/// Where a `grid` map came from, kept for `to_spec`.
#[derive(Debug, Clone, PartialEq)]
pub enum MapSource {
    /// One of the built-in maps, registered as its own kind.
    Named,
    /// `"map": "path"`.
    File(PathBuf),
    /// `"map_text": "..."`.
    Text,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Idle,
    Running,
    Ended,
}

/// A grid world (module docs).
#[derive(Debug, Clone)]
pub struct GridWorld {
    kind: String,
    map: Arc<GridMap>,
    source: MapSource,
    settings: GridSettings,
    /// `moves[cell][d]`: the cell reached by moving in direction `d`.
    moves: Vec<[u32; 4]>,
    cell: usize,
    t: usize,
    phase: Phase,
}

impl GridWorld {
    /// A grid world on `map` registered as `kind`.
    pub fn new(
        kind: impl Into<String>,
        map: GridMap,
        source: MapSource,
        settings: GridSettings,
    ) -> Result<Self> {
        let kind = kind.into();
        settings.validate(&kind)?;
        if map.cells() > u32::MAX as usize {
            return Err(SpecError::invalid(
                &kind,
                format!(
                    "the map has {} cells; at most {} are supported",
                    map.cells(),
                    u32::MAX
                ),
            )
            .into());
        }
        let moves = (0..map.cells())
            .map(|cell| Direction::ALL.map(|d| map.neighbour(cell, d) as u32))
            .collect();
        Ok(GridWorld {
            kind,
            cell: map.start(),
            map: Arc::new(map),
            source,
            settings,
            moves,
            t: 0,
            phase: Phase::Idle,
        })
    }

    /// The map.
    pub fn map(&self) -> &GridMap {
        &self.map
    }

    /// The settings.
    pub fn settings(&self) -> &GridSettings {
        &self.settings
    }

    /// The agent's cell.
    pub fn cell(&self) -> usize {
        self.cell
    }

    /// Steps taken in this episode.
    pub fn steps_taken(&self) -> usize {
        self.t
    }

    /// Starts an episode with the agent in `cell` (for tests and evaluations from chosen states).
    pub fn reset_to(&mut self, cell: usize) -> Result<Vec<f64>> {
        if cell >= self.map.cells() || self.map.is_blocked(cell) || cell == self.map.goal() {
            return Err(Error::input(
                &self.kind,
                format!(
                    "reset_to({cell}): the agent can only start in a free, non-goal cell of the {}×{} map",
                    self.map.rows(),
                    self.map.cols()
                ),
            ));
        }
        self.cell = cell;
        self.t = 0;
        self.phase = Phase::Running;
        Ok(vec![cell as f64])
    }

    /// The probabilities of the next cell after `action` in `cell`: at most five distinct cells,
    /// summing to 1 (the model value iteration uses; `step` samples from it).
    pub fn transition(&self, cell: usize, action: usize) -> Vec<(usize, f64)> {
        transition(&self.map, self.settings.success_prob, cell, action)
    }

    fn sample_direction(&self, action: usize, rng: &mut dyn Rng) -> usize {
        if rng.random::<f64>() < self.settings.success_prob {
            action
        } else {
            SLIP_DIRECTIONS[rng.random_range(0..SLIP_DIRECTIONS.len())].action()
        }
    }

    /// The reward and termination of arriving in `cell` at 1-based step `t` (module docs).
    pub fn reward(&self, cell: usize, t: usize) -> (f64, bool) {
        if cell == self.map.goal() {
            (self.settings.steps.saturating_sub(t) as f64, true)
        } else {
            (-1.0, false)
        }
    }
}

/// P(s' | s, a) on `map` (see [`GridWorld::transition`]); empty for `action ≥ 4`. A `cell`
/// outside the map stays where it is.
pub fn transition(
    map: &GridMap,
    success_prob: f64,
    cell: usize,
    action: usize,
) -> Vec<(usize, f64)> {
    let mut out: Vec<(usize, f64)> = Vec::with_capacity(5);
    let mut add = |c: usize, p: f64| match out.iter_mut().find(|(x, _)| *x == c) {
        Some(e) => e.1 += p,
        None => out.push((c, p)),
    };
    let Some(d) = Direction::from_action(action) else {
        return Vec::new();
    };
    add(map.neighbour(cell, d), success_prob);
    let slip = (1.0 - success_prob) / SLIP_DIRECTIONS.len() as f64;
    for d in SLIP_DIRECTIONS {
        add(map.neighbour(cell, d), slip);
    }
    out.retain(|&(_, p)| p > 0.0);
    out
}

impl Environment for GridWorld {
    fn kind(&self) -> &str {
        &self.kind
    }

    fn observation_space(&self) -> Space {
        Space::discrete(self.map.cells())
    }

    fn action_space(&self) -> Space {
        Space::discrete(4)
    }

    fn max_steps(&self) -> usize {
        self.settings.steps
    }

    fn reset(&mut self, _rng: &mut dyn Rng) -> Result<Vec<f64>> {
        self.reset_to(self.map.start())
    }

    fn step(&mut self, action: &Action, rng: &mut dyn Rng) -> Result<Step> {
        match self.phase {
            Phase::Running => {}
            Phase::Idle => {
                return Err(Error::input(
                    &self.kind,
                    "step before the first reset; call reset to start an episode",
                ));
            }
            Phase::Ended => {
                return Err(Error::input(
                    &self.kind,
                    format!(
                        "the episode ended after {} steps; call reset to start a new one",
                        self.t
                    ),
                ));
            }
        }
        let a = match action {
            Action::Discrete(a) if *a < 4 => *a,
            Action::Discrete(a) => {
                return Err(Error::input(
                    &self.kind,
                    format!("action {a} is outside Discrete(4) (0 up, 1 down, 2 left, 3 right)"),
                ));
            }
            Action::Continuous(v) => {
                return Err(Error::input(
                    &self.kind,
                    format!(
                        "a continuous action {v:?}; a grid world takes a discrete action in 0..4"
                    ),
                ));
            }
        };
        let d = self.sample_direction(a, rng);
        self.cell = self.moves[self.cell][d] as usize;
        self.t += 1;
        let (reward, terminated) = self.reward(self.cell, self.t);
        let truncated = !terminated && self.t >= self.settings.steps;
        if terminated || truncated {
            self.phase = Phase::Ended;
        }
        Ok(Step {
            observation: vec![self.cell as f64],
            reward,
            terminated,
            truncated,
        })
    }

    fn to_spec(&self) -> Value {
        let mut spec = json!({
            "success_prob": self.settings.success_prob,
            "steps": self.settings.steps,
        });
        match &self.source {
            MapSource::Named => {}
            MapSource::File(path) => {
                spec["map"] = json!(path.display().to_string());
            }
            MapSource::Text => {
                spec["map_text"] = json!(self.map.to_text());
            }
        }
        spec
    }
}
