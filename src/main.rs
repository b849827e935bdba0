//! `optinf`: the command-line program. See `optinf --help` and the README.

mod cli;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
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
        Err(e @ optinf_framework::Error::Interrupted { .. }) => {
            eprintln!("error: {e}");
            ExitCode::from(130)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
