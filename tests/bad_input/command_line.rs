//! The command-line catalogue: cases that run `optinf` in a fresh folder and check its one-line
//! error. Each file of `command_line/` holds the cases of one subcommand.

use crate::harness::CliCase;

mod demos;
mod fit;
mod plugins;
mod run;
mod score;

/// Every command-line case, subcommand by subcommand.
pub fn cases() -> Vec<CliCase> {
    [
        fit::cases(),
        score::cases(),
        run::cases(),
        plugins::cases(),
        demos::cases(),
    ]
    .into_iter()
    .flatten()
    .collect()
}
