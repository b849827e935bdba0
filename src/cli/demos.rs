//! `optinf demos`: record demonstrations of an environment's demonstration policy.

use std::path::Path;

use optinf_framework::Error;
use optinf_framework::registry::EnvironmentContext;
use serde_json::Value;

use super::overwrite;

pub fn run(
    env_kind: &str,
    env_params: Option<&str>,
    settings: Option<&str>,
    episodes: usize,
    seed: u64,
    out: &Path,
    force: bool,
) -> Result<(), Error> {
    super::check_output(out, force)?;
    let parse = |text: Option<&str>, place: &str| -> Result<Value, Error> {
        match text {
            None => Ok(Value::Object(Default::default())),
            Some(t) => serde_json::from_str(t).map_err(|e| Error::json(place, &e)),
        }
    };
    let env_params = parse(env_params, "--env-params")?;
    let settings = parse(settings, "--settings")?;
    let registry = optinf::registry()?;
    let mut env = registry.build_environment(
        env_kind,
        &env_params,
        &EnvironmentContext {
            place: "--env".into(),
        },
    )?;
    let mut demo = optinf_envs::demonstrator(env_kind, &env_params, &settings)?;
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
