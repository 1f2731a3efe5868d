//! numpy <-> core conversions with argument checking.
//!
//! Input: anything numpy can turn into a real-valued array (float64 arrays of any strides are
//! copied straight out, integer and other float dtypes are converted first); bool, complex, object
//! and string data are a `TypeError`, a wrong shape a `ValueError`; both name the argument
//! and the expected shape. Output: fresh, C-contiguous float64 arrays.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use numpy::{
    PyArray1, PyArray2, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyFloat, PyList, PyTuple};
use tpgp_core::geometry::Pose;

use crate::errors::{IntoPyResult, type_error, value_error};
use crate::pose_forms;

/// A real array copied out of Python, in row-major order.
pub struct FloatArray {
    pub data: Vec<f64>,
    pub shape: Vec<usize>,
}

/// Python's spelling of a shape: `(5,)`, `(5, 2)`, `()`.
pub fn shape_str(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => {
            let parts: Vec<String> = shape.iter().map(|n| n.to_string()).collect();
            format!("({})", parts.join(", "))
        }
    }
}

fn numpy_asarray<'py>(py: Python<'py>) -> PyResult<&'py Bound<'py, PyAny>> {
    static ASARRAY: PyOnceLock<Py<PyAny>> = PyOnceLock::new();
    ASARRAY.import(py, "numpy", "asarray")
}

/// A flat list or tuple of Python floats: read without going through numpy, which is most of
/// the cost of a small `policy.step` call.
fn float_sequence(obj: &Bound<'_, PyAny>) -> Option<Vec<f64>> {
    let read = |items: &mut dyn Iterator<Item = Bound<'_, PyAny>>| -> Option<Vec<f64>> {
        items.map(|x| x.cast::<PyFloat>().ok().map(|f| f.value())).collect()
    };
    if let Ok(list) = obj.cast::<PyList>() {
        return read(&mut list.iter());
    }
    if let Ok(tuple) = obj.cast::<PyTuple>() {
        return read(&mut tuple.iter());
    }
    None
}

/// Read `obj` as a real array; `expected` describes the wanted shape for error messages.
pub fn float_array(obj: &Bound<'_, PyAny>, name: &str, expected: &str) -> PyResult<FloatArray> {
    if let Ok(arr) = obj.cast::<PyArrayDyn<f64>>() {
        return Ok(read_f64(arr));
    }
    if let Some(data) = float_sequence(obj) {
        let shape = vec![data.len()];
        return Ok(FloatArray { data, shape });
    }
    let py = obj.py();
    let arr = numpy_asarray(py)?.call1((obj,)).map_err(|e| {
        PyValueError::new_err(format!("{name}: expected {expected}; numpy could not read it: {e}"))
    })?;
    let untyped = arr.cast::<PyUntypedArray>()?;
    let dtype = untyped.dtype();
    if !matches!(dtype.kind(), b'f' | b'i' | b'u') {
        let got = format!("an array of dtype {dtype}");
        return Err(type_error(name, expected, &got));
    }
    let converted = arr.call_method1("astype", ("float64",))?;
    let f64_arr = converted.cast::<PyArrayDyn<f64>>()?;
    Ok(read_f64(f64_arr))
}

fn read_f64(arr: &Bound<'_, PyArrayDyn<f64>>) -> FloatArray {
    // Copies in logical (row-major) order whatever the strides, so any contiguity works.
    let owned = arr.to_owned_array();
    let shape = owned.shape().to_vec();
    FloatArray { data: owned.iter().copied().collect(), shape }
}

