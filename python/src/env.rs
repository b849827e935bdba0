//! Environments both ways: `RawEnv` exposes an optinf environment (pendulum, grid worlds) to
//! Python, where `optinf.gym` wraps it as a Gymnasium environment; [`PyEnvironment`] is a Python
//! object (an adapter over a Gymnasium environment, see `optinf/rl.py`) as an optinf
//! [`Environment`] for the RL loop, which calls back into Python only for `reset` and `step`.

use std::sync::{Arc, Condvar, Mutex};

use optinf_framework::rng::{ChaCha8Rng, seeded};
use optinf_framework::{Action, Environment, Error, Space, Step};
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use rand::{Rng, RngExt};
use serde_json::Value;

use crate::data::{RawDataset, space_to_json};
use crate::errors::{About, Raised, guard, to_py};
use crate::model::registry;

/// An optinf environment built from its spec object (`{"type": "pendulum", ...}`).
#[pyclass(module = "optinf._optinf", frozen)]
pub struct RawEnv {
    env: Mutex<(Box<dyn Environment>, ChaCha8Rng)>,
}

fn poisoned() -> PyErr {
    PyRuntimeError::new_err("the environment was poisoned by a failed call")
}

#[pymethods]
impl RawEnv {
    /// Builds the environment of `spec_json` with the built-in kinds and `plugins`.
    #[new]
    fn new(spec_json: &str, plugins: Vec<std::path::PathBuf>) -> PyResult<Self> {
        guard(|| {
            let spec: Value = serde_json::from_str(spec_json)
                .map_err(|e| to_py(&Error::json("environment", &e), About::Spec))?;
            let registry = registry(&plugins)?;
            let env = optinf::experiment::imitation::build_environment(&registry, &spec)
                .map_err(|e| to_py(&e, About::Spec))?;
            Ok(RawEnv {
                env: Mutex::new((env, seeded(0, 0))),
            })
        })
    }

    /// The observation space as JSON.
    fn observation_space(&self) -> PyResult<String> {
        let g = self.env.lock().map_err(|_| poisoned())?;
        Ok(space_to_json(&g.0.observation_space()))
    }

    /// The action space as JSON.
    fn action_space(&self) -> PyResult<String> {
        let g = self.env.lock().map_err(|_| poisoned())?;
        Ok(space_to_json(&g.0.action_space()))
    }

    /// The environment's settings as JSON (every field, defaults filled in).
    fn settings(&self) -> PyResult<String> {
        let g = self.env.lock().map_err(|_| poisoned())?;
        Ok(g.0.to_spec().to_string())
    }

    /// Steps after which an episode is truncated.
    fn max_steps(&self) -> PyResult<usize> {
        Ok(self.env.lock().map_err(|_| poisoned())?.0.max_steps())
    }

    /// Starts an episode drawing from `seed`: the first observation.
    fn reset(&self, seed: u64) -> PyResult<Vec<f64>> {
        guard(|| {
            let mut g = self.env.lock().map_err(|_| poisoned())?;
            let (env, rng) = &mut *g;
            *rng = seeded(seed, 0);
            env.reset(rng).map_err(|e| to_py(&e, About::Data))
        })
    }

    /// Records `episodes` episodes of the environment's demonstration policy (settings as
    /// JSON), episode i from its own stream of `seed`, as `optinf demos` does.
    fn record_demonstrations(
        &self,
        py: Python<'_>,
        settings_json: &str,
        episodes: usize,
        seed: u64,
    ) -> PyResult<RawDataset> {
        guard(|| {
            let settings: Value = serde_json::from_str(settings_json)
                .map_err(|e| to_py(&Error::json("demonstrator settings", &e), About::Spec))?;
            let mut g = self.env.lock().map_err(|_| poisoned())?;
            let env = &mut g.0;
            let data = py
                .detach(|| {
                    let mut demo = optinf::envs::demos::demonstrator_for(env.as_ref(), &settings)?;
                    optinf::envs::demos::record(env.as_mut(), demo.as_mut(), episodes, seed)
                })
                .map_err(|e| to_py(&e, About::Spec))?;
            Ok(RawDataset { data })
        })
    }

    /// Applies an action (an int for a discrete space, a list of floats for a box):
    /// `(observation, reward, terminated, truncated)`.
    fn step(&self, action: Bound<'_, PyAny>) -> PyResult<(Vec<f64>, f64, bool, bool)> {
        guard(|| {
            let mut g = self.env.lock().map_err(|_| poisoned())?;
            let (env, rng) = &mut *g;
            let action = match env.action_space() {
                Space::Discrete { .. } => Action::Discrete(action.extract::<usize>()?),
                Space::Box { .. } => Action::Continuous(action.extract::<Vec<f64>>()?),
            };
            let s = env.step(&action, rng).map_err(|e| to_py(&e, About::Data))?;
            Ok((s.observation, s.reward, s.terminated, s.truncated))
        })
    }
}

