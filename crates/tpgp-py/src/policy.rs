//! `tpgp.Policy` and `tpgp.Step`: the real-time step for a Python control loop.

use std::sync::Arc;

use numpy::PyArray1;
use pyo3::prelude::*;
use tpgp_core::model::Model;
use tpgp_core::policy::{Policy, StepInput, StepOutput, Workspace};

use crate::convert;
use crate::errors::IntoPyResult;

/// The combined skill stepped once per control tick.
///
/// Create it with :meth:`Model.policy`. It owns its scratch workspace and the current progress
/// ``phi``: each :meth:`step` starts at the stored phi and stores the new one, so a control loop
/// is ``s = policy.step(position, frames); position = position + s.displacement`` (or send the
/// displacement to the robot and measure the next position). Not for sharing between threads;
/// make one policy per loop.
#[pyclass(module = "tpgp", name = "Policy")]
pub struct PyPolicy {
    pub(crate) model: Arc<Model>,
    pub(crate) policy: Policy,
    pub(crate) workspace: Workspace,
    pub(crate) output: StepOutput,
    phi: f64,
}

/// The control period for `rate` Hz (default: the demonstrations' rate); a rate that is not a
/// positive number is a ValueError.
pub fn period(rate: Option<f64>, model: &Model) -> PyResult<f64> {
    match rate {
        None => Ok(model.timing.sample_period),
        Some(r) if r.is_finite() && r > 0.0 => Ok(1.0 / r),
        Some(r) => Err(crate::errors::value_error("rate", "a number of Hz > 0", &r.to_string())),
    }
}

impl PyPolicy {
    /// Build the core policy for control period `period` (validates the model).
    pub fn new(py: Python<'_>, model: Arc<Model>, period: f64) -> PyResult<Self> {
        let policy = Policy::with_period(&model, period).or_raise(py)?;
        let workspace = policy.workspace();
        let output = policy.output();
        Ok(Self { model, policy, workspace, output, phi: 0.0 })
    }
}

#[pymethods]
impl PyPolicy {
    /// Set the progress back to ``phi`` (default 0, the start of the skill).
    #[pyo3(signature = (phi=0.0))]
    fn reset(&mut self, py: Python<'_>, phi: f64) -> PyResult<()> {
        if !phi.is_finite() {
            return Err(crate::errors::tpgp_error(
                py,
                format!("phi is {phi}; expected a finite number"),
            ));
        }
        self.phi = phi;
        Ok(())
    }

    /// Current progress phi (0 at the start, >= 1 when the skill is done).
    #[getter]
    fn phi(&self) -> f64 {
        self.phi
    }

    /// True once phi has reached 1.
    #[getter]
    fn done(&self) -> bool {
        self.phi >= 1.0
    }

    /// The control period (s) one :meth:`step` covers.
    #[getter]
    fn period(&self) -> f64 {
        self.policy.period()
    }

    /// Spatial dimension of the model.
    #[getter]
    fn dim(&self) -> usize {
        self.model.dim
    }

    /// Names of the task frames, in the order :meth:`step` takes a sequence of poses.
    #[getter]
    fn frame_names(&self) -> Vec<String> {
        self.model.frame_names.clone()
    }

    /// One control tick at the measured ``position`` with the current ``frames``.
    ///
    /// Parameters
    /// ----------
    /// position : array_like, shape (dim,)
    ///     Current world-frame position.
    /// frames : dict[str, array_like] or array_like, shape (m, 3) or (m, 7)
    ///     Current pose of every task frame: a dict naming exactly the model's frames, or one
    ///     pose per frame in ``frame_names`` order (an ``(m, 3)`` / ``(m, 7)`` float64 array is
    ///     the fastest form).
    /// phi : float, optional
    ///     Progress to step from instead of the stored one.
    ///
    /// Returns
    /// -------
    /// Step
    ///     The displacement to apply, the new phi (also stored), relevance and variances.
    #[pyo3(signature = (position, frames, phi=None))]
    fn step(
        &mut self,
        py: Python<'_>,
        position: &Bound<'_, PyAny>,
        frames: &Bound<'_, PyAny>,
        phi: Option<f64>,
    ) -> PyResult<PyStep> {
        let dim = self.model.dim;
        let position = convert::point(position, "position", dim)?;
        let frames = convert::model_frames(py, frames, "frames", dim, &self.model.frame_names)?;
        let input = StepInput { position, frames: &frames, phi: phi.unwrap_or(self.phi) };
        self.policy.step(&mut self.workspace, &input, &mut self.output).or_raise(py)?;
        self.phi = self.output.phi();
        Ok(PyStep::from_output(dim, &self.output))
    }

    fn __repr__(&self) -> String {
        format!(
            "Policy(dim={}, frames={}, phi={})",
            self.model.dim,
            convert::py_list(&self.model.frame_names),
            self.phi
        )
    }
}

/// The result of one :meth:`Policy.step`.
#[pyclass(module = "tpgp", name = "Step", frozen)]
pub struct PyStep {
    dim: usize,
    displacement: [f64; 3],
    phi: f64,
    alpha: Vec<f64>,
    variance: Vec<f64>,
    std: f64,
    out_of_distribution: bool,
    orientation: Option<[f64; 4]>,
    gripper: Option<f64>,
}

impl PyStep {
    fn from_output(dim: usize, out: &StepOutput) -> Self {
        let d = out.displacement();
        Self {
            dim,
            displacement: [d.x, d.y, d.z],
            phi: out.phi(),
            alpha: out.alpha().to_vec(),
            variance: out.variance().to_vec(),
            std: out.std(),
            out_of_distribution: out.out_of_distribution(),
            orientation: out.orientation(),
            gripper: out.gripper(),
        }
    }
}

#[pymethods]
impl PyStep {
    /// World-frame displacement for this tick, shape (dim,).
    #[getter]
    fn displacement<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.displacement[..self.dim])
    }

    /// The new progress phi.
    #[getter]
    fn phi(&self) -> f64 {
        self.phi
    }

    /// Relevance of each frame at the input phi, shape (m,); sums to 1.
    #[getter]
    fn alpha<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.alpha)
    }

    /// Predictive variance of each frame's local policy, shape (m,).
    #[getter]
    fn variance<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.variance)
    }

    /// Blended predictive standard deviation (world units): how unsure the skill is here.
    #[getter]
    fn std(&self) -> f64 {
        self.std
    }

    /// True when the blended variance is above half the blended prior variance: the state is
    /// far from the demonstrations; slow down or stop.
    #[getter]
    fn out_of_distribution(&self) -> bool {
        self.out_of_distribution
    }

    /// Commanded orientation ``[qx, qy, qz, qw]`` (each frame's demonstrated orientation
    /// relative to it, blended by relevance), or None.
    #[getter]
    fn orientation<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.orientation.map(|q| PyArray1::from_slice(py, &q))
    }

    /// Gripper command (the open or the closed demonstrated value, with hysteresis), or None.
    #[getter]
    fn gripper(&self) -> Option<f64> {
        self.gripper
    }

    fn __repr__(&self) -> String {
        format!(
            "Step(displacement={:?}, phi={}, alpha={:?})",
            &self.displacement[..self.dim],
            self.phi,
            self.alpha
        )
    }
}
