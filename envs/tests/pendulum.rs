//! Physics of the pendulum swing-up (paper Sect. 5.1, `docs/algorithms.md#pendulum`).
//!
//! Run with `cargo test -p optinf-envs --release --test pendulum -- --nocapture` to see the
//! measured numbers.

use std::f64::consts::{FRAC_PI_2, PI};

use optinf_envs::demos::{self, PendulumDemoSettings, PendulumDemonstrator};
use optinf_envs::pendulum::{Pendulum, PendulumSettings, state_of_observation, wrap_angle};
use optinf_framework::data::Dataset;
use serde_json::json;

fn frictionless() -> Pendulum {
    Pendulum::new(PendulumSettings {
        friction: 0.0,
        steps: 10_000,
        ..PendulumSettings::default()
    })
    .expect("valid settings")
}

/// With zero torque and zero friction, energy E = ½ I θ̇² + m g l cos θ stays within the bound
/// of symplectic Euler over 10 000 control steps (3.03 million sub-steps).
///
/// The bound. The update θ̇ ← θ̇ + h (m g l / I) sin θ, θ ← θ + h θ̇ is symplectic Euler for
/// H(θ, p) = p² / (2I) + m g l cos θ, p = I θ̇. Backward error analysis (Hairer, Lubich & Wanner,
/// Geometric Numerical Integration, IX.1) gives a modified energy that the numerical map conserves
/// up to exponentially small terms over exponentially long times:
///
///   H̃ = H − (h/2) H_p H_q + (h²/12)(H_pp H_q² + H_qq H_p²) + O(h³)
///     = H + (h/2) m g l θ̇ sin θ + (h²/12)((m g l sin θ)² / I − m g l cos θ θ̇²) + O(h³).
///
/// Hence |E(t) − E(0)| ≤ |H − H̃|(t) + |H − H̃|(0) ≤ h m g l ω_max + (h²/6)((m g l)²/I + m g l ω_max²),
/// where ω_max = sqrt(2 (E(0) + m g l) / I) is the speed at the bottom. The error is O(h), bounded,
/// and does not grow with time (no drift) — unlike explicit Euler, whose energy grows every swing.
/// From θ(0) = 0.1 rad (a full swing through the bottom): ω_max = 15.33 rad/s and the bound is
/// 1e-4 · 49.05 · 15.33 + 2e-5 = 0.0752 J, i.e. 0.15 % of m g l. The sharper statement, that H̃
/// itself is conserved, is checked too: |H̃(t) − H̃(0)| must stay below the O(h²) term's size
/// (h²/6)((m g l)²/I + m g l ω_max²) = 2.4e-5 J.
#[test]
fn energy_is_conserved_within_the_symplectic_euler_bound() {
    let mut env = frictionless();
    let s = env.settings().clone();
    let h = s.dt;
    let mgl = s.gravity_torque();
    let inertia = s.inertia();
    let theta0 = 0.1;
    env.reset_to(theta0, 0.0).unwrap();
    let e0 = s.energy(theta0, 0.0);
    let omega_max = (2.0 * (e0 + mgl) / inertia).sqrt();
    let second_order = h * h / 6.0 * (mgl * mgl / inertia + mgl * omega_max * omega_max);
    let bound = h * mgl * omega_max + second_order;
    let modified =
        |theta: f64, omega: f64| s.energy(theta, omega) + 0.5 * h * mgl * omega * theta.sin();
    let h0 = modified(theta0, 0.0);
    let (mut max_err, mut max_mod_err) = (0.0f64, 0.0f64);
    let (mut first_half, mut second_half) = (0.0f64, 0.0f64);
    for t in 0..10_000 {
        let step = env.step_torque(0.0).unwrap();
        let (theta, omega) = env.state().unwrap();
        assert_eq!(step.truncated, t == 9_999);
        let err = (s.energy(theta, omega) - e0).abs();
        max_err = max_err.max(err);
        max_mod_err = max_mod_err.max((modified(theta, omega) - h0).abs());
        if t < 5_000 {
            first_half = first_half.max(err);
        } else {
            second_half = second_half.max(err);
        }
    }
    println!(
        "energy: E0 = {e0:.4} J, omega_max = {omega_max:.3} rad/s, bound {bound:.5} J, \
         max |E - E0| = {max_err:.5} J (first half {first_half:.5}, second half {second_half:.5}), \
         max |H~ - H~0| = {max_mod_err:.2e} J (O(h^2) scale {second_order:.2e} J)"
    );
    assert!(
        max_err <= bound,
        "max |E - E0| = {max_err} exceeds the bound {bound}"
    );
    assert!(
        max_mod_err <= second_order,
        "the modified energy changed by {max_mod_err}, more than the O(h²) scale {second_order}"
    );
    // No drift: the second half of the run is no worse than the first (to 1 %).
    assert!(
        second_half <= 1.01 * first_half,
        "{first_half} then {second_half}"
    );
}

