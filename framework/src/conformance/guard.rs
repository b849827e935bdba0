//! Guarding the kit's calls into the code under test: a panic becomes a failed check with the
//! panic's message and place, never a panic out of the kit — and never a trace on stderr.
//!
//! # Silence
//! A caught panic is reported in the check's message, so the panic hook's printout would be a
//! second, multi-line report of the same failure. [`catch_quietly`] keeps it off stderr: on its
//! first use it installs a panic hook that stays silent for the threads currently inside a
//! guard (a thread-local depth counter) — recording where the panic happened, for the message —
//! and hands every other panic to the hook that was installed before. Swapping the
//! process-global hook in and out around each call instead would race between threads (tests
//! run in parallel): one thread's restore would unsilence another's call or reinstate a stale
//! hook. The depth is restored when the guarded call returns, so a thread is silent only while
//! it runs guarded code.

use std::any::Any;
use std::cell::{Cell, RefCell};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Once;
use std::sync::atomic::{AtomicBool, Ordering};

use super::report::ConformanceReport;

thread_local! {
    /// How many guards this thread is inside (a panic here is caught and reported).
    static GUARDED: Cell<usize> = const { Cell::new(0) };
    /// Where the last panic caught on this thread happened.
    static PANIC_AT: RefCell<Option<String>> = const { RefCell::new(None) };
}

/// Whether the kit names each check and each call into the code under test on stderr.
static PROGRESS: AtomicBool = AtomicBool::new(false);

/// The prefix of the kit's progress lines on stderr: `optinf-kit: check <name>` before each
/// check and `optinf-kit: call <method>` before each call into the code under test.
pub const PROGRESS_PREFIX: &str = "optinf-kit: ";

/// Has the kit write a progress line on stderr before each check and before each call into the
/// code under test (a call is written when it differs from the one before on this thread). A
/// parent process that runs the kit in a child, for crash isolation, reads the last lines to say
/// in which check and which method a crash or a hang happened.
pub fn report_progress_on_stderr(on: bool) {
    PROGRESS.store(on, Ordering::SeqCst);
}

thread_local! {
    /// The last call this thread wrote as progress.
    static LAST_CALL: RefCell<String> = const { RefCell::new(String::new()) };
}

/// Writes a progress line (see [`report_progress_on_stderr`]).
pub(crate) fn progress(stage: &str, name: &str) {
    if !PROGRESS.load(Ordering::Relaxed) {
        return;
    }
    if stage == "call" {
        let repeated = LAST_CALL.with(|l| {
            let same = *l.borrow() == name;
            if !same {
                *l.borrow_mut() = name.to_string();
            }
            same
        });
        if repeated {
            return;
        }
    } else {
        LAST_CALL.with(|l| l.borrow_mut().clear());
    }
    eprintln!("{PROGRESS_PREFIX}{stage} {name}");
}

/// Installs, once per process, the hook described in the module docs.
fn install_quiet_hook() {
    static QUIET: Once = Once::new();
    QUIET.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if GUARDED.with(Cell::get) > 0 {
                let at = info
                    .location()
                    .map(|l| format!("{}:{}:{}", l.file(), l.line(), l.column()));
                PANIC_AT.with(|p| *p.borrow_mut() = at);
            } else {
                previous(info);
            }
        }));
    });
}

/// `catch_unwind` of `f` without the panic's trace on stderr (see the module docs).
pub(crate) fn catch_quietly<T>(f: impl FnOnce() -> T) -> std::thread::Result<T> {
    install_quiet_hook();
    GUARDED.with(|g| g.set(g.get() + 1));
    let result = catch_unwind(AssertUnwindSafe(f));
    GUARDED.with(|g| g.set(g.get() - 1));
    result
}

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

/// The message of a panic just caught on this thread by [`catch_quietly`], with its place:
/// `message, at file:line:column`.
pub(crate) fn caught_message(payload: Box<dyn Any + Send>) -> String {
    let message = panic_message(payload);
    match PANIC_AT.with(|p| p.borrow_mut().take()) {
        Some(at) => format!("{message}, at {at}"),
        None => message,
    }
}

/// Runs `f`, turning a panic into `Err("{what} panicked (...); it must return an error instead")`.
pub(crate) fn guard<T>(what: &str, f: impl FnOnce() -> T) -> Result<T, String> {
    progress("call", what);
    catch_quietly(f).map_err(|p| {
        format!(
            "{what} panicked ({}); it must return an error instead",
            caught_message(p)
        )
    })
}

/// Runs a fallible call under [`guard`], flattening its error into `"{what} failed: ..."`.
pub(crate) fn call<T>(what: &str, f: impl FnOnce() -> crate::Result<T>) -> Result<T, String> {
    guard(what, f)?.map_err(|e| format!("{what} failed: {e}"))
}

/// Runs `f` on another thread (scoped, so it may borrow), quietly; a panic there is an error.
pub(crate) fn on_another_thread<T: Send>(
    what: &str,
    f: impl FnOnce() -> T + Send,
) -> Result<T, String> {
    std::thread::scope(|s| {
        // The message is taken on the thread that panicked: the place is in its thread-locals.
        match s.spawn(|| catch_quietly(f).map_err(caught_message)).join() {
            Ok(Ok(value)) => Ok(value),
            Ok(Err(message)) => Err(format!("{what} panicked: {message}")),
            Err(p) => Err(format!("{what} panicked: {}", panic_message(p))),
        }
    })
}

/// Runs a check body and records its outcome as the check `name`; a panic anywhere in the body
/// is a failure of that check.
pub(crate) fn run(
    report: &mut ConformanceReport,
    name: &str,
    f: impl FnOnce() -> Result<String, String>,
) {
    progress("check", name);
    let outcome = match catch_quietly(f) {
        Ok(r) => r,
        Err(p) => Err(format!("the check panicked: {}", caught_message(p))),
    };
    report.record(name, outcome);
}
