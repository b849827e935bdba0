//! The plugin's own test: the conformance kit on every kind it declares, in process, with the
//! sample spec each kind declares (`optinf plugin check` runs the same checks on the built
//! library, in a child process).

// guide: begin test_declaration
#[test]
fn every_declared_kind_conforms() {
    let declaration = optinf_plugin_laplace::declare();
    let reports = optinf_framework::conformance::plugin::check_declaration(&declaration)
        .expect("the sample specs parse");
    assert!(!reports.is_empty());
    for report in reports {
        report.assert_passed(); // on failure: every check, and what it expected
    }
}
// guide: end test_declaration
