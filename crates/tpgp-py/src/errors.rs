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

/// Command-line options that core messages suggest, and the Python arguments that do the
/// same (a Python user has no `--pose-topic`).
const CLI_TO_PYTHON: &[(&str, &str)] = &[
    ("--frame NAME (repeat it)", "frames=[...]"),
    ("--frame", "frames="),
    ("--pose-topic", "pose_topic="),
    ("--pose-frame", "pose_frame="),
    ("--gripper-topic", "gripper_topic="),
    ("--gripper-joint", "gripper_joint="),
    ("--max-samples", "max_samples="),
    ("--max-messages", "max_messages="),
    ("--max-record-bytes", "max_record_bytes="),
    ("--max-message-entries", "max_message_entries="),
    ("--max-entries", "max_entries="),
    ("--max-decoded-bytes", "max_decoded_bytes="),
];

/// `text` with each `tpgp` option of [`CLI_TO_PYTHON`] named as its Python argument. Only
/// whole option names are replaced (`--frames-from` or a `ros2 bag` option stay as they are),
/// and `tpgp: ` before one goes (it said "the tpgp command's option"). For reader notes
/// (Python warnings) too.
pub fn python_names(text: &str) -> String {
    let mut out = text.replace("(tpgp: --", "(--");
    for &(cli, py) in CLI_TO_PYTHON {
        let mut result = String::with_capacity(out.len());
        let mut rest = out.as_str();
        while let Some(i) = rest.find(cli) {
            let after = &rest[i + cli.len()..];
            let whole = !after.starts_with(|c: char| c.is_ascii_alphanumeric() || c == '-');
            result.push_str(&rest[..i]);
            result.push_str(if whole { py } else { cli });
            rest = after;
        }
        result.push_str(rest);
        out = result;
    }
    out
}

/// The message of an error and its sources, each said once, with Python argument names.
fn full_message(err: &(dyn Error + 'static)) -> String {
    python_names(&tpgp_core::error_message(err))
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
