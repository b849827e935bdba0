#![no_main]
//! Fuzz target `experiment_spec`: the body is `fuzz/bodies.rs`'s `experiment_spec`, shared with the stable regression
//! test `tests/fuzz_regressions.rs`. Any `Err` is an acceptable answer; panics and hangs are bugs.

use libfuzzer_sys::fuzz_target;

#[path = "../bodies.rs"]
mod fuzzing;

fuzz_target!(|data: &[u8]| {
    let _ = fuzzing::experiment_spec(data);
});
