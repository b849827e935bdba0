//! Demonstration policies and the recorder that turns their episodes into a
//! [`Dataset`] (the input of imitation learning, paper Sect. 5.1).
//!
//! * Pendulum ([`PendulumDemonstrator`], `docs/algorithms.md#pendulum-demonstrator`, after the
//!   paper's Fig. 2a): with
//!   E = ½ I θ̇² + m g l cos θ,
//!   `u = −(k_p sin θ + k_d θ̇)` if E ≥ 0.9 m g l (the stabilising centre band), else
//!   `u = +300` if θ̇ ≥ 0 and `−300` otherwise (the two accelerating bands); then
//!   `u ← u + N(0, 10²)`. k_p = 100, k_d = 20. The recorded action is this commanded torque,
//!   before the plant's ±30 Nm cap.
//! * Grid worlds ([`GridDemonstrator`]): a noisy shortest-path policy. With probability 1 − ε it
//!   takes an action whose intended move decreases the breadth-first distance to the goal
//!   (uniformly among such actions), with probability ε a uniformly random action of the four.
//!   ε = `epsilon`, default 0.1 (our choice). Where no action helps (a cell cut off from the
//!   goal) it acts uniformly at random.
//!
//! [`record`] runs episode `i` on its own random stream,
//! `rng::seeded(seed, rng::streams::ROLLOUT_BASE + i)`, shared by the environment and the
//! demonstrator, so a data set depends only on the seed — not on how many episodes are recorded
//! before it, nor on threads.

use std::fmt::Debug;

use optinf_framework::data::{Action, Actions, Dataset, Trajectory};
use optinf_framework::env::Environment;
use optinf_framework::error::{Error, Result, SpecError};
use optinf_framework::registry::Params;
use optinf_framework::rng::{seeded, streams};
use rand::{Rng, RngExt};
use rand_distr::StandardNormal;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::grid::{Direction, GridMap, GridWorld};
use crate::pendulum::{self, Pendulum, PendulumSettings};

/// A policy that produces demonstrations. Object-safe; all randomness comes from `rng`.
pub trait Demonstrator: Send + Debug {
    /// A short name, e.g. `pendulum energy pumping + PD`.
    fn name(&self) -> &str;

    /// Called at the start of every episode (a demonstrator with memory clears it).
    fn reset(&mut self) {}

    /// The action in the state observed as `observation`.
    fn act(&mut self, observation: &[f64], rng: &mut dyn Rng) -> Result<Action>;
}

/// The settings of the pendulum's demonstrator (module docs; `docs/algorithms.md#pendulum`): the
/// `settings` of an experiment's `"data": {"type": "demonstrator", ...}` on `pendulum`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct PendulumDemoSettings {
    /// The proportional gain k_p of the stabilising band on sin θ, in Nm: a finite number.
    /// Default 100.
    pub kp: f64,
    /// The derivative gain k_d of the stabilising band on θ̇, in Nm·s/rad: a finite number.
    /// Default 20.
    pub kd: f64,
    /// The torque of the two accelerating bands, in Nm: a finite number. Default 300.
    pub swing_torque: f64,
    /// The stabilising band is E ≥ `energy_fraction` · m g l (E the pendulum's energy): a
    /// finite number. Default 0.9.
    pub energy_fraction: f64,
    /// The standard deviation of the Gaussian noise added to the commanded torque, in Nm: a
    /// finite number ≥ 0. Default 10.
    #[schemars(range(min = 0.0))]
    pub noise_std: f64,
}

impl Default for PendulumDemoSettings {
    fn default() -> Self {
        PendulumDemoSettings {
            kp: 100.0,
            kd: 20.0,
            swing_torque: 300.0,
            energy_fraction: 0.9,
            noise_std: 10.0,
        }
    }
}

/// The pendulum's energy-pumping + PD demonstrator (module docs).
#[derive(Debug, Clone)]
pub struct PendulumDemonstrator {
    settings: PendulumDemoSettings,
    inertia: f64,
    gravity_torque: f64,
}

