//! `pendulum`: the under-powered pendulum swing-up of the paper's Sect. 5.1, with its constants
//! (`docs/algorithms.md#pendulum`).
//!
//! # Dynamics
//!
//! θ is the angle from upright (θ = 0 upright, θ = π hanging down), θ̇ its velocity. With
//! I = m l² / 3 (a rod about its pivot) and the commanded torque capped, u = clip(u_raw, −u_max,
//! u_max), held for a whole control step (zero-order hold), symplectic Euler at dt integrates
//!
//! ```text
//! θ̇ ← θ̇ + dt · ( (m g l / I) sin θ + u / I − friction · θ̇ )
//! θ  ← θ + dt · θ̇                       (the new velocity: symplectic)
//! ```
//!
//! `substeps` times per control step. The defaults are the paper's: m = 10 kg, l = 0.5 m,
//! friction 0.2 (the coefficient multiplies θ̇ directly, as the authors' toolbox writes it),
//! g = 9.81 m/s², u_max = 30 Nm, dt = 1e-4 s (10 kHz), 303 sub-steps per control step (33 Hz),
//! 100 control steps per episode. Gravity's torque reaches m g l = 49.05 Nm > 30 Nm: the
//! pendulum cannot be lifted directly and must pre-swing.
//!
//! An episode starts hanging down, θ = π + N(0, σ²) with σ = `start_std` (default 0.05), θ̇ = 0,
//! and is truncated after `steps` control steps; it never terminates. The reward of a step is
//! r = −|wrap(θ)| of the state *after* the step, wrap to (−π, π] (0 upright, −π hanging down).
//!
//! # Spaces
//!
//! * Observation: the periodic representation `(sin θ, cos θ, θ̇)` as a `Box` with bounds
//!   `[−1, 1] × [−1, 1] × [−b, b]`, b = `velocity_bound` (default 16 rad/s: a swing-up
//!   passes the bottom at about 15 rad/s). θ̇ is **not** clipped: the bound is only
//!   declared, for feature maps that scale by it. A policy that spins the pendulum can exceed it.
//! * Action: the commanded torque, a `Box(1)` with unbounded sides. Any finite value is accepted;
//!   the plant caps it at ±u_max. Demonstrations record the commanded value, before the cap.
//!   NaN, infinite values and a width other than 1 are refused with an error.
//!
//! # Speed
//!
//! The inner loop needs sin θ at every one of the 30 300 sub-steps of an episode, which dominates
//! the cost with a library `sin`. Since a sub-step turns the pendulum by ν = dt·θ̇, which is tiny
//! (|ν| ≤ 0.005 for |θ̇| ≤ 50 rad/s at dt = 1e-4), the loop carries (sin θ, cos θ) and rotates
//! them by ν with the angle-addition formulas and Taylor polynomials of sin ν and cos ν whose first
//! omitted terms are below 2.2e-17, i.e. below the rounding error of a double near 1. (sin θ,
//! cos θ) are recomputed exactly from θ at the start of every control step, so rounding cannot
//! accumulate over an episode. When a control step could exceed |ν| = 0.005 (fast spins, a large
//! `dt` or torque) the loop falls back to the library `sin`. The loop allocates nothing.

use optinf_framework::data::Action;
use optinf_framework::env::{Environment, Step};
use optinf_framework::error::{Error, Result, SpecError};
use optinf_framework::registry::{EnvironmentContext, Params};
use optinf_framework::settings::{KindSettings, family};
use optinf_framework::space::Space;
use rand::{Rng, RngExt};
use rand_distr::StandardNormal;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use std::f64::consts::{PI, TAU};

/// The registered kind.
pub const KIND: &str = "pendulum";

/// Largest rotation per sub-step for which the fast path is exact to rounding (see the module
/// docs): the first omitted Taylor terms are ν⁶/720 ≈ 2.2e-17 and ν⁷/5040 ≈ 1.6e-20 at ν = 0.005.
const FAST_PATH_MAX_ROTATION: f64 = 0.005;

