//! Crash isolation for the kit: running checks in a child process with a timeout, so that code
//! under test that segfaults, aborts or hangs is a failed check naming the signal or the
//! timeout — and the check and the method it happened in, read from the child kit's progress
//! lines ([`report_progress_on_stderr`](super::report_progress_on_stderr)) — while the caller
//! lives on. `optinf plugin check` uses it for every kind; [`check_declaration_isolated`] gives
//! a plugin's own tests the same protection.

use std::io::Read;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::error::{Error, Result};
use crate::plugin::PluginDeclaration;

use super::report::ConformanceReport;

/// How a child process ended.
pub enum ChildEnd {
    /// It exited with status 0 and printed this on stdout.
    Done(String),
    /// It exited with a non-zero status (and no signal).
    Failed {
        /// The exit status.
        code: i32,
        /// What it printed on stderr.
        stderr: String,
    },
    /// A signal ended it.
    Signaled {
        /// The signal number.
        signal: i32,
        /// What it printed on stderr.
        stderr: String,
    },
    /// It ran past the timeout and was killed.
    TimedOut {
        /// What it printed on stderr.
        stderr: String,
    },
}

fn read_all(mut r: impl Read + Send + 'static) -> std::thread::JoinHandle<String> {
    std::thread::spawn(move || {
        let mut buf = Vec::new();
        let _ = r.read_to_end(&mut buf);
        String::from_utf8_lossy(&buf).into_owned()
    })
}

/// Runs `cmd` with its output captured, killing it after `timeout`; `what` names the caller in
/// errors.
pub fn run_child(mut cmd: Command, timeout: Duration, what: &str) -> Result<ChildEnd> {
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| Error::input(what, format!("cannot start the check process: {e}")))?;
    let out = child.stdout.take().map(read_all);
    let err = child.stderr.take().map(read_all);
    let started = Instant::now();
    let status = loop {
        match child.try_wait() {
            Ok(Some(status)) => break Some(status),
            Ok(None) if started.elapsed() >= timeout => {
                let _ = child.kill();
                let _ = child.wait();
                break None;
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(10)),
            Err(e) => {
                return Err(Error::input(
                    what,
                    format!("waiting for the check process: {e}"),
                ));
            }
        }
    };
    let stdout = out.and_then(|h| h.join().ok()).unwrap_or_default();
    let stderr = err.and_then(|h| h.join().ok()).unwrap_or_default();
    let Some(status) = status else {
        return Ok(ChildEnd::TimedOut { stderr });
    };
    if status.success() {
        return Ok(ChildEnd::Done(stdout));
    }
    #[cfg(unix)]
    {
        use std::os::unix::process::ExitStatusExt;
        if let Some(signal) = status.signal() {
            return Ok(ChildEnd::Signaled { signal, stderr });
        }
    }
    Ok(ChildEnd::Failed {
        code: status.code().unwrap_or(-1),
        stderr,
    })
}

/// The usual name of a signal number (the ones a crashing or killed program gets).
fn signal_name(signal: i32) -> String {
    let name = match signal {
        4 => "SIGILL",
        6 => "SIGABRT",
        7 => "SIGBUS",
        8 => "SIGFPE",
        9 => "SIGKILL",
        11 => "SIGSEGV",
        15 => "SIGTERM",
        _ => return format!("signal {signal}"),
    };
    format!("signal {signal} ({name})")
}

/// Where the child's kit was when it ended: "in check `x` while calling `y`", from its progress
/// lines.
fn last_progress(stderr: &str) -> String {
    let prefix = super::PROGRESS_PREFIX;
    let mut check = None;
    let mut call = None;
    for line in stderr.lines() {
        if let Some(rest) = line.strip_prefix(prefix) {
            if let Some(c) = rest.strip_prefix("check ") {
                check = Some(c.to_string());
                call = None;
            } else if let Some(c) = rest.strip_prefix("call ") {
                call = Some(c.to_string());
            }
        }
    }
    match (check, call) {
        (Some(k), Some(c)) => format!(" in check `{k}`, while calling `{c}`"),
        (Some(k), None) => format!(" in check `{k}`"),
        (None, Some(c)) => format!(" while calling `{c}`"),
        (None, None) => " while loading the plugin".into(),
    }
}