impl PendulumDemonstrator {
    /// The demonstrator for a pendulum with `physics`.
    pub fn new(physics: &PendulumSettings, settings: PendulumDemoSettings) -> Result<Self> {
        let fields = [
            ("kp", settings.kp),
            ("kd", settings.kd),
            ("swing_torque", settings.swing_torque),
            ("energy_fraction", settings.energy_fraction),
        ];
        for (field, v) in fields {
            if !v.is_finite() {
                return Err(SpecError::invalid(
                    "demonstrator",
                    format!("`{field}` is {v}; it must be a finite number"),
                )
                .into());
            }
        }
        if !(settings.noise_std.is_finite() && settings.noise_std >= 0.0) {
            return Err(SpecError::invalid(
                "demonstrator",
                format!(
                    "`noise_std` is {}; it must be a finite number ≥ 0",
                    settings.noise_std
                ),
            )
            .into());
        }
        Ok(PendulumDemonstrator {
            settings,
            inertia: physics.inertia(),
            gravity_torque: physics.gravity_torque(),
        })
    }

    /// The noise-free commanded torque in state (sin θ, cos θ, θ̇).
    pub fn torque(&self, sin: f64, cos: f64, omega: f64) -> f64 {
        let s = &self.settings;
        let energy = 0.5 * self.inertia * omega * omega + self.gravity_torque * cos;
        if energy >= s.energy_fraction * self.gravity_torque {
            -(s.kp * sin + s.kd * omega)
        } else if omega >= 0.0 {
            s.swing_torque
        } else {
            -s.swing_torque
        }
    }
}

impl Demonstrator for PendulumDemonstrator {
    fn name(&self) -> &str {
        "pendulum energy pumping + PD"
    }

    fn act(&mut self, observation: &[f64], rng: &mut dyn Rng) -> Result<Action> {
        let [sin, cos, omega] = match observation {
            [s, c, w] if s.is_finite() && c.is_finite() && w.is_finite() => [*s, *c, *w],
            _ => {
                return Err(Error::input(
                    "pendulum demonstrator",
                    format!(
                        "observation {observation:?}; expected three finite numbers (sin θ, cos θ, θ̇)"
                    ),
                ));
            }
        };
        let noise: f64 = rng.sample(StandardNormal);
        Ok(Action::Continuous(vec![
            self.torque(sin, cos, omega) + self.settings.noise_std * noise,
        ]))
    }
}

/// The settings of the grid worlds' demonstrator (module docs): the `settings` of an
/// experiment's `"data": {"type": "demonstrator", ...}` on a grid world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct GridDemoSettings {
    /// The probability ε of a uniformly random action instead of a shortest-path one: a
    /// probability in [0, 1]. Default 0.1.
    #[schemars(range(min = 0.0, max = 1.0))]
    pub epsilon: f64,
}

impl Default for GridDemoSettings {
    fn default() -> Self {
        GridDemoSettings { epsilon: 0.1 }
    }
}

/// The noisy shortest-path demonstrator for grid worlds (module docs).
#[derive(Debug, Clone)]
pub struct GridDemonstrator {
    epsilon: f64,
    /// For each cell, the actions whose intended move decreases the distance to the goal.
    good: Vec<Vec<usize>>,
}

impl GridDemonstrator {
    /// The demonstrator for `map`.
    pub fn new(map: &GridMap, settings: GridDemoSettings) -> Result<Self> {
        if !(0.0..=1.0).contains(&settings.epsilon) {
            return Err(SpecError::invalid(
                "demonstrator",
                format!(
                    "`epsilon` is {}; it must be a probability in [0, 1]",
                    settings.epsilon
                ),
            )
            .into());
        }
        let dist = map.distances_to(map.goal());
        let good = (0..map.cells())
            .map(|cell| match dist[cell] {
                Some(d) if d > 0 => Direction::ALL
                    .iter()
                    .filter(|&&dir| dist[map.neighbour(cell, dir)] == Some(d - 1))
                    .map(|dir| dir.action())
                    .collect(),
                _ => Vec::new(),
            })
            .collect();
        Ok(GridDemonstrator {
            epsilon: settings.epsilon,
            good,
        })
    }

    /// The shortest-path actions in `cell` (empty at the goal, in obstacles and cut-off cells).
    pub fn shortest_path_actions(&self, cell: usize) -> &[usize] {
        self.good.get(cell).map_or(&[], Vec::as_slice)
    }
}

impl Demonstrator for GridDemonstrator {
    fn name(&self) -> &str {
        "grid noisy shortest path"
    }

    fn act(&mut self, observation: &[f64], rng: &mut dyn Rng) -> Result<Action> {
        let cell = match observation {
            [x] if x.is_finite()
                && *x >= 0.0
                && x.fract() == 0.0
                && (*x as usize) < self.good.len() =>
            {
                *x as usize
            }
            _ => {
                return Err(Error::input(
                    "grid demonstrator",
                    format!(
                        "observation {observation:?}; expected one cell index in 0..{}",
                        self.good.len()
                    ),
                ));
            }
        };
        let good = &self.good[cell];
        let explore = rng.random::<f64>() < self.epsilon;
        let a = if explore || good.is_empty() {
            rng.random_range(0..4)
        } else {
            good[rng.random_range(0..good.len())]
        };
        Ok(Action::Discrete(a))
    }
}

