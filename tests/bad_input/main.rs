//! The bad-input catalogue (issue 9): every way a user can hand the program bad input that we know
//! of, each a named case. A library case builds the thing and checks the typed [`Error`] variant
//! and that the message names the place; a command-line case runs `optinf` and checks a non-zero
//! exit (not a panic) with exactly one line on stderr, `error: ...`, naming the file and the fix.
//! Each test runs its whole table and lists every failing case, not only the first; with
//! `--nocapture` it prints every case with its message. `docs/troubleshooting.md` is drawn from
//! these messages.
//!
//! Elsewhere, and not repeated here: the graph errors with a test-only feature map
//! (`tests/spec_graph.rs`), broken components under the conformance kit
//! (`components/tests/broken_components/`), the data-file checks of `framework/src/data/`'s
//! unit tests, and the grid-map errors of `envs/src/grid/map.rs`.
//!
//! Where a new case goes: a [`harness::LibCase`] in the `library/` file of what it feeds (the
//! model spec, data and weights, environments and weighters, plugins, experiment specs), a
//! [`harness::CliCase`] in the `command_line/` file of its subcommand (`fit`, `score`, `run` and
//! `plot`, `--plugin` and `plugin check`, `demos`); each file's list is split by `// --- ... ---`
//! headings. Helpers that only one file's cases use live at the bottom of that file, those that
//! several use in `library.rs`, and the case structs, the loops that run them and the fixtures in
//! `harness.rs`.
//!
//! Input that looks bad but is read as meant (a byte-order mark) is checked in `accepted.rs`.
//!
//! [`Error`]: optinf_framework::error::Error

#![allow(clippy::unwrap_used)]

#[path = "../common/plugin_libs.rs"]
mod plugin_libs;

mod accepted;
mod command_line;
mod harness;
mod library;

#[test]
fn library_bad_input_catalogue() {
    harness::check_library(&library::cases());
}

#[test]
fn command_line_bad_input_catalogue() {
    harness::check_command_line(&command_line::cases());
}

#[test]
fn a_byte_order_mark_is_accepted() {
    accepted::a_byte_order_mark_changes_nothing();
}
