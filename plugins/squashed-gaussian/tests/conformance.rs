//! The plugin's own test: the conformance kit on every kind it declares, in-process, with the
//! sample spec each kind declares (the same checks `optinf plugin check` runs on the built
//! library).

#[test]
fn every_declared_kind_conforms() {
    let reports = optinf_framework::conformance::plugin::check_declaration(
        &optinf_plugin_squashed_gaussian::declare(),
    )
    .expect("the sample specs parse");
    assert!(!reports.is_empty());
    for report in reports {
        report.assert_passed();
    }
}
