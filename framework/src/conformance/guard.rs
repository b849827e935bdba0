//! Guarding the kit's calls into the code under test: a panic becomes a failed check with the
//! panic's message, never a panic out of the kit.

use std::any::Any;
use std::panic::{AssertUnwindSafe, catch_unwind};

use super::report::ConformanceReport;

/// The message of a panic payload (`&str` or `String`; anything else is named as such).
pub(crate) fn panic_message(payload: Box<dyn Any + Send>) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "a non-string panic payload".into()
    }
}

/// Runs `f`, turning a panic into `Err("{what} panicked (...); it must return an error instead")`.
pub(crate) fn guard<T>(what: &str, f: impl FnOnce() -> T) -> Result<T, String> {
    catch_unwind(AssertUnwindSafe(f)).map_err(|p| {
        format!(
            "{what} panicked ({}); it must return an error instead",
            panic_message(p)
        )
    })
}

/// Runs a fallible call under [`guard`], flattening its error into `"{what} failed: ..."`.
pub(crate) fn call<T>(what: &str, f: impl FnOnce() -> crate::Result<T>) -> Result<T, String> {
    guard(what, f)?.map_err(|e| format!("{what} failed: {e}"))
}

/// Runs a check body and records its outcome as the check `name`; a panic anywhere in the body
/// is a failure of that check.
pub(crate) fn run(
    report: &mut ConformanceReport,
    name: &str,
    f: impl FnOnce() -> Result<String, String>,
) {
    let outcome = match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(p) => Err(format!("the check panicked: {}", panic_message(p))),
    };
    report.record(name, outcome);
}
