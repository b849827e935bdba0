//! Graceful interruption. A program sets the flag (the `optinf` CLI does on the first Ctrl-C);
//! long loops (EM, the RL loop) check it after each completed iteration, after any checkpoint of
//! that iteration is written, and stop with [`Error::Interrupted`](crate::Error::Interrupted).

use std::sync::atomic::{AtomicBool, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);

/// Asks every running loop to stop after its current iteration.
pub fn request() {
    REQUESTED.store(true, Ordering::SeqCst);
}

/// Whether a stop was asked for.
pub fn requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}

/// Clears the request (for tests, or a program that handles the stop and goes on).
pub fn clear() {
    REQUESTED.store(false, Ordering::SeqCst);
}

/// `Err(Interrupted)` naming `at` when a stop was asked for.
pub fn check(at: impl FnOnce() -> String) -> crate::Result<()> {
    if requested() {
        Err(crate::Error::Interrupted { at: at() })
    } else {
        Ok(())
    }
}
