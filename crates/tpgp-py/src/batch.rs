//! Many rollouts in one call (`Model.rollout_batch`) and the per-frame query of the local
//! GPs (`Model.predict`): the numpy-shaped parts of `tpgp.Model`.

use numpy::PyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use tpgp_core::geometry::Pose;
use tpgp_core::model::Model;

use crate::convert::{self, FloatArray, float_array, pose_layout};
use crate::errors::value_error;

/// `(n, dim)` start positions.
pub fn starts(obj: &Bound<'_, PyAny>, dim: usize) -> PyResult<Vec<nalgebra::Vector3<f64>>> {
    Ok(convert::points(obj, "starts", Some(dim))?.1)
}

/// The frames of each of `n` rollouts: one frames argument for all (a dict, an `(m, 3|7)`
/// array or a sequence of poses), or one per start (a sequence of `n` frames arguments, or an
/// `(n, m, 3|7)` array).
pub fn frames_per_start(
    py: Python<'_>,
    obj: &Bound<'_, PyAny>,
    n: usize,
    model: &Model,
) -> PyResult<Vec<Vec<Pose>>> {
    let (dim, names) = (model.dim, &model.frame_names);
    let (len, _) = pose_layout(dim);
    let m = names.len();
    if obj.cast::<PyDict>().is_err() {
        // An (n, m, len) array: one row of flat poses per start.
        if let Ok(FloatArray { data, shape }) = float_array(obj, "frames", "frames") {
            if let [rows, frames, cols] = shape.as_slice() {
                if *cols == len && *frames == m && *rows == n {
                    return data
                        .chunks_exact(m * len)
                        .enumerate()
                        .map(|(i, one)| {
                            one.chunks_exact(len)
                                .enumerate()
                                .map(|(k, p)| {
                                    Pose::from_slice(dim, p).map_err(|e| {
                                        PyValueError::new_err(format!("frames[{i}][{k}]: {e}"))
                                    })
                                })
                                .collect()
                        })
                        .collect();
                }
            }
        }
        // A sequence of n frames arguments, each a dict or an array of its own.
        if let Some(items) = convert::sequence_items(obj) {
            let per_start = items.len() == n
                && items.iter().all(|f| f.cast::<PyDict>().is_ok() || is_frames_array(f, m, len));
            if per_start {
                return items
                    .iter()
                    .enumerate()
                    .map(|(i, f)| convert::model_frames(py, f, &format!("frames[{i}]"), dim, names))
                    .collect();
            }
        }
    }
    let shared = convert::model_frames(py, obj, "frames", dim, names)?;
    Ok(vec![shared; n])
}

/// Whether `obj` reads as the frames of one rollout in array form: `(m, len)` flat poses or
/// `(m, k, k)` homogeneous matrices.
fn is_frames_array(obj: &Bound<'_, PyAny>, m: usize, len: usize) -> bool {
    float_array(obj, "frames", "frames").is_ok_and(|a| match a.shape.as_slice() {
        [rows, cols] => *rows == m && *cols == len,
        [rows, r, c] => *rows == m && r == c && (*r == 3 || *r == 4),
        _ => false,
    })
}

/// The frame `frame` names: a frame name or an index into the model's frames.
pub fn frame_index(frame: &Bound<'_, PyAny>, names: &[String]) -> PyResult<usize> {
    if let Ok(name) = frame.extract::<String>() {
        return names.iter().position(|n| *n == name).ok_or_else(|| {
            PyValueError::new_err(format!(
                "frame: unknown frame name {}; the frames are {}",
                convert::py_str(&name),
                convert::py_list(names)
            ))
        });
    }
    match frame.extract::<i64>() {
        Ok(i) if (0..names.len() as i64).contains(&i) => Ok(i as usize),
        Ok(i) => Err(value_error(
            "frame",
            &format!("an index from 0 to {}", names.len() - 1),
            &i.to_string(),
        )),
        Err(_) => Err(pyo3::exceptions::PyTypeError::new_err(
            "frame: expected a frame name (str) or an index (int)",
        )),
    }
}

/// The local GP of frame `f` at frame-local positions `x` (`(n, dim)`) and progress `phi`
/// (a number or `(n,)`): its mean displacement per phi-grid step (frame coordinates,
/// explicit mean function included) and its latent variance, as the step uses them.
pub fn predict(
    model: &Model,
    f: usize,
    x: &[nalgebra::Vector3<f64>],
    phi: &[f64],
) -> (Vec<f64>, Vec<f64>) {
    let d = model.dim;
    let lp = &model.local_policies[f];
    let mut means = Vec::with_capacity(x.len() * d);
    let mut vars = Vec::with_capacity(x.len());
    let mut input = [0.0; 4];
    for (p, &ph) in x.iter().zip(phi) {
        input[..d].copy_from_slice(&p.as_slice()[..d]);
        input[d] = ph;
        let mut mean = [0.0; 3];
        let var = lp.gp.predict(&input[..=d], &mut mean[..d]);
        if let Some(m) = &lp.mean {
            m.add_to(&input[..d], ph, &mut mean[..d]);
        }
        means.extend_from_slice(&mean[..d]);
        vars.push(var);
    }
    (means, vars)
}

/// `phi` as one value per point: a number for all, or `(n,)`; finite.
pub fn phis(obj: &Bound<'_, PyAny>, n: usize) -> PyResult<Vec<f64>> {
    let v = match obj.extract::<f64>() {
        Ok(p) => vec![p; n],
        Err(_) => convert::vector(obj, "phi", Some(n))?,
    };
    if let Some(bad) = v.iter().find(|p| !p.is_finite()) {
        return Err(value_error("phi", "finite progress values (0 to 1)", &bad.to_string()));
    }
    Ok(v)
}

/// Output of [`predict`] as numpy: `(n, dim)` means, and with `return_std` a tuple of them
/// and the `(n,)` standard deviations.
pub fn predict_out<'py>(
    py: Python<'py>,
    dim: usize,
    means: Vec<f64>,
    vars: &[f64],
    return_std: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let mean = convert::matrix(py, dim, means)?.into_any();
    if !return_std {
        return Ok(mean);
    }
    let std: Vec<f64> = vars.iter().map(|v| v.max(0.0).sqrt()).collect();
    let std = PyArray1::from_vec(py, std).into_any();
    Ok(PyTuple::new(py, [mean, std])?.into_any())
}
