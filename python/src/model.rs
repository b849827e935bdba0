//! `optinf._optinf.RawModel` and `RawPolicy`: an option model built from a spec or a saved
//! file, fitted by EM exactly as `optinf fit` does (cli/src/cli/fit.rs), scored as `optinf
//! score` does, and run as a hierarchical policy in any control loop.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard};

use numpy::{PyArray1, PyArray3};
use optinf_framework::em::{IterationReport, PreparedData, e_step, fit, most_likely_paths};
use optinf_framework::io::Overwrite;
use optinf_framework::policy::ActionMode;
use optinf_framework::rng::{ChaCha8Rng, seeded, streams};
use optinf_framework::spec::AutoOptions;
use optinf_framework::{Action, Error, ModelSpec, OptionModel};
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::PyList;
use serde_json::{Value, json};

use crate::data::{RawDataset, space_from_json, space_to_json};
use crate::errors::{About, Raised, guard, interruptible, to_py};

/// An option model shared with the policies made from it.
pub type Shared = Arc<Mutex<OptionModel>>;

/// Locks the model without holding the GIL (a fit on another thread may need the GIL for its
/// callback while it holds the lock).
pub fn lock<'a>(py: Python<'_>, model: &'a Shared) -> PyResult<MutexGuard<'a, OptionModel>> {
    loop {
        match model.try_lock() {
            Ok(guard) => return Ok(guard),
            Err(std::sync::TryLockError::WouldBlock) => {
                py.detach(|| std::thread::sleep(std::time::Duration::from_millis(1)))
            }
            Err(std::sync::TryLockError::Poisoned(_)) => {
                return Err(PyRuntimeError::new_err(
                    "the model was poisoned by a failed call",
                ));
            }
        }
    }
}

/// The registry of every built-in kind and the plugins at `paths`.
pub fn registry(paths: &[PathBuf]) -> PyResult<optinf_framework::Registry> {
    optinf::registry_with_plugins(paths).map_err(|e| to_py(&e, About::Spec))
}

/// An option model.
#[pyclass(module = "optinf._optinf", frozen)]
pub struct RawModel {
    pub(crate) model: Shared,
    /// For a spec whose options are `{"auto": ...}`: that spec and its plugin paths. Every fit
    /// then chooses K afresh (`docs/algorithms.md#auto-options`) and replaces the model, which
    /// has K_max options until the first fit.
    auto: Option<(ModelSpec, AutoOptions, Vec<PathBuf>)>,
}

impl RawModel {
    pub(crate) fn new(model: OptionModel) -> Self {
        RawModel {
            model: Arc::new(Mutex::new(model)),
            auto: None,
        }
    }
}

fn overwrite(yes: bool) -> Overwrite {
    if yes {
        Overwrite::Replace
    } else {
        Overwrite::Never
    }
}

/// The spec and its plugin paths (a file's resolved against its folder, as the CLI does).
fn read_spec(
    spec_file: Option<&Path>,
    spec_json: Option<&str>,
    place: &str,
    plugins: &[PathBuf],
) -> PyResult<(ModelSpec, Vec<PathBuf>)> {
    let in_spec = |e: Error| to_py(&e, About::Spec);
    let (spec, resolved) = match (spec_file, spec_json) {
        (Some(path), _) => {
            let spec = OptionModel::read_spec(path).map_err(in_spec)?;
            let resolved = optinf::resolve_plugins(path, &spec.plugins);
            (spec, resolved)
        }
        (None, Some(text)) => {
            let spec = OptionModel::parse_spec(text, place).map_err(in_spec)?;
            let resolved = spec.plugins.clone();
            (spec, resolved)
        }
        (None, None) => return Err(PyRuntimeError::new_err("no spec given")),
    };
    let mut all = plugins.to_vec();
    all.extend(resolved);
    Ok((spec, all))
}