/// The settings of a `pendulum` environment, `{"type": "pendulum", ...}`: every physical
/// constant is a field with the paper's default (see `docs/algorithms.md#pendulum`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct PendulumSettings {
    /// The mass m in kg: a finite number > 0. Default 10 (the paper's).
    pub mass: f64,
    /// The length l in m: a finite number > 0. Default 0.5 (the paper's).
    pub length: f64,
    /// The friction coefficient f multiplying θ̇ in the angular acceleration, in 1/s: a finite
    /// number ≥ 0 and below 1 / `dt`. Default 0.2 (the paper's).
    #[schemars(range(min = 0.0))]
    pub friction: f64,
    /// The gravitational acceleration g in m/s²: a finite number. Default 9.81.
    pub gravity: f64,
    /// The torque limit u_max in Nm: a finite number ≥ 0; commanded torques are clipped to
    /// ±u_max. Default 30 (the paper's).
    #[schemars(range(min = 0.0))]
    pub max_torque: f64,
    /// The integration step dt in s: a finite number > 0. Default 1e-4 (10 kHz, the paper's).
    pub dt: f64,
    /// The integration steps per control step, an integer ≥ 1. Default 303 (33 Hz control at
    /// 10 kHz).
    #[schemars(range(min = 1))]
    pub substeps: usize,
    /// The control steps per episode, an integer ≥ 1. Default 100 (the paper's).
    #[schemars(range(min = 1))]
    pub steps: usize,
    /// The standard deviation σ of the start angle around π, in rad: a finite number ≥ 0.
    /// Default 0.05.
    #[schemars(range(min = 0.0))]
    pub start_std: f64,
    /// The declared bound of θ̇ in the observation space, in rad/s: a finite number > 0; it only
    /// scales feature maps, θ̇ is not clipped. Default 16 (a swing-up passes the bottom at
    /// about 15 rad/s).
    pub velocity_bound: f64,
}

impl KindSettings for PendulumSettings {
    type Family = family::Environment;
    const KIND: &'static str = KIND;

    fn check(&self, place: &str) -> Result<(), SpecError> {
        self.validate(place)
    }
}

impl Default for PendulumSettings {
    fn default() -> Self {
        PendulumSettings {
            mass: 10.0,
            length: 0.5,
            friction: 0.2,
            gravity: 9.81,
            max_torque: 30.0,
            dt: 1e-4,
            substeps: 303,
            steps: 100,
            start_std: 0.05,
            velocity_bound: 16.0,
        }
    }
}

impl PendulumSettings {
    /// The moment of inertia I = m l² / 3 (a rod about its pivot).
    pub fn inertia(&self) -> f64 {
        self.mass * self.length * self.length / 3.0
    }

    /// Gravity's largest torque m g l (49.05 Nm with the defaults).
    pub fn gravity_torque(&self) -> f64 {
        self.mass * self.gravity * self.length
    }

    /// The energy E = ½ I θ̇² + m g l cos θ (upright at rest: E = m g l; hanging at rest: −m g l).
    /// With zero torque and zero friction the continuous dynamics conserve it.
    pub fn energy(&self, theta: f64, omega: f64) -> f64 {
        0.5 * self.inertia() * omega * omega + self.gravity_torque() * theta.cos()
    }

    /// Checks the settings; errors name `place` and the field.
    pub fn validate(&self, place: &str) -> Result<(), SpecError> {
        let bad = |field: &str, rule: &str, value: String| {
            SpecError::invalid(
                place,
                format!("`{field}` is {value} but must be {rule} (kind `{KIND}`)"),
            )
        };
        let positive = [
            ("mass", self.mass),
            ("length", self.length),
            ("dt", self.dt),
            ("velocity_bound", self.velocity_bound),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(field, "a finite number > 0", v.to_string()));
            }
        }
        let non_negative = [
            ("friction", self.friction),
            ("max_torque", self.max_torque),
            ("start_std", self.start_std),
        ];
        for (field, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(field, "a finite number ≥ 0", v.to_string()));
            }
        }
        if !self.gravity.is_finite() {
            return Err(bad("gravity", "a finite number", self.gravity.to_string()));
        }
        if self.substeps == 0 {
            return Err(bad("substeps", "at least 1", "0".into()));
        }
        if self.steps == 0 {
            return Err(bad("steps", "at least 1", "0".into()));
        }
        if self.dt * self.friction >= 1.0 {
            return Err(bad(
                "friction",
                "below 1 / dt (explicit friction with dt · friction ≥ 1 reverses the velocity)",
                self.friction.to_string(),
            ));
        }
        Ok(())
    }
}