/// `(T, 2)` or `(T, 3)` points; `dim` fixes the width when known. Returns points with z = 0 in 2D.
pub fn points(
    obj: &Bound<'_, PyAny>,
    name: &str,
    dim: Option<usize>,
) -> PyResult<(usize, Vec<Vector3<f64>>)> {
    let expected = match dim {
        Some(d) => format!("a (T, {d}) float array"),
        None => "a (T, 2) or (T, 3) float array".to_string(),
    };
    let arr = float_array(obj, name, &expected)?;
    let cols = match (arr.shape.as_slice(), dim) {
        ([_, c], Some(d)) if *c == d => d,
        ([_, c @ (2 | 3)], None) => *c,
        (shape, _) => {
            return Err(value_error(name, &expected, &format!("shape {}", shape_str(shape))));
        }
    };
    let pts = arr
        .data
        .chunks_exact(cols)
        .map(|r| Vector3::new(r[0], r[1], if cols == 3 { r[2] } else { 0.0 }))
        .collect();
    Ok((cols, pts))
}

/// A 1-D array of exactly `len` values (any length when `None`).
pub fn vector(obj: &Bound<'_, PyAny>, name: &str, len: Option<usize>) -> PyResult<Vec<f64>> {
    let expected = match len {
        Some(n) => format!("a ({n},) float array"),
        None => "a 1-D float array".to_string(),
    };
    let arr = float_array(obj, name, &expected)?;
    match (arr.shape.as_slice(), len) {
        ([n], Some(want)) if *n == want => Ok(arr.data),
        ([_], None) => Ok(arr.data),
        (shape, _) => Err(value_error(name, &expected, &format!("shape {}", shape_str(shape)))),
    }
}

/// One point of dimension `dim`.
pub fn point(obj: &Bound<'_, PyAny>, name: &str, dim: usize) -> PyResult<Vector3<f64>> {
    let v = vector(obj, name, Some(dim))?;
    Ok(Vector3::new(v[0], v[1], if dim == 3 { v[2] } else { 0.0 }))
}

/// The flat pose layout for a dimension.
pub fn pose_layout(dim: usize) -> (usize, &'static str) {
    if dim == 2 { (3, "[x, y, yaw]") } else { (7, "[x, y, z, qx, qy, qz, qw]") }
}

/// One pose in any form of [`pose_forms`]: flat, a homogeneous matrix or an `(A, b)` pair.
pub fn pose(py: Python<'_>, obj: &Bound<'_, PyAny>, name: &str, dim: usize) -> PyResult<Pose> {
    if let Some((a, b)) = pose_forms::as_pair(obj) {
        return pose_forms::from_pair(&a, &b, name, dim);
    }
    let (len, layout) = pose_layout(dim);
    let expected = format!(
        "a {dim}D pose {layout} ({len} values), a {n}x{n} homogeneous matrix or an (A, b) pair",
        n = dim + 1
    );
    let arr = float_array(obj, name, &expected)?;
    if let Some(p) = pose_forms::from_matrix(&arr, name, dim) {
        return p;
    }
    if arr.shape.as_slice() != [len] {
        return Err(value_error(name, &expected, &format!("shape {}", shape_str(&arr.shape))));
    }
    Pose::from_slice(dim, &arr.data).or_raise_in(py, name)
}

/// Task-frame poses as given by a user: a dict `name -> pose` or an `(m, 3)` / `(m, 7)` array
/// (or sequence of poses) in frame order.
pub struct Frames {
    pub poses: Vec<Pose>,
    /// Names when given as a dict, in the dict's order.
    pub names: Option<Vec<String>>,
}