/// The `"fitted"` summary of a model fitted by `optinf fit` (cli/src/cli/fit.rs), with `data`
/// naming the data set's source.
fn fitted_summary(
    data: &str,
    seed: u64,
    model: &OptionModel,
    outcome: &optinf_framework::em::EmOutcome,
) -> Value {
    let mut summary = json!({
        "data": data,
        "seed": seed,
        "init": model.init_spec(),
        "em_iterations": outcome.iterations(),
        "converged": outcome.converged,
        "log_likelihood": outcome.log_likelihood(),
        "log_likelihood_history": outcome.history.iter().map(|r| r.log_likelihood).collect::<Vec<_>>(),
        "restart": outcome.restart,
        "restart_log_likelihoods": outcome.restart_log_likelihoods,
    });
    if !outcome.warnings.is_empty() {
        summary["warnings"] = json!(outcome.warning_messages());
    }
    summary
}

#[pymethods]
impl RawModel {
    /// Builds a model from a spec file (`spec_file`) or JSON text (`spec_json`, named `place`
    /// in errors), over the spaces of `data` or the given ones (JSON) unless the spec names
    /// its own, with the built-in kinds, `plugins` and the spec's plugins.
    #[staticmethod]
    #[pyo3(signature = (spec_file, spec_json, place, plugins, data=None, observation_space=None, action_space=None))]
    #[allow(clippy::too_many_arguments)]
    fn build(
        spec_file: Option<PathBuf>,
        spec_json: Option<&str>,
        place: &str,
        plugins: Vec<PathBuf>,
        data: Option<&RawDataset>,
        observation_space: Option<&str>,
        action_space: Option<&str>,
    ) -> PyResult<Self> {
        guard(|| {
            let (spec, all) = read_spec(spec_file.as_deref(), spec_json, place, &plugins)?;
            let registry = registry(&all)?;
            let obs = observation_space
                .map(|s| space_from_json(s, "observation"))
                .transpose()?;
            let act = action_space
                .map(|s| space_from_json(s, "action"))
                .transpose()?;
            let (obs, act) = match data {
                Some(d) => (
                    Some(d.data.observation_space().clone()),
                    Some(d.data.action_space().clone()),
                ),
                None => (obs, act),
            };
            let name = spec_file
                .as_ref()
                .map_or(place.to_string(), |p| p.display().to_string());
            let model = OptionModel::build(&spec, &registry, obs.as_ref(), act.as_ref())
                .map_err(|e| to_py(&e.within(&name), About::Spec))?;
            let mut raw = RawModel::new(model);
            if let Some(auto) = spec.options.auto().cloned() {
                raw.auto = Some((spec, auto, all));
            }
            Ok(raw)
        })
    }

    /// Loads a saved model (as `optinf score` does: its plugins resolved against its folder).
    #[staticmethod]
    fn load(path: PathBuf, plugins: Vec<PathBuf>) -> PyResult<Self> {
        guard(|| {
            let (spec, all) = read_spec(Some(&path), None, "", &plugins)?;
            let registry = registry(&all)?;
            let model = OptionModel::build(&spec, &registry, None, None)
                .map_err(|e| to_py(&e.within(path.display()), About::Spec))?;
            Ok(RawModel::new(model))
        })
    }

