//! Grid-world rules (paper Sect. 5.2.1, `docs/algorithms.md#grid-worlds`), map parsing, the shipped maps and the
//! solution of their known model.
//!
//! `cargo test -p optinf-envs --release --test grid -- --nocapture` prints the measured numbers.

use optinf_envs::demos::{self, GridDemoSettings, GridDemonstrator};
use optinf_envs::grid::value_iteration::{self, evaluate_policy};
use optinf_envs::grid::{GridMap, GridSettings, GridWorld, MapError, MapSource, NAMED_MAPS};
use optinf_framework::data::Action;
use optinf_framework::env::Environment;
use optinf_framework::rng::seeded;
use serde_json::json;

fn world(text: &str, success_prob: f64, steps: usize) -> GridWorld {
    GridWorld::new(
        "grid",
        GridMap::parse(text).expect("a valid test map"),
        MapSource::Text,
        GridSettings {
            success_prob,
            steps,
        },
    )
    .expect("a valid test world")
}

/// Pearson's χ² of `counts` against probabilities `expected` (all > 0).
fn chi_square(counts: &[u64], expected: &[f64]) -> f64 {
    let n: u64 = counts.iter().sum();
    counts
        .iter()
        .zip(expected)
        .map(|(&o, &p)| {
            let e = p * n as f64;
            (o as f64 - e).powi(2) / e
        })
        .sum()
}

/// Counts the cell reached by one `action` from `cell`, over `trials` seeded trials, for the
/// outcome cells `outcomes` (anything else panics: it is impossible under the rules), on random
/// stream `stream`.
fn outcome_counts(
    env: &mut GridWorld,
    cell: usize,
    action: usize,
    outcomes: &[usize],
    trials: usize,
    stream: u64,
) -> Vec<u64> {
    let mut rng = seeded(2016, stream);
    let mut counts = vec![0u64; outcomes.len()];
    for _ in 0..trials {
        env.reset_to(cell).expect("a free start cell");
        let step = env
            .step(&Action::Discrete(action), &mut rng)
            .expect("a valid action");
        let to = step.observation[0] as usize;
        let k = outcomes
            .iter()
            .position(|&c| c == to)
            .unwrap_or_else(|| panic!("impossible outcome {to} from {cell}"));
        counts[k] += 1;
    }
    counts
}

/// Outcome frequencies of a move over 100 000 seeded trials against the model: the intended
/// cell with 0.8 + 0.2/4 = 0.85, each adjacent cell with 0.05, and blocked directions (border or
/// obstacle) leaving the agent in place. Pearson χ² against the critical value at p = 0.001 for
/// (outcomes − 1) degrees of freedom: 16.266 (3 dof), 10.828 (1 dof). The same counts must reject
/// the other reading of the paper (a failed move goes to one of the *other three* neighbours:
/// 0.8 / 0.0667), which shows the test has the power to tell the two apart.
#[test]
fn move_outcomes_match_the_slip_model_chi_square() {
    const TRIALS: usize = 100_000;
    // Open interior: the centre of a 3×3 map, every neighbour free.
    let mut open = world("...\n.S.\n..G", 0.8, 500);
    // up 1, down 7, left 3, right 5; action 3 (right).
    let counts = outcome_counts(&mut open, 4, 3, &[5, 1, 7, 3], TRIALS, 1);
    let x2 = chi_square(&counts, &[0.85, 0.05, 0.05, 0.05]);
    let x2_other = chi_square(&counts, &[0.8, 0.2 / 3.0, 0.2 / 3.0, 0.2 / 3.0]);
    println!(
        "open cell, action right: counts {counts:?}, chi2 = {x2:.3} (3 dof, critical 16.266); against 0.8/0.0667: {x2_other:.0}"
    );
    assert!(x2 < 16.266, "χ² = {x2}");
    assert!(
        x2_other > 16.266,
        "the other reading was not rejected: {x2_other}"
    );

    // Next to an obstacle: centre of ".#.\n...\nS.G", up is blocked.
    let mut walled = world(".#.\n...\nS.G", 0.8, 500);
    let counts = outcome_counts(&mut walled, 4, 3, &[5, 4, 7, 3], TRIALS, 2);
    let x2 = chi_square(&counts, &[0.85, 0.05, 0.05, 0.05]);
    println!(
        "cell below an obstacle, action right: counts {counts:?} (right, stay, down, left), chi2 = {x2:.3} (3 dof, critical 16.266)"
    );
    assert!(x2 < 16.266, "χ² = {x2}");

    // A corner with the border above and left and an obstacle right: only down is open.
    let counts = outcome_counts(&mut walled, 0, 1, &[3, 0], TRIALS, 3);
    let x2 = chi_square(&counts, &[0.85, 0.15]);
    println!(
        "corner cell, action down: counts {counts:?} (down, stay), chi2 = {x2:.3} (1 dof, critical 10.828)"
    );
    assert!(x2 < 10.828, "χ² = {x2}");
}

