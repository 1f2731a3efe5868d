//! Python bindings for tpgp: the native module `tpgp._tpgp` behind the `tpgp` package.
//!
//! A thin adapter: argument checking and numpy conversion live here, every algorithm in
//! `tpgp-core`. The pure-Python package (`python/tpgp`) re-exports these names, defines the
//! exception classes and holds the typed stubs.

use pyo3::prelude::*;

mod batch;
mod bench;
mod convert;
mod demo;
mod errors;
mod io;
mod json;
mod metrics;
mod model;
mod policy;
mod pose_forms;
mod suggest;
mod synth;
mod tpgmm;

#[pymodule]
fn _tpgp(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<demo::PyDemonstration>()?;
    m.add_class::<synth::PyTaskSet>()?;
    m.add_class::<model::PyTrainConfig>()?;
    m.add_class::<model::PyModel>()?;
    m.add_class::<model::PyRollout>()?;
    m.add_class::<tpgmm::PyTpGmmModel>()?;
    m.add_class::<policy::PyPolicy>()?;
    m.add_class::<policy::PyStep>()?;
    m.add_function(wrap_pyfunction!(model::py_train, m)?)?;
    m.add_function(wrap_pyfunction!(model::py_load, m)?)?;
    m.add_function(wrap_pyfunction!(model::model_from_json, m)?)?;
    m.add_function(wrap_pyfunction!(tpgmm::tpgmm_from_json, m)?)?;
    m.add_function(wrap_pyfunction!(io::py_read_demonstrations, m)?)?;
    m.add_function(wrap_pyfunction!(io::py_read_scene, m)?)?;
    m.add_function(wrap_pyfunction!(synth::synth, m)?)?;
    m.add_function(wrap_pyfunction!(suggest::suggest, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::frechet, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::goal_distances, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::success, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::mann_whitney_u, m)?)?;
    m.add_function(wrap_pyfunction!(bench::bench_step, m)?)?;
    m.add_function(wrap_pyfunction!(bench::bench_rollout, m)?)?;
    Ok(())
}