    /// Fits the model to `data` by EM as `optinf fit` does (initialisation from `seed`, the
    /// spec's seed when None), recording the fit in the model with `source` as its data.
    /// `callback(report_json)` hears every iteration; an exception from it stops the fit and
    /// is raised. Gives `{"history": [...], "summary": {...}}` as JSON.
    #[pyo3(signature = (data, source, seed=None, callback=None))]
    fn fit(
        &self,
        py: Python<'_>,
        data: &RawDataset,
        source: String,
        seed: Option<u64>,
        callback: Option<Py<PyAny>>,
    ) -> PyResult<String> {
        guard(|| {
            let raised = Raised::default();
            let result = interruptible(py, || {
                let mut model = self
                    .model
                    .lock()
                    .map_err(|_| Error::input("fit", "the model was poisoned by a failed call"))?;
                let seed = seed.unwrap_or(model.seed());
                // EM stops after the iteration in which the waiting thread saw a Ctrl-C (it
                // sets the stop request), in every restart.
                let mut observer = |r: &IterationReport| -> Result<(), Error> {
                    if let Some(cb) = &callback {
                        let text = serde_json::to_string(r).unwrap_or_default();
                        Python::attach(|py| cb.call1(py, (text,)).map(|_| ()))
                            .map_err(|e| raised.keep("fit callback", e))?;
                    }
                    Ok(())
                };
                let (outcome, options) = match &self.auto {
                    Some((spec, auto, plugins)) => {
                        // As `optinf fit` does for an auto spec: K chosen from the data.
                        let mut spec = spec.clone();
                        spec.seed = seed;
                        let registry = optinf::registry_with_plugins(plugins)?;
                        let chosen = optinf_framework::select::fit_auto(
                            &spec,
                            &registry,
                            &data.data,
                            &mut observer,
                        )
                        .map_err(|e| e.within(&source))?;
                        let options =
                            optinf_framework::select::fitted_summary(auto, &chosen.report);
                        *model = chosen.model;
                        (chosen.outcome, Some(options))
                    }
                    None => {
                        let (init, em) = (model.init_spec().clone(), model.em_spec().clone());
                        let outcome = fit(
                            &mut model,
                            &data.data,
                            None,
                            &init,
                            seed,
                            &em,
                            &mut observer,
                        )
                        .map_err(|e| e.within(&source))?;
                        (outcome, None)
                    }
                };
                let mut summary = fitted_summary(&source, seed, &model, &outcome);
                if let Some(options) = options {
                    summary["options"] = options;
                }
                model.set_fitted(summary.clone());
                Ok::<_, Error>(json!({"history": outcome.history, "summary": summary}).to_string())
            })?;
            match (result, raised.take()) {
                (_, Some(err)) => Err(err),
                (Ok(text), None) => Ok(text),
                (Err(e), None) => Err(to_py(&e, About::Data)),
            }
        })
    }

