//! The environment contract (reset/step, spaces respected, determinism by seed) and
//! [`check_environment`], which checks an environment kind against it.
//!
//! # The contract
//!
//! 1. **Spaces**: `observation_space` and `action_space` are valid spaces and do not change
//!    during an episode; `max_steps() ≥ 1`; `kind()` is not empty; `to_spec()` is a JSON object
//!    without `"type"`.
//! 2. **Reset/step**: every observation `reset` and `step` give is an element of the observation
//!    space ([`Space::check_row`]: the right width, finite values, and for a `Discrete` space a
//!    whole number in range — `Box` bounds are declared, not enforced); every reward is finite; an
//!    episode is over (`terminated` or `truncated`) after `max_steps()` steps at the latest.
//! 3. **The end of an episode**: once a step reports `terminated` or `truncated`, further `step`s
//!    return an error (not a panic, not a silent fresh episode) until `reset` is called. (Chosen
//!    over auto-reset so that a caller who misses the end of an episode cannot splice two
//!    episodes into one trajectory unnoticed.)
//! 4. **Valid actions**: every element of the action space is accepted — every `Discrete` action;
//!    for a `Box`, zero, the finite bounds, values far beyond unbounded sides (1e6) and random
//!    draws. An environment clips what it cannot execute.
//! 5. **Invalid actions** give an `Err`, never a panic or an `Ok`: a discrete action out of range,
//!    an action of the other kind, a continuous action of the wrong width (one more, none), with a
//!    NaN or with an infinity. A refused action leaves the episode usable: the next valid step
//!    succeeds.
//! 6. **Determinism by seed**: all randomness comes from the `rng` argument. Two instances from
//!    the factory, driven with the same seeds and the same actions, give identical episodes
//!    (bit for bit), and so does one instance used twice (nothing leaks between episodes).
//!
//! Each check runs under the kit's guard: a panic is reported as a failure of that check, with the
//! panic's message and place, and its trace is not printed to stderr.
//!
//! ```
//! use optinf_framework::conformance::environment::check_environment;
//! # use optinf_framework::{data::Action, env::{Environment, Step}, error::{Error, Result}, space::Space};
//! # use rand::Rng;
//! # #[derive(Debug, Default)] struct Counter { t: usize, running: bool }
//! # impl Environment for Counter {
//! #     fn kind(&self) -> &str { "counter" }
//! #     fn observation_space(&self) -> Space { Space::discrete(4) }
//! #     fn action_space(&self) -> Space { Space::discrete(2) }
//! #     fn max_steps(&self) -> usize { 3 }
//! #     fn reset(&mut self, _: &mut dyn Rng) -> Result<Vec<f64>> { self.t = 0; self.running = true; Ok(vec![0.0]) }
//! #     fn step(&mut self, a: &Action, _: &mut dyn Rng) -> Result<Step> {
//! #         if !self.running { return Err(Error::input("counter", "call reset")); }
//! #         match a { Action::Discrete(a) if *a < 2 => {}, _ => return Err(Error::input("counter", "bad action")) }
//! #         self.t += 1; self.running = self.t < 3;
//! #         Ok(Step { observation: vec![self.t as f64], reward: 1.0, terminated: false, truncated: !self.running })
//! #     }
//! #     fn to_spec(&self) -> serde_json::Value { serde_json::json!({}) }
//! # }
//! let report = check_environment(&|| Box::new(Counter::default()), 7);
//! assert!(report.passed(), "{report}");
//! ```

use std::fmt;

use rand::{Rng, RngExt};
use rand_distr::StandardNormal;

use super::guard::{catch_quietly, caught_message, progress};
use crate::data::Action;
use crate::env::{Environment, Step};
use crate::rng::{ChaCha8Rng, seeded, streams};
use crate::space::Space;

/// Episodes run by the reset/step and determinism checks.
pub const EPISODES: usize = 3;

/// Random stream of the actions the checks choose (the environment gets the rollout streams).
const ACTION_STREAM: u64 = 0xE7;

/// The names of the checks, in the order they run.
pub const CHECKS: [&str; 6] = [
    "spaces",
    "reset_step",
    "step_after_end",
    "valid_actions",
    "invalid_actions",
    "determinism",
];

/// The outcome of one check.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EnvironmentCheck {
    /// One of [`CHECKS`].
    pub name: &'static str,
    /// Whether it passed.
    pub passed: bool,
    /// What was checked (when it passed) or what was expected and what happened (when it failed).
    pub message: String,
}

/// The outcome of [`check_environment`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EnvironmentReport {
    /// The environment's kind (or `?` when the factory panicked).
    pub kind: String,
    /// One entry per check, in the order of [`CHECKS`].
    pub checks: Vec<EnvironmentCheck>,
}

