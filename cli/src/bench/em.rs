//! The EM iteration: `em_iteration/pendulum`, one E-step and one M-step of the pendulum imitation
//! model with three options (the plugin overhead figures time the same iteration).

use optinf_framework::data::Dataset;
use optinf_framework::em::{PreparedData, e_step, initialize, m_step};
use optinf_framework::error::{Error, Result};
use optinf_framework::registry::Registry;
use optinf_framework::spec::EmSpec;
use optinf_framework::{ModelSpec, OptionModel};
use serde_json::{Value, json};

use super::{BenchOptions, Figure, Sink, measure};

/// `em_iteration/pendulum`: 5 demonstrations, 3 options, a linear-Gaussian sub-policy.
pub(super) fn figures(registry: &Registry, opts: &BenchOptions, sink: &mut Sink<'_>) -> Result<()> {
    if opts.wants("em_iteration") {
        let mut f = em_iteration(
            registry,
            "em_iteration/pendulum",
            "linear_gaussian",
            5,
            if opts.quick { 5 } else { 51 },
        )?;
        f.extra.insert("options".into(), json!(3));
        sink.push(f);
    }
    Ok(())
}

/// The pendulum imitation model (softmax activation and logistic termination on squared
/// features, the given sub-policy on the state with a bias) over `episodes` demonstrations,
/// initialised by k-means.
pub(super) fn pendulum_model(
    registry: &Registry,
    options: usize,
    sub_policy: &str,
    episodes: usize,
) -> Result<(OptionModel, Dataset)> {
    let spec = json!({
        "options": options,
        "features": {
            "quad": {"type": "polynomial", "input": "state", "degree": 2},
            "lin": {"type": "bias", "input": "state"}
        },
        "activation": {"type": "softmax", "features": "quad"},
        "termination": {"type": "logistic", "features": "quad", "init_prob": 0.5},
        "sub_policy": {"type": sub_policy, "features": "lin"},
        "init": {"type": "kmeans"}
    });
    let spec: ModelSpec =
        serde_json::from_value(spec).map_err(|e| Error::input("bench", e.to_string()))?;
    let mut env = optinf_envs::Pendulum::new(optinf_envs::PendulumSettings::default())?;
    let mut demo = optinf_envs::demonstrator_for(&env, &Value::Null)?;
    let data = optinf_envs::record(&mut env, demo.as_mut(), episodes, 0)?;
    let mut model = OptionModel::for_data(&spec, registry, &data)?;
    initialize(&mut model, Some(&data), &spec.init, 0)?;
    Ok((model, data))
}

/// One EM iteration (E-step and M-step) of the pendulum imitation model.
pub(super) fn em_iteration(
    registry: &Registry,
    name: &str,
    sub_policy: &str,
    episodes: usize,
    reps: usize,
) -> Result<Figure> {
    let (mut model, data) = pendulum_model(registry, 3, sub_policy, episodes)?;
    let prepared = PreparedData::new(&model, &data)?;
    let em = EmSpec::default();
    let snapshot = model.snapshot();
    let mut f = measure(name, reps, || {
        model.restore(&snapshot)?;
        let e = e_step(&model, &prepared)?;
        m_step(&mut model, &prepared, &e.posteriors, None, &em)?;
        Ok(e.log_likelihood)
    })?;
    f.work = Some((data.total_steps() as f64, "steps"));
    Ok(f)
}
