//! The paper's experiments, quick variants: `optinf run experiments/... --quick` end to end.

#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::process::Command;

use serde_json::Value;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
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
