//! Input that looks bad but is accepted: files that start with a UTF-8 byte-order mark (as some
//! Windows editors write them) read as the same files without one.

use std::path::Path;
use std::process::{Command, Output};

use crate::harness::{examples, scratch};

/// Runs `optinf` in `dir` and insists that it succeeds.
fn optinf(dir: &Path, args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_optinf"))
        .current_dir(dir)
        .env("RUST_BACKTRACE", "0")
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "optinf {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// `optinf fit` and `optinf score` on the tabular example, its spec and data written with and
/// without a byte-order mark: the fitted models are the same bytes, the scores the same lines.
pub fn a_byte_order_mark_changes_nothing() {
    let spec = std::fs::read_to_string(examples().join("tabular-spec.json")).unwrap();
    let data = std::fs::read_to_string(examples().join("tabular-demos.json")).unwrap();
    let mut results = Vec::new();
    for (name, mark) in [("bom-plain", ""), ("bom-marked", "\u{feff}")] {
        let dir = scratch(name);
        std::fs::write(dir.join("spec.json"), format!("{mark}{spec}")).unwrap();
        std::fs::write(dir.join("demos.json"), format!("{mark}{data}")).unwrap();
        optinf(
            &dir,
            &[
                "fit",
                "--quiet",
                "--spec",
                "spec.json",
                "--data",
                "demos.json",
                "--out",
                "model.json",
            ],
        );
        let model = std::fs::read(dir.join("model.json")).unwrap();
        // The saved model, given back with a mark, scores the same.
        std::fs::write(
            dir.join("marked-model.json"),
            [mark.as_bytes(), &model].concat(),
        )
        .unwrap();
        let score = optinf(
            &dir,
            &[
                "score",
                "--model",
                "marked-model.json",
                "--data",
                "demos.json",
            ],
        );
        results.push((model, score.stdout));
        let _ = std::fs::remove_dir_all(&dir);
    }
    assert!(!results[0].1.is_empty());
    assert_eq!(results[0].0, results[1].0, "the fitted models differ");
    assert_eq!(results[0].1, results[1].1, "the scores differ");
}