#[test]
fn rewards_and_timing_on_hand_made_trajectories() {
    let mut rng = seeded(1, 1);
    let right = Action::Discrete(3);
    let left = Action::Discrete(2);
    // Reach the goal at step t = 2 of T = 10: −1, then T − t = 8; return T + 1 − 2t = 7.
    let mut env = world("S.G", 1.0, 10);
    assert!(env.step(&right, &mut rng).is_err(), "step before reset");
    assert_eq!(env.reset(&mut rng).unwrap(), vec![0.0]);
    let s1 = env.step(&right, &mut rng).unwrap();
    assert_eq!(
        (s1.observation[0], s1.reward, s1.terminated, s1.truncated),
        (1.0, -1.0, false, false)
    );
    let s2 = env.step(&right, &mut rng).unwrap();
    assert_eq!(
        (s2.observation[0], s2.reward, s2.terminated, s2.truncated),
        (2.0, 8.0, true, false)
    );
    assert_eq!(s1.reward + s2.reward, 10.0 + 1.0 - 2.0 * 2.0);
    assert!(env.step(&right, &mut rng).is_err(), "step after the goal");

    // Walking into the border or an obstacle stays in place and costs −1.
    let mut env = world("S#\n.G", 1.0, 10);
    env.reset(&mut rng).unwrap();
    for a in [0, 2, 3] {
        let s = env.step(&Action::Discrete(a), &mut rng).unwrap();
        assert_eq!(
            (s.observation[0], s.reward, s.terminated),
            (0.0, -1.0, false),
            "action {a}"
        );
    }
    let s = env.step(&Action::Discrete(1), &mut rng).unwrap();
    assert_eq!((s.observation[0], s.reward), (2.0, -1.0));
    let s = env.step(&right, &mut rng).unwrap();
    assert_eq!(
        (s.observation[0], s.reward, s.terminated),
        (3.0, 10.0 - 5.0, true)
    );

    // Truncated at T without reaching the goal: T × −1, then step is an error until reset.
    let mut env = world("S.G", 1.0, 3);
    env.reset(&mut rng).unwrap();
    let rewards: Vec<(f64, bool, bool)> = (0..3)
        .map(|_| {
            let s = env.step(&left, &mut rng).unwrap();
            (s.reward, s.terminated, s.truncated)
        })
        .collect();
    assert_eq!(
        rewards,
        vec![
            (-1.0, false, false),
            (-1.0, false, false),
            (-1.0, false, true)
        ]
    );
    assert!(env.step(&left, &mut rng).is_err());
    assert_eq!(env.reset(&mut rng).unwrap(), vec![0.0]);

    // Reaching the goal on the last step: terminated (not truncated), reward T − T = 0.
    let mut env = world("S.G", 1.0, 2);
    env.reset(&mut rng).unwrap();
    env.step(&right, &mut rng).unwrap();
    let s = env.step(&right, &mut rng).unwrap();
    assert_eq!((s.reward, s.terminated, s.truncated), (0.0, true, false));

    // Index order row-major from the top-left, actions up, down, left, right.
    let mut env = world("...\n.S.\n..G", 1.0, 10);
    assert_eq!(env.observation_space().discrete_size(), Some(9));
    for (a, to) in [(0, 1.0), (1, 7.0), (2, 3.0), (3, 5.0)] {
        assert_eq!(env.reset(&mut rng).unwrap(), vec![4.0]);
        let s = env.step(&Action::Discrete(a), &mut rng).unwrap();
        assert_eq!(s.observation[0], to, "action {a}");
    }

    // Invalid actions are errors and do not consume the step.
    env.reset(&mut rng).unwrap();
    assert!(env.step(&Action::Discrete(4), &mut rng).is_err());
    assert!(env.step(&Action::Continuous(vec![0.0]), &mut rng).is_err());
    assert_eq!(env.steps_taken(), 0);
}