/// The demonstrator of environment kind `env_kind` built with `env_params`, with its own
/// settings `params` (`{}` or `null` for the defaults): [`PendulumDemoSettings`] for `pendulum`,
/// [`GridDemoSettings`] for the grid kinds.
pub fn demonstrator(
    env_kind: &str,
    env_params: &Value,
    params: &Value,
) -> Result<Box<dyn Demonstrator>> {
    let place = "demonstrator";
    if env_kind == pendulum::KIND {
        let physics = Pendulum::from_params(env_params, "environment")?;
        let settings: PendulumDemoSettings = Params::new(env_kind, place, params).parse()?;
        return Ok(Box::new(PendulumDemonstrator::new(
            physics.settings(),
            settings,
        )?));
    }
    let is_grid =
        env_kind == crate::grid::GRID_KIND || crate::grid::named_map_text(env_kind).is_some();
    if is_grid {
        let world = GridWorld::from_kind(env_kind, env_params, "environment")?;
        let settings: GridDemoSettings = Params::new(env_kind, place, params).parse()?;
        return Ok(Box::new(GridDemonstrator::new(world.map(), settings)?));
    }
    Err(SpecError::invalid(
        place,
        format!(
            "no demonstration policy for environment kind `{env_kind}`; there are demonstrators for pendulum, grid, two_rooms, corridors and obstacles"
        ),
    )
    .into())
}

/// The demonstrator for `env` (its kind and its [`Environment::to_spec`]).
pub fn demonstrator_for(env: &dyn Environment, params: &Value) -> Result<Box<dyn Demonstrator>> {
    demonstrator(env.kind(), &env.to_spec(), params)
}

/// Records `episodes` episodes of `demonstrator` in `env`: states, actions (as commanded),
/// rewards, the final observation and whether the episode terminated. Episode `i` uses the
/// stream `rng::seeded(seed, ROLLOUT_BASE + i)` for the environment and the demonstrator.
pub fn record(
    env: &mut dyn Environment,
    demonstrator: &mut dyn Demonstrator,
    episodes: usize,
    seed: u64,
) -> Result<Dataset> {
    if episodes == 0 {
        return Err(Error::input(
            "record",
            "episodes is 0; record at least one episode",
        ));
    }
    let action_space = env.action_space();
    let limit = env.max_steps().max(1);
    let mut trajectories = Vec::with_capacity(episodes);
    for i in 0..episodes {
        let mut rng = seeded(seed, streams::ROLLOUT_BASE + i as u64);
        demonstrator.reset();
        let mut observation = env.reset(&mut rng)?;
        let mut states = Vec::with_capacity(limit);
        let mut actions = Vec::with_capacity(limit);
        let mut rewards = Vec::with_capacity(limit);
        let mut terminated = false;
        for _ in 0..limit {
            let action = demonstrator.act(&observation, &mut rng)?;
            let step = env.step(&action, &mut rng)?;
            states.push(std::mem::replace(&mut observation, step.observation));
            actions.push(action);
            rewards.push(step.reward);
            if step.terminated || step.truncated {
                terminated = step.terminated;
                break;
            }
        }
        let actions = match action_space.discrete_size() {
            Some(_) => Actions::Discrete(
                actions
                    .iter()
                    .map(|a| match a {
                        Action::Discrete(a) => Ok(*a),
                        Action::Continuous(_) => Err(Error::input(
                            "record",
                            "the demonstrator gave a continuous action for a discrete action space",
                        )),
                    })
                    .collect::<Result<_>>()?,
            ),
            None => {
                let d = action_space.dim();
                let rows: Vec<Vec<f64>> = actions.iter().map(Action::to_row).collect();
                if let Some(r) = rows.iter().find(|r| r.len() != d) {
                    return Err(Error::input(
                        "record",
                        format!(
                            "the demonstrator gave an action of width {}, expected {d}",
                            r.len()
                        ),
                    ));
                }
                Actions::from_rows(&rows, d)
            }
        };
        trajectories.push(
            Trajectory::from_rows(&states, actions)?
                .with_rewards(rewards)?
                .with_final_state(observation, terminated),
        );
    }
    Ok(Dataset::new(
        env.observation_space(),
        action_space,
        trajectories,
    )?)
}
