//! The conformance kit catches every planted bug in process — each kind checked in a child of
//! this test binary, so that the segfault and the hang are failed checks too — with a message
//! that points at the faulty method.

use std::time::Duration;

use optinf_framework::conformance::isolation::check_declaration_isolated;

/// Long enough for an honest kind's checks many times over; the hanging kind uses all of it.
const TIMEOUT: Duration = Duration::from_secs(20);

#[test]
fn every_planted_bug_is_caught() {
    let reports = check_declaration_isolated(&optinf_test_plugin_planted::declare(), TIMEOUT)
        .expect("the kinds are checked");
    if reports.is_empty() {
        // This process is the child that checked one kind; the parent asserts.
        return;
    }
    let expected = [
        (
            "one_row",
            "one_row_fit",
            "fit on a batch of one row panicked",
        ),
        ("nan_scale", "zero_weights_on_some_rows", "NaN"),
        ("overshoot", "generalised_em", "lowered the objective"),
        (
            "nan_parameters",
            "parameters_finite",
            "parameters() gives parameter 2 = NaN",
        ),
        ("segfault", "runs", "SIGSEGV"),
        ("hang", "runs", "timed out"),
    ];
    assert_eq!(reports.len(), expected.len());
    for (report, (kind, check, text)) in reports.iter().zip(expected) {
        let failed = report
            .checks
            .iter()
            .find(|c| c.name == check)
            .unwrap_or_else(|| panic!("{kind}: no check `{check}` in\n{report}"));
        assert!(!failed.passed, "{kind}: `{check}` passed:\n{report}");
        assert!(
            failed.message.contains(text),
            "{kind}: `{check}` says {:?}, expected it to mention {text:?}",
            failed.message
        );
    }
    // The crash and the hang name where they happened.
    assert!(
        reports[4].checks[0].message.contains("log_prob"),
        "{}",
        reports[4]
    );
    assert!(
        reports[5].checks[0].message.contains("`fit`"),
        "{}",
        reports[5]
    );
}