fn parse_err(text: &str) -> MapError {
    GridMap::parse(text).expect_err("a map that must be refused")
}

#[test]
fn bad_user_maps_are_refused_with_line_and_column() {
    assert_eq!(
        parse_err("...\n..G\n..."),
        MapError::MissingStart { line: 3, column: 4 }
    );
    assert_eq!(
        parse_err("S..\n...\n..."),
        MapError::MissingGoal { line: 3, column: 4 }
    );
    assert_eq!(
        parse_err("S..\n..S\n..G"),
        MapError::DuplicateStart {
            line: 2,
            column: 3,
            first_line: 1,
            first_column: 1
        }
    );
    assert_eq!(
        parse_err("S.G\n...\nG.."),
        MapError::DuplicateGoal {
            line: 3,
            column: 1,
            first_line: 1,
            first_column: 3
        }
    );
    assert_eq!(
        parse_err("S..\n..x\n..G"),
        MapError::UnknownChar {
            line: 2,
            column: 3,
            found: 'x'
        }
    );
    assert_eq!(
        parse_err("S. \n..G"),
        MapError::UnknownChar {
            line: 1,
            column: 3,
            found: ' '
        }
    );
    assert!(matches!(
        parse_err("S..\n..\n..G"),
        MapError::Ragged {
            line: 2,
            column: 3,
            expected: 3,
            found: 2,
            ..
        }
    ));
    assert!(matches!(
        parse_err("S..\n....\n..G"),
        MapError::Ragged {
            line: 2,
            column: 4,
            expected: 3,
            found: 4,
            ..
        }
    ));
    assert!(matches!(
        parse_err("S..\n\n..G"),
        MapError::Ragged {
            line: 2,
            column: 1,
            found: 0,
            ..
        }
    ));
    assert_eq!(parse_err("\n\n"), MapError::Empty);
    assert_eq!(
        parse_err("S#.\n.#G"),
        MapError::Unreachable {
            line: 2,
            column: 3,
            start_line: 1,
            start_column: 1
        }
    );
    // The messages name the position too.
    let msg = parse_err("S..\n..x\n..G").to_string();
    assert!(
        msg.starts_with("line 2, column 3: unknown character 'x'"),
        "{msg}"
    );
    let msg = parse_err("S.G\n...\nG..").to_string();
    assert!(
        msg.contains("line 3, column 1") && msg.contains("line 1, column 3"),
        "{msg}"
    );
    let msg = parse_err("...\n..G").to_string();
    assert!(
        msg.contains("line 2, column 4") && msg.contains("without a start"),
        "{msg}"
    );

    // Through the `grid` kind: a typed framework error naming the source, the line and the column.
    let err = GridWorld::from_kind("grid", &json!({"map_text": "S.G\n.#.\n..G"}), "environment")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("environment")
            && err.contains("map_text")
            && err.contains("line 3, column 3")
            && err.contains("second goal"),
        "{err}"
    );
    let dir = std::env::temp_dir().join(format!("optinf-envs-map-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.txt");
    std::fs::write(&path, "S..\n.?.\n..G\n").unwrap();
    let err = GridWorld::from_kind("grid", &json!({"map": path}), "environment")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("bad.txt") && err.contains("line 2, column 2") && err.contains("'?'"),
        "{err}"
    );
    let good = dir.join("good.txt");
    std::fs::write(&good, "S..\n.#.\n..G\n").unwrap();
    let env =
        GridWorld::from_kind("grid", &json!({"map": good, "steps": 50}), "environment").unwrap();
    assert_eq!((env.map().rows(), env.max_steps()), (3, 50));
    let missing =
        GridWorld::from_kind("grid", &json!({"map": dir.join("nope.txt")}), "environment")
            .unwrap_err()
            .to_string();
    assert!(missing.contains("nope.txt"), "{missing}");
    std::fs::remove_dir_all(&dir).ok();
    for bad in [
        json!({}),
        json!({"map_text": "SG", "map": "x.txt"}),
        json!({"map_text": "SG", "success_prob": 1.5}),
        json!({"map_text": "SG", "steps": 0}),
        json!({"map_text": "SG", "stpes": 10}),
    ] {
        assert!(
            GridWorld::from_kind("grid", &bad, "environment").is_err(),
            "{bad}"
        );
    }
}

