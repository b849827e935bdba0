//! Demonstration policies and the recorder (`docs/algorithms.md#pendulum-demonstrator`,
//! `#grid-demonstrator`).

use optinf_envs::demos::{self, Demonstrator, PendulumDemonstrator};
use optinf_envs::grid::GridWorld;
use optinf_envs::pendulum::{Pendulum, PendulumSettings};
use optinf_framework::data::{Actions, Dataset};
use optinf_framework::space::Space;
use serde_json::{Value, json};

fn pendulum_demos(episodes: usize, seed: u64) -> Dataset {
    let mut env = Pendulum::default();
    let mut demo = demos::demonstrator_for(&env, &Value::Null).expect("pendulum demonstrator");
    demos::record(&mut env, demo.as_mut(), episodes, seed).expect("recorded demonstrations")
}

#[test]
fn pendulum_data_sets_hold_everything_the_learner_needs() {
    let data = pendulum_demos(5, 11);
    assert_eq!(data.len(), 5);
    assert_eq!(
        *data.observation_space(),
        Space::boxed(vec![-1.0, -1.0, -16.0], vec![1.0, 1.0, 16.0])
    );
    assert_eq!(*data.action_space(), Space::unbounded(1));
    for t in data.trajectories() {
        assert_eq!(t.len(), 100);
        assert_eq!(t.rewards().map(<[f64]>::len), Some(100));
        assert!(
            t.rewards()
                .unwrap()
                .iter()
                .all(|r| *r <= 0.0 && *r >= -std::f64::consts::PI)
        );
        assert_eq!(t.final_state().map(<[f64]>::len), Some(3));
        assert!(
            !t.terminated(),
            "the pendulum is truncated, never terminated"
        );
        let Actions::Continuous(a) = t.actions() else {
            panic!("continuous actions expected")
        };
        assert_eq!(a.ncols(), 1);
        // Commanded torques are recorded before the ±30 Nm cap.
        assert!(a.amax() > 30.0, "largest |u| {}", a.amax());
    }
    // The data set survives the demonstrations file format (serde_json parses floats to within
    // an ulp or so without its `float_roundtrip` feature, hence the relative 1e-14).
    let text = data.to_json_string();
    let back = Dataset::from_json_str(&text, "memory").unwrap();
    assert_eq!(back.len(), data.len());
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-14 * a.abs().max(1.0);
    for (x, y) in back.trajectories().iter().zip(data.trajectories()) {
        assert!(
            x.states()
                .iter()
                .zip(y.states().iter())
                .all(|(a, b)| close(*a, *b))
        );
        assert!(
            x.rewards()
                .unwrap()
                .iter()
                .zip(y.rewards().unwrap())
                .all(|(a, b)| close(*a, *b))
        );
        assert_eq!(x.terminated(), y.terminated());
        assert_eq!(x.final_state().map(<[f64]>::len), Some(3));
    }
}

#[test]
fn recordings_depend_only_on_the_seed_and_the_episode_index() {
    let a = pendulum_demos(5, 3);
    let b = pendulum_demos(5, 3);
    assert_eq!(a, b);
    let prefix = pendulum_demos(3, 3);
    assert_eq!(prefix.trajectories(), &a.trajectories()[..3]);
    let other = pendulum_demos(3, 4);
    assert_ne!(other.trajectories()[0], a.trajectories()[0]);
}

