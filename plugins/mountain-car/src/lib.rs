//! # optinf example plugin: `mountaincar/mountain_car`
//!
//! The classic mountain car (Moore 1990; Sutton & Barto 2018, Example 10.1): an under-powered car
//! in a valley must rock back and forth to reach the hill top at x ≥ 0.5.
//!
//! ```text
//! v ← clip(v + 0.001 (a − 1) − 0.0025 cos(3x), −0.07, 0.07)
//! x ← clip(x + v, −1.2, 0.6);   v ← 0 if x = −1.2
//! ```
//!
//! Actions `Discrete(3)` (push left, nothing, push right); observation (x, v) in
//! Box([−1.2, −0.07], [0.6, 0.07]); reward −1 per step; the episode terminates at the goal and is
//! truncated after `steps` (default 500). The start is x ~ U(−0.6, −0.4), v = 0.

use optinf_framework::data::Action;
use optinf_framework::env::{Environment, Step};
use optinf_framework::error::{Error, Result, SpecError};
use optinf_framework::plugin::PluginDeclaration;
use optinf_framework::rand::{Rng, RngExt};
use optinf_framework::registry::{EnvironmentContext, Params};
use optinf_framework::serde::Deserialize;
use optinf_framework::serde_json::{Value, json};
use optinf_framework::space::Space;

/// The mountain car.
#[derive(Debug, Clone)]
pub struct MountainCar {
    steps: usize,
    state: Option<(f64, f64)>,
    t: usize,
}

#[derive(Deserialize)]
#[serde(crate = "optinf_framework::serde", deny_unknown_fields)]
struct Settings {
    #[serde(default = "default_steps")]
    steps: usize,
}

fn default_steps() -> usize {
    500
}

impl MountainCar {
    /// The registry factory.
    pub fn build(params: &Params<'_>, ctx: &EnvironmentContext) -> Result<Box<dyn Environment>> {
        let s: Settings = params.parse()?;
        if s.steps == 0 {
            return Err(SpecError::invalid(&ctx.place, "`steps` must be at least 1").into());
        }
        Ok(Box::new(MountainCar {
            steps: s.steps,
            state: None,
            t: 0,
        }))
    }
}

impl Environment for MountainCar {
    fn kind(&self) -> &str {
        "mountaincar/mountain_car"
    }

    fn observation_space(&self) -> Space {
        Space::boxed(vec![-1.2, -0.07], vec![0.6, 0.07])
    }

    fn action_space(&self) -> Space {
        Space::discrete(3)
    }

    fn max_steps(&self) -> usize {
        self.steps
    }

    fn reset(&mut self, rng: &mut dyn Rng) -> Result<Vec<f64>> {
        let x = -0.6 + 0.2 * rng.random::<f64>();
        self.state = Some((x, 0.0));
        self.t = 0;
        Ok(vec![x, 0.0])
    }

    fn step(&mut self, action: &Action, _rng: &mut dyn Rng) -> Result<Step> {
        let a = match action {
            Action::Discrete(a) if *a < 3 => *a as f64,
            other => {
                return Err(Error::input(
                    "mountain car",
                    format!("action {other:?} is not one of 0, 1, 2"),
                ));
            }
        };
        let (mut x, mut v) = self.state.ok_or_else(|| {
            Error::input(
                "mountain car",
                "step before reset, or after the episode ended; call reset",
            )
        })?;
        v = (v + 0.001 * (a - 1.0) - 0.0025 * (3.0 * x).cos()).clamp(-0.07, 0.07);
        x = (x + v).clamp(-1.2, 0.6);
        if x <= -1.2 {
            v = 0.0;
        }
        self.t += 1;
        let terminated = x >= 0.5;
        let truncated = !terminated && self.t >= self.steps;
        self.state = if terminated || truncated {
            None
        } else {
            Some((x, v))
        };
        Ok(Step {
            observation: vec![x, v],
            reward: -1.0,
            terminated,
            truncated,
        })
    }

    fn to_spec(&self) -> Value {
        json!({"steps": self.steps})
    }
}

/// The plugin's kinds.
pub fn declare() -> PluginDeclaration {
    PluginDeclaration::new("mountaincar").environment(
        "mountain_car",
        "the classic under-powered mountain car (Moore 1990): rock back and forth to reach the top",
        MountainCar::build,
        json!({"steps": 200}),
    )
}

optinf_framework::export_plugin!(declare);
