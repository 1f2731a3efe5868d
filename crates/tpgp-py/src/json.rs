//! Python dicts <-> serde types, for configuration structs (`TrainConfig`).
//!
//! The core's configurations are serde structs with defaults; going through JSON keeps the
//! binding free of a field-by-field copy that would drift when the core adds a field.

use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::Value;

/// A Python object (dict, list, numbers, str, None) as JSON.
pub fn to_value(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Value> {
    static DUMPS: PyOnceLock<Py<PyAny>> = PyOnceLock::new();
    let py = obj.py();
    let text: String = DUMPS
        .import(py, "json", "dumps")?
        .call1((obj,))
        .map_err(|e| {
            PyTypeError::new_err(format!(
                "{name}: expected plain numbers, strings, lists and dicts: {e}"
            ))
        })?
        .extract()?;
    serde_json::from_str(&text).map_err(|e| crate::errors::tpgp_error(py, format!("{name}: {e}")))
}

/// JSON as Python objects.
pub fn to_py<'py>(py: Python<'py>, value: &Value) -> PyResult<Bound<'py, PyAny>> {
    static LOADS: PyOnceLock<Py<PyAny>> = PyOnceLock::new();
    let text = serde_json::to_string(value)
        .map_err(|e| crate::errors::tpgp_error(py, format!("cannot convert to Python: {e}")))?;
    LOADS.import(py, "json", "loads")?.call1((text,))
}

/// Lay `overlay` over `base`; every key of `overlay` must exist in `base` (nested objects are
/// merged key by key). `path` names the place for messages.
fn merge(base: &mut Value, overlay: Value, path: &str) -> Result<(), String> {
    match (base, overlay) {
        // An enum (serde's external tagging: one key naming the variant) switched to another
        // variant is replaced whole; serde then checks the variant name.
        (slot @ Value::Object(_), Value::Object(overlay))
            if slot
                .as_object()
                .is_some_and(|b| b.len() == 1 && overlay.keys().all(|k| !b.contains_key(k))) =>
        {
            *slot = Value::Object(overlay);
            Ok(())
        }
        (Value::Object(base), Value::Object(overlay)) => {
            for (key, value) in overlay {
                let here = if path.is_empty() { key.clone() } else { format!("{path}.{key}") };
                match base.get_mut(&key) {
                    Some(slot) => merge(slot, value, &here)?,
                    None => {
                        let known: Vec<&String> = base.keys().collect();
                        let known = crate::convert::py_list(&known);
                        return Err(format!(
                            "unknown field {}; the fields are {known}",
                            crate::convert::py_str(&here)
                        ));
                    }
                }
            }
            Ok(())
        }
        (slot, value) => {
            *slot = value;
            Ok(())
        }
    }
}

/// `T::default()` with the fields of `overlay` (a JSON object) replaced.
pub fn with_fields<T: Serialize + DeserializeOwned>(base: &T, overlay: Value) -> Result<T, String> {
    let mut value = serde_json::to_value(base).map_err(|e| e.to_string())?;
    merge(&mut value, overlay, "")?;
    serde_json::from_value(value).map_err(|e| e.to_string())
}
