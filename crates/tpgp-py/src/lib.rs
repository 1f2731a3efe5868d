//! Python bindings for tpgp: the native module `tpgp._tpgp` behind the `tpgp` package.
//!
//! A thin adapter: argument checking and numpy conversion live here, every algorithm in
//! `tpgp-core`. The pure-Python package (`python/tpgp`) re-exports these names, defines the
//! exception classes and holds the typed stubs.

use pyo3::prelude::*;

mod convert;
mod demo;
mod errors;

#[pymodule]
fn _tpgp(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<demo::PyDemonstration>()?;
    Ok(())
}