/// Read frames for dimension `dim`.
pub fn frames(py: Python<'_>, obj: &Bound<'_, PyAny>, name: &str, dim: usize) -> PyResult<Frames> {
    let (len, layout) = pose_layout(dim);
    if let Ok(dict) = obj.cast::<PyDict>() {
        let mut poses = Vec::with_capacity(dict.len());
        let mut names = Vec::with_capacity(dict.len());
        for (key, value) in dict.iter() {
            let shown = key.repr().map(|r| r.to_string()).unwrap_or_default();
            let key: String = key.extract().map_err(|_| {
                let got = key.get_type().name().map(|n| n.to_string()).unwrap_or_default();
                type_error(name, "frame names (str) as dict keys", &format!("a key of type {got}"))
            })?;
            poses.push(pose(py, &value, &format!("{name}[{shown}]"), dim)?);
            names.push(key);
        }
        return Ok(Frames { poses, names: Some(names) });
    }
    let expected = format!(
        "a dict of frame name -> pose or an (m, {len}) array of {dim}D poses {layout} (or \
         (m, {n}, {n}) homogeneous matrices, or a sequence of poses in any form)",
        n = dim + 1
    );
    let arr = match float_array(obj, name, &expected) {
        Ok(arr) => arr,
        // A sequence of poses in mixed or pair forms ((A, b) pairs) is no numeric array.
        Err(e) => return pose_sequence(py, obj, name, dim).unwrap_or(Err(e)),
    };
    let poses = match arr.shape.as_slice() {
        [_, cols] if *cols == len => arr
            .data
            .chunks_exact(len)
            .enumerate()
            .map(|(k, row)| Pose::from_slice(dim, row).or_raise_in(py, &format!("{name}[{k}]")))
            .collect::<PyResult<Vec<_>>>()?,
        [m, r, c] if r == c && (*r == 4 || (dim == 2 && *r == 3)) => {
            let size = r * c;
            (0..*m)
                .map(|k| {
                    let one = FloatArray {
                        data: arr.data[k * size..(k + 1) * size].to_vec(),
                        shape: vec![*r, *c],
                    };
                    let what = format!("{name}[{k}]");
                    pose_forms::from_matrix(&one, &what, dim).unwrap_or_else(|| {
                        Err(value_error(&what, "a homogeneous matrix", "another shape"))
                    })
                })
                .collect::<PyResult<Vec<_>>>()?
        }
        shape => {
            return pose_sequence(py, obj, name, dim).unwrap_or_else(|| {
                Err(value_error(name, &expected, &format!("shape {}", shape_str(shape))))
            });
        }
    };
    Ok(Frames { poses, names: None })
}

/// The items of a list or tuple; `None` for another object (an array, a dict, a number).
pub fn sequence_items<'py>(obj: &Bound<'py, PyAny>) -> Option<Vec<Bound<'py, PyAny>>> {
    if let Ok(l) = obj.cast::<PyList>() {
        return Some(l.iter().collect());
    }
    obj.cast::<PyTuple>().ok().map(|t| t.iter().collect())
}

/// Frames given as a list or tuple of poses, each in any form; `None` for another object.
fn pose_sequence(
    py: Python<'_>,
    obj: &Bound<'_, PyAny>,
    name: &str,
    dim: usize,
) -> Option<PyResult<Frames>> {
    let items = sequence_items(obj)?;
    let poses = items
        .iter()
        .enumerate()
        .map(|(k, item)| pose(py, item, &format!("{name}[{k}]"), dim))
        .collect::<PyResult<Vec<_>>>();
    Some(poses.map(|poses| Frames { poses, names: None }))
}

/// Frames for a model with `model_names`: a dict must name exactly those frames (any order);
/// an array must have one row per frame, in the model's order.
pub fn model_frames(
    py: Python<'_>,
    obj: &Bound<'_, PyAny>,
    name: &str,
    dim: usize,
    model_names: &[String],
) -> PyResult<Vec<Pose>> {
    let given = frames(py, obj, name, dim)?;
    match given.names {
        None => {
            if given.poses.len() != model_names.len() {
                let (len, _) = pose_layout(dim);
                return Err(value_error(
                    name,
                    &format!(
                        "a ({}, {len}) array: one pose per frame of {}",
                        model_names.len(),
                        py_list(model_names)
                    ),
                    &format!("{} poses", given.poses.len()),
                ));
            }
            Ok(given.poses)
        }
        Some(names) => order_by_name(&names, given.poses, model_names)
            .map_err(|msg| PyValueError::new_err(format!("{name}: {msg}"))),
    }
}

/// `'name'`, as Python prints a str.
pub fn py_str(s: &str) -> String {
    format!("'{}'", s.replace('\\', "\\\\").replace('\'', "\\'"))
}

