//! # optinf-python
//!
//! The extension module `optinf._optinf` of the Python package `optinf` (python/optinf/): the
//! typed Rust API of the crate `optinf` with numpy arrays in and out. The Python package holds
//! the public, documented API over it (`optinf.Dataset`, `optinf.OptionModel`, `optinf.run`,
//! `optinf.rl.train`, `optinf.gym`); this module is its engine:
//!
//! * [`errors`]: the exception hierarchy, the panic guard, long calls without the GIL;
//! * [`data`]: data sets from numpy arrays and files;
//! * [`model`]: option models, their fit, scores and policies;
//! * [`env`](mod@env): environments both ways (optinf's to Python, Python's to the RL loop);
//! * [`rl`]: the RL loop; [`run`]: experiments, kinds and plugins;
//! * [`jobs`]: an experiment as jobs for a cluster (the Ray runner's driver and workers).

pub mod data;
pub mod env;
pub mod errors;
pub mod jobs;
pub mod model;
pub mod rl;
pub mod run;

use pyo3::prelude::*;

/// The module `optinf._optinf`.
#[pymodule]
fn _optinf(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("Error", py.get_type::<errors::OptinfError>())?;
    m.add("SpecError", py.get_type::<errors::SpecError>())?;
    m.add("DataError", py.get_type::<errors::DataError>())?;
    m.add("InferenceError", py.get_type::<errors::InferenceError>())?;
    m.add("PluginError", py.get_type::<errors::PluginError>())?;
    m.add("FileError", py.get_type::<errors::FileError>())?;
    m.add_class::<data::RawDataset>()?;
    m.add_class::<model::RawModel>()?;
    m.add_class::<model::RawPolicy>()?;
    m.add_class::<env::RawEnv>()?;
    m.add_class::<jobs::RawDriver>()?;
    m.add_function(wrap_pyfunction!(jobs::run_job, m)?)?;
    m.add_function(wrap_pyfunction!(rl::train, m)?)?;
    m.add_function(wrap_pyfunction!(run::run, m)?)?;
    m.add_function(wrap_pyfunction!(run::list_kinds, m)?)?;
    m.add_function(wrap_pyfunction!(run::load_plugin, m)?)?;
    m.add_function(wrap_pyfunction!(errors::panic_for_tests, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
