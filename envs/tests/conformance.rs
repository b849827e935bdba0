//! The environment contract of the conformance kit (stated in
//! `optinf_framework::conformance::environment`) on every built-in environment, and on deliberately
//! broken environments that must fail it with the expected messages.

use optinf_framework::conformance::environment::{CHECKS, EnvironmentReport, check_environment};
use optinf_framework::data::Action;
use optinf_framework::env::{Environment, Step};
use optinf_framework::error::{Error, Result};
use optinf_framework::registry::{EnvironmentContext, Registry};
use optinf_framework::space::Space;
use rand::{Rng, RngExt};
use serde_json::{Value, json};

fn registry() -> Registry {
    let mut r = Registry::new();
    optinf_envs::register(&mut r).expect("register the built-in environments");
    r
}

fn built_in(kind: &'static str, params: Value) -> impl Fn() -> Box<dyn Environment> {
    let reg = registry();
    move || {
        reg.build_environment(
            kind,
            &params,
            &EnvironmentContext {
                place: "environment".into(),
            },
        )
        .expect("a built-in environment")
    }
}

#[test]
fn every_built_in_environment_passes_the_contract() {
    let cases: Vec<(&'static str, Value)> = vec![
        ("pendulum", json!({})),
        ("pendulum", json!({"start_std": 0.0, "steps": 20})),
        ("two_rooms", json!({})),
        ("corridors", json!({})),
        ("obstacles", json!({"success_prob": 0.5, "steps": 60})),
        ("grid", json!({"map_text": "S.#\n..G\n"})),
    ];
    let mut kinds: Vec<String> = registry().environments().known();
    for (kind, params) in cases {
        kinds.retain(|k| k != kind);
        for seed in [0, 1, 2016] {
            let report = check_environment(&built_in(kind, params.clone()), seed);
            println!("{report}");
            assert!(report.passed(), "{kind} {params} seed {seed}:\n{report}");
            assert_eq!(report.checks.len(), CHECKS.len());
        }
    }
    assert!(kinds.is_empty(), "kinds not checked: {kinds:?}");
}

/// A small well-behaved environment: a counter over `Discrete(5)` with 4 steps per episode and a
/// random reward. The broken variants below each break one rule.
#[derive(Debug, Default, Clone, Copy, PartialEq)]
enum Fault {
    #[default]
    None,
    NanObservation,
    PanicOnBadAction,
    AcceptsBadAction,
    NeverEnds,
    AutoReset,
    Nondeterministic,
    InfiniteReward,
    OutOfRangeObservation,
}

#[derive(Debug, Default)]
struct Toy {
    fault: Fault,
    t: usize,
    running: bool,
}

static GLOBAL: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

impl Environment for Toy {
    fn kind(&self) -> &str {
        "toy"
    }
    fn observation_space(&self) -> Space {
        Space::discrete(5)
    }
    fn action_space(&self) -> Space {
        Space::discrete(2)
    }
    fn max_steps(&self) -> usize {
        4
    }
    fn reset(&mut self, _rng: &mut dyn Rng) -> Result<Vec<f64>> {
        self.t = 0;
        self.running = true;
        Ok(vec![0.0])
    }
    fn step(&mut self, action: &Action, rng: &mut dyn Rng) -> Result<Step> {
        if !self.running && self.fault != Fault::AutoReset {
            return Err(Error::input("toy", "the episode has ended; call reset"));
        }
        let a = match action {
            Action::Discrete(a) if *a < 2 => *a,
            Action::Discrete(a) => match self.fault {
                Fault::PanicOnBadAction => {
                    let table = [0.0, 1.0];
                    let _ = table[*a]; // index out of bounds
                    0
                }
                Fault::AcceptsBadAction => 0,
                _ => return Err(Error::input("toy", format!("action {a} is not in 0..2"))),
            },
            Action::Continuous(_) => {
                return Err(Error::input("toy", "a continuous action"));
            }
        };
        if !self.running {
            self.t = 0; // auto-reset
        }
        self.t += 1;
        let limit = if self.fault == Fault::NeverEnds {
            usize::MAX
        } else {
            4
        };
        self.running = self.t < limit;
        let mut reward = rng.random::<f64>() + a as f64;
        let mut obs = self.t.min(4) as f64;
        match self.fault {
            Fault::NanObservation if self.t == 2 => obs = f64::NAN,
            Fault::OutOfRangeObservation if self.t == 3 => obs = 5.0,
            Fault::InfiniteReward if self.t == 1 => reward = f64::INFINITY,
            Fault::Nondeterministic => {
                reward += GLOBAL.fetch_add(1, std::sync::atomic::Ordering::Relaxed) as f64;
            }
            _ => {}
        }
        Ok(Step {
            observation: vec![obs],
            reward,
            terminated: false,
            truncated: !self.running,
        })
    }
    fn to_spec(&self) -> Value {
        json!({})
    }
}