/// The same bound is violated by explicit (non-symplectic) Euler, so the test above can fail.
#[test]
fn explicit_euler_breaks_the_energy_bound() {
    let s = PendulumSettings::default();
    let (h, mgl, inertia) = (s.dt, s.gravity_torque(), s.inertia());
    let theta0: f64 = 0.1;
    let e0 = s.energy(theta0, 0.0);
    let omega_max = (2.0 * (e0 + mgl) / inertia).sqrt();
    let bound = h * mgl * omega_max;
    let (mut theta, mut omega) = (theta0, 0.0f64);
    let mut max_err = 0.0f64;
    for _ in 0..10_000 * s.substeps {
        let accel = mgl / inertia * theta.sin();
        theta += h * omega; // old velocity: explicit Euler
        omega += h * accel;
        max_err = max_err.max((s.energy(theta, omega) - e0).abs());
        if max_err > bound {
            break;
        }
    }
    assert!(max_err > bound, "explicit Euler stayed within {bound}");
}

/// Gravity's torque at 90° is m g l = 49.05 Nm; the plant gives at most 30 Nm. From rest at
/// θ = ±π/2 with any commanded torque (capped), the net torque is at least
/// m g l cos(0.05) − 30 = 18.99 Nm while |θ − π/2| < 0.05, so within one control step
/// (Δt = 303 · 1e-4 s) the pendulum falls by at least ½ a Δt² with
/// a = 18.99 / I − 0.2 · ω_max ≥ 22.42 rad/s² (ω ≤ 60 · Δt = 1.82 rad/s): at least 0.0103 rad
/// (0.010293).
#[test]
fn full_torque_cannot_hold_the_pendulum_at_90_degrees() {
    let mut env = Pendulum::default();
    let s = env.settings().clone();
    let dt_control = s.dt * s.substeps as f64;
    let net = s.gravity_torque() * 0.05f64.cos() - s.max_torque;
    let accel = net / s.inertia() - s.friction * 60.0 * dt_control;
    let min_fall = 0.5 * accel * dt_control * dt_control;
    assert!(net > 0.0 && min_fall > 0.0, "{net} {min_fall}");
    let mut smallest_fall = f64::INFINITY;
    for side in [1.0, -1.0] {
        for i in -300..=300 {
            let u = i as f64;
            env.reset_to(side * FRAC_PI_2, 0.0).unwrap();
            env.step_torque(u).unwrap();
            let (theta, omega) = env.state().unwrap();
            // Falling means moving away from upright: |θ| grows, θ̇ has the sign of θ.
            let fall = theta.abs() - FRAC_PI_2;
            smallest_fall = smallest_fall.min(fall);
            assert!(
                fall >= min_fall && omega * side > 0.0,
                "u = {u} at θ = {}: fell only {fall} rad (θ̇ = {omega})",
                side * FRAC_PI_2
            );
            // Within ten control steps it leaves the 0.3 rad neighbourhood of 90° (torques that
            // push it down make it swing through the bottom, others let it fall).
            let mut farthest = fall;
            for _ in 0..9 {
                env.step_torque(u).unwrap();
                let (theta, _) = env.state().unwrap();
                farthest = farthest.max(wrap_angle(theta - side * FRAC_PI_2).abs());
            }
            assert!(
                farthest > 0.3,
                "u = {u}: stayed within 0.3 rad of 90° for 10 steps (at most {farthest} away)"
            );
        }
    }
    println!(
        "at 90 degrees: smallest fall in one control step {smallest_fall:.4} rad (bound {min_fall:.4})"
    );
    // Control: with a 60 Nm cap, u = −m g l holds it exactly — it is the cap that prevents it.
    let mut strong = Pendulum::new(PendulumSettings {
        max_torque: 60.0,
        ..PendulumSettings::default()
    })
    .unwrap();
    strong.reset_to(FRAC_PI_2, 0.0).unwrap();
    for _ in 0..10 {
        strong.step_torque(-s.gravity_torque()).unwrap();
    }
    let (theta, _) = strong.state().unwrap();
    assert!((theta - FRAC_PI_2).abs() < 1e-9, "{theta}");
}

