//! `optinf`: the command-line program. See `optinf --help` and the README.

mod allocator;
mod bench;
mod cli;

use std::process::ExitCode;

use clap::Parser;
use clap::error::ErrorKind;

/// An error as one line: every failure is reported as `error: <message>` on a single line of
/// stderr, so that scripts can grep it and users see it whole.
fn one_line(message: &str) -> String {
    message
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" ")
}

/// A command-line usage error of clap, as one line with the usage and where to find help.
fn usage_error(e: &clap::Error) -> String {
    let text = e.render().to_string();
    let mut parts = Vec::new();
    let mut usage = None;
    for paragraph in text.split("\n\n") {
        let paragraph = paragraph.trim();
        if let Some(u) = paragraph.strip_prefix("Usage: ") {
            usage = Some(one_line(u));
        } else if !paragraph.is_empty() && !paragraph.starts_with("For more information") {
            parts.push(one_line(paragraph.trim_start_matches("error:")));
        }
    }
    let what = parts.join("; ");
    match usage {
        Some(usage) => format!("{what}; usage: {usage} (see --help)"),
        None => format!("{what} (see `optinf --help`)"),
    }
}

fn main() -> ExitCode {
    allocator::keep_freed_memory();
    let args = match cli::Cli::try_parse() {
        Ok(args) => args,
        Err(e) => match e.kind() {
            ErrorKind::DisplayHelp
            | ErrorKind::DisplayVersion
            | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => e.exit(),
            _ => {
                eprintln!("error: {}", usage_error(&e));
                return ExitCode::from(2);
            }
        },
    };
    // The first Ctrl-C asks the running loop to stop after its current iteration (its checkpoint
    // is written first); a second one stops at once.
    let _ = ctrlc::set_handler(|| {
        if optinf_framework::interrupt::requested() {
            std::process::exit(130);
        }
        eprintln!("\nstopping after the current iteration (Ctrl-C again to stop at once)");
        optinf_framework::interrupt::request();
    });
    match cli::run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", one_line(&e.to_string()));
            if matches!(e.root(), optinf_framework::Error::Interrupted { .. }) {
                ExitCode::from(130)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}