fn report(fault: Fault) -> EnvironmentReport {
    check_environment(
        &move || {
            Box::new(Toy {
                fault,
                ..Toy::default()
            })
        },
        3,
    )
}

/// Asserts that exactly the checks `failing` fail, and that each failure message contains the
/// given fragment.
fn expect_failures(fault: Fault, failing: &[(&str, &[&str])]) {
    let r = report(fault);
    println!("{fault:?}:\n{r}");
    for check in &r.checks {
        match failing.iter().find(|(name, _)| *name == check.name) {
            Some((_, fragments)) => {
                assert!(
                    !check.passed,
                    "{fault:?}: `{}` should fail:\n{r}",
                    check.name
                );
                for f in *fragments {
                    assert!(
                        check.message.contains(f),
                        "{fault:?}: `{}` message lacks {f:?}: {}",
                        check.name,
                        check.message
                    );
                }
            }
            None => assert!(
                check.passed,
                "{fault:?}: `{}` should pass:\n{r}",
                check.name
            ),
        }
    }
}

#[test]
fn a_correct_toy_environment_passes() {
    let r = report(Fault::None);
    assert!(r.passed(), "{r}");
    assert_eq!(r.kind, "toy");
}

#[test]
fn nan_observations_fail_the_reset_step_contract() {
    let msg: &[&str] = &["expected the observation after step 2", "NaN", "not finite"];
    expect_failures(
        Fault::NanObservation,
        &[
            ("reset_step", msg),
            ("step_after_end", msg),
            ("determinism", msg),
            ("valid_actions", &["after discrete action 1", "NaN"]),
        ],
    );
}

#[test]
fn out_of_range_observations_and_infinite_rewards_fail() {
    let msg: &[&str] = &["after step 3", "is not a whole number in 0..5"];
    expect_failures(
        Fault::OutOfRangeObservation,
        &[
            ("reset_step", msg),
            ("step_after_end", msg),
            ("determinism", msg),
        ],
    );
    let r = report(Fault::InfiniteReward);
    let m = &r.check("reset_step").unwrap().message;
    assert!(
        m.contains("expected a finite reward after step 1") && m.contains("inf"),
        "{m}"
    );
    let m = &r.check("valid_actions").unwrap().message;
    assert!(m.contains("expected a finite reward"), "{m}");
}

#[test]
fn a_panic_on_a_bad_action_is_a_failure_not_a_crash() {
    expect_failures(
        Fault::PanicOnBadAction,
        &[(
            "invalid_actions",
            &[
                "step with the out-of-range discrete action 2 panicked",
                "index out of bounds",
                "expected no panic",
            ],
        )],
    );
}

#[test]
fn accepting_a_bad_action_fails() {
    expect_failures(
        Fault::AcceptsBadAction,
        &[(
            "invalid_actions",
            &[
                "expected the out-of-range discrete action 2 to be refused with an error, but it was accepted",
            ],
        )],
    );
}

#[test]
fn an_episode_that_never_ends_fails() {
    let msg: &[&str] = &["terminated or truncated after max_steps = 4 steps at the latest"];
    expect_failures(
        Fault::NeverEnds,
        &[
            ("reset_step", msg),
            ("step_after_end", msg),
            ("determinism", msg),
        ],
    );
}