/// The shipped maps: 20 × 20, start lower left, goal upper right, shortest path 38, and the optimum
/// of their known model.
#[test]
fn shipped_maps_and_their_optimal_solutions() {
    for (kind, _, _) in NAMED_MAPS {
        let env = GridWorld::named(kind).unwrap();
        let map = env.map();
        assert_eq!((map.rows(), map.cols()), (20, 20), "{kind}");
        assert_eq!(
            map.position(map.start()),
            (19, 0),
            "{kind}: start lower left"
        );
        assert_eq!(
            map.position(map.goal()),
            (0, 19),
            "{kind}: goal upper right"
        );
        let shortest = map.shortest_path_length();
        let solution = value_iteration::solve(&env);
        let e = solution.start_expected_steps();
        let v0 = solution.start_optimal_return();
        // Lower bound: a step shortens the BFS distance by at most one, with probability at most
        // 0.85 + 0.05 (the intended move and one slip, when two directions lead closer).
        let lower = shortest as f64 / 0.9;
        // The noise-free shortest-path policy's expected steps (exact), an upper bound.
        let demo = GridDemonstrator::new(map, GridDemoSettings { epsilon: 0.0 }).unwrap();
        let bfs_policy: Vec<[f64; 4]> = (0..map.cells())
            .map(|s| {
                let good = demo.shortest_path_actions(s);
                let mut row = [0.0; 4];
                if good.is_empty() {
                    row = [0.25; 4];
                } else {
                    for &a in good {
                        row[a] = 1.0 / good.len() as f64;
                    }
                }
                row
            })
            .collect();
        let bfs = evaluate_policy(map, 0.8, &bfs_policy).unwrap()[map.start()];
        println!(
            "{kind}: shortest path {shortest}; optimal expected steps to goal {e:.4} \
             (value iteration {} sweeps); shortest-path policy {bfs:.4}; \
             optimal expected return {v0:.4} (T + 1 − 2E* = {:.4})",
            solution.iterations,
            501.0 - 2.0 * e
        );
        assert_eq!(shortest, 38, "{kind}");
        assert!(
            e >= lower && e <= bfs + 1e-9,
            "{kind}: {lower} ≤ {e} ≤ {bfs}"
        );
        assert!(
            (v0 - (501.0 - 2.0 * e)).abs() < 1e-6,
            "{kind}: {v0} vs {}",
            501.0 - 2.0 * e
        );
        // Bellman optimality of the final values, checked independently of the solver.
        for s in 0..map.cells() {
            if map.is_blocked(s) || s == map.goal() {
                continue;
            }
            let q = |a: usize| {
                1.0 + env
                    .transition(s, a)
                    .iter()
                    .map(|&(t, p)| p * solution.expected_steps[t])
                    .sum::<f64>()
            };
            let best = (0..4).map(q).fold(f64::INFINITY, f64::min);
            let v = solution.expected_steps[s];
            assert!(
                (best - v).abs() < 1e-9 * v.max(1.0),
                "{kind}: cell {s}: {v} vs {best}"
            );
            assert!(
                (q(solution.policy[s]) - v).abs() < 1e-9 * v.max(1.0),
                "{kind}: cell {s}"
            );
        }
    }
}

