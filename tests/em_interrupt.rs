//! A stop request (Ctrl-C) ends EM after the iteration in which it arrived, in every restart:
//! the loop checks it itself, so a silent observer (as the restarts have) does not hide it.
//! One test in its own binary, because the request is process-wide.

#![allow(clippy::unwrap_used)]

mod common;

use optinf_framework::em::{IterationReport, fit};
use optinf_framework::{Error, OptionModel, interrupt};
use serde_json::json;

/// Two tabular options from a perturbed start, EM capped at `iterations` with no tolerance,
/// `restarts` restarts.
fn tabular(iterations: usize, restarts: usize) -> optinf_framework::ModelSpec {
    OptionModel::spec_from_value(
        json!({
            "options": 2,
            "activation": {"type": "tabular"},
            "termination": {"type": "tabular", "init_prob": 0.1},
            "sub_policy": {"type": "categorical"},
            "init": {"type": "perturb", "scale": 0.5},
            "em": {"iterations": iterations, "tolerance": 0.0, "restarts": restarts}
        }),
        "spec",
    )
    .unwrap()
}

#[test]
fn a_stop_request_ends_em_after_the_current_iteration_in_every_restart() {
    let truth = common::two_option_truth(0.0);
    let mut env = common::IidStates::new(2, 3, 100);
    let data = common::sample(&truth, &mut env, 10, 7);
    for restarts in [1, 3] {
        let spec = tabular(1000, restarts);
        let registry = optinf::registry().unwrap();
        let mut model = OptionModel::for_data(&spec, &registry, &data).unwrap();
        // The request arrives during iteration 3 (from the observer, as it would from a signal
        // handler); with restarts the observer hears nothing until the end, so the first
        // restart's own check must stop it.
        let mut seen = 0;
        let mut observer = |r: &IterationReport| -> optinf_framework::Result<()> {
            seen += 1;
            if r.iteration == 3 {
                interrupt::request();
            }
            Ok(())
        };
        if restarts > 1 {
            interrupt::request();
        }
        let err = fit(
            &mut model,
            &data,
            None,
            &spec.init,
            0,
            &spec.em,
            &mut observer,
        )
        .expect_err("a stop request must end EM");
        interrupt::clear();
        match err {
            Error::Interrupted { at } => {
                let expected = if restarts == 1 {
                    "EM iteration 3"
                } else {
                    "EM iteration 0"
                };
                assert_eq!(at, expected, "restarts = {restarts}");
            }
            other => panic!("restarts = {restarts}: not an interruption: {other}"),
        }
        assert_eq!(
            seen,
            if restarts == 1 { 4 } else { 0 },
            "restarts = {restarts}"
        );
        // Cleared, the same fit runs to its cap.
        let spec_short = tabular(5, restarts);
        let mut model = OptionModel::for_data(&spec_short, &registry, &data).unwrap();
        let outcome = fit(
            &mut model,
            &data,
            None,
            &spec_short.init,
            0,
            &spec_short.em,
            &mut optinf_framework::em::Silent,
        )
        .unwrap();
        assert_eq!(outcome.iterations(), 5);
    }
}
