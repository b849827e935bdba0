//! Models saved before a change load and score to the same bits after it: the fixtures in
//! `tests/fixtures/saved-2026-12-17/` were written by the program as it was on 2026-12-17
//! (see the README there); today's `optinf score` must print the same table and segmentation
//! and write the same posteriors file, byte for byte.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).to_path_buf()
}

fn check(model: &str, data: &str, name: &str) {
    let fixtures = root().join("tests/fixtures/saved-2026-12-17");
    let out = std::env::temp_dir().join(format!(
        "optinf-saved-{}-{name}-posteriors.json",
        std::process::id()
    ));
    let _ = std::fs::remove_file(&out);
    let run = Command::new(env!("CARGO_BIN_EXE_optinf"))
        .current_dir(&fixtures)
        .args([
            "score",
            "--model",
            model,
            "--data",
            data,
            "--segment",
            "--posteriors",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let table = std::fs::read_to_string(fixtures.join(format!("{name}-score.txt"))).unwrap();
    assert_eq!(
        String::from_utf8_lossy(&run.stdout),
        table,
        "{name}: the score table"
    );
    let want = std::fs::read(fixtures.join(format!("{name}-posteriors.json"))).unwrap();
    let got = std::fs::read(&out).unwrap();
    assert!(
        got == want,
        "{name}: the posteriors differ from the saved ones"
    );
    let _ = std::fs::remove_file(&out);
}

#[test]
fn a_saved_pendulum_model_scores_to_the_same_bytes() {
    check("pendulum-model.json", "pendulum-demos.json", "pendulum");
}

#[test]
fn a_saved_tabular_model_scores_to_the_same_bytes() {
    let data = root().join("examples/tabular-demos.json");
    check("tabular-model.json", data.to_str().unwrap(), "tabular");
}
