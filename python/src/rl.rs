//! `optinf._optinf.train`: the RL loop of the paper's Table 1 (`optinf_rl::rl_loop::run_rl`)
//! on a model, with a weighter from its spec object, over a Python environment or an optinf
//! one, as a reinforcement experiment's job runs it (src/experiment/reinforcement.rs).

use std::path::PathBuf;
use std::sync::Arc;

use optinf_framework::em::initialize;
use optinf_framework::registry::{WeighterContext, split_kind};
use optinf_framework::{Environment, Error, OptionModel, Result};
use optinf_rl::rl_loop::{RlIteration, RlSettings, run_rl};
use pyo3::prelude::*;
use serde_json::Value;

use crate::data::space_from_json;
use crate::env::{Gate, PyEnvironmentFactory};
use crate::errors::{About, Raised, guard, interruptible, to_py};
use crate::model::{RawModel, registry};

/// Where the episodes come from.
enum Source {
    Python(PyEnvironmentFactory),
    Optinf(Value),
}

/// Runs `rl` iterations of the loop on a model built from `model_json` over the environment's
/// spaces and initialised from `seed` (the experiment runner's order), with the weighter of
/// `weighter_json`. The environment is a Python adapter object (`env`, with its spaces as
/// JSON and `max_steps`) or an optinf environment spec (`env_spec_json`). `callback(report_json)`
/// hears every iteration. Gives the model and the reports (JSON).
#[pyfunction]
#[pyo3(signature = (model_json, weighter_json, rl_json, seed, plugins, env=None, observation_space=None, action_space=None, max_steps=None, env_spec_json=None, callback=None))]
#[allow(clippy::too_many_arguments)]
pub fn train(
    py: Python<'_>,
    model_json: &str,
    weighter_json: &str,
    rl_json: &str,
    seed: u64,
    plugins: Vec<PathBuf>,
    env: Option<Py<PyAny>>,
    observation_space: Option<&str>,
    action_space: Option<&str>,
    max_steps: Option<usize>,
    env_spec_json: Option<&str>,
    callback: Option<Py<PyAny>>,
) -> PyResult<(RawModel, String)> {
    guard(|| {
        let registry = registry(&plugins)?;
        let in_spec = |e: Error| to_py(&e, About::Spec);
        let raised = Arc::new(Raised::default());
        let source = match (env, env_spec_json) {
            (Some(object), _) => {
                let obs = space_from_json(observation_space.unwrap_or("null"), "observation")?;
                let act = space_from_json(action_space.unwrap_or("null"), "action")?;
                Source::Python(PyEnvironmentFactory {
                    object: Arc::new(object),
                    observation_space: obs,
                    action_space: act,
                    max_steps: max_steps.unwrap_or(1000).max(1),
                    gate: Gate::new(),
                    raised: raised.clone(),
                })
            }
            (None, Some(spec)) => Source::Optinf(
                serde_json::from_str(spec).map_err(|e| in_spec(Error::json("environment", &e)))?,
            ),
            (None, None) => {
                return Err(in_spec(Error::input(
                    "train",
                    "give an environment: a Gymnasium environment or an optinf environment spec",
                )));
            }
        };
        let make_env = || -> Result<Box<dyn Environment>> {
            match &source {
                Source::Python(f) => Ok(Box::new(f.make())),
                Source::Optinf(spec) => {
                    optinf::experiment::imitation::build_environment(&registry, spec)
                }
            }
        };
        let settings: RlSettings = optinf_framework::io::from_value(
            serde_json::from_str(rl_json).map_err(|e| in_spec(Error::json("rl", &e)))?,
        )
        .map_err(|e| in_spec(Error::input("rl", e.message_with_field())))?;
        let weighter_spec: Value = serde_json::from_str(weighter_json)
            .map_err(|e| in_spec(Error::json("weighter", &e)))?;
        let model_spec = OptionModel::parse_spec(model_json, "model").map_err(in_spec)?;
        let result = interruptible(py, || -> Result<(OptionModel, Vec<RlIteration>)> {
            let (obs, act) = {
                let probe = make_env()?;
                (probe.observation_space(), probe.action_space())
            };
            let mut model = OptionModel::build(&model_spec, &registry, Some(&obs), Some(&act))
                .map_err(|e| e.within("model"))?;
            initialize(&mut model, None, &model_spec.init, seed)?;
            let (kind, params) =
                split_kind(&weighter_spec, "weighter", registry.weighters(), None)?;
            let mut weighter = registry.build_weighter(
                &kind,
                &params,
                &WeighterContext {
                    place: "weighter".into(),
                    options: model.options(),
                    observation_space: obs,
                    action_space: act,
                },
            )?;
            let mut observer = |r: &RlIteration| -> Result<()> {
                if let Some(cb) = &callback {
                    let text = serde_json::to_string(r).unwrap_or_default();
                    Python::attach(|py| cb.call1(py, (text,)).map(|_| ()))
                        .map_err(|e| raised.keep("train callback", e))?;
                }
                Ok(())
            };
            let reports = run_rl(
                &mut model,
                &make_env,
                weighter.as_mut(),
                &settings,
                seed,
                &mut observer,
            )?;
            Ok((model, reports))
        })?;
        if let Some(err) = raised.take() {
            return Err(err);
        }
        let (model, reports) = result.map_err(|e| to_py(&e, About::Spec))?;
        let text = serde_json::to_string(&reports).unwrap_or_default();
        Ok((RawModel::new(model), text))
    })
}
