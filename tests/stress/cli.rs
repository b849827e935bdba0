//! Where the warnings surface: the `optinf` program's stderr and the saved model.

use optinf_framework::rng::seeded;
use serde_json::{Value, json};

use crate::harness::{continuous_data, continuous_spec, normal};

/// `optinf fit` on identical actions prints each warning once (not once per EM iteration) and
/// records it in the saved model's `fitted.warnings`.
pub fn the_cli_prints_each_warning_once_and_saves_it_with_the_model() {
    let dir = std::env::temp_dir().join(format!("optinf-stress-{}-cli", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let mut rng = seeded(1, 0);
    let states: Vec<Vec<f64>> = (0..40).map(|_| vec![normal(&mut rng)]).collect();
    let data = continuous_data(&[states], &[vec![vec![0.7]; 40]], 1);
    std::fs::write(dir.join("data.json"), data.to_json_string()).unwrap();
    let spec = continuous_spec(2, json!({}), json!({}), "b");
    std::fs::write(dir.join("spec.json"), spec.to_string()).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_optinf"))
        .args(["fit", "--spec"])
        .arg(dir.join("spec.json"))
        .arg("--data")
        .arg(dir.join("data.json"))
        .arg("--out")
        .arg(dir.join("model.json"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let line = "warning: option 0 of sub_policy (linear_gaussian): all 40 actions identical; variance held at the floor 1e-6";
    assert_eq!(err.matches(line).count(), 1, "{err}");
    assert_eq!(err.matches("warning:").count(), 2, "{err}");
    let saved: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("model.json")).unwrap()).unwrap();
    let warnings = saved["fitted"]["warnings"].as_array().unwrap();
    assert_eq!(warnings.len(), 2);
    assert!(
        warnings[0]
            .as_str()
            .unwrap()
            .contains("all 40 actions identical")
    );
    let _ = std::fs::remove_dir_all(&dir);
}
