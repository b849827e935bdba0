//! The subcommands of `optinf`.

mod fit;
mod list;
mod score;

use std::path::PathBuf;

use clap::{Parser, Subcommand};
use optinf_framework::Error;

/// Option discovery for reinforcement learning by probabilistic inference (Daniel et al. 2016).
#[derive(Debug, Parser)]
#[command(name = "optinf", version, about, long_about = None)]
pub struct Cli {
    /// Worker threads for the E-step (default: all cores). Results do not depend on it.
    #[arg(long, global = true)]
    threads: Option<usize>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Fit an option model to a demonstrations file by EM (imitation learning).
    Fit {
        /// The model spec (JSON).
        #[arg(long)]
        spec: PathBuf,
        /// The demonstrations file (JSON, `optinf-demonstrations`).
        #[arg(long)]
        data: PathBuf,
        /// Where to write the fitted model.
        #[arg(long)]
        out: PathBuf,
        /// Seed of the initialisation (default: the spec's `seed`).
        #[arg(long)]
        seed: Option<u64>,
        /// Replace `--out` if it exists.
        #[arg(long)]
        force: bool,
        /// Print nothing but errors.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Score demonstrations under a fitted model: log p(τ) per trajectory.
    Score {
        /// The fitted model (JSON, `optinf-model`).
        #[arg(long)]
        model: PathBuf,
        /// The demonstrations file.
        #[arg(long)]
        data: PathBuf,
        /// Also write the posteriors γ_t(o, b) of every step to this JSON file.
        #[arg(long)]
        posteriors: Option<PathBuf>,
        /// Also print the most likely option path of each trajectory (Viterbi).
        #[arg(long)]
        segment: bool,
        /// Replace `--posteriors` if it exists.
        #[arg(long)]
        force: bool,
    },
    /// List every registered kind with its origin.
    List,
}

/// Runs the parsed command line.
pub fn run(cli: Cli) -> Result<(), Error> {
    if let Some(n) = cli.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n.max(1))
            .build_global()
            .map_err(|e| Error::input("--threads", e.to_string()))?;
    }
    match cli.command {
        Command::Fit {
            spec,
            data,
            out,
            seed,
            force,
            quiet,
        } => fit::run(&spec, &data, &out, seed, force, quiet),
        Command::Score {
            model,
            data,
            posteriors,
            segment,
            force,
        } => score::run(&model, &data, posteriors.as_deref(), segment, force),
        Command::List => list::run(),
    }
}

/// `Overwrite::Replace` when `force`, else `Never`.
fn overwrite(force: bool) -> optinf_framework::io::Overwrite {
    if force {
        optinf_framework::io::Overwrite::Replace
    } else {
        optinf_framework::io::Overwrite::Never
    }
}

/// Refuses early (before any work) to overwrite an existing output.
fn check_output(path: &std::path::Path, force: bool) -> Result<(), Error> {
    if !force && path.exists() {
        return Err(Error::AlreadyExists {
            path: path.to_path_buf(),
        });
    }
    Ok(())
}
