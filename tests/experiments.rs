//! The paper's experiments, quick variants: `optinf run experiments/... --quick` end to end.

#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::process::Command;

use serde_json::Value;

fn root() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

fn run_quick(spec: &str, tag: &str) -> (PathBuf, Value) {
    let out = std::env::temp_dir().join(format!("optinf-exp-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let status = Command::new(env!("CARGO_BIN_EXE_optinf"))
        .current_dir(root())
        .args(["run", spec, "--quick", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    (out, summary)
}

fn variant<'a>(summary: &'a Value, name: &str) -> &'a Value {
    summary["variants"]
        .as_array()
        .unwrap()
        .iter()
        .find(|v| v["variant"] == name)
        .unwrap()
}

/// Sect. 5.1: three options imitate the swing-up (EM converges in a few iterations and never
/// lowers the likelihood; the imitated stochastic policy swings up and holds); one linear
/// sub-policy cannot.
#[test]
fn pendulum_imitation_quick() {
    let (out, summary) = run_quick("experiments/pendulum-imitation.json", "pendulum");
    let three = variant(&summary, "options-3");
    let seeds = three["seeds"].as_u64().unwrap();
    assert_eq!(
        three["converged_within_10"].as_u64().unwrap(),
        seeds,
        "{three}"
    );
    assert_eq!(three["monotone"].as_u64().unwrap(), seeds, "{three}");
    assert!(
        three["success_rate"]["mean"].as_f64().unwrap() >= 0.9,
        "{three}"
    );
    assert_eq!(
        three["seeds_with_unused_option"].as_u64().unwrap(),
        0,
        "{three}"
    );
    let one = variant(&summary, "options-1");
    assert!(one["success_rate"]["max"].as_f64().unwrap() < 0.1, "{one}");
    for f in [
        "spec.json",
        "metrics.jsonl",
        "summary.md",
        "models/options-3/seed-0.json",
        "data/seed-0.json",
        "rollouts/options-3/seed-0.json",
        "plots/loglik-options-3.png",
        "plots/loglik-options-3.svg",
        "plots/policy.png",
        "plots/terminations.svg",
        "plots/rollout.png",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // The run folder is never overwritten.
    let again = Command::new(env!("CARGO_BIN_EXE_optinf"))
        .current_dir(root())
        .args([
            "run",
            "experiments/pendulum-imitation.json",
            "--quick",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("already exists"));
    // `optinf plot` redraws from the folder alone.
    std::fs::remove_file(out.join("plots/policy.png")).unwrap();
    let plot = Command::new(env!("CARGO_BIN_EXE_optinf"))
        .arg("plot")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        plot.status.success(),
        "{}",
        String::from_utf8_lossy(&plot.stderr)
    );
    assert!(out.join("plots/policy.png").is_file());
    let _ = std::fs::remove_dir_all(&out);
}

fn variants(summary: &Value) -> &Vec<Value> {
    summary["variants"].as_array().unwrap()
}

/// A quick reinforcement experiment on the grid worlds: every variant of its sweep is present, and
/// each learned to reach the goal (an untrained policy takes the full 500 steps; the quick runs
/// end far below half of that) in at least 90 % of its evaluation episodes.
fn grid_quick(spec: &str, tag: &str, expected_variants: usize) {
    let (out, summary) = run_quick(spec, tag);
    let vs = variants(&summary);
    assert_eq!(vs.len(), expected_variants, "{summary}");
    for v in vs {
        let steps = v["final_steps_to_goal"]["mean"].as_f64().unwrap();
        assert!(steps < 250.0, "{v}");
        assert!(v["success_rate"]["mean"].as_f64().unwrap() >= 0.9, "{v}");
        assert!(v["optimal_steps"].as_f64().unwrap() < steps, "{v}");
    }
    for f in [
        "plots/steps_to_goal.png",
        "plots/average_return.svg",
        "metrics.jsonl",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// Sect. 5.2.1, Fig. 5 (proposed side): 3 maps × 2 learners × {options, flat}.
#[test]
fn grid_worlds_quick() {
    grid_quick("experiments/grid-worlds.json", "grid-worlds", 12);
}

/// Figs. 6 and 7 on the obstacle world: the four sweeps.
#[test]
fn obstacle_sweeps_quick() {
    grid_quick("experiments/obstacles-options.json", "obst-options", 5);
    grid_quick("experiments/obstacles-em-iterations.json", "obst-em", 4);
    grid_quick(
        "experiments/obstacles-termination-prior.json",
        "obst-prior",
        5,
    );
    grid_quick("experiments/obstacles-terminations.json", "obst-term", 2);
    // Fig. 7b against stochasticity, quick: success probability 0.4 only, both termination kinds.
    grid_quick("experiments/obstacles-stochasticity.json", "obst-stoch", 2);
}

/// Fig. 5 a: every method of the comparison runs; the cut methods, which learn fastest in the
/// first 200 episodes, are well below the 500-step cap by then; one plot per map.
#[test]
fn compare_grid_quick() {
    let (out, summary) = run_quick("experiments/compare-grid.json", "compare");
    let methods = summary["methods"].as_array().unwrap();
    assert_eq!(methods.len(), 6, "{summary}");
    for m in methods {
        let at = m["at"].as_array().unwrap();
        assert_eq!(at.len(), 3, "{m}");
        let last = at[2][1]["mean"].as_f64().unwrap();
        assert!(last.is_finite() && last > 0.0, "{m}");
        let name = m["method"].as_str().unwrap();
        if name == "Q-Cut" || name == "L-Cut" {
            assert!(last < 250.0, "{m}");
        }
    }
    for m in methods {
        // The area under the steps-to-goal curve per episode lies between the optimum and the
        // 500-step cap of a proposed episode (a baseline's episodes may run to 10 000 steps).
        let auc = m["mean_steps_per_episode"]["mean"].as_f64().unwrap();
        assert!(auc > 10.0 && auc < 10_000.0, "{m}");
        let used = m["environment_steps"]["mean"].as_f64().unwrap();
        assert!((used - 200.0 * auc).abs() < 1e-6 * used, "{m}");
    }
    assert!(out.join("plots/compare-map-two_rooms.png").is_file());
    assert!(out.join("plots/compare-map-two_rooms-steps.png").is_file());
    let _ = std::fs::remove_dir_all(&out);
}

/// Fig. 5 on equal terms, quick: every method's episodes, the baselines' included, end at the
/// paper's 500 steps, and every method runs the same number of episodes.
#[test]
fn compare_grid_equal_quick() {
    let (out, summary) = run_quick("experiments/compare-grid-equal.json", "compare-equal");
    assert_eq!(summary["methods"].as_array().unwrap().len(), 8, "{summary}");
    let metrics = std::fs::read_to_string(out.join("metrics.jsonl")).unwrap();
    let mut jobs = 0;
    for line in metrics.lines() {
        let v: Value = serde_json::from_str(line).unwrap();
        if v["event"] != "episodes" {
            continue;
        }
        jobs += 1;
        let steps = v["steps_to_goal"].as_array().unwrap();
        assert_eq!(steps.len(), 100, "{}", v["method"]);
        let longest = steps.iter().map(|s| s.as_u64().unwrap()).max().unwrap();
        assert!(
            longest <= 500,
            "{}: an episode of {longest} steps",
            v["method"]
        );
    }
    assert_eq!(jobs, 8);
    let _ = std::fs::remove_dir_all(&out);
}

/// Sect. 5.2.2 with HiREPS, quick: the loop runs, every iteration reports a finite return and
/// the KL it achieved, which never exceeds the bound ε = 0.5 by more than the solver tolerance.
#[test]
fn pendulum_rl_quick() {
    let (out, summary) = run_quick("experiments/pendulum-rl.json", "pendulum-rl");
    let vs = variants(&summary);
    assert_eq!(vs.len(), 1, "{summary}");
    let rate = vs[0]["success_rate"]["mean"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&rate));
    let metrics = std::fs::read_to_string(out.join("metrics.jsonl")).unwrap();
    let mut iterations = 0;
    for line in metrics.lines() {
        let v: Value = serde_json::from_str(line).unwrap();
        if v["event"] != "rl_iteration" {
            continue;
        }
        iterations += 1;
        assert!(
            v["training"]["average_return"]
                .as_f64()
                .unwrap()
                .is_finite(),
            "{v}"
        );
        let kl = v["diagnostics"]["kl"].as_f64().unwrap();
        assert!((0.0..=0.5 + 1e-2).contains(&kl), "{v}");
    }
    assert_eq!(iterations, 10);
    let _ = std::fs::remove_dir_all(&out);
}