/// Wraps an angle to (−π, π].
pub fn wrap_angle(theta: f64) -> f64 {
    let x = theta.rem_euclid(TAU);
    if x > PI { x - TAU } else { x }
}

/// The constants of the inner loop, precomputed once.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Plant {
    dt: f64,
    substeps: usize,
    max_torque: f64,
    /// m g l / I.
    gravity_accel: f64,
    /// 1 / I.
    inv_inertia: f64,
    /// 1 − dt · friction: θ̇ ← damping · θ̇ + dt · (…).
    damping: f64,
    /// dt² m g l / I (the velocity update in units of rotation per sub-step, ν = dt θ̇).
    gravity_rot: f64,
    /// dt² / I.
    torque_rot: f64,
}

impl Plant {
    fn new(s: &PendulumSettings) -> Self {
        let inertia = s.inertia();
        let gravity_accel = s.gravity_torque() / inertia;
        Plant {
            dt: s.dt,
            substeps: s.substeps,
            max_torque: s.max_torque,
            gravity_accel,
            inv_inertia: 1.0 / inertia,
            damping: 1.0 - s.dt * s.friction,
            gravity_rot: s.dt * s.dt * gravity_accel,
            torque_rot: s.dt * s.dt / inertia,
        }
    }

    /// One control step: `substeps` sub-steps of symplectic Euler with the capped torque held.
    /// `u_raw` must be finite (the caller checks). Returns the new (θ, θ̇), θ wrapped to (−π, π].
    #[inline]
    fn control_step(&self, theta: f64, omega: f64, u_raw: f64) -> (f64, f64) {
        let u = u_raw.clamp(-self.max_torque, self.max_torque);
        // |θ̇| can grow by at most dt·(|m g l / I| + |u| / I) per sub-step (0 ≤ damping ≤ 1).
        let max_omega = omega.abs()
            + self.substeps as f64
                * self.dt
                * (self.gravity_accel.abs() + u.abs() * self.inv_inertia);
        let (theta, omega) = if max_omega * self.dt <= FAST_PATH_MAX_ROTATION {
            self.integrate_rotating(theta, omega, u)
        } else {
            self.integrate_reference(theta, omega, u)
        };
        (wrap_angle(theta), omega)
    }

    /// The fast path: (sin θ, cos θ) rotated by ν = dt θ̇ each sub-step.
    #[inline]
    fn integrate_rotating(&self, theta: f64, omega: f64, u: f64) -> (f64, f64) {
        let (mut s, mut c) = theta.sin_cos();
        let mut nu = self.dt * omega;
        let push = self.torque_rot * u;
        let (damping, gravity_rot) = (self.damping, self.gravity_rot);
        let mut turned = 0.0;
        for _ in 0..self.substeps {
            // ν ← (1 − dt·f) ν + dt² (m g l / I) sin θ + dt² u / I   (= dt × the velocity update)
            nu = damping * nu + (gravity_rot * s + push);
            let n2 = nu * nu;
            let cos_nu = 1.0 - n2 * (0.5 - n2 * (1.0 / 24.0));
            let sin_nu = nu * (1.0 - n2 * (1.0 / 6.0 - n2 * (1.0 / 120.0)));
            let s_next = s * cos_nu + c * sin_nu;
            c = c * cos_nu - s * sin_nu;
            s = s_next;
            turned += nu;
        }
        (theta + turned, nu / self.dt)
    }

    /// The reference path: the update rule exactly as written, with the library `sin`.
    #[inline]
    fn integrate_reference(&self, mut theta: f64, mut omega: f64, u: f64) -> (f64, f64) {
        let push = u * self.inv_inertia;
        for _ in 0..self.substeps {
            omega = self.damping * omega + self.dt * (self.gravity_accel * theta.sin() + push);
            theta += self.dt * omega;
        }
        (theta, omega)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// Before the first reset.
    Idle,
    /// Inside an episode.
    Running,
    /// The episode was truncated; `step` is an error until `reset`.
    Ended,
}

/// The under-powered pendulum swing-up environment (module docs).
#[derive(Debug, Clone)]
pub struct Pendulum {
    settings: PendulumSettings,
    plant: Plant,
    theta: f64,
    omega: f64,
    t: usize,
    phase: Phase,
}

impl Default for Pendulum {
    /// The paper's pendulum.
    fn default() -> Self {
        let settings = PendulumSettings::default();
        Pendulum {
            plant: Plant::new(&settings),
            settings,
            theta: PI,
            omega: 0.0,
            t: 0,
            phase: Phase::Idle,
        }
    }
}

impl Pendulum {
    /// A pendulum with the given settings (checked).
    pub fn new(settings: PendulumSettings) -> Result<Self> {
        settings.validate(KIND)?;
        Ok(Pendulum {
            plant: Plant::new(&settings),
            settings,
            ..Pendulum::default()
        })
    }

