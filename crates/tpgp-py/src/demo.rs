//! `tpgp.Demonstration`: a recorded trajectory plus its task-frame poses.

use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use tpgp_core::demo::Demonstration;

use crate::convert;
use crate::errors::IntoPyResult;

/// Name given to frame `k` (from 0) when frames come as a sequence without names: `frame1`,
/// `frame2`, ... as the synthetic tasks name them.
pub fn default_frame_name(k: usize) -> String {
    format!("frame{}", k + 1)
}

/// One demonstration of a skill: positions over time and the pose of every task frame.
///
/// Parameters
/// ----------
/// positions : array_like, shape (T, 2) or (T, 3)
///     World-frame positions; the width sets the dimension of the demonstration.
/// frames : dict[str, array_like] or array_like, shape (m, 3) or (m, 7)
///     The task frames: a dict ``name -> pose`` or a sequence of poses in frame order. A pose is
///     ``[x, y, yaw]`` in 2D and ``[x, y, z, qx, qy, qz, qw]`` in 3D (quaternions are
///     normalised).
/// times : array_like, shape (T,), optional
///     Strictly increasing sample times in seconds; default ``0, 1, 2, ...``.
/// orientations : array_like, shape (T, 4), optional
///     End-effector orientation quaternions ``[qx, qy, qz, qw]`` per sample.
/// gripper : array_like, shape (T,), optional
///     Gripper value per sample (e.g. 0 open, 1 closed).
/// frame_names : sequence of str, optional
///     Names for frames given as a sequence; default ``frame1, frame2, ...``.
///
/// Raises
/// ------
/// TypeError
///     An argument is not real-valued numeric data.
/// ValueError
///     An argument has the wrong shape.
/// TpgpError
///     The core rejects the demonstration (too short, non-finite, times not increasing, a 2D
///     demonstration with z != 0, never moving, ...).
#[pyclass(module = "tpgp", name = "Demonstration", frozen)]
pub struct PyDemonstration {
    pub demo: Demonstration,
    pub frame_names: Vec<String>,
}

#[pymethods]
impl PyDemonstration {
    #[new]
    #[pyo3(signature = (positions, frames, times=None, orientations=None, gripper=None, frame_names=None))]
    fn new(
        py: Python<'_>,
        positions: &Bound<'_, PyAny>,
        frames: &Bound<'_, PyAny>,
        times: Option<&Bound<'_, PyAny>>,
        orientations: Option<&Bound<'_, PyAny>>,
        gripper: Option<&Bound<'_, PyAny>>,
        frame_names: Option<Vec<String>>,
    ) -> PyResult<Self> {
        let (dim, positions) = convert::points(positions, "positions", None)?;
        let n = positions.len();
        let given = convert::frames(py, frames, "frames", dim)?;
        let names = match (given.names, frame_names) {
            (Some(_), Some(_)) => {
                return Err(PyValueError::new_err(
                    "frame_names: give names either as the keys of a frames dict or here, not both",
                ));
            }
            (Some(names), None) => names,
            (None, Some(names)) => {
                if names.len() != given.poses.len() {
                    return Err(PyValueError::new_err(format!(
                        "frame_names: expected {} names (one per frame), got {}",
                        given.poses.len(),
                        names.len()
                    )));
                }
                names
            }
            (None, None) => (0..given.poses.len()).map(default_frame_name).collect(),
        };
        if let Some(dup) = names.iter().enumerate().find(|(i, n)| names[..*i].contains(n)) {
            return Err(PyValueError::new_err(format!(
                "frames: duplicate frame name {}",
                convert::py_str(dup.1)
            )));
        }
        let times = match times {
            Some(t) => convert::vector(t, "times", Some(n))?,
            None => (0..n).map(|i| i as f64).collect(),
        };
        let orientations =
            orientations.map(|o| convert::quaternions(o, "orientations", n)).transpose()?;
        let gripper = gripper.map(|g| convert::vector(g, "gripper", Some(n))).transpose()?;
        let mut demo = Demonstration::new(dim, times, positions, given.poses).or_raise(py)?;
        if let Some(o) = orientations {
            demo = demo.with_orientations(o).or_raise(py)?;
        }
        if let Some(g) = gripper {
            demo = demo.with_gripper(g).or_raise(py)?;
        }
        Ok(Self { demo, frame_names: names })
    }

    /// Spatial dimension (2 or 3).
    #[getter]
    fn dim(&self) -> usize {
        self.demo.dim()
    }

    /// World-frame positions, shape (T, dim).
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        convert::points_out(py, self.demo.dim(), self.demo.positions())
    }

    /// Sample times in seconds, shape (T,).
    #[getter]
    fn times<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.demo.times())
    }

    /// Names of the task frames, in frame order.
    #[getter]
    fn frame_names(&self) -> Vec<String> {
        self.frame_names.clone()
    }

    /// Task-frame poses in frame order, shape (m, 3) in 2D or (m, 7) in 3D.
    #[getter]
    fn frame_poses<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        convert::poses_out(py, self.demo.dim(), self.demo.frames())
    }

    /// Task frames as a dict ``name -> pose``.
    #[getter]
    fn frames<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let dict = PyDict::new(py);
        for (name, pose) in self.frame_names.iter().zip(self.demo.frames()) {
            dict.set_item(name, PyArray1::from_vec(py, pose.to_vec(self.demo.dim())))?;
        }
        Ok(dict)
    }

    /// End-effector orientations ``[qx, qy, qz, qw]``, shape (T, 4), or None.
    #[getter]
    fn orientations<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<f64>>>> {
        self.demo.orientations().map(|q| convert::quaternions_out(py, q)).transpose()
    }

    /// Gripper values, shape (T,), or None.
    #[getter]
    fn gripper<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.demo.gripper().map(|g| PyArray1::from_slice(py, g))
    }

    /// Total path length.
    #[getter]
    fn path_length(&self) -> f64 {
        self.demo.path_length()
    }

    fn __len__(&self) -> usize {
        self.demo.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "Demonstration(dim={}, samples={}, frames={}{}{})",
            self.demo.dim(),
            self.demo.len(),
            convert::py_list(&self.frame_names),
            if self.demo.orientations().is_some() { ", orientations" } else { "" },
            if self.demo.gripper().is_some() { ", gripper" } else { "" },
        )
    }
}