/// `['a', 'b']`, as Python prints a list of str.
pub fn py_list<S: AsRef<str>>(items: &[S]) -> String {
    let parts: Vec<String> = items.iter().map(|s| py_str(s.as_ref())).collect();
    format!("[{}]", parts.join(", "))
}

/// Reorder `poses` (named `names`) into the order of `wanted`; the two name sets must agree.
pub fn order_by_name(
    names: &[String],
    poses: Vec<Pose>,
    wanted: &[String],
) -> Result<Vec<Pose>, String> {
    if let Some(unknown) = names.iter().find(|n| !wanted.contains(n)) {
        return Err(format!(
            "unknown frame name {}; the frames are {}",
            py_str(unknown),
            py_list(wanted)
        ));
    }
    if let Some(missing) = wanted.iter().find(|n| !names.contains(n)) {
        return Err(format!(
            "missing frame {}; the frames are {}",
            py_str(missing),
            py_list(wanted)
        ));
    }
    if names.len() != wanted.len() {
        return Err(format!("duplicate frame names in {}", py_list(names)));
    }
    wanted
        .iter()
        .map(|w| {
            names
                .iter()
                .position(|n| n == w)
                .and_then(|i| poses.get(i).copied())
                .ok_or_else(|| format!("missing frame {}", py_str(w)))
        })
        .collect()
}

/// `(T, 4)` unit quaternions `[qx, qy, qz, qw]` (normalised; zero norm rejected).
pub fn quaternions(
    obj: &Bound<'_, PyAny>,
    name: &str,
    len: usize,
) -> PyResult<Vec<UnitQuaternion<f64>>> {
    let expected = format!("a ({len}, 4) float array of quaternions [qx, qy, qz, qw]");
    let arr = float_array(obj, name, &expected)?;
    if arr.shape.as_slice() != [len, 4] {
        return Err(value_error(name, &expected, &format!("shape {}", shape_str(&arr.shape))));
    }
    arr.data
        .chunks_exact(4)
        .enumerate()
        .map(|(i, q)| {
            let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            // NaN fails this test too, so non-finite input is caught here.
            if norm.is_finite() && norm > 1e-9 {
                Ok(UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2])))
            } else {
                Err(PyValueError::new_err(format!(
                    "{name}[{i}]: expected a finite quaternion of non-zero norm, got {q:?}"
                )))
            }
        })
        .collect()
}

/// Output: a `(rows, cols)` float64 array from row-major data.
pub fn matrix<'py>(
    py: Python<'py>,
    cols: usize,
    data: Vec<f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let rows = data.len().checked_div(cols).unwrap_or(0);
    PyArray1::from_vec(py, data).reshape([rows, cols])
}

/// Output: points as `(T, dim)`.
pub fn points_out<'py>(
    py: Python<'py>,
    dim: usize,
    pts: &[Vector3<f64>],
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let data = pts.iter().flat_map(|p| p.iter().take(dim).copied().collect::<Vec<_>>()).collect();
    matrix(py, dim, data)
}

/// Output: equal-length rows as `(rows, cols)`.
pub fn rows_out<'py>(
    py: Python<'py>,
    cols: usize,
    rows: &[Vec<f64>],
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    if let Some((i, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != cols) {
        return Err(PyValueError::new_err(format!(
            "internal: row {i} has {} values, expected {cols}",
            r.len()
        )));
    }
    matrix(py, cols, rows.concat())
}

/// Output: quaternions as `(T, 4)` `[qx, qy, qz, qw]`.
pub fn quaternions_out<'py>(
    py: Python<'py>,
    q: &[UnitQuaternion<f64>],
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let data = q.iter().flat_map(|q| [q.i, q.j, q.k, q.w]).collect();
    matrix(py, 4, data)
}

/// Output: poses as `(m, 3)` or `(m, 7)`.
pub fn poses_out<'py>(
    py: Python<'py>,
    dim: usize,
    poses: &[Pose],
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (len, _) = pose_layout(dim);
    matrix(py, len, poses.iter().flat_map(|p| p.to_vec(dim)).collect())
}