    /// Builds from spec parameters (the fields of [`PendulumSettings`], all optional).
    pub fn from_params(params: &Value, place: &str) -> Result<Self> {
        let settings: PendulumSettings = Params::new(KIND, place, params).parse()?;
        settings.validate(place)?;
        Pendulum::new(settings)
    }

    /// The untyped registry factory: the spec object's fields as [`PendulumSettings`].
    pub fn build(params: &Params<'_>, ctx: &EnvironmentContext) -> Result<Box<dyn Environment>> {
        Ok(Box::new(Pendulum::from_params(params.json(), &ctx.place)?))
    }

    /// The typed registry factory: [`Pendulum::new`] after checking the settings at the spec
    /// object's place.
    pub(crate) fn boxed(
        settings: PendulumSettings,
        ctx: &EnvironmentContext,
    ) -> Result<Box<dyn Environment>> {
        settings.validate(&ctx.place)?;
        Ok(Box::new(Pendulum::new(settings)?))
    }

    /// The settings.
    pub fn settings(&self) -> &PendulumSettings {
        &self.settings
    }

    /// The current (θ, θ̇), θ wrapped to (−π, π]; `None` before the first reset.
    pub fn state(&self) -> Option<(f64, f64)> {
        (self.phase != Phase::Idle).then_some((wrap_angle(self.theta), self.omega))
    }

    /// The number of control steps taken in this episode.
    pub fn steps_taken(&self) -> usize {
        self.t
    }

    /// Starts an episode from (θ, θ̇) instead of hanging down (for tests, plots and evaluations
    /// from chosen states), and gives its observation.
    pub fn reset_to(&mut self, theta: f64, omega: f64) -> Result<Vec<f64>> {
        if !(theta.is_finite() && omega.is_finite()) {
            return Err(Error::input(
                KIND,
                format!("reset_to({theta}, {omega}): the state must be finite"),
            ));
        }
        self.theta = wrap_angle(theta);
        self.omega = omega;
        self.t = 0;
        self.phase = Phase::Running;
        Ok(observation(self.theta, self.omega).to_vec())
    }

    /// One control step with the (uncapped) torque `u_raw`: the plant caps it. Unlike
    /// [`Environment::step`] this takes a plain number; it is what `step` calls.
    pub fn step_torque(&mut self, u_raw: f64) -> Result<Step> {
        match self.phase {
            Phase::Running => {}
            Phase::Idle => {
                return Err(Error::input(
                    KIND,
                    "step before the first reset; call reset to start an episode",
                ));
            }
            Phase::Ended => {
                return Err(Error::input(
                    KIND,
                    format!(
                        "the episode was truncated after {} steps; call reset to start a new one",
                        self.t
                    ),
                ));
            }
        }
        if !u_raw.is_finite() {
            return Err(Error::input(
                KIND,
                format!(
                    "the torque is {u_raw}; it must be a finite number (the plant caps it at ±{} Nm)",
                    self.settings.max_torque
                ),
            ));
        }
        let (theta, omega) = self.plant.control_step(self.theta, self.omega, u_raw);
        self.theta = theta;
        self.omega = omega;
        self.t += 1;
        let truncated = self.t >= self.settings.steps;
        if truncated {
            self.phase = Phase::Ended;
        }
        Ok(Step {
            observation: observation(theta, omega).to_vec(),
            reward: -theta.abs(),
            terminated: false,
            truncated,
        })
    }
}

/// The periodic observation (sin θ, cos θ, θ̇).
pub fn observation(theta: f64, omega: f64) -> [f64; 3] {
    let (s, c) = theta.sin_cos();
    [s, c, omega]
}

/// (θ, θ̇) from an observation (sin θ, cos θ, θ̇), θ in (−π, π].
pub fn state_of_observation(obs: &[f64]) -> Option<(f64, f64)> {
    match obs {
        [s, c, omega] => Some((wrap_angle(s.atan2(*c)), *omega)),
        _ => None,
    }
}

impl Environment for Pendulum {
    fn kind(&self) -> &str {
        KIND
    }

