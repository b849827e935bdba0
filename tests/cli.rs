//! The command line, as the README uses it: `optinf fit` then `optinf score`.

#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::process::Command;

fn optinf() -> Command {
    Command::new(env!("CARGO_BIN_EXE_optinf"))
}

fn example(name: &str) -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .join("examples")
        .join(name)
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("optinf-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn fit_then_score_as_in_the_readme() {
    let dir = scratch("fit");
    let model = dir.join("model.json");
    let out = optinf()
        .args(["fit", "--spec"])
        .arg(example("tabular-spec.json"))
        .arg("--data")
        .arg(example("tabular-demos.json"))
        .arg("--out")
        .arg(&model)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&model).unwrap();
    assert!(text.contains("\"format\": \"optinf-model\""));

    // A second fit to the same path is refused, and the model is left untouched.
    let again = optinf()
        .args(["fit", "--spec"])
        .arg(example("tabular-spec.json"))
        .arg("--data")
        .arg(example("tabular-demos.json"))
        .arg("--out")
        .arg(&model)
        .output()
        .unwrap();
    assert!(!again.status.success());
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(
        err.contains("already exists") && err.contains("--force"),
        "{err}"
    );
    assert_eq!(std::fs::read_to_string(&model).unwrap(), text);

    let post = dir.join("posteriors.json");
    let score = optinf()
        .args(["score", "--model"])
        .arg(&model)
        .arg("--data")
        .arg(example("tabular-demos.json"))
        .arg("--segment")
        .arg("--posteriors")
        .arg(&post)
        .output()
        .unwrap();
    assert!(
        score.status.success(),
        "{}",
        String::from_utf8_lossy(&score.stderr)
    );
    let stdout = String::from_utf8_lossy(&score.stdout);
    assert!(
        stdout.contains("total") && stdout.contains("Viterbi"),
        "{stdout}"
    );
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&post).unwrap()).unwrap();
    let traj = &doc["trajectories"][0];
    let (stay, switch) = (
        traj["stay"].as_array().unwrap(),
        traj["switch"].as_array().unwrap(),
    );
    assert_eq!(stay.len(), 100);
    let step_sum: f64 = stay[5]
        .as_array()
        .unwrap()
        .iter()
        .chain(switch[5].as_array().unwrap())
        .map(|v| v.as_f64().unwrap())
        .sum();
    assert!((step_sum - 1.0).abs() < 1e-9);
    // The total in the score output equals the model's recorded final log-likelihood.
    let saved: serde_json::Value = serde_json::from_str(&text).unwrap();
    let ll = saved["fitted"]["log_likelihood"].as_f64().unwrap();
    let total_line = stdout
        .lines()
        .find(|l| l.trim_start().starts_with("total"))
        .unwrap();
    let total: f64 = total_line
        .split_whitespace()
        .last()
        .unwrap()
        .parse()
        .unwrap();
    assert!((total - ll).abs() < 1e-3, "{total} vs {ll}");
    let _ = std::fs::remove_dir_all(&dir);
}

// Bad input on the command line (a one-line error and a non-zero exit) is catalogued in
// tests/bad_input/ (command_line/).

#[test]
fn list_shows_kinds_with_their_origin() {
    let out = optinf().arg("list").output().unwrap();
    assert!(out.status.success());
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(
        s.contains("sub_policy:")
            && s.contains("categorical")
            && s.contains("built-in (optinf-components)"),
        "{s}"
    );
}
