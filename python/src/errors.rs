//! optinf's typed errors as a small Python exception hierarchy, a guard that turns a Rust panic
//! into `optinf.Error` instead of a crash, and the runner of long calls: the work runs on its
//! own thread without the GIL while the calling thread waits for it and checks for Ctrl-C.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::{Condvar, Mutex};
use std::time::Duration;

use optinf_framework::Error;
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyKeyboardInterrupt};
use pyo3::prelude::*;

create_exception!(
    optinf,
    OptinfError,
    PyException,
    "Every error of optinf; its message is the CLI's one-line message."
);
create_exception!(
    optinf,
    SpecError,
    OptinfError,
    "A model or experiment spec that cannot be read or built (a missing field, an unknown kind, widths that do not fit)."
);
create_exception!(
    optinf,
    DataError,
    OptinfError,
    "Bad trajectory data: the message names the trajectory and the step."
);
create_exception!(
    optinf,
    InferenceError,
    DataError,
    "Data the model cannot explain (an action of probability zero under every option)."
);
create_exception!(
    optinf,
    PluginError,
    OptinfError,
    "A plugin library that cannot be loaded, or a call into it that failed."
);
create_exception!(
    optinf,
    FileError,
    OptinfError,
    "A file that cannot be read or written, or one that exists where a new one was to be written."
);

/// What an ambiguous error (malformed JSON, a bad input) is about, chosen by the caller: the
/// same `Error::Json` is a spec error when a spec is read and a data error when data is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum About {
    /// A model or experiment spec.
    Spec,
    /// Trajectory data.
    Data,
}

/// The Python exception of a framework error; the message is the error's `Display`, as the
/// CLI prints it.
pub fn to_py(err: &Error, about: About) -> PyErr {
    let msg = err.to_string();
    match err.root() {
        Error::Data(_) => DataError::new_err(msg),
        Error::Inference(_) => InferenceError::new_err(msg),
        Error::Spec(_) | Error::Registry(_) => SpecError::new_err(msg),
        Error::Plugin(_) => PluginError::new_err(msg),
        Error::Io { .. } | Error::AlreadyExists { .. } => FileError::new_err(msg),
        Error::Interrupted { .. } => PyKeyboardInterrupt::new_err(msg),
        Error::Json { .. } | Error::Input { .. } => match about {
            About::Spec => SpecError::new_err(msg),
            About::Data => DataError::new_err(msg),
        },
        _ => OptinfError::new_err(msg),
    }
}

/// The message of a panic payload.
fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "(no message)".to_string()
    }
}

/// The `optinf.Error` of a Rust panic (a bug in optinf or in a plugin, never the caller's).
fn panic_error(payload: &(dyn std::any::Any + Send)) -> PyErr {
    OptinfError::new_err(format!(
        "internal error (a bug, please report it): {}",
        panic_message(payload)
    ))
}

/// Runs `f`, turning a panic into `optinf.Error`.
pub fn guard<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or_else(|p| Err(panic_error(p.as_ref())))
}

/// A Python exception raised in a callback (an environment's `step`, an observer) while Rust
/// was working: the Rust side stops with an error, and the caller re-raises this one, with
/// its traceback, instead.
#[derive(Default)]
pub struct Raised(Mutex<Option<PyErr>>);

impl Raised {
    /// Keeps `err` (the first one wins) and gives the framework error that stops the loop.
    pub fn keep(&self, place: &str, err: PyErr) -> Error {
        let message = Python::attach(|py| err.value(py).to_string());
        if let Ok(mut slot) = self.0.lock()
            && slot.is_none()
        {
            *slot = Some(err);
        }
        Error::input(place, format!("the Python callback raised: {message}"))
    }

    /// The kept exception, if any.
    pub fn take(&self) -> Option<PyErr> {
        self.0.lock().ok().and_then(|mut s| s.take())
    }
}

/// Runs `work` on its own thread while the calling thread, without the GIL, waits for it and
/// checks for signals every 50 ms. On Ctrl-C (a `KeyboardInterrupt` from the signal check) it
/// asks optinf's loops to stop after their current iteration (`optinf_framework::interrupt`),
/// waits for the work to stop, and raises the `KeyboardInterrupt`. A panic in the work becomes
/// `optinf.Error`.
pub fn interruptible<T: Send>(py: Python<'_>, work: impl FnOnce() -> T + Send) -> PyResult<T> {
    let done = (Mutex::new(false), Condvar::new());
    std::thread::scope(|scope| {
        let handle = scope.spawn(|| {
            let out = catch_unwind(AssertUnwindSafe(work));
            *done.0.lock().unwrap_or_else(|p| p.into_inner()) = true;
            done.1.notify_all();
            out
        });
        loop {
            let finished = py.detach(|| {
                let g = done.0.lock().unwrap_or_else(|p| p.into_inner());
                let (g, _) = done
                    .1
                    .wait_timeout_while(g, Duration::from_millis(50), |d| !*d)
                    .unwrap_or_else(|p| p.into_inner());
                *g
            });
            if finished {
                break;
            }
            if let Err(interrupt) = py.check_signals() {
                optinf_framework::interrupt::request();
                let _ = py.detach(|| handle.join());
                optinf_framework::interrupt::clear();
                return Err(interrupt);
            }
        }
        match py.detach(|| handle.join()) {
            Ok(Ok(value)) => Ok(value),
            Ok(Err(payload)) | Err(payload) => Err(panic_error(payload.as_ref())),
        }
    })
}

/// Panics with `message`, on the calling thread or (with `in_thread`) on the worker thread of a
/// long call: for the tests that check that a panic reaches Python as `optinf.Error`.
#[pyfunction]
#[pyo3(name = "_panic_for_tests")]
pub fn panic_for_tests(py: Python<'_>, message: &str, in_thread: bool) -> PyResult<()> {
    guard(|| {
        if in_thread {
            interruptible(py, || panic!("{message}"))
        } else {
            panic!("{message}")
        }
    })
}