    fn observation_space(&self) -> Space {
        let b = self.settings.velocity_bound;
        Space::boxed(vec![-1.0, -1.0, -b], vec![1.0, 1.0, b])
    }

    fn action_space(&self) -> Space {
        Space::unbounded(1)
    }

    fn max_steps(&self) -> usize {
        self.settings.steps
    }

    fn reset(&mut self, rng: &mut dyn Rng) -> Result<Vec<f64>> {
        let noise: f64 = if self.settings.start_std > 0.0 {
            self.settings.start_std * rng.sample::<f64, _>(StandardNormal)
        } else {
            0.0
        };
        self.reset_to(PI + noise, 0.0)
    }

    fn step(&mut self, action: &Action, _rng: &mut dyn Rng) -> Result<Step> {
        match action {
            Action::Continuous(v) if v.len() == 1 => self.step_torque(v[0]),
            Action::Continuous(v) => Err(Error::input(
                KIND,
                format!(
                    "the action has {} values; the pendulum takes one torque (Box(1))",
                    v.len()
                ),
            )),
            Action::Discrete(a) => Err(Error::input(
                KIND,
                format!(
                    "the action is the discrete value {a}; the pendulum takes a continuous torque (Box(1))"
                ),
            )),
        }
    }

    fn to_spec(&self) -> Value {
        serde_json::to_value(&self.settings).unwrap_or(Value::Null)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_maps_to_the_half_open_interval() {
        assert_eq!(wrap_angle(PI), PI);
        assert_eq!(wrap_angle(-PI), PI);
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(TAU + 0.25) - 0.25).abs() < 1e-12);
        assert!((wrap_angle(-0.25) + 0.25).abs() < 1e-15);
        assert_eq!(wrap_angle(0.0), 0.0);
    }

    /// The fast path and the update rule as written agree to rounding over a whole episode of
    /// bang-bang torques, and the fallback takes over for fast spins.
    #[test]
    fn fast_path_matches_the_reference_rule() {
        let plant = Plant::new(&PendulumSettings::default());
        let (mut a, mut b) = ((PI - 0.05, 0.0), (PI - 0.05, 0.0));
        let mut max_dev: f64 = 0.0;
        for t in 0..100 {
            let u = if t % 7 < 4 { 30.0 } else { -30.0 };
            a = plant.integrate_rotating(a.0, a.1, u);
            b = plant.integrate_reference(b.0, b.1, u);
            a.0 = wrap_angle(a.0);
            b.0 = wrap_angle(b.0);
            max_dev = max_dev.max((a.0 - b.0).abs()).max((a.1 - b.1).abs());
        }
        assert!(
            max_dev < 1e-9,
            "fast and reference paths differ by {max_dev}"
        );
        // 60 rad/s gives ν = 0.006 > 0.005: the fallback runs, the result is the reference one.
        let fast = plant.control_step(0.3, 60.0, 0.0);
        let reference = plant.integrate_reference(0.3, 60.0, 0.0);
        assert_eq!(fast, (wrap_angle(reference.0), reference.1));
    }

    #[test]
    fn invalid_settings_are_refused_naming_the_field() {
        for (json, field) in [
            (serde_json::json!({"mass": 0.0}), "mass"),
            (serde_json::json!({"dt": -1.0}), "dt"),
            (serde_json::json!({"substeps": 0}), "substeps"),
            (serde_json::json!({"friction": -0.1}), "friction"),
            (serde_json::json!({"steps": 0}), "steps"),
        ] {
            let err = Pendulum::from_params(&json, "environment").unwrap_err();
            assert!(err.to_string().contains(field), "{err}");
        }
        let err = Pendulum::from_params(&serde_json::json!({"masss": 1.0}), "environment")
            .unwrap_err()
            .to_string();
        assert!(err.contains("unknown field `masss`"), "{err}");
    }
}
