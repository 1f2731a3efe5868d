//! `tpgp.TpGmmModel`: the TP-GMM baseline (`tpgp.train(..., method="tpgmm")`), in the CLI's
//! `tpgp-tpgmm` file format.

use std::path::PathBuf;
use std::sync::Arc;

use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use tpgp_core::demo::Demonstration;
use tpgp_lab::baseline::{Reproduction, TpGmmConfig, TpGmmModel};

use crate::convert;
use crate::errors::{IntoPyResult, tpgp_error};
use crate::json;
use crate::model::PyRollout;

fn reproduction_name(r: Reproduction) -> &'static str {
    match r {
        Reproduction::Lqr => "lqr",
        Reproduction::Gmr => "gmr",
    }
}

/// The TP-GMM configuration of a `config` dict: the fields of the core's `TpGmmConfig` plus
/// `reproduction` (`"lqr"` or `"gmr"`); unknown fields are a `TypeError` naming the known ones.
fn tpgmm_config(
    py: Python<'_>,
    config: Option<&Bound<'_, PyAny>>,
) -> PyResult<(TpGmmConfig, Reproduction)> {
    let Some(config) = config.filter(|c| !c.is_none()) else {
        return Ok((TpGmmConfig::default(), Reproduction::default()));
    };
    let dict = config.cast::<PyDict>().map_err(|_| {
        PyTypeError::new_err(
            "config: with method=\"tpgmm\" expected a dict of TP-GMM settings (components, reg, \
             max_iter, tol, init, seed, control_cost, steps, start_frame, track_velocity, \
             reproduction)",
        )
    })?;
    let mut overlay = json::to_value(dict.as_any(), "config")?;
    let reproduction = match overlay.as_object_mut().and_then(|m| m.remove("reproduction")) {
        None => Reproduction::default(),
        Some(v) => serde_json::from_value(v.clone()).map_err(|_| {
            tpgp_error(py, format!("config: reproduction must be 'lqr' or 'gmr', got {v}"))
        })?,
    };
    let config = json::with_fields(&TpGmmConfig::default(), overlay).map_err(|msg| {
        if msg.starts_with("unknown field") {
            PyTypeError::new_err(format!("config: {msg} (and 'reproduction')"))
        } else {
            tpgp_error(py, format!("config: {msg}"))
        }
    })?;
    config.validate().or_raise(py)?;
    Ok((config, reproduction))
}

/// Fit the TP-GMM of `tpgp.train(..., method="tpgmm")`.
pub fn train(
    py: Python<'_>,
    demos: Vec<Demonstration>,
    names: Vec<String>,
    config: Option<&Bound<'_, PyAny>>,
    seed: Option<u64>,
) -> PyResult<PyTpGmmModel> {
    let (mut config, reproduction) = tpgmm_config(py, config)?;
    if let Some(seed) = seed {
        config.seed = seed;
    }
    let model =
        py.detach(|| TpGmmModel::fit(&demos, &names, &config, reproduction)).or_raise(py)?;
    Ok(PyTpGmmModel { model: Arc::new(model) })
}

/// Parse TP-GMM model file contents (the unpickler of :class:`TpGmmModel`).
#[pyfunction]
#[pyo3(name = "_tpgmm_from_json")]
pub fn tpgmm_from_json(py: Python<'_>, text: &str) -> PyResult<PyTpGmmModel> {
    let model = TpGmmModel::from_json(text, std::path::Path::new("<model text>")).or_raise(py)?;
    Ok(PyTpGmmModel { model: Arc::new(model) })
}

/// A TP-GMM (the paper's TPGMM-LQR baseline): a Gaussian mixture per task frame, multiplied
/// in the world for new frames, whose GMR reference an LQR tracks from the start.
///
/// Get one from ``tpgp.train(demos, method="tpgmm")`` or :func:`load`. It reached the goals
/// of every held-out configuration of the synthetic two- and three-frame tasks, but it plans
/// the whole trajectory at once for fixed frames: it has no per-step :class:`Policy`, no
/// relevance weights and no variances. The file format is the CLI's (``tpgp train --method
/// tpgmm``).
#[pyclass(module = "tpgp", name = "TpGmmModel", frozen)]
pub struct PyTpGmmModel {
    pub model: Arc<TpGmmModel>,
}

#[pymethods]
impl PyTpGmmModel {
    /// Load a TP-GMM model file (:func:`tpgp.load` reads either kind).
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<PyTpGmmModel> {
        let model = py.detach(|| TpGmmModel::load(&path)).or_raise(py)?;
        Ok(PyTpGmmModel { model: Arc::new(model) })
    }