#[test]
fn stepping_after_the_end_must_be_an_error() {
    expect_failures(
        Fault::AutoReset,
        &[(
            "step_after_end",
            &[
                "expected step after the end of an episode (it ended at step 4) to return an error until reset",
            ],
        )],
    );
}

#[test]
fn hidden_state_breaks_determinism() {
    expect_failures(
        Fault::Nondeterministic,
        &[(
            "determinism",
            &[
                "expected two instances with the same seed and actions to give identical episodes",
                "episode 0, step 1",
            ],
        )],
    );
}

#[test]
fn a_panicking_factory_fails_every_check() {
    let r = check_environment(&|| panic!("no environment today"), 0);
    assert_eq!(r.kind, "?");
    assert!(
        r.checks
            .iter()
            .all(|c| !c.passed && c.message.contains("no environment today")),
        "{r}"
    );
}

/// An environment with a bad space description fails `spaces`.
#[derive(Debug)]
struct BadSpace;

impl Environment for BadSpace {
    fn kind(&self) -> &str {
        "bad_space"
    }
    fn observation_space(&self) -> Space {
        Space::boxed(vec![1.0], vec![0.0])
    }
    fn action_space(&self) -> Space {
        Space::discrete(1)
    }
    fn max_steps(&self) -> usize {
        1
    }
    fn reset(&mut self, _rng: &mut dyn Rng) -> Result<Vec<f64>> {
        Ok(vec![0.5])
    }
    fn step(&mut self, _action: &Action, _rng: &mut dyn Rng) -> Result<Step> {
        Err(Error::input("bad_space", "never"))
    }
    fn to_spec(&self) -> Value {
        json!({"type": "bad_space"})
    }
}

#[test]
fn an_invalid_space_fails_the_spaces_check() {
    let r = check_environment(&|| Box::new(BadSpace), 0);
    let m = &r.check("spaces").unwrap().message;
    assert!(!r.check("spaces").unwrap().passed);
    assert!(
        m.contains("expected a valid observation space") && m.contains("do not form an interval"),
        "{m}"
    );
}

/// Continuous action spaces: the kit sends NaN, infinities and wrong widths, all of which the
/// pendulum refuses; an environment that reads `v[1]` of a one-wide action panics and fails.
#[derive(Debug, Default)]
struct SloppyContinuous {
    running: bool,
}

impl Environment for SloppyContinuous {
    fn kind(&self) -> &str {
        "sloppy"
    }
    fn observation_space(&self) -> Space {
        Space::unbounded(1)
    }
    fn action_space(&self) -> Space {
        Space::unbounded(2)
    }
    fn max_steps(&self) -> usize {
        3
    }
    fn reset(&mut self, _rng: &mut dyn Rng) -> Result<Vec<f64>> {
        self.running = true;
        Ok(vec![0.0])
    }
    fn step(&mut self, action: &Action, _rng: &mut dyn Rng) -> Result<Step> {
        let Action::Continuous(v) = action else {
            return Err(Error::input("sloppy", "discrete"));
        };
        let x = v[0] + v[1]; // panics on a short action; NaN passes through
        Ok(Step {
            observation: vec![x],
            reward: 0.0,
            terminated: false,
            truncated: false,
        })
    }
    fn to_spec(&self) -> Value {
        json!({})
    }
}

#[test]
fn a_sloppy_continuous_environment_fails_with_each_reason() {
    let r = check_environment(&|| Box::new(SloppyContinuous::default()), 0);
    let m = &r.check("invalid_actions").unwrap().message;
    assert!(m.contains("an empty continuous action panicked"), "{m}");
    assert!(
        m.contains("expected a continuous action of width 3 (one too many) to be refused"),
        "{m}"
    );
    assert!(
        m.contains("expected an action with a NaN to be refused"),
        "{m}"
    );
    assert!(
        r.check("reset_step")
            .unwrap()
            .message
            .contains("after max_steps = 3 steps"),
        "{r}"
    );
}
