#![allow(clippy::unwrap_used)]
//! Runs every fuzz input kept in the repository — the seeds (`fuzz/seeds/<target>/`), the
//! minimised corpus (`fuzz/corpus/<target>/`) and the crash cases (`fuzz/regressions/<target>/`)
//! — through the same functions as the cargo-fuzz targets (`fuzz/bodies.rs`), on stable Rust.
//! Errors are fine; a panic fails the test, which lists every file that panicked.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::time::Instant;

#[path = "../fuzz/bodies.rs"]
mod fuzzing;

type Target = fn(&[u8]) -> optinf::framework::Result<()>;

const TARGETS: [(&str, Target); 3] = [
    ("model_spec", fuzzing::model_spec),
    ("demonstrations", fuzzing::demonstrations),
    ("experiment_spec", fuzzing::experiment_spec),
];

fn files(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut out: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .filter(|p| p.file_name().and_then(|n| n.to_str()) != Some("README.md"))
        .collect();
    out.sort();
    out
}

#[test]
fn every_kept_fuzz_input_runs_without_panicking() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz");
    // Panics are expected to be caught; keep their messages but not the default hook's noise
    // for each one (they are reported below).
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let mut failures = Vec::new();
    let mut count = 0;
    let start = Instant::now();
    for (target, run) in TARGETS {
        for kind in ["seeds", "corpus", "regressions"] {
            for path in files(&root.join(kind).join(target)) {
                let bytes = std::fs::read(&path).unwrap();
                count += 1;
                let t = Instant::now();
                let result = catch_unwind(AssertUnwindSafe(|| run(&bytes)));
                let seconds = t.elapsed().as_secs_f64();
                match result {
                    Ok(_) if seconds < 10.0 => {}
                    Ok(_) => failures.push(format!(
                        "{}: took {seconds:.1} s (a hang; the fuzz runs use -timeout=10)",
                        path.display()
                    )),
                    Err(payload) => {
                        let message = payload
                            .downcast_ref::<String>()
                            .cloned()
                            .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
                            .unwrap_or_default();
                        failures.push(format!("{}: panicked: {message}", path.display()));
                    }
                }
            }
        }
    }
    std::panic::set_hook(default_hook);
    assert!(count > 0, "no fuzz inputs found under {}", root.display());
    assert!(
        failures.is_empty(),
        "{} of {count} fuzz inputs failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
    eprintln!(
        "{count} fuzz inputs ran in {:.1} s",
        start.elapsed().as_secs_f64()
    );
}

/// The crash cases that the library now refuses with a typed error: (target, file, a phrase the
/// error must contain).
const REFUSED: [(&str, &str, &str); 15] = [
    (
        "model_spec",
        "options-1e12-template-oom.json",
        "exceed the limit of 1000",
    ),
    (
        "model_spec",
        "tabular-activation-discrete-1e15-states-oom.json",
        "states × options",
    ),
    (
        "model_spec",
        "tabular-termination-discrete-1e15-states-oom.json",
        "(states)",
    ),
    (
        "model_spec",
        "tabular-sub-policy-discrete-1e15-actions-oom.json",
        "states × actions",
    ),
    (
        "model_spec",
        "categorical-discrete-1e15-actions-oom.json",
        "(actions)",
    ),
    (
        "model_spec",
        "softmax-sub-policy-discrete-1e15-actions-oom.json",
        "actions × features",
    ),
    (
        "model_spec",
        "tabular-features-discrete-1e15-one-hot-oom.json",
        "one-hot columns",
    ),
    (
        "model_spec",
        "softmax-activation-1000-options-100k-features-timeout.json",
        "options × features",
    ),
    (
        "model_spec",
        "fourier-order-usize-max-overflow.json",
        "(n + 1)^d",
    ),
    (
        "demonstrations",
        "state-string-multibyte-describe-value-slice.json",
        "trajectory 0, step 0: the states value must be a number",
    ),
    (
        "demonstrations",
        "action-string-multibyte-describe-value-slice.json",
        "discrete (a whole number)",
    ),
    (
        "demonstrations",
        "final-state-multibyte-describe-value-slice.json",
        "the final_state value must be a number",
    ),
    (
        "experiment_spec",
        "seeds-count-u64-max-capacity-overflow.json",
        "seeds: 18446744073709551615 seeds exceed the limit",
    ),
    (
        "experiment_spec",
        "seeds-count-1e12-oom.json",
        "seeds: 1000000000000 seeds exceed the limit",
    ),
    (
        "experiment_spec",
        "sweeps-2-pow-40-variants-hang.json",
        "more than 10000 variants",
    ),
];

#[test]
fn crash_cases_are_refused_with_typed_errors_naming_the_setting() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/regressions");
    for (target, file, phrase) in REFUSED {
        let run = TARGETS.iter().find(|(t, _)| *t == target).unwrap().1;
        let bytes = std::fs::read(root.join(target).join(file)).unwrap();
        let err = run(&bytes).expect_err(file).to_string();
        assert!(err.contains(phrase), "{file}: {err}");
    }
}