/// Demonstrations: the last ten observations (after steps 91..100) of an episode.
fn holds_upright(data: &Dataset, i: usize) -> (bool, Option<usize>) {
    let traj = &data.trajectories()[i];
    let states = traj.states();
    let t_len = traj.len();
    let mut angles: Vec<f64> = (1..t_len)
        .map(|t| {
            let row: Vec<f64> = states.row(t).iter().copied().collect();
            state_of_observation(&row)
                .expect("a pendulum observation")
                .0
        })
        .collect();
    let last = traj.final_state().expect("recorded final state");
    angles.push(
        state_of_observation(last)
            .expect("a pendulum observation")
            .0,
    );
    // angles[k] is the angle after step k + 1.
    let holds = angles[angles.len() - 10..].iter().all(|a| a.abs() < 0.3);
    let first = angles.iter().position(|a| a.abs() < 0.3).map(|k| k + 1);
    (holds, first)
}

/// The demonstration policy swings up and holds (|wrap θ| < 0.3 over each of the last 10 steps)
/// in at least 19 of 20 seeded episodes; an independent simulation of the same dynamics first
/// reached upright near step 38 (paper Fig. 9a: ~40). We require the median first-upright step within ±10 % of 38.
#[test]
fn demonstrator_swings_up_and_holds() {
    let mut env = Pendulum::default();
    let mut demo = demos::demonstrator_for(&env, &json!({})).unwrap();
    let data = demos::record(&mut env, demo.as_mut(), 20, 2016).unwrap();
    let mut successes = 0;
    let mut firsts = Vec::new();
    for i in 0..20 {
        let (holds, first) = holds_upright(&data, i);
        successes += usize::from(holds);
        firsts.push(first.unwrap_or(usize::MAX));
    }
    firsts.sort_unstable();
    let median = firsts[10];
    println!(
        "demonstrator: {successes}/20 swing up and hold; first upright (|θ| < 0.3) at steps {firsts:?}, median {median}"
    );
    assert!(
        successes >= 19,
        "only {successes} of 20 episodes swing up and hold"
    );
    assert!(
        (34..=42).contains(&median),
        "median first-upright step {median}"
    );
    // The commanded torques are recorded before the cap.
    let Some(max_torque) = data
        .trajectories()
        .iter()
        .map(|t| match t.actions() {
            optinf_framework::data::Actions::Continuous(m) => m.amax(),
            optinf_framework::data::Actions::Discrete(_) => 0.0,
        })
        .reduce(f64::max)
    else {
        panic!("no trajectories")
    };
    assert!(max_torque > 250.0, "largest recorded torque {max_torque}");
}

/// The rates over 100 episodes and with the noise doubled. An independent simulation of the same
/// dynamics gave 100/100 and 99/100 (σ = 20). We require ≥ 95/100: if the true rate is
/// ≥ 0.99, fewer than 95 successes has probability P(Bin(100, 0.01) ≥ 6) ≈ 6e-4.
#[test]
fn demonstrator_rates_over_100_episodes() {
    for noise_std in [10.0, 20.0] {
        let mut env = Pendulum::default();
        let physics = env.settings().clone();
        let mut demo = PendulumDemonstrator::new(
            &physics,
            PendulumDemoSettings {
                noise_std,
                ..PendulumDemoSettings::default()
            },
        )
        .unwrap();
        let data = demos::record(&mut env, &mut demo, 100, 7).unwrap();
        let holds = (0..100).filter(|&i| holds_upright(&data, i).0).count();
        println!("demonstrator with noise σ = {noise_std}: {holds}/100 swing up and hold");
        assert!(holds >= 95, "σ = {noise_std}: only {holds}/100");
    }
}

#[test]
fn episodes_start_hanging_down_and_are_truncated_after_100_steps() {
    let mut env = Pendulum::default();
    let mut rng = optinf_framework::rng::seeded(3, 0);
    let first = optinf_framework::Environment::reset(&mut env, &mut rng).unwrap();
    let (theta, omega) = state_of_observation(&first).unwrap();
    assert!((wrap_angle(theta - PI)).abs() < 0.05 * 5.0, "{theta}");
    assert_eq!(omega, 0.0);
    let mut total = 0.0;
    for t in 1..=100 {
        let step = env.step_torque(0.0).unwrap();
        assert!(!step.terminated);
        assert_eq!(step.truncated, t == 100);
        // Reward −|wrap θ| of the state after the step.
        let (theta, _) = env.state().unwrap();
        assert_eq!(step.reward, -theta.abs());
        total += step.reward;
    }
    assert!(
        total < -250.0,
        "hanging down costs about π per step, got {total}"
    );
    assert!(env.step_torque(0.0).is_err());
    assert!(env.step_torque(f64::NAN).is_err());
}