    /// Write the model to ``path`` in the CLI's versioned ``tpgp-tpgmm`` format (atomically).
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let model = Arc::clone(&self.model);
        py.detach(move || model.save(&path, &[])).or_raise(py)
    }

    /// The model file's contents as a JSON string (what :meth:`save` writes).
    fn to_json(&self) -> String {
        self.model.to_json()
    }

    /// Parse TP-GMM model file contents (as written by :meth:`save` or :meth:`to_json`).
    #[staticmethod]
    fn from_json(py: Python<'_>, text: &str) -> PyResult<PyTpGmmModel> {
        tpgmm_from_json(py, text)
    }

    /// Pickling goes through the model file format.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        let rebuild = py.import("tpgp._tpgp")?.getattr("_tpgmm_from_json")?;
        Ok((rebuild, (self.model.to_json(),)))
    }

    /// ``"tpgmm"`` (``"tpgp"`` for a :class:`Model`).
    #[getter]
    fn method(&self) -> &'static str {
        "tpgmm"
    }

    /// Spatial dimension (2 or 3).
    #[getter]
    fn dim(&self) -> usize {
        self.model.dim()
    }

    /// Names of the task frames, in the order poses are given as a sequence.
    #[getter]
    fn frame_names(&self) -> Vec<String> {
        self.model.frame_names.clone()
    }

    /// Number of mixture components.
    #[getter]
    fn components(&self) -> usize {
        self.model.gmm.components()
    }

    /// Points (rows) of every :meth:`rollout`, the start included: it takes ``points - 1``
    /// steps.
    #[getter]
    fn points(&self) -> usize {
        self.model.gmm.steps()
    }

    /// How a trajectory is produced: ``"lqr"`` (an LQR tracking the GMR reference from the
    /// start) or ``"gmr"`` (the GMR mean itself).
    #[getter]
    fn reproduction(&self) -> &'static str {
        reproduction_name(self.model.reproduction)
    }

    /// How EM went: a dict with ``iterations``, ``converged`` and ``log_likelihood`` (the data
    /// log-likelihood at the initial M-step and after each iteration: ``iterations + 1``
    /// values).
    #[getter]
    fn fit_info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let info = self.model.gmm.fit_info();
        let d = PyDict::new(py);
        d.set_item("iterations", info.iterations)?;
        d.set_item("converged", info.converged)?;
        d.set_item("log_likelihood", info.log_likelihood.clone())?;
        Ok(d)
    }

    /// Plan the trajectory from ``start`` (at rest) for fixed ``frames``.
    ///
    /// Parameters
    /// ----------
    /// start : array_like, shape (dim,)
    /// frames : dict[str, array_like] or array_like, shape (m, 3) or (m, 7)
    ///     The frame poses: a dict naming exactly the model's frames, or one pose per frame
    ///     in ``frame_names`` order.
    ///
    /// Returns
    /// -------
    /// Rollout
    ///     ``points`` rows; ``phi`` is the progress ``i / (points - 1)`` of each row;
    ///     ``alpha`` and ``variance`` have shape (points, 0): a TP-GMM has neither.
    ///
    /// The GIL is released while planning.
    fn rollout(
        &self,
        py: Python<'_>,
        start: &Bound<'_, PyAny>,
        frames: &Bound<'_, PyAny>,
    ) -> PyResult<PyRollout> {
        let dim = self.model.dim();
        let start = convert::point(start, "start", dim)?;
        let frames = convert::model_frames(py, frames, "frames", dim, &self.model.frame_names)?;
        let model = Arc::clone(&self.model);
        let positions = py.detach(move || model.reproduce(&start, &frames)).or_raise(py)?;
        let traj = tpgp_core::rollout::Trajectory {
            phi: self.model.progress(),
            positions,
            ..Default::default()
        };
        PyRollout::new(py, dim, &self.model.frame_names, &traj)
    }

    /// Always raises TpgpError: a TP-GMM plans whole trajectories and has no per-step
    /// policy; use :meth:`rollout`, or a TPGP :class:`Model` for a control loop.
    fn policy(&self, py: Python<'_>) -> PyResult<()> {
        Err(tpgp_error(
            py,
            "a TP-GMM model has no per-step policy (it plans the whole trajectory for fixed \
             frames); use rollout(), or train with method=\"tpgp\" for a real-time policy",
        ))
    }

    fn __repr__(&self) -> String {
        format!(
            "TpGmmModel(dim={}, frames={}, components={}, reproduction={})",
            self.model.dim(),
            convert::py_list(&self.model.frame_names),
            self.model.gmm.components(),
            convert::py_str(self.reproduction())
        )
    }
}
