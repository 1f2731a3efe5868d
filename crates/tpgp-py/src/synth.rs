//! `tpgp.synth`: seeded synthetic demonstration sets for the paper's tasks (core `synth`).

use pyo3::prelude::*;
use tpgp_lab::synth::{Task, TaskSet, generate};

use crate::convert;
use crate::demo::PyDemonstration;
use crate::errors::IntoPyResult;

/// A generated task: training demonstrations plus held-out test configurations (each with its
/// own demonstration, the reference for the Fréchet metric).
#[pyclass(module = "tpgp", name = "TaskSet", frozen)]
pub struct PyTaskSet {
    set: TaskSet,
}

fn wrap(set: &TaskSet, demos: &[tpgp_core::demo::Demonstration]) -> Vec<PyDemonstration> {
    demos
        .iter()
        .map(|d| PyDemonstration { demo: d.clone(), frame_names: set.frame_names.clone() })
        .collect()
}

#[pymethods]
impl PyTaskSet {
    /// Task name (``two_frame``, ``three_frame``, ``two_frame_irrelevant``, ``letter``, ``pick_place``).
    #[getter]
    fn task(&self) -> &'static str {
        self.set.task.name()
    }
    /// Spatial dimension.
    #[getter]
    fn dim(&self) -> usize {
        self.set.dim
    }
    /// Names of the task frames.
    #[getter]
    fn frame_names(&self) -> Vec<String> {
        self.set.frame_names.clone()
    }
    /// Distance within which a goal counts as reached.
    #[getter]
    fn tolerance(&self) -> f64 {
        self.set.tolerance
    }
    /// Training demonstrations.
    #[getter]
    fn train(&self) -> Vec<PyDemonstration> {
        wrap(&self.set, &self.set.train)
    }
    /// Held-out test configurations, one demonstration each.
    #[getter]
    fn test(&self) -> Vec<PyDemonstration> {
        wrap(&self.set, &self.set.test)
    }
    /// The goals in world coordinates for a frame configuration, shape (goals, dim), in the
    /// order they must be reached.
    fn world_goals<'py>(
        &self,
        py: Python<'py>,
        frames: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
        let poses =
            convert::model_frames(py, frames, "frames", self.set.dim, &self.set.frame_names)?;
        convert::points_out(py, self.set.dim, &self.set.world_goals(&poses))
    }
    fn __repr__(&self) -> String {
        format!(
            "TaskSet(task='{}', train={}, test={}, frames={})",
            self.set.task.name(),
            self.set.train.len(),
            self.set.test.len(),
            convert::py_list(&self.set.frame_names)
        )
    }
}

/// Generate ``n_train`` training demonstrations and ``n_test`` held-out test configurations of
/// a synthetic task, deterministically for ``seed`` (the CLI's ``tpgp synth`` gives the same
/// set for the same arguments).
///
/// Tasks: ``two_frame``, ``three_frame``, ``two_frame_irrelevant``, ``letter``, ``pick_place``.
#[pyfunction]
#[pyo3(signature = (task, n_train=10, n_test=20, seed=0))]
pub fn synth(
    py: Python<'_>,
    task: &str,
    n_train: usize,
    n_test: usize,
    seed: u64,
) -> PyResult<PyTaskSet> {
    let task: Task = task.parse().or_raise(py)?;
    let set = py.detach(|| generate(task, n_train, n_test, seed)).or_raise(py)?;
    Ok(PyTaskSet { set })
}
