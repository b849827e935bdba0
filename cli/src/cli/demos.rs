//! `optinf demos`: record demonstrations of an environment's demonstration policy.

use optinf_framework::Error;
use optinf_framework::registry::EnvironmentContext;
use serde_json::Value;

use super::overwrite;

/// `optinf demos` arguments.
#[derive(Debug, clap::Args)]
pub struct DemosArgs {
    /// The environment kind (pendulum, two_rooms, corridors, obstacles, grid).
    #[arg(long)]
    env: String,
    /// The environment's settings as JSON, e.g. '{"map": "my-map.txt"}'.
    #[arg(long)]
    env_params: Option<String>,
    /// The demonstrator's settings as JSON, e.g. '{"noise_std": 20}'.
    #[arg(long)]
    settings: Option<String>,
    /// Number of episodes.
    #[arg(long, default_value_t = 5)]
    episodes: usize,
    /// Seed (episode i uses its own stream of it).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Where to write the demonstrations file.
    #[arg(long)]
    out: std::path::PathBuf,
    /// Replace --out if it exists.
    #[arg(long)]
    force: bool,
}

pub fn run(args: &DemosArgs, plugins: &[std::path::PathBuf]) -> Result<(), Error> {
    let (env_kind, out, force, episodes, seed) = (
        args.env.as_str(),
        args.out.as_path(),
        args.force,
        args.episodes,
        args.seed,
    );
    let (env_params, settings) = (args.env_params.as_deref(), args.settings.as_deref());
    super::check_output(out, force)?;
    let parse = |text: Option<&str>, place: &str| -> Result<Value, Error> {
        match text {
            None => Ok(Value::Object(Default::default())),
            Some(t) => serde_json::from_str(t).map_err(|e| Error::json(place, &e)),
        }
    };
    let env_params = parse(env_params, "--env-params")?;
    let settings = parse(settings, "--settings")?;
    let registry = optinf::registry_with_plugins(plugins)?;
    let mut env = registry.build_environment(
        env_kind,
        &env_params,
        &EnvironmentContext {
            place: "--env".into(),
        },
    )?;
    let mut demo = optinf_envs::demonstrator(env_kind, &env_params, &settings)
        .map_err(|e| e.within("--settings"))?;
    let data = optinf_envs::record(env.as_mut(), demo.as_mut(), episodes, seed)?;
    data.write(out, overwrite(force))?;
    let mean: f64 = data
        .trajectories()
        .iter()
        .map(|t| t.total_reward())
        .sum::<f64>()
        / data.len() as f64;
    eprintln!(
        "{} episodes of `{}` ({} steps, average return {mean:.2}) written to {}",
        data.len(),
        demo.name(),
        data.total_steps(),
        out.display()
    );
    Ok(())
}
