//! `tpgp.metrics`: how well a trajectory reached its goals (core `metrics`).

use nalgebra::Vector3;
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{self, pose_layout, shape_str};
use crate::errors::value_error;

/// Goals as given: a dict of poses, an `(m, dim)` array of points, or an `(m, 3|7)` array of
/// poses (their origins are the goals).
fn goals(
    py: Python<'_>,
    obj: &Bound<'_, PyAny>,
    name: &str,
    dim: usize,
) -> PyResult<Vec<Vector3<f64>>> {
    if obj.cast::<PyDict>().is_ok() {
        let frames = convert::frames(py, obj, name, dim)?;
        return Ok(frames.poses.iter().map(|p| p.translation).collect());
    }
    let (len, layout) = pose_layout(dim);
    let expected = format!(
        "an (m, {dim}) array of goal points, or frames: (m, {len}) poses {layout} or a dict of them"
    );
    let arr = convert::float_array(obj, name, &expected)?;
    match arr.shape.as_slice() {
        [_, c] if *c == dim => Ok(convert::points(obj, name, Some(dim))?.1),
        [_, c] if *c == len => {
            Ok(convert::frames(py, obj, name, dim)?.poses.iter().map(|p| p.translation).collect())
        }
        shape => Err(value_error(name, &expected, &format!("shape {}", shape_str(shape)))),
    }
}

/// Discrete Fréchet distance between two trajectories (shape (T, dim) and (U, dim)).
#[pyfunction]
pub fn frechet(a: &Bound<'_, PyAny>, b: &Bound<'_, PyAny>) -> PyResult<f64> {
    let (dim, a) = convert::points(a, "a", None)?;
    let (_, b) = convert::points(b, "b", Some(dim))?;
    Ok(tpgp_core::metrics::frechet(&a, &b))
}

/// Closest approach of ``positions`` (T, dim) to each goal, shape (m,).
///
/// ``frames`` gives the goals: frame poses (a dict, or an (m, 3) / (m, 7) array; each origin
/// is a goal) or goal points as an (m, dim) array.
#[pyfunction]
pub fn goal_distances<'py>(
    py: Python<'py>,
    positions: &Bound<'py, PyAny>,
    frames: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let (dim, positions) = convert::points(positions, "positions", None)?;
    let goals = goals(py, frames, "frames", dim)?;
    Ok(PyArray1::from_vec(py, tpgp_core::metrics::goal_distances(&positions, &goals)))
}

/// True when ``positions`` passes within ``tol`` of every goal, in order (ordered success).
///
/// ``frames`` gives the goals as in :func:`goal_distances`.
#[pyfunction]
pub fn success(
    py: Python<'_>,
    positions: &Bound<'_, PyAny>,
    frames: &Bound<'_, PyAny>,
    tol: f64,
) -> PyResult<bool> {
    let (dim, positions) = convert::points(positions, "positions", None)?;
    let goals = goals(py, frames, "frames", dim)?;
    if !(tol.is_finite() && tol >= 0.0) {
        return Err(value_error("tol", "a finite tolerance >= 0", &tol.to_string()));
    }
    Ok(tpgp_core::metrics::ordered_success(&positions, &goals, tol))
}

/// Mann-Whitney U test of sample ``a`` against ``b`` (as scipy's ``mannwhitneyu``).
///
/// Returns a dict with ``u`` (the U statistic of ``a``), ``p_less`` (alternative: ``a`` is
/// stochastically smaller; use it to claim model A's errors are lower), ``p_greater``,
/// ``p_two_sided`` and ``exact`` (exact null distribution or normal approximation).
#[pyfunction]
pub fn mann_whitney_u<'py>(
    py: Python<'py>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyDict>> {
    let a = convert::vector(a, "a", None)?;
    let b = convert::vector(b, "b", None)?;
    // An empty sample or a NaN would give p = 1 that looks like an answer.
    for (name, v) in [("a", &a), ("b", &b)] {
        if v.is_empty() || v.iter().any(|x| x.is_nan()) {
            let got = if v.is_empty() { "an empty array".to_string() } else { "a NaN".to_string() };
            return Err(crate::errors::value_error(name, "at least one value, none NaN", &got));
        }
    }
    let r = tpgp_core::metrics::mann_whitney_u(&a, &b);
    let out = PyDict::new(py);
    out.set_item("u", r.u)?;
    out.set_item("p_less", r.p_less)?;
    out.set_item("p_greater", r.p_greater)?;
    out.set_item("p_two_sided", r.p_two_sided)?;
    out.set_item("exact", r.exact)?;
    Ok(out)
}