/// The environment's sampler and the model agree: 20 000 episodes of the optimal policy take on
/// average E* steps, within 4 standard errors.
#[test]
fn optimal_policy_rollouts_match_the_model() {
    let mut env = GridWorld::named("two_rooms").unwrap();
    let solution = value_iteration::solve(&env);
    let n = 20_000;
    let (mut sum, mut sum2) = (0.0, 0.0);
    for i in 0..n {
        let mut rng = seeded(5, i as u64);
        let mut obs = env.reset(&mut rng).unwrap();
        let mut t = 0;
        loop {
            let a = solution.policy[obs[0] as usize];
            let s = env.step(&Action::Discrete(a), &mut rng).unwrap();
            t += 1;
            obs = s.observation;
            if s.terminated || s.truncated {
                assert!(s.terminated);
                break;
            }
        }
        sum += t as f64;
        sum2 += (t * t) as f64;
    }
    let mean = sum / n as f64;
    let se = ((sum2 / n as f64 - mean * mean) / n as f64).sqrt();
    let e = solution.start_expected_steps();
    println!("two_rooms: optimal policy rollouts {mean:.3} ± {se:.3} steps; model {e:.4}");
    assert!((mean - e).abs() < 4.0 * se, "{mean} ± {se} vs {e}");
}

#[test]
fn noisy_shortest_path_demonstrations() {
    for (kind, _, _) in NAMED_MAPS {
        let mut env = GridWorld::named(kind).unwrap();
        let mut demo = demos::demonstrator_for(&env, &json!({"epsilon": 0.0})).unwrap();
        let data = demos::record(&mut env, demo.as_mut(), 10, 3).unwrap();
        let goal = env.map().goal() as f64;
        for t in data.trajectories() {
            assert!(t.terminated(), "{kind}");
            assert_eq!(t.final_state(), Some(&[goal][..]));
            let len = t.len() as f64;
            assert_eq!(t.total_reward(), 500.0 + 1.0 - 2.0 * len, "{kind}");
            assert!(len >= 38.0);
        }
        // With ε = 0 every recorded action is a shortest-path action.
        let oracle = GridDemonstrator::new(env.map(), GridDemoSettings { epsilon: 0.0 }).unwrap();
        for t in data.trajectories() {
            let optinf_framework::data::Actions::Discrete(actions) = t.actions() else {
                panic!("discrete actions expected")
            };
            for (k, &a) in actions.iter().enumerate() {
                let s = t.states()[(k, 0)] as usize;
                assert!(
                    oracle.shortest_path_actions(s).contains(&a),
                    "{kind}: cell {s}, action {a}"
                );
            }
        }
    }
    // ε = 1: uniformly random actions; ε outside [0, 1] is refused.
    let env = GridWorld::named("obstacles").unwrap();
    assert!(demos::demonstrator_for(&env, &json!({"epsilon": 1.5})).is_err());
    assert!(demos::demonstrator_for(&env, &json!({"epsilon": 0.1, "eps": 1})).is_err());
    let mut random = demos::demonstrator_for(&env, &json!({"epsilon": 1.0})).unwrap();
    let mut rng = seeded(4, 4);
    let mut counts = [0u64; 4];
    let start = [env.map().start() as f64];
    for _ in 0..40_000 {
        let Action::Discrete(a) = random.act(&start, &mut rng).unwrap() else {
            panic!()
        };
        counts[a] += 1;
    }
    // χ² against uniform, 3 dof, p = 0.001: 16.266.
    let x2 = chi_square(&counts, &[0.25; 4]);
    assert!(x2 < 16.266, "{counts:?}: χ² = {x2}");
}
