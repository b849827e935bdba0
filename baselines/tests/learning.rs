//! Flat Q-learning, Q-Cut and L-Cut learn on `two_rooms` (the steps-to-goal curve falls), and a
//! run is a function of its seed.

#![allow(clippy::unwrap_used)]

use optinf_baselines::q_learning::LearnerSettings;
use optinf_baselines::qcut::QCutSettings;
use optinf_baselines::replay::{ReplayMethod, ReplaySettings};
use optinf_baselines::{BaselineSpec, run_baseline};
use optinf_envs::GridWorld;
use serde_json::json;

fn mean(x: &[usize]) -> f64 {
    x.iter().sum::<usize>() as f64 / x.len() as f64
}

/// The comparison asserted: over 60 episodes, the mean steps to goal of the last 10 episodes is
/// below half the mean of the first 10. Why it is safe: the first episodes explore from Q ≡ 0 and
/// take thousands of steps (≈ 1500–2900 on average, measured), while by episode 50 every method
/// has found the doorway and takes a few hundred steps at most on average; single episodes stay
/// noisy (ε = 0.1, 20 % slips: flat Q-learning still has episodes of 1000–2700 steps among the
/// last 10), hence a mean over 10 episodes and a factor of 2. Measured ratios, seeds 0–7:
/// flat ≤ 0.39, Q-Cut ≤ 0.15, L-Cut ≤ 0.03.
#[test]
fn every_method_learns_on_two_rooms() {
    let world = GridWorld::named("two_rooms").unwrap();
    for spec in [
        BaselineSpec::q_learning(),
        BaselineSpec::q_cut(),
        BaselineSpec::l_cut(),
    ] {
        for seed in 0..3 {
            let run = run_baseline(&spec, &world, 60, seed).unwrap();
            let (first, last) = (
                mean(&run.steps_to_goal[..10]),
                mean(&run.steps_to_goal[50..]),
            );
            println!(
                "{} seed {seed}: mean steps first 10 {first:.0}, last 10 {last:.0}, options {}",
                spec.kind(),
                run.options.len()
            );
            assert!(
                last < 0.5 * first,
                "{} seed {seed}: {last} vs {first}",
                spec.kind()
            );
            assert_eq!(run.steps_to_goal.len(), 60);
            assert_eq!(run.returns.len(), 60);
            assert!(run.steps_to_goal.iter().all(|&s| (1..=10_000).contains(&s)));
            assert_eq!(run.diagnostics["options"], run.options.len() as f64);
            match spec.kind() {
                "q_learning" => assert!(run.options.is_empty()),
                kind => {
                    assert!(!run.options.is_empty(), "{kind} created no option");
                    assert!(run.options.iter().all(|o| o.kind == kind));
                    assert!(
                        run.diagnostics["option_calls"] > 0.0,
                        "{kind} never used its options"
                    );
                }
            }
        }
    }
}

#[test]
fn the_same_seed_gives_the_same_run() {
    let world = GridWorld::named("two_rooms").unwrap();
    let variants = [
        BaselineSpec::q_learning(),
        BaselineSpec::q_cut(),
        BaselineSpec::l_cut(),
        BaselineSpec::QCut {
            learner: LearnerSettings { intra_option: true, ..LearnerSettings::default() },
            replay: ReplaySettings { method: ReplayMethod::ReverseSweeps, ..ReplaySettings::default() },
            cut: QCutSettings { extra_sinks: 3, ..QCutSettings::default() },
        },
        BaselineSpec::from_json(&json!({"type": "l_cut", "learner": {"intra_option": true}, "replay": {"method": "reverse_sweeps"}})).unwrap(),
    ];
    for spec in &variants {
        let a = run_baseline(spec, &world, 25, 11).unwrap();
        let b = run_baseline(spec, &world, 25, 11).unwrap();
        assert_eq!(a, b, "{}", spec.kind());
        let c = run_baseline(spec, &world, 25, 12).unwrap();
        assert_ne!(
            a.steps_to_goal,
            c.steps_to_goal,
            "{}: another seed, another run",
            spec.kind()
        );
        // The run serialises (the runner writes it as JSON).
        let text = serde_json::to_string(&a).unwrap();
        let back: optinf_baselines::BaselineRun = serde_json::from_str(&text).unwrap();
        assert_eq!(back.steps_to_goal, a.steps_to_goal);
    }
}

#[test]
fn the_episode_cap_counts_as_t_max() {
    let world = GridWorld::named("obstacles").unwrap();
    let spec = BaselineSpec::QLearning {
        learner: LearnerSettings {
            t_max: 50,
            ..LearnerSettings::default()
        },
    };
    let run = run_baseline(&spec, &world, 3, 1).unwrap();
    assert_eq!(run.steps_to_goal, [50, 50, 50]);
    assert_eq!(run.diagnostics["goal_episodes"], 0.0);
    // Every step costs −1 and the goal is never reached.
    assert!(run.returns.iter().all(|&r| r == -50.0));
}
