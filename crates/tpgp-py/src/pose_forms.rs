//! The forms a numpy user gives a pose in, besides the flat `[x, y, yaw]` /
//! `[x, y, z, qx, qy, qz, qw]`: a homogeneous matrix (4x4, or 3x3 in 2D), an `(A, b)` pair
//! of a rotation matrix and a translation, or `(scipy.spatial.transform.Rotation, b)`.
//!
//! A rotation matrix must be one (orthonormal within [`ROTATION_TOL`], determinant +1): a
//! scaled or sheared matrix is refused rather than silently projected.

use nalgebra::{Matrix2, Matrix3, Rotation3, UnitQuaternion, Vector3};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use tpgp_core::geometry::Pose;

use crate::convert::{FloatArray, float_array, sequence_items, shape_str};
use crate::errors::value_error;

/// How far `R^T R` may be from the identity.
pub const ROTATION_TOL: f64 = 1e-6;

/// An `(A, b)` pair: a tuple or list of two items whose first is not a number.
pub fn as_pair<'py>(obj: &Bound<'py, PyAny>) -> Option<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    match sequence_items(obj)?.as_slice() {
        [a, b] if a.extract::<f64>().is_err() => Some((a.clone(), b.clone())),
        _ => None,
    }
}

/// A scipy `Rotation` (duck-typed: `as_matrix` and `as_quat`, not an array) as its matrix.
fn scipy_rotation(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Option<FloatArray>> {
    if !(obj.hasattr("as_matrix")? && obj.hasattr("as_quat")?) || obj.hasattr("shape")? {
        return Ok(None);
    }
    let m = obj.call_method0("as_matrix")?;
    let arr = float_array(&m, name, "a single rotation")?;
    if arr.shape.as_slice() != [3, 3] {
        return Err(value_error(
            name,
            "a single Rotation",
            &format!("a stack of rotations, as_matrix() shape {}", shape_str(&arr.shape)),
        ));
    }
    Ok(Some(arr))
}

/// The pose of an `(A, b)` pair.
pub fn from_pair(
    a: &Bound<'_, PyAny>,
    b: &Bound<'_, PyAny>,
    name: &str,
    dim: usize,
) -> PyResult<Pose> {
    let rotation = match scipy_rotation(a, &format!("{name}[0]"))? {
        Some(r) => r,
        None => float_array(a, &format!("{name}[0]"), "a rotation matrix")?,
    };
    let k = match rotation.shape.as_slice() {
        [2, 2] if dim == 2 => 2,
        [3, 3] => 3,
        shape => {
            let want =
                if dim == 2 { "a 2x2 or 3x3 rotation matrix" } else { "a 3x3 rotation matrix" };
            return Err(value_error(
                &format!("{name}[0]"),
                want,
                &format!("shape {}", shape_str(shape)),
            ));
        }
    };
    let t = float_array(b, &format!("{name}[1]"), "a translation")?;
    // A 2D model takes (x, y) with a 2x2 or a planar 3x3 rotation; a 3D one (x, y, z).
    let ok_len = match t.shape.as_slice() {
        [2] => dim == 2,
        [3] => k == 3,
        _ => false,
    };
    if !ok_len {
        let want = if dim == 2 { "a (2,) translation" } else { "a (3,) translation" };
        return Err(value_error(
            &format!("{name}[1]"),
            want,
            &format!("shape {}", shape_str(&t.shape)),
        ));
    }
    from_rt(&rotation.data, k, &t.data, name, dim)
}

/// The pose of a homogeneous matrix (`(k + 1) x (k + 1)`, row-major), if `arr` is one.
pub fn from_matrix(arr: &FloatArray, name: &str, dim: usize) -> Option<PyResult<Pose>> {
    let n = match arr.shape.as_slice() {
        [3, 3] if dim == 2 => 3,
        [4, 4] => 4,
        _ => return None,
    };
    let at = |r: usize, c: usize| arr.data[r * n + c];
    let last: Vec<f64> = (0..n).map(|c| at(n - 1, c)).collect();
    let want: Vec<f64> = (0..n).map(|c| f64::from(u8::from(c == n - 1))).collect();
    if last.iter().zip(&want).any(|(x, w)| (x - w).abs() > ROTATION_TOL) {
        return Some(Err(PyValueError::new_err(format!(
            "{name}: a homogeneous matrix's last row must be {want:?}, got {last:?}"
        ))));
    }
    let k = n - 1;
    let r: Vec<f64> =
        (0..k).flat_map(|i| (0..k).map(move |j| (i, j))).map(|(i, j)| at(i, j)).collect();
    let t: Vec<f64> = (0..k).map(|i| at(i, k)).collect();
    Some(from_rt(&r, k, &t, name, dim))
}

/// The pose of a `k x k` rotation matrix (row-major) and a translation.
fn from_rt(r: &[f64], k: usize, t: &[f64], name: &str, dim: usize) -> PyResult<Pose> {
    if r.iter().chain(t).any(|v| !v.is_finite()) {
        return Err(PyValueError::new_err(format!("{name}: the pose has non-finite values")));
    }
    let not_rotation = |err: f64, det: f64| {
        PyValueError::new_err(format!(
            "{name}: not a rotation matrix (|A^T A - I| = {err:.3e}, det A = {det:.6}); expected \
             an orthonormal matrix with determinant +1"
        ))
    };
    let pose = if k == 2 {
        let m = Matrix2::from_row_slice(r);
        let err = (m.transpose() * m - Matrix2::identity()).amax();
        if err > ROTATION_TOL || m.determinant() <= 0.0 {
            return Err(not_rotation(err, m.determinant()));
        }
        Pose::planar(t[0], t[1], m[(1, 0)].atan2(m[(0, 0)]))
            .map_err(|e| PyValueError::new_err(format!("{name}: {e}")))?
    } else {
        let m = Matrix3::from_row_slice(r);
        let err = (m.transpose() * m - Matrix3::identity()).amax();
        if err > ROTATION_TOL || m.determinant() <= 0.0 {
            return Err(not_rotation(err, m.determinant()));
        }
        let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
        let z = t.get(2).copied().unwrap_or(0.0);
        Pose { translation: Vector3::new(t[0], t[1], z), rotation }
    };
    if dim == 2 {
        if !pose.is_planar(ROTATION_TOL) {
            return Err(PyValueError::new_err(format!(
                "{name}: the model is 2D but this pose is not planar (z = 0, rotation about z only)"
            )));
        }
        return Pose::planar(pose.translation.x, pose.translation.y, pose.yaw())
            .map_err(|e| PyValueError::new_err(format!("{name}: {e}")));
    }
    Ok(pose)
}