/// The child's typed error (its last `error: ` line), as an error of this process with the same
/// text.
pub fn child_error(stderr: &str, what: &str) -> Option<Error> {
    let line = stderr
        .lines()
        .rev()
        .find_map(|l| l.strip_prefix("error: "))?;
    Some(match line.split_once(": ") {
        Some((place, message)) => Error::input(place, message),
        None => Error::input(what, line),
    })
}

/// The message of a child that did not finish.
pub fn crash_message(end: &ChildEnd, timeout: Duration) -> String {
    match end {
        ChildEnd::Signaled { signal, stderr } => format!(
            "the check process was killed by {}{}: the plugin crashed the process (a memory error or an abort in that method); the host is unaffected",
            signal_name(*signal),
            last_progress(stderr)
        ),
        ChildEnd::TimedOut { stderr } => format!(
            "the check process timed out after {:.0} s{} and was killed: that call does not return (raise the limit with --timeout if the plugin is only slow)",
            timeout.as_secs_f64(),
            last_progress(stderr)
        ),
        ChildEnd::Failed { code, stderr } => format!(
            "the check process exited with status {code}{}",
            last_progress(stderr)
        ),
        ChildEnd::Done(_) => String::new(),
    }
}

/// The environment variable that makes [`check_declaration_isolated`] check one kind in this
/// process (set in its children).
pub const CHILD_KIND_VAR: &str = "OPTINF_KIT_CHILD_KIND";
/// The line before a child's report on stdout.
const REPORT_MARKER: &str = "optinf-kit-report: ";

/// [`check_declaration`](super::plugin::check_declaration) with crash isolation, for a plugin's
/// own tests: each kind is checked in a child process — the test binary itself, re-run with
/// only the calling test selected — so a kind that segfaults, aborts or hangs (past `timeout`)
/// is a failed check that names the signal or the timeout and where it happened, and the other
/// kinds are still checked. Call it from a `#[test]` function with the default test harness
/// (it finds its test by the thread's name); run with `--test-threads=1`, where that name is
/// not available, it checks in this process instead.
pub fn check_declaration_isolated(
    declaration: &PluginDeclaration,
    timeout: Duration,
) -> Result<Vec<ConformanceReport>> {
    if let Ok(kind) = std::env::var(CHILD_KIND_VAR) {
        // The child: check one kind here and hand the report to the parent.
        super::report_progress_on_stderr(true);
        let reports = super::plugin::check_declaration_kinds(declaration, Some(&kind))?;
        for r in &reports {
            println!(
                "{REPORT_MARKER}{}",
                serde_json::to_string(r).unwrap_or_default()
            );
        }
        return Ok(Vec::new());
    }
    let test = std::thread::current()
        .name()
        .filter(|n| *n != "main")
        .map(str::to_string);
    let (Some(test), Ok(exe)) = (test, std::env::current_exe()) else {
        return super::plugin::check_declaration(declaration);
    };
    let what = format!("conformance of plugin `{}`", declaration.name());
    let mut reports = Vec::new();
    for k in declaration.kinds() {
        let kind = format!("{}/{}", declaration.name(), k.kind);
        let mut cmd = Command::new(&exe);
        cmd.args([test.as_str(), "--exact", "--nocapture", "--test-threads=1"])
            .env(CHILD_KIND_VAR, &kind);
        let end = run_child(cmd, timeout, &what)?;
        let report = match &end {
            ChildEnd::Done(out) => {
                // The harness may have written the test's name on the same line before it.
                let line = out
                    .lines()
                    .find_map(|l| l.find(REPORT_MARKER).map(|i| &l[i + REPORT_MARKER.len()..]))
                    .ok_or_else(|| {
                        Error::input(
                            &what,
                            format!("the child checking `{kind}` printed no report"),
                        )
                    })?;
                serde_json::from_str(line).map_err(|e| {
                    Error::input(&what, format!("the report of `{kind}` does not parse: {e}"))
                })?
            }
            end => {
                let mut r = ConformanceReport::new(format!("kind `{kind}`"));
                r.fail("runs", crash_message(end, timeout));
                r
            }
        };
        reports.push(report);
    }
    Ok(reports)
}