/// One Python environment shared by the RL loop's episodes. The loop runs episodes in
/// parallel, each on an environment of its own; a Python environment is one object, so an
/// episode takes it (`Gate::take`) for its whole length and gives it back when its
/// environment is dropped. Every episode resets from its own random stream, so the samples do
/// not depend on which episode ran first.
pub struct Gate {
    busy: Mutex<bool>,
    free: Condvar,
}

impl Gate {
    /// A free gate.
    pub fn new() -> Arc<Self> {
        Arc::new(Gate {
            busy: Mutex::new(false),
            free: Condvar::new(),
        })
    }

    fn take(&self) {
        let mut busy = self.busy.lock().unwrap_or_else(|p| p.into_inner());
        while *busy {
            busy = self.free.wait(busy).unwrap_or_else(|p| p.into_inner());
        }
        *busy = true;
    }

    fn give_back(&self) {
        *self.busy.lock().unwrap_or_else(|p| p.into_inner()) = false;
        self.free.notify_one();
    }
}

/// A Python object with `reset(seed) -> list[float]` and `step(action) -> (list[float], float,
/// bool, bool)` (an int action for a discrete space, a list of floats for a box) as an optinf
/// environment. An exception from it is kept in `raised` and stops the loop.
pub struct PyEnvironment {
    object: Arc<Py<PyAny>>,
    observation_space: Space,
    action_space: Space,
    max_steps: usize,
    gate: Arc<Gate>,
    raised: Arc<Raised>,
}

impl std::fmt::Debug for PyEnvironment {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PyEnvironment")
            .field("observation_space", &self.observation_space)
            .field("action_space", &self.action_space)
            .finish()
    }
}

/// What makes [`PyEnvironment`]s over one Python object.
#[derive(Clone)]
pub struct PyEnvironmentFactory {
    /// The adapter object.
    pub object: Arc<Py<PyAny>>,
    /// Its observation space.
    pub observation_space: Space,
    /// Its action space.
    pub action_space: Space,
    /// Steps after which the loop truncates an episode.
    pub max_steps: usize,
    /// Serialises the episodes on the one object.
    pub gate: Arc<Gate>,
    /// The first Python exception of a callback.
    pub raised: Arc<Raised>,
}

impl PyEnvironmentFactory {
    /// The environment of one episode (waits until the object is free).
    pub fn make(&self) -> PyEnvironment {
        self.gate.take();
        PyEnvironment {
            object: self.object.clone(),
            observation_space: self.observation_space.clone(),
            action_space: self.action_space.clone(),
            max_steps: self.max_steps,
            gate: self.gate.clone(),
            raised: self.raised.clone(),
        }
    }
}

impl Drop for PyEnvironment {
    fn drop(&mut self) {
        self.gate.give_back();
    }
}

impl Environment for PyEnvironment {
    fn kind(&self) -> &str {
        "python"
    }

    fn observation_space(&self) -> Space {
        self.observation_space.clone()
    }

    fn action_space(&self) -> Space {
        self.action_space.clone()
    }

    fn max_steps(&self) -> usize {
        self.max_steps
    }

    fn reset(&mut self, rng: &mut dyn Rng) -> optinf_framework::Result<Vec<f64>> {
        let seed: u32 = rng.random();
        Python::attach(|py| {
            self.object
                .call_method1(py, "reset", (seed,))
                .and_then(|o| o.extract::<Vec<f64>>(py))
        })
        .map_err(|e| self.raised.keep("environment reset", e))
    }

    fn step(&mut self, action: &Action, _rng: &mut dyn Rng) -> optinf_framework::Result<Step> {
        let out = Python::attach(|py| {
            let a = match action {
                Action::Discrete(a) => a.into_pyobject(py)?.into_any().unbind(),
                Action::Continuous(v) => v.clone().into_pyobject(py)?.into_any().unbind(),
            };
            self.object
                .call_method1(py, "step", (a,))
                .and_then(|o| o.extract::<(Vec<f64>, f64, bool, bool)>(py))
        })
        .map_err(|e| self.raised.keep("environment step", e))?;
        Ok(Step {
            observation: out.0,
            reward: out.1,
            terminated: out.2,
            truncated: out.3,
        })
    }

    fn to_spec(&self) -> Value {
        serde_json::json!({})
    }
}