#[test]
fn the_pendulum_demonstrator_has_three_bands() {
    let physics = PendulumSettings::default();
    let demo = PendulumDemonstrator::new(&physics, Default::default()).unwrap();
    // Upright at rest: E = m g l ≥ 0.9 m g l, the PD band: u = −(100 sin θ + 20 θ̇).
    let (s, c) = 0.1f64.sin_cos();
    assert!((demo.torque(s, c, 0.5) - -(100.0 * s + 20.0 * 0.5)).abs() < 1e-12);
    // Hanging down: the accelerating bands, by the sign of θ̇ (θ̇ = 0 counts as positive).
    assert_eq!(demo.torque(0.0, -1.0, 0.0), 300.0);
    assert_eq!(demo.torque(0.0, -1.0, -0.1), -300.0);
    assert_eq!(demo.torque(0.0, -1.0, 0.1), 300.0);
    // The band edge: E = 0.9 m g l exactly at rest is cos θ = 0.9.
    let c: f64 = 0.9;
    let s = (1.0 - c * c).sqrt();
    assert_eq!(demo.torque(s, c, 0.0), -(100.0 * s));
    assert_eq!(demo.torque(s, c - 1e-9, 0.0), 300.0);
    // Noise N(0, 10²): the sample mean and variance of 20 000 draws at a fixed state.
    let mut demo = demo;
    let mut rng = optinf_framework::rng::seeded(8, 8);
    let n = 20_000;
    let draws: Vec<f64> = (0..n)
        .map(|_| match demo.act(&[0.0, -1.0, 0.0], &mut rng).unwrap() {
            optinf_framework::data::Action::Continuous(v) => v[0],
            optinf_framework::data::Action::Discrete(_) => unreachable!(),
        })
        .collect();
    let mean = draws.iter().sum::<f64>() / n as f64;
    let var = draws.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    // Standard errors: 10/√n = 0.071 for the mean, 100·√(2/n) = 1.0 for the variance; 4 of each.
    assert!((mean - 300.0).abs() < 4.0 * 0.0707, "mean {mean}");
    assert!((var - 100.0).abs() < 4.0 * 1.0, "variance {var}");
    assert!(demo.act(&[0.0, 1.0], &mut rng).is_err());
    assert!(demo.act(&[f64::NAN, 1.0, 0.0], &mut rng).is_err());
}

#[test]
fn demonstrators_are_built_by_kind_with_typed_errors() {
    let pendulum = demos::demonstrator(
        "pendulum",
        &json!({"mass": 5.0}),
        &json!({"noise_std": 0.0}),
    )
    .unwrap();
    assert_eq!(pendulum.name(), "pendulum energy pumping + PD");
    let grid = demos::demonstrator("grid", &json!({"map_text": "S.\n.G"}), &json!({})).unwrap();
    assert_eq!(grid.name(), "grid noisy shortest path");
    for kind in ["two_rooms", "corridors", "obstacles"] {
        assert!(
            demos::demonstrator(kind, &json!({}), &Value::Null).is_ok(),
            "{kind}"
        );
    }
    let err = demos::demonstrator("cartpole", &json!({}), &json!({}))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("cartpole") && err.contains("pendulum"),
        "{err}"
    );
    let err = demos::demonstrator("pendulum", &json!({}), &json!({"gain": 1}))
        .unwrap_err()
        .to_string();
    assert!(err.contains("unknown field `gain`"), "{err}");
    let err = demos::demonstrator("pendulum", &json!({}), &json!({"noise_std": -1.0}))
        .unwrap_err()
        .to_string();
    assert!(err.contains("noise_std"), "{err}");
    let mut env = GridWorld::named("two_rooms").unwrap();
    let mut demo = demos::demonstrator_for(&env, &json!({})).unwrap();
    assert!(demos::record(&mut env, demo.as_mut(), 0, 1).is_err());
    // A demonstrator of the wrong environment gives an error, not a panic.
    let mut pendulum = demos::demonstrator("pendulum", &json!({}), &json!({})).unwrap();
    assert!(demos::record(&mut env, pendulum.as_mut(), 1, 1).is_err());
}

#[test]
fn public_types_are_send_and_sync() {
    fn send_sync<T: Send + Sync>() {}
    send_sync::<Pendulum>();
    send_sync::<GridWorld>();
    send_sync::<optinf_envs::GridMap>();
    send_sync::<optinf_envs::MapError>();
    send_sync::<PendulumDemonstrator>();
    send_sync::<demos::GridDemonstrator>();
    send_sync::<optinf_envs::grid::Solution>();
    fn send<T: Send + ?Sized>() {}
    send::<dyn Demonstrator>();
}
