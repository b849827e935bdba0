//! The subcommands of `optinf`.

mod bench;
mod demos;
mod fit;
mod list;
mod run;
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
    /// Load a plugin library (repeatable); its kinds are named `plugin-name/kind`.
    #[arg(long = "plugin", global = true, value_name = "PATH")]
    plugins: Vec<PathBuf>,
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
    /// Run an experiment spec end to end into a new run folder.
    Run {
        /// The experiment spec (JSON), e.g. experiments/pendulum-imitation.json.
        spec: PathBuf,
        /// Run the spec's quick variant (fewer seeds and rollouts).
        #[arg(long)]
        quick: bool,
        /// The run folder (default: runs/<name>-<timestamp>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Reuse an existing --out folder, replacing its files.
        #[arg(long)]
        force: bool,
        /// Continue an interrupted run in --out: finished jobs are kept, RL jobs continue from
        /// their last completed iteration.
        #[arg(long, conflicts_with = "force")]
        resume: bool,
    },
    /// Run the benchmark suite (medians over repetitions; `--json` adds machine-readable lines).
    Bench {
        /// Print a `JSON {...}` line after each figure.
        #[arg(long)]
        json: bool,
        /// Smaller sizes and fewer repetitions.
        #[arg(long)]
        quick: bool,
        /// Only figures whose name starts with this (repeatable), e.g. `estep/K8`.
        #[arg(long)]
        only: Vec<String>,
        /// The linear-Gaussian plugin for the overhead figure (default: next to this program).
        #[arg(long)]
        plugin_lib: Option<PathBuf>,
    },
    /// (internal) Measures the E-step's peak memory in a fresh process.
    #[command(hide = true)]
    BenchMemoryProbe,
    /// Work with plugins.
    Plugin {
        #[command(subcommand)]
        command: PluginCommand,
    },
    /// Redraw the plots of a run folder.
    Plot {
        /// The run folder.
        run: PathBuf,
    },
    /// Record demonstrations of an environment's demonstration policy.
    Demos(demos::DemosArgs),
    /// Print the JSON Schema of spec files (model specs, saved models and experiment specs),
    /// with the kinds of any --plugin; point an editor at it to check and complete specs.
    Schema {
        /// Only the schema of model specs and saved models.
        #[arg(long)]
        model: bool,
    },
}

#[derive(Debug, Subcommand)]
enum PluginCommand {
    /// Run the conformance kit on every kind a plugin offers, through the plugin boundary; exits
    /// non-zero on any failure. Each kind is checked in a child process, so a plugin that
    /// crashes or hangs is a failed check naming the signal or the timeout.
    Check {
        /// The plugin library (.so / .dylib / .dll).
        path: PathBuf,
        /// Seconds one kind's checks may take before they count as hung.
        #[arg(long, default_value_t = 300.0)]
        timeout: f64,
        /// Check in this process (no crash isolation: a crashing plugin ends the program).
        #[arg(long)]
        in_process: bool,
    },
    /// (internal) The child process of `plugin check`: lists the plugin, or checks one kind.
    #[command(hide = true)]
    Child {
        /// The plugin library.
        path: PathBuf,
        /// The kind to check (namespaced); without it, list the plugin.
        #[arg(long)]
        kind: Option<String>,
    },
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
        } => fit::run(&spec, &data, &out, seed, force, quiet, &cli.plugins),
        Command::Score {
            model,
            data,
            posteriors,
            segment,
            force,
        } => score::run(
            &model,
            &data,
            posteriors.as_deref(),
            segment,
            force,
            &cli.plugins,
        ),
        Command::List => list::run(&cli.plugins),
        Command::Plugin {
            command:
                PluginCommand::Check {
                    path,
                    timeout,
                    in_process,
                },
        } => run::check_plugin(&path, timeout, in_process),
        Command::Plugin {
            command: PluginCommand::Child { path, kind },
        } => run::plugin_child(&path, kind.as_deref()),
        Command::Bench {
            json,
            quick,
            only,
            plugin_lib,
        } => bench::run(json, quick, only, plugin_lib),
        Command::BenchMemoryProbe => {
            println!("{}", crate::bench::memory_probe()?);
            Ok(())
        }
        Command::Run {
            spec,
            quick,
            out,
            force,
            resume,
        } => run::run(&spec, quick, out, force, resume, &cli.plugins),
        Command::Plot { run } => run::redraw(&run),
        Command::Demos(args) => demos::run(&args, &cli.plugins),
        Command::Schema { model } => {
            let registry = optinf::registry_with_plugins(&cli.plugins)?;
            let schema = if model {
                optinf::schema::model_document(&registry)
            } else {
                optinf::schema::document(&registry)
            };
            println!(
                "{}",
                serde_json::to_string_pretty(&schema).unwrap_or_default()
            );
            Ok(())
        }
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
