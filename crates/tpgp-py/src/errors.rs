//! Core errors become Python exceptions with the core's message.
//!
//! The exception classes live in `tpgp/_errors.py`: `TpgpIOError` inherits from both
//! `TpgpError` (a `ValueError`) and `OSError`, and multiple inheritance is plain in Python but
//! awkward through the C API. They are imported once, on first use.

use std::error::Error;
use std::io;

use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::PyType;

static TPGP_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static TPGP_IO_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static TPGP_NOT_FOUND: PyOnceLock<Py<PyType>> = PyOnceLock::new();

fn raise(py: Python<'_>, cell: &PyOnceLock<Py<PyType>>, name: &str, msg: String) -> PyErr {
    match cell.import(py, "tpgp._errors", name) {
        Ok(ty) => PyErr::from_type(ty.clone(), (msg,)),
        // Only when the package is broken (the native module imported on its own).
        Err(_) => PyValueError::new_err(msg),
    }
}

/// `tpgp.TpgpError(msg)`.
pub fn tpgp_error(py: Python<'_>, msg: impl Into<String>) -> PyErr {
    raise(py, &TPGP_ERROR, "TpgpError", msg.into())
}

/// The message of an error and its sources, each said once.
fn full_message(err: &(dyn Error + 'static)) -> String {
    tpgp_core::error_message(err)
}

/// Map a core error to `TpgpError`, or to `TpgpIOError` / `TpgpFileNotFoundError` when an
/// `io::Error` lies anywhere in its source chain.
pub fn core_error(py: Python<'_>, err: &(dyn Error + 'static)) -> PyErr {
    let msg = full_message(err);
    let mut current: Option<&(dyn Error + 'static)> = Some(err);
    while let Some(e) = current {
        if let Some(io_err) = e.downcast_ref::<io::Error>() {
            return if io_err.kind() == io::ErrorKind::NotFound {
                raise(py, &TPGP_NOT_FOUND, "TpgpFileNotFoundError", msg)
            } else {
                raise(py, &TPGP_IO_ERROR, "TpgpIOError", msg)
            };
        }
        current = e.source();
    }
    tpgp_error(py, msg)
}

/// Shorthand for `map_err` on core results.
pub trait IntoPyResult<T> {
    /// Convert the error with [`core_error`].
    fn or_raise(self, py: Python<'_>) -> PyResult<T>;
    /// Like [`IntoPyResult::or_raise`], with `context: ` before the message.
    fn or_raise_in(self, py: Python<'_>, context: &str) -> PyResult<T>;
}

impl<T, E: Error + 'static> IntoPyResult<T> for Result<T, E> {
    fn or_raise(self, py: Python<'_>) -> PyResult<T> {
        self.map_err(|e| core_error(py, &e))
    }
    fn or_raise_in(self, py: Python<'_>, context: &str) -> PyResult<T> {
        self.map_err(|e| tpgp_error(py, format!("{context}: {}", full_message(&e))))
    }
}

/// `TypeError("{name}: expected {expected}, got {got}")`.
pub fn type_error(name: &str, expected: &str, got: &str) -> PyErr {
    PyTypeError::new_err(format!("{name}: expected {expected}, got {got}"))
}

/// `ValueError("{name}: expected {expected}, got {got}")`.
pub fn value_error(name: &str, expected: &str, got: &str) -> PyErr {
    PyValueError::new_err(format!("{name}: expected {expected}, got {got}"))
}