    /// Σ log p(τ) of every trajectory of `data` (a float64 array, one per trajectory).
    fn log_likelihood<'py>(
        &self,
        py: Python<'py>,
        data: &RawDataset,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        guard(|| {
            let model = lock(py, &self.model)?;
            let e = py
                .detach(|| {
                    let prepared = PreparedData::new(&model, &data.data)?;
                    e_step(&model, &prepared)
                })
                .map_err(|e| to_py(&e, About::Data))?;
            let v: Vec<f64> = e.posteriors.iter().map(|p| p.log_likelihood()).collect();
            Ok(PyArray1::from_vec(py, v))
        })
    }

    /// The posteriors of every trajectory as `(T, K, 2)` arrays: `[t, o, 0]` = p(o_t = o,
    /// b_t = 0 | τ) (stay), `[t, o, 1]` = p(o_t = o, b_t = 1 | τ) (switch), the numbers that
    /// `optinf score --posteriors` writes.
    fn posteriors<'py>(&self, py: Python<'py>, data: &RawDataset) -> PyResult<Bound<'py, PyList>> {
        guard(|| {
            let model = lock(py, &self.model)?;
            let e = py
                .detach(|| {
                    let prepared = PreparedData::new(&model, &data.data)?;
                    e_step(&model, &prepared)
                })
                .map_err(|e| to_py(&e, About::Data))?;
            let k = model.options();
            let arrays = e.posteriors.iter().map(|p| {
                let t = p.steps();
                let mut v = Vec::with_capacity(t * k * 2);
                for step in 0..t {
                    for o in 0..k {
                        v.push(p.stay(step)[o]);
                        v.push(p.switch(step)[o]);
                    }
                }
                let a = numpy::ndarray::Array3::from_shape_vec((t, k, 2), v)
                    .unwrap_or_else(|_| numpy::ndarray::Array3::zeros((t, k, 2)));
                PyArray3::from_owned_array(py, a)
            });
            PyList::new(py, arrays)
        })
    }

    /// The most likely option path of every trajectory (Viterbi): a list of `(options int64
    /// (T,), terminations bool (T,))`.
    fn segment<'py>(&self, py: Python<'py>, data: &RawDataset) -> PyResult<Bound<'py, PyList>> {
        guard(|| {
            let model = lock(py, &self.model)?;
            let paths = py
                .detach(|| {
                    let prepared = PreparedData::new(&model, &data.data)?;
                    most_likely_paths(&model, &prepared)
                })
                .map_err(|e| to_py(&e, About::Data))?;
            let items = paths.iter().map(|p| {
                let o: Vec<i64> = p.options.iter().map(|o| *o as i64).collect();
                (
                    PyArray1::from_vec(py, o),
                    PyArray1::from_slice(py, &p.terminations),
                )
            });
            PyList::new(py, items)
        })
    }

    /// The saved-model JSON text (what `save` writes).
    fn to_json(&self, py: Python<'_>) -> PyResult<String> {
        Ok(lock(py, &self.model)?.to_json_string())
    }

    /// Saves the model atomically (the format of `optinf fit`).
    fn save(&self, py: Python<'_>, path: PathBuf, overwrite_existing: bool) -> PyResult<()> {
        guard(|| {
            lock(py, &self.model)?
                .save(&path, overwrite(overwrite_existing))
                .map_err(|e| to_py(&e, About::Spec))
        })
    }

    /// Number of options K.
    fn options(&self, py: Python<'_>) -> PyResult<usize> {
        Ok(lock(py, &self.model)?.options())
    }

    /// The observation space as JSON.
    fn observation_space(&self, py: Python<'_>) -> PyResult<String> {
        Ok(space_to_json(lock(py, &self.model)?.observation_space()))
    }

    /// The action space as JSON.
    fn action_space(&self, py: Python<'_>) -> PyResult<String> {
        Ok(space_to_json(lock(py, &self.model)?.action_space()))
    }

    /// A hierarchical policy of this model drawing from `seed`.
    fn policy(&self, seed: u64, deterministic: bool) -> RawPolicy {
        RawPolicy {
            model: self.model.clone(),
            state: Mutex::new(PolicyState {
                rng: seeded(seed, streams::ROLLOUT_BASE),
                previous: None,
            }),
            mode: if deterministic {
                ActionMode::Mean
            } else {
                ActionMode::Sample
            },
        }
    }
}

struct PolicyState {
    rng: ChaCha8Rng,
    previous: Option<usize>,
}

/// The hierarchical policy of a model (Eq. 2): `reset` starts an episode, `act` gives the
/// action and the active option.
#[pyclass(module = "optinf._optinf", frozen)]
pub struct RawPolicy {
    model: Shared,
    state: Mutex<PolicyState>,
    mode: ActionMode,
}

#[pymethods]
impl RawPolicy {
    /// Starts a new episode: the next `act` activates an option (b_1 = 1).
    fn reset(&self) -> PyResult<()> {
        let mut s = self
            .state
            .lock()
            .map_err(|_| PyRuntimeError::new_err("the policy was poisoned"))?;
        s.previous = None;
        Ok(())
    }

    /// One decision in `observation` (a row of floats): `(action, option, terminated)`,
    /// the action an int (discrete) or a list of floats.
    fn act<'py>(
        &self,
        py: Python<'py>,
        observation: Vec<f64>,
    ) -> PyResult<(Py<PyAny>, usize, bool)> {
        guard(|| {
            let model = lock(py, &self.model)?;
            let mut s = self
                .state
                .lock()
                .map_err(|_| PyRuntimeError::new_err("the policy was poisoned"))?;
            let PolicyState { rng, previous } = &mut *s;
            let d = model
                .decide(&observation, *previous, self.mode, rng)
                .map_err(|e| to_py(&e, About::Data))?;
            s.previous = Some(d.option);
            let action = match d.action {
                Action::Discrete(a) => a.into_pyobject(py)?.into_any().unbind(),
                Action::Continuous(v) => PyArray1::from_vec(py, v).into_any().unbind(),
            };
            Ok((action, d.option, d.terminated))
        })
    }
}