impl EnvironmentReport {
    /// True when every check passed.
    pub fn passed(&self) -> bool {
        self.checks.iter().all(|c| c.passed)
    }

    /// The failed checks.
    pub fn failures(&self) -> Vec<&EnvironmentCheck> {
        self.checks.iter().filter(|c| !c.passed).collect()
    }

    /// The check called `name`.
    pub fn check(&self, name: &str) -> Option<&EnvironmentCheck> {
        self.checks.iter().find(|c| c.name == name)
    }
}

impl fmt::Display for EnvironmentReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let passed = self.checks.iter().filter(|c| c.passed).count();
        writeln!(
            f,
            "environment `{}`: {passed} of {} checks passed",
            self.kind,
            self.checks.len()
        )?;
        for c in &self.checks {
            let tag = if c.passed { "ok  " } else { "FAIL" };
            writeln!(f, "  {tag} {}: {}", c.name, c.message)?;
        }
        Ok(())
    }
}

/// The factory the checks build fresh environments with.
type Factory<'a> = &'a dyn Fn() -> Box<dyn Environment>;

/// Runs every check of the contract (module docs) on environments built by `env_factory`, with
/// the random streams of `seed`.
pub fn check_environment(
    env_factory: &dyn Fn() -> Box<dyn Environment>,
    seed: u64,
) -> EnvironmentReport {
    let kind =
        catch_quietly(|| env_factory().kind().to_string()).unwrap_or_else(|_| "?".to_string());
    let checks: [(&'static str, CheckFn); 6] = [
        ("spaces", check_spaces),
        ("reset_step", check_reset_step),
        ("step_after_end", check_step_after_end),
        ("valid_actions", check_valid_actions),
        ("invalid_actions", check_invalid_actions),
        ("determinism", check_determinism),
    ];
    let checks = checks
        .into_iter()
        .map(|(name, check)| {
            progress("check", name);
            let outcome = catch_quietly(|| check(env_factory, seed))
                .unwrap_or_else(|payload| Err(format!("panicked: {}", caught_message(payload))));
            match outcome {
                Ok(message) => EnvironmentCheck {
                    name,
                    passed: true,
                    message,
                },
                Err(message) => EnvironmentCheck {
                    name,
                    passed: false,
                    message,
                },
            }
        })
        .collect();
    EnvironmentReport { kind, checks }
}

type CheckFn = fn(Factory<'_>, u64) -> Result<String, String>;

/// Runs `f`, turning a panic into an error that names `what`.
fn guarded<T>(what: &str, f: impl FnOnce() -> T) -> Result<T, String> {
    progress("call", what);
    catch_quietly(f)
        .map_err(|p| format!("{what} panicked: {}; expected no panic", caught_message(p)))
}

fn env_rng(seed: u64, episode: usize) -> ChaCha8Rng {
    seeded(seed, streams::ROLLOUT_BASE + episode as u64)
}

fn show_row(row: &[f64]) -> String {
    let items: Vec<String> = row.iter().take(6).map(|v| format!("{v}")).collect();
    let more = if row.len() > 6 { ", …" } else { "" };
    format!("[{}{more}]", items.join(", "))
}

fn in_space(space: &Space, row: &[f64], what: &str) -> Result<(), String> {
    space.check_row(row).map_err(|e| {
        let why = match e {
            crate::space::RowError::Width { expected, found } => {
                format!("{found} values instead of {expected}")
            }
            crate::space::RowError::NonFinite { column, value } => {
                format!("value {value} in column {column} is not finite")
            }
            crate::space::RowError::OutOfSpace { value, n } => {
                format!("{value} is not a whole number in 0..{n}")
            }
        };
        format!(
            "expected {what} to be in the observation space {}, got {}: {why}",
            space.describe(),
            show_row(row)
        )
    })
}

fn check_step(space: &Space, step: &Step, what: &str) -> Result<(), String> {
    in_space(
        space,
        &step.observation,
        &format!("the observation after {what}"),
    )?;
    if !step.reward.is_finite() {
        return Err(format!(
            "expected a finite reward after {what}, got {}",
            step.reward
        ));
    }
    Ok(())
}

/// A random element of `space`. Unbounded box sides: N(0, 10²) (from the finite side, if any).
pub fn sample_action(space: &Space, rng: &mut dyn Rng) -> Action {
    match space {
        Space::Discrete { n } => Action::Discrete(rng.random_range(0..(*n).max(1))),
        Space::Box { low, high } => Action::Continuous(
            low.iter()
                .zip(high)
                .map(|(&l, &h)| {
                    let z: f64 = rng.sample(StandardNormal);
                    match (l.is_finite(), h.is_finite()) {
                        (true, true) => l + (h - l) * rng.random::<f64>(),
                        (true, false) => l + 10.0 * z.abs(),
                        (false, true) => h - 10.0 * z.abs(),
                        (false, false) => 10.0 * z,
                    }
                })
                .collect(),
        ),
    }
}

fn check_spaces(factory: Factory<'_>, seed: u64) -> Result<String, String> {
    let mut env = guarded("the factory", factory)?;
    if env.kind().is_empty() {
        return Err("expected a non-empty kind() name".into());
    }
    let obs = env.observation_space();
    let act = env.action_space();
    obs.validate("observation")
        .map_err(|e| format!("expected a valid observation space: {e}"))?;
    act.validate("action")
        .map_err(|e| format!("expected a valid action space: {e}"))?;
    if env.max_steps() == 0 {
        return Err("expected max_steps() ≥ 1, got 0".into());
    }
    match env.to_spec() {
        serde_json::Value::Object(m) if m.contains_key("type") => {
            return Err(
                "expected to_spec() without \"type\" (the registry adds it), but it has one".into(),
            );
        }
        serde_json::Value::Object(_) => {}
        other => {
            return Err(format!(
                "expected to_spec() to be a JSON object of settings, got {other}"
            ));
        }
    }
    let mut rng = env_rng(seed, 0);
    let mut actions = seeded(seed, ACTION_STREAM);
    env.reset(&mut rng)
        .map_err(|e| format!("expected reset to succeed, got the error: {e}"))?;
    let a = sample_action(&act, &mut actions);
    let _ = env.step(&a, &mut rng);
    if env.observation_space() != obs || env.action_space() != act {
        return Err(format!(
            "expected the spaces to stay fixed, but after reset and a step they are {} and {} (were {} and {})",
            env.observation_space().describe(),
            env.action_space().describe(),
            obs.describe(),
            act.describe()
        ));
    }
    Ok(format!(
        "observation {}, action {}, max_steps {}",
        obs.describe(),
        act.describe(),
        env.max_steps()
    ))
}

/// One recorded step, for comparisons.
#[derive(Debug, Clone, PartialEq)]
struct Record {
    observation: Vec<u64>,
    reward: u64,
    terminated: bool,
    truncated: bool,
}

impl Record {
    fn of(step: &Step) -> Self {
        Record {
            observation: step.observation.iter().map(|v| v.to_bits()).collect(),
            reward: step.reward.to_bits(),
            terminated: step.terminated,
            truncated: step.truncated,
        }
    }
}

/// Runs one episode with actions from `actions`, checking the reset/step contract; returns the
/// first observation (as bits), the steps, and whether the episode ended.
fn run_episode(
    env: &mut dyn Environment,
    rng: &mut dyn Rng,
    actions: &mut dyn Rng,
    episode: usize,
) -> Result<(Vec<u64>, Vec<Record>), String> {
    let obs = env.observation_space();
    let act = env.action_space();
    let max_steps = env.max_steps();
    let first = env
        .reset(rng)
        .map_err(|e| format!("episode {episode}: expected reset to succeed, got the error: {e}"))?;
    in_space(
        &obs,
        &first,
        &format!("the observation of reset (episode {episode})"),
    )?;
    let mut steps = Vec::new();
    for t in 1..=max_steps {
        let a = sample_action(&act, actions);
        let step = env.step(&a, rng).map_err(|e| {
            format!("episode {episode}, step {t}: expected the valid action {a:?} to be accepted, got the error: {e}")
        })?;
        check_step(&obs, &step, &format!("step {t} of episode {episode}"))?;
        let ended = step.terminated || step.truncated;
        steps.push(Record::of(&step));
        if ended {
            return Ok((first.iter().map(|v| v.to_bits()).collect(), steps));
        }
    }
    Err(format!(
        "episode {episode}: expected the episode to be terminated or truncated after max_steps = {max_steps} steps at the latest, but step {max_steps} reported neither"
    ))
}

fn check_reset_step(factory: Factory<'_>, seed: u64) -> Result<String, String> {
    let mut env = guarded("the factory", factory)?;
    let mut actions = seeded(seed, ACTION_STREAM);
    let mut lengths = Vec::new();
    for e in 0..EPISODES {
        let mut rng = env_rng(seed, e);
        let (_, steps) = run_episode(env.as_mut(), &mut rng, &mut actions, e)?;
        lengths.push(steps.len().to_string());
    }
    Ok(format!(
        "{EPISODES} episodes of random actions (lengths {}), observations in the space, rewards finite",
        lengths.join(", ")
    ))
}

fn check_step_after_end(factory: Factory<'_>, seed: u64) -> Result<String, String> {
    let mut env = guarded("the factory", factory)?;
    let mut actions = seeded(seed, ACTION_STREAM);
    let mut rng = env_rng(seed, 0);
    let (_, steps) = run_episode(env.as_mut(), &mut rng, &mut actions, 0)?;
    let a = sample_action(&env.action_space(), &mut actions);
    if let Ok(step) = guarded("step after the end of an episode", || {
        env.step(&a, &mut rng)
    })? {
        return Err(format!(
            "expected step after the end of an episode (it ended at step {}) to return an error until reset, but it returned Ok with observation {}",
            steps.len(),
            show_row(&step.observation)
        ));
    }
    let first = env
        .reset(&mut rng)
        .map_err(|e| format!("expected reset after the end of an episode to succeed, got: {e}"))?;
    in_space(
        &env.observation_space(),
        &first,
        "the observation of reset after an ended episode",
    )?;
    let step = env
        .step(&a, &mut rng)
        .map_err(|e| format!("expected a valid step after reset to succeed, got the error: {e}"))?;
    check_step(
        &env.observation_space(),
        &step,
        "the first step after reset",
    )?;
    Ok(format!(
        "a step after the end (step {}) is an error; reset starts a new episode",
        steps.len()
    ))
}

/// The actions every environment must accept, described.
fn valid_actions(space: &Space, rng: &mut dyn Rng) -> Vec<(String, Action)> {
    let mut out = Vec::new();
    match space {
        Space::Discrete { n } => {
            for a in 0..(*n).min(64) {
                out.push((format!("discrete action {a}"), Action::Discrete(a)));
            }
            if *n > 64 {
                out.push((
                    format!("discrete action {}", n - 1),
                    Action::Discrete(n - 1),
                ));
            }
        }
        Space::Box { low, high } => {
            let d = low.len();
            let side = |bounds: &[f64], far: f64| -> Vec<f64> {
                bounds
                    .iter()
                    .map(|&b| if b.is_finite() { b } else { far })
                    .collect()
            };
            out.push(("the zero action".into(), Action::Continuous(vec![0.0; d])));
            out.push((
                "the lower bound (1e6 below where unbounded)".into(),
                Action::Continuous(side(low, -1e6)),
            ));
            out.push((
                "the upper bound (1e6 above where unbounded)".into(),
                Action::Continuous(side(high, 1e6)),
            ));
            for i in 0..5 {
                out.push((format!("random action {i}"), sample_action(space, rng)));
            }
        }
    }
    out
}

fn check_valid_actions(factory: Factory<'_>, seed: u64) -> Result<String, String> {
    let mut env = guarded("the factory", factory)?;
    let obs = env.observation_space();
    let mut actions = seeded(seed, ACTION_STREAM);
    let list = valid_actions(&env.action_space(), &mut actions);
    let mut rng = env_rng(seed, 0);
    env.reset(&mut rng)
        .map_err(|e| format!("expected reset to succeed, got the error: {e}"))?;
    for (what, a) in &list {
        let step = guarded(&format!("step with {what}"), || env.step(a, &mut rng))?
            .map_err(|e| format!("expected {what} {a:?} to be accepted, got the error: {e}"))?;
        check_step(&obs, &step, &format!("{what} {a:?}"))?;
        if step.terminated || step.truncated {
            env.reset(&mut rng)
                .map_err(|e| format!("expected reset to succeed, got the error: {e}"))?;
        }
    }
    Ok(format!(
        "{} actions of {} accepted",
        list.len(),
        env.action_space().describe()
    ))
}

/// Actions outside the space, described.
fn invalid_actions(space: &Space) -> Vec<(String, Action)> {
    match space {
        Space::Discrete { n } => vec![
            (
                format!("the out-of-range discrete action {n}"),
                Action::Discrete(*n),
            ),
            (
                "the out-of-range discrete action usize::MAX".into(),
                Action::Discrete(usize::MAX),
            ),
            (
                "a continuous action [0.0] for a discrete space".into(),
                Action::Continuous(vec![0.0]),
            ),
        ],
        Space::Box { low, .. } if low.is_empty() => vec![(
            "a discrete action 0 for a continuous space".into(),
            Action::Discrete(0),
        )],
        Space::Box { low, .. } => {
            let d = low.len();
            let mut nan = vec![0.0; d];
            nan[0] = f64::NAN;
            let mut inf = vec![0.0; d];
            inf[d - 1] = f64::INFINITY;
            vec![
                (
                    format!("a continuous action of width {} (one too many)", d + 1),
                    Action::Continuous(vec![0.0; d + 1]),
                ),
                (
                    "an empty continuous action".into(),
                    Action::Continuous(Vec::new()),
                ),
                ("an action with a NaN".into(), Action::Continuous(nan)),
                ("an action with +inf".into(), Action::Continuous(inf)),
                (
                    "a discrete action 0 for a continuous space".into(),
                    Action::Discrete(0),
                ),
            ]
        }
    }
}

fn check_invalid_actions(factory: Factory<'_>, seed: u64) -> Result<String, String> {
    let probe = guarded("the factory", factory)?;
    let list = invalid_actions(&probe.action_space());
    let mut failures = Vec::new();
    for (what, bad) in &list {
        let mut env = guarded("the factory", factory)?;
        let mut rng = env_rng(seed, 0);
        let mut actions = seeded(seed, ACTION_STREAM);
        env.reset(&mut rng)
            .map_err(|e| format!("expected reset to succeed, got the error: {e}"))?;
        match guarded(&format!("step with {what}"), || env.step(bad, &mut rng)) {
            Err(panicked) => {
                failures.push(panicked);
                continue;
            }
            Ok(Ok(step)) => {
                failures.push(format!(
                    "expected {what} to be refused with an error, but it was accepted (observation {})",
                    show_row(&step.observation)
                ));
                continue;
            }
            Ok(Err(_)) => {}
        }
        let good = sample_action(&env.action_space(), &mut actions);
        match guarded("a valid step after a refused action", || {
            env.step(&good, &mut rng)
        }) {
            Err(panicked) => failures.push(panicked),
            Ok(Err(e)) => failures.push(format!(
                "expected the episode to stay usable after {what} was refused, but the next valid action gave the error: {e}"
            )),
            Ok(Ok(_)) => {}
        }
    }
    if failures.is_empty() {
        Ok(format!(
            "{} invalid actions refused with an error: {}",
            list.len(),
            list.iter()
                .map(|(w, _)| w.as_str())
                .collect::<Vec<_>>()
                .join("; ")
        ))
    } else {
        Err(failures.join("; "))
    }
}

type Episode = (Vec<u64>, Vec<Record>);

fn run_seeded(env: &mut dyn Environment, seed: u64) -> Result<Vec<Episode>, String> {
    let mut actions = seeded(seed, ACTION_STREAM);
    (0..EPISODES)
        .map(|e| {
            let mut rng = env_rng(seed, e);
            run_episode(env, &mut rng, &mut actions, e)
        })
        .collect()
}

fn first_difference(a: &[Episode], b: &[Episode]) -> Option<String> {
    for (e, (x, y)) in a.iter().zip(b).enumerate() {
        if x.0 != y.0 {
            return Some(format!("episode {e}: the observations of reset differ"));
        }
        if x.1.len() != y.1.len() {
            return Some(format!(
                "episode {e}: the lengths differ ({} vs {} steps)",
                x.1.len(),
                y.1.len()
            ));
        }
        for (t, (p, q)) in x.1.iter().zip(&y.1).enumerate() {
            if p != q {
                let show = |r: &Record| {
                    let obs: Vec<f64> = r.observation.iter().map(|b| f64::from_bits(*b)).collect();
                    format!(
                        "observation {}, reward {}, terminated {}, truncated {}",
                        show_row(&obs),
                        f64::from_bits(r.reward),
                        r.terminated,
                        r.truncated
                    )
                };
                return Some(format!(
                    "episode {e}, step {}: {} vs {}",
                    t + 1,
                    show(p),
                    show(q)
                ));
            }
        }
    }
    None
}

fn check_determinism(factory: Factory<'_>, seed: u64) -> Result<String, String> {
    let mut first = guarded("the factory", factory)?;
    let mut second = guarded("the factory", factory)?;
    let a = run_seeded(first.as_mut(), seed)?;
    let b = run_seeded(second.as_mut(), seed)?;
    if let Some(diff) = first_difference(&a, &b) {
        return Err(format!(
            "expected two instances with the same seed and actions to give identical episodes, but {diff}"
        ));
    }
    let again = run_seeded(first.as_mut(), seed)?;
    if let Some(diff) = first_difference(&a, &again) {
        return Err(format!(
            "expected one instance to repeat its episodes when reset with the same seeds, but {diff}"
        ));
    }
    let steps: usize = a.iter().map(|e| e.1.len()).sum();
    Ok(format!(
        "{EPISODES} seeded episodes ({steps} steps) identical across two instances and on reuse"
    ))
}
