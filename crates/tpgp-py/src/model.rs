//! `tpgp.Model`, `tpgp.Rollout`, `tpgp.TrainConfig`, `tpgp.train` and `tpgp.load`.

use std::path::PathBuf;
use std::sync::Arc;

use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use tpgp_core::demo::Demonstration;
use tpgp_core::model::Model;
use tpgp_core::provenance::Provenance;
use tpgp_core::rollout::{RolloutOptions, Settle, Trajectory, rollout};
use tpgp_core::train::{TrainReport, add_demonstrations};
use tpgp_core::tuning::{TuneConfig, TunedConfig, train_tuned};
use tpgp_lab::baseline::AnyModel;

use crate::batch;
use crate::convert;
use crate::demo::PyDemonstration;
use crate::errors::{IntoPyResult, tpgp_error};
use crate::json;
use crate::policy::PyPolicy;

/// Training settings of :func:`train`; every field has a default.
///
/// ``TrainConfig(**fields)`` overrides the named fields (nested settings as dicts); an unknown
/// field is a ``TypeError`` that lists the known ones. :meth:`to_dict` shows every field with
/// its value; fields also read as attributes (``config.seed``).
#[pyclass(module = "tpgp", name = "TrainConfig", frozen)]
pub struct PyTrainConfig {
    pub config: TunedConfig,
}

fn config_with(
    py: Python<'_>,
    base: &TunedConfig,
    fields: Option<&Bound<'_, PyDict>>,
) -> PyResult<TunedConfig> {
    let Some(fields) = fields else { return Ok(base.clone()) };
    let overlay = json::to_value(fields.as_any(), "config")?;
    json::with_fields(base, overlay).map_err(|msg| {
        if msg.starts_with("unknown field") {
            PyTypeError::new_err(format!("config: {msg}"))
        } else {
            tpgp_error(py, format!("config: {msg}"))
        }
    })
}

#[pymethods]
impl PyTrainConfig {
    #[new]
    #[pyo3(signature = (**fields))]
    fn new(py: Python<'_>, fields: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        Ok(Self { config: config_with(py, &TunedConfig::default(), fields)? })
    }

    /// A copy with the given fields replaced.
    #[pyo3(signature = (**fields))]
    fn replace(&self, py: Python<'_>, fields: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        Ok(Self { config: config_with(py, &self.config, fields)? })
    }

    /// Every field and its value, as plain Python objects.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let value =
            serde_json::to_value(&self.config).map_err(|e| tpgp_error(py, e.to_string()))?;
        json::to_py(py, &value)
    }

    fn __getattr__<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyAny>> {
        let value =
            serde_json::to_value(&self.config).map_err(|e| tpgp_error(py, e.to_string()))?;
        match value.get(name) {
            Some(v) => json::to_py(py, v),
            None => Err(pyo3::exceptions::PyAttributeError::new_err(format!(
                "TrainConfig has no field {}",
                convert::py_str(name)
            ))),
        }
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other.cast::<PyTrainConfig>().is_ok_and(|o| {
            serde_json::to_value(&o.get().config).ok() == serde_json::to_value(&self.config).ok()
        })
    }

    fn __repr__(&self) -> String {
        let text = serde_json::to_string(&self.config).unwrap_or_default();
        format!("TrainConfig({text})")
    }
}

/// Demonstrations from Python, with their frames put into one order (the first one's).
fn collect_demos(
    py: Python<'_>,
    demos: &Bound<'_, PyAny>,
) -> PyResult<(Vec<Demonstration>, Vec<String>)> {
    let mut out = Vec::new();
    let mut names: Option<Vec<String>> = None;
    for (i, item) in demos
        .try_iter()
        .map_err(|_| PyTypeError::new_err("demos: expected a sequence of tpgp.Demonstration"))?
        .enumerate()
    {
        let item = item?;
        let demo = item.cast::<PyDemonstration>().map_err(|_| {
            let got = item.get_type().name().map(|n| n.to_string()).unwrap_or_default();
            PyTypeError::new_err(format!("demos[{i}]: expected a tpgp.Demonstration, got {got}"))
        })?;
        let demo = demo.get();
        match &names {
            None => {
                names = Some(demo.frame_names.clone());
                out.push(demo.demo.clone());
            }
            Some(first) if *first == demo.frame_names => out.push(demo.demo.clone()),
            Some(first) => {
                let frames =
                    convert::order_by_name(&demo.frame_names, demo.demo.frames().to_vec(), first)
                        .map_err(|msg| {
                        PyValueError::new_err(format!("demos[{i}]: {msg} (as in demos[0])"))
                    })?;
                out.push(reframed(py, &demo.demo, frames)?);
            }
        }
    }
    Ok((out, names.unwrap_or_default()))
}

fn reframed(
    py: Python<'_>,
    d: &Demonstration,
    frames: Vec<tpgp_core::geometry::Pose>,
) -> PyResult<Demonstration> {
    let mut demo = Demonstration::new(d.dim(), d.times().to_vec(), d.positions().to_vec(), frames)
        .or_raise(py)?;
    if let Some(o) = d.orientations() {
        demo = demo.with_orientations(o.to_vec()).or_raise(py)?;
    }
    if let Some(g) = d.gripper() {
        demo = demo.with_gripper(g.to_vec()).or_raise(py)?;
    }
    Ok(demo)
}

/// Train a TPGP model from demonstrations (paper Fig. 2: alignment, local GPs, relevance),
/// or with ``method="tpgmm"`` the TP-GMM baseline.
///
/// Parameters
/// ----------
/// demos : sequence of Demonstration
///     All with the same dimension and frames. Frames are matched by name; the first
///     demonstration's frame order becomes the model's.
/// config : TrainConfig or dict, optional
///     Training settings; a dict holds the same fields as :class:`TrainConfig`. With
///     ``method="tpgmm"`` a dict of TP-GMM settings: ``components`` (12), ``reg``,
///     ``max_iter``, ``tol``, ``init`` (``"time_bins"`` or ``"k_means"``), ``seed``,
///     ``control_cost``, ``steps`` (points per trajectory; default the demonstrations' mean
///     length), ``start_frame``, ``track_velocity`` and ``reproduction`` (``"lqr"`` or
///     ``"gmr"``), as in ``tpgp train --method tpgmm --config``.
/// seed : int, optional
///     Seed of every random choice (overrides ``config.seed``, which defaults to 0); the same
///     inputs and seed give the same model.
/// method : {"tpgp", "tpgmm"}, default "tpgp"
///     ``"tpgmm"`` fits the TP-GMM baseline (GMR tracked by an LQR) and returns a
///     :class:`TpGmmModel`: it reached the goals of every held-out configuration of the
///     synthetic two- and three-frame tasks, but plans the whole trajectory for fixed frames
///     (no per-step policy, no relevance weights).
/// select : bool, default False
///     Choose the configuration by leave-demonstrations-out validation on ``demos``, as
///     ``tpgp train`` does unless given ``--no-select``: the paper's split and the additions
///     to the paper on or off, and the rollout gains, each candidate trained on two thirds of
///     the demonstrations and rolled out from the others' starts (needs 3 or more; 12 such
///     trainings, 7-8 times one training's time on data/three_frame with 2 cores). The model
///     is trained with the winner; its ``provenance`` holds the validation table
///     (``"validation"``) and the configuration chosen (``"config"``). A ``config`` with its
///     own search (a dict with ``"tune"``) keeps it. Only with ``method="tpgp"``.
///
/// Returns
/// -------
/// Model or TpGmmModel
///
/// The GIL is released while training.
#[pyfunction]
#[pyo3(name = "train", signature = (demos, config=None, seed=None, method="tpgp", select=false))]
pub fn py_train<'py>(
    py: Python<'py>,
    demos: &Bound<'py, PyAny>,
    config: Option<&Bound<'py, PyAny>>,
    seed: Option<u64>,
    method: &str,
    select: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let (demos, names) = collect_demos(py, demos)?;
    match method {
        "tpgp" => {
            Ok(Bound::new(py, train_tpgp(py, demos, names, config, seed, select)?)?.into_any())
        }
        "tpgmm" if select => Err(PyValueError::new_err(
            "select: the validation search is for method='tpgp'; TP-GMM has no candidates",
        )),
        "tpgmm" => {
            Ok(Bound::new(py, crate::tpgmm::train(py, demos, names, config, seed)?)?.into_any())
        }
        other => Err(PyValueError::new_err(format!(
            "method: expected 'tpgp' or 'tpgmm', got {}",
            convert::py_str(other)
        ))),
    }
}

/// A `config` argument: a `TrainConfig`, a dict of its fields, or None (`Ok(None)`).
fn given_config(
    py: Python<'_>,
    config: Option<&Bound<'_, PyAny>>,
) -> PyResult<Option<TunedConfig>> {
    let Some(c) = config.filter(|c| !c.is_none()) else { return Ok(None) };
    if let Ok(tc) = c.cast::<PyTrainConfig>() {
        return Ok(Some(tc.get().config.clone()));
    }
    let dict = c.cast::<PyDict>().map_err(|_| {
        PyTypeError::new_err("config: expected a tpgp.TrainConfig or a dict of its fields")
    })?;
    config_with(py, &TunedConfig::default(), Some(dict)).map(Some)
}

fn train_tpgp(
    py: Python<'_>,
    demos: Vec<Demonstration>,
    names: Vec<String>,
    config: Option<&Bound<'_, PyAny>>,
    seed: Option<u64>,
    select: bool,
) -> PyResult<PyModel> {
    let mut config = given_config(py, config)?.unwrap_or_default();
    if let Some(seed) = seed {
        config.train.seed = seed;
    }
    if select && config.tune.is_none() {
        config.tune = Some(TuneConfig::selection());
    }
    let (mut model, report, validation) =
        py.detach(|| train_tuned(&demos, &names, &config, &mut |_| {})).or_raise(py)?;
    // As `tpgp train` records it: the configuration the model was trained with, which trains
    // it again without the search.
    let trained_with = match &validation {
        Some(v) => TunedConfig::from(v.config(&config.train)),
        None => config,
    };
    let trained_with =
        serde_json::to_value(&trained_with).map_err(|e| tpgp_error(py, format!("config: {e}")))?;
    let mut provenance = Provenance::new(trained_with);
    provenance.validation = validation;
    model.provenance = Some(Box::new(provenance));
    Ok(PyModel { model: Arc::new(model), report: Some(report) })
}

// `Model.add`'s default `warm_iter` is the core's.
const _: () = assert!(tpgp_core::train::WARM_MAX_ITER == 30);

/// Load a model file written by ``save`` or by ``tpgp train``: a :class:`Model`, or a
/// :class:`TpGmmModel` for a file of ``method="tpgmm"`` (``tpgp train --method tpgmm``).
///
/// Raises TpgpFileNotFoundError (a FileNotFoundError) when the file does not exist,
/// TpgpIOError (an OSError) when it cannot be read, and TpgpError for a corrupt, truncated or
/// newer-version file.
#[pyfunction]
#[pyo3(name = "load")]
pub fn py_load(py: Python<'_>, path: PathBuf) -> PyResult<Bound<'_, PyAny>> {
    let model = py.detach(|| AnyModel::load(&path)).or_raise(py)?;
    match model {
        AnyModel::Tpgp(m) => {
            Ok(Bound::new(py, PyModel { model: Arc::new(m), report: None })?.into_any())
        }
        AnyModel::TpGmm(m) => {
            Ok(Bound::new(py, crate::tpgmm::PyTpGmmModel { model: Arc::new(m) })?.into_any())
        }
    }
}

/// Parse model file contents (the unpickler of :class:`Model`).
#[pyfunction]
#[pyo3(name = "_model_from_json")]
pub fn model_from_json(py: Python<'_>, text: &str) -> PyResult<PyModel> {
    let model = Model::from_json(text, std::path::Path::new("<model text>")).or_raise(py)?;
    Ok(PyModel { model: Arc::new(model), report: None })
}

/// A trained TPGP model: the local policies, the relevance classifier and the rollout gains.
///
/// Get one from :func:`train` or :func:`load`. The file format is the CLI's, so models move
/// freely between ``tpgp`` and Python.
#[pyclass(module = "tpgp", name = "Model", frozen)]
pub struct PyModel {
    pub model: Arc<Model>,
    report: Option<TrainReport>,
}

#[pymethods]
impl PyModel {
    /// Load a TPGP model file (:func:`tpgp.load` reads TP-GMM files too).
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<PyModel> {
        let model = py.detach(|| Model::load(&path)).or_raise(py)?;
        Ok(PyModel { model: Arc::new(model), report: None })
    }

    /// ``"tpgp"`` (``"tpgmm"`` for a :class:`TpGmmModel`).
    #[getter]
    fn method(&self) -> &'static str {
        "tpgp"
    }

    /// The model file's contents as a JSON string (what :meth:`save` writes).
    fn to_json(&self) -> String {
        self.model.to_json()
    }

    /// Parse model file contents (as written by :meth:`save` or :meth:`to_json`).
    #[staticmethod]
    fn from_json(py: Python<'_>, text: &str) -> PyResult<PyModel> {
        model_from_json(py, text)
    }

    /// Pickling goes through the model file format (so copies and multiprocessing work).
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        let rebuild = py.import("tpgp._tpgp")?.getattr("_model_from_json")?;
        Ok((rebuild, (self.model.to_json(),)))
    }

    /// Write the model to ``path`` in the CLI's versioned format.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let model = Arc::clone(&self.model);
        py.detach(move || model.save(&path, &[])).or_raise(py)
    }

    /// Spatial dimension (2 or 3).
    #[getter]
    fn dim(&self) -> usize {
        self.model.dim
    }

    /// Names of the task frames, in the order poses are given as a sequence.
    #[getter]
    fn frame_names(&self) -> Vec<String> {
        self.model.frame_names.clone()
    }

    /// Default step cap of :meth:`rollout`.
    #[getter]
    fn max_steps(&self) -> usize {
        self.model.max_steps
    }

    /// What happened in training (None for a loaded model): a dict with ``stages`` (list of
    /// ``(stage, seconds)``), ``demos``, ``samples``, ``bound_per_frame`` (collapsed bound per
    /// training point of each local GP) and ``unvisited_frames`` (frames no demonstration
    /// visits).
    #[getter]
    fn train_report<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(r) = &self.report else { return Ok(None) };
        let d = PyDict::new(py);
        d.set_item("stages", r.stages.clone())?;
        d.set_item("demos", r.demos)?;
        d.set_item("samples", r.samples)?;
        d.set_item("bound_per_frame", r.bound_per_frame.clone())?;
        d.set_item("unvisited_frames", r.unvisited_frames.clone())?;
        Ok(Some(d))
    }

    /// Number of training samples behind the local policies.
    #[getter]
    fn train_points(&self) -> usize {
        self.model.train_points()
    }

    /// Generate a trajectory (paper eq. 19): start at ``start`` with phi = 0 and step with
    /// fixed ``frames`` until phi >= 1 or ``max_steps`` steps.
    ///
    /// Parameters
    /// ----------
    /// start : array_like, shape (dim,)
    /// frames : dict[str, array_like] or array_like, shape (m, 3) or (m, 7)
    ///     The frame poses: a dict naming exactly the model's frames, or one pose per frame
    ///     in ``frame_names`` order.
    /// max_steps : int, optional
    ///     Step cap; default the model's ``max_steps``.
    /// settle : int, optional
    ///     After phi reaches 1, keep stepping with phi held at 1 for at most this many steps,
    ///     until a step is shorter than ``settle_tolerance`` (a rollout that arrives late then
    ///     still converges). Default: no settle phase.
    /// settle_tolerance : float, default 1e-3
    ///     Step length (world units per phi-grid step) that ends the settle phase.
    /// rate : float, optional
    ///     Control rate in Hz (default: the demonstrations' rate); the skill lasts as long at
    ///     any rate, with ``rate * duration`` rows.
    ///
    /// Returns
    /// -------
    /// Rollout
    ///     Row ``i`` is the state before step ``i``: row 0 is the start, the last row where the
    ///     rollout stopped.
    ///
    /// The GIL is released while rolling out.
    #[pyo3(signature = (start, frames, max_steps=None, settle=None, settle_tolerance=1e-3, rate=None))]
    #[allow(clippy::too_many_arguments)]
    fn rollout(
        &self,
        py: Python<'_>,
        start: &Bound<'_, PyAny>,
        frames: &Bound<'_, PyAny>,
        max_steps: Option<usize>,
        settle: Option<usize>,
        settle_tolerance: f64,
        rate: Option<f64>,
    ) -> PyResult<PyRollout> {
        let dim = self.model.dim;
        let start = convert::point(start, "start", dim)?;
        let frames = convert::model_frames(py, frames, "frames", dim, &self.model.frame_names)?;
        let options = rollout_options(max_steps, settle, settle_tolerance, rate, &self.model)?;
        let model = Arc::clone(&self.model);
        let traj = py.detach(move || rollout(&model, &start, &frames, &options)).or_raise(py)?;
        PyRollout::new(py, dim, &self.model.frame_names, &traj)
    }

    /// Many rollouts at once: one per row of ``starts``, each with its own frames or all
    /// with the same, as :meth:`rollout` does them one by one.
    ///
    /// Parameters
    /// ----------
    /// starts : array_like, shape (n, dim)
    /// frames : frames for all (as :meth:`rollout` takes them), or one frames argument per
    ///     start: a sequence of ``n`` dicts or arrays, or an array of shape ``(n, m, 3)`` /
    ///     ``(n, m, 7)``.
    /// max_steps, settle, settle_tolerance, rate
    ///     As for :meth:`rollout`, the same for every rollout.
    ///
    /// Returns
    /// -------
    /// list of Rollout
    ///     In the order of ``starts``.
    ///
    /// The GIL is released while rolling out (all rollouts in one release).
    #[pyo3(signature = (starts, frames, max_steps=None, settle=None, settle_tolerance=1e-3, rate=None))]
    #[allow(clippy::too_many_arguments)]
    fn rollout_batch(
        &self,
        py: Python<'_>,
        starts: &Bound<'_, PyAny>,
        frames: &Bound<'_, PyAny>,
        max_steps: Option<usize>,
        settle: Option<usize>,
        settle_tolerance: f64,
        rate: Option<f64>,
    ) -> PyResult<Vec<PyRollout>> {
        let starts = batch::starts(starts, self.model.dim)?;
        let frames = batch::frames_per_start(py, frames, starts.len(), &self.model)?;
        let options = rollout_options(max_steps, settle, settle_tolerance, rate, &self.model)?;
        let model = Arc::clone(&self.model);
        let trajs = py
            .detach(move || {
                starts
                    .iter()
                    .zip(&frames)
                    .enumerate()
                    .map(|(i, (s, f))| rollout(&model, s, f, &options).map_err(|e| (i, e)))
                    .collect::<Result<Vec<_>, _>>()
            })
            .map_err(|(i, e)| {
                tpgp_error(py, format!("starts[{i}]: {}", tpgp_core::error_message(&e)))
            })?;
        trajs
            .iter()
            .map(|t| PyRollout::new(py, self.model.dim, &self.model.frame_names, t))
            .collect()
    }

    /// Query one frame's local GP, scikit-learn style: its predicted displacement per
    /// phi-grid step (frame coordinates, the explicit mean function included) at frame-local
    /// positions ``x`` and progress ``phi``, and optionally its predictive standard deviation
    /// (the square root of the variance the step weighs frames by).
    ///
    /// Parameters
    /// ----------
    /// frame : str or int
    ///     A name in ``frame_names`` or its index.
    /// x : array_like, shape (n, dim)
    ///     Positions in the frame's coordinates.
    /// phi : float or array_like, shape (n,)
    /// return_std : bool, default False
    ///
    /// Returns
    /// -------
    /// mean : ndarray, shape (n, dim)
    /// std : ndarray, shape (n,)
    ///     Only with ``return_std=True``.
    #[pyo3(signature = (frame, x, phi, return_std=false))]
    fn predict<'py>(
        &self,
        py: Python<'py>,
        frame: &Bound<'py, PyAny>,
        x: &Bound<'py, PyAny>,
        phi: &Bound<'py, PyAny>,
        return_std: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let m = &self.model;
        let f = batch::frame_index(frame, &m.frame_names)?;
        let (_, x) = convert::points(x, "x", Some(m.dim))?;
        let phi = batch::phis(phi, x.len())?;
        let (means, vars) = batch::predict(m, f, &x, &phi);
        batch::predict_out(py, m.dim, means, &vars, return_std)
    }

    /// Where the model came from (None for a model trained before it was recorded): a dict
    /// with ``tpgp_version``, ``config`` (the training configuration) and ``sources`` (for
    /// ``tpgp train``: each recording's files with sizes and SHA-256, topics, frame ids,
    /// samples and duration; empty for a model trained in Python).
    #[getter]
    fn provenance<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        let Some(p) = &self.model.provenance else { return Ok(None) };
        let value =
            serde_json::to_value(p).map_err(|e| tpgp_error(py, format!("provenance: {e}")))?;
        json::to_py(py, &value).map(Some)
    }

    /// Add demonstrations to this model without training from scratch (``tpgp train
    /// --from``): the model's kept training demonstrations and ``demos`` are re-aligned, and
    /// every local GP starts from this model's (hyperparameters and inducing inputs, a share
    /// of them re-placed for the new data) for ``warm_iter`` optimiser iterations.
    ///
    /// Parameters
    /// ----------
    /// demos : sequence of Demonstration
    ///     With this model's dimension and frames (matched by name).
    /// config : TrainConfig or dict, optional
    ///     Training settings; default the configuration recorded in the model.
    /// warm_iter : int, default 30
    ///     Optimiser iterations of each local GP's warm start.
    ///
    /// Returns
    /// -------
    /// Model
    ///     A new model trained on both; this one is unchanged.
    ///
    /// The GIL is released while training.
    // A literal, so that the signature Python shows has the value (checked below).
    #[pyo3(signature = (demos, config=None, warm_iter=30))]
    fn add(
        &self,
        py: Python<'_>,
        demos: &Bound<'_, PyAny>,
        config: Option<&Bound<'_, PyAny>>,
        warm_iter: usize,
    ) -> PyResult<PyModel> {
        let (demos, names) = collect_demos(py, demos)?;
        let frames = &self.model.frame_names;
        let demos = if names == *frames {
            demos
        } else {
            let mut ordered = Vec::with_capacity(demos.len());
            for (i, d) in demos.iter().enumerate() {
                let poses =
                    convert::order_by_name(&names, d.frames().to_vec(), frames).map_err(|msg| {
                        PyValueError::new_err(format!("demos[{i}]: {msg} (as in the model)"))
                    })?;
                ordered.push(reframed(py, d, poses)?);
            }
            ordered
        };
        let recorded = self.model.provenance.as_ref().map(|p| p.config.clone());
        let config = match (given_config(py, config)?, recorded) {
            (Some(c), _) => c,
            (None, Some(value)) => serde_json::from_value::<TunedConfig>(value).map_err(|e| {
                tpgp_error(py, format!("the model's recorded configuration: {e}; pass config="))
            })?,
            (None, None) => {
                return Err(tpgp_error(
                    py,
                    "the model records no training configuration; pass config=",
                ));
            }
        };
        let (mut model, report) = py
            .detach(|| {
                add_demonstrations(&self.model, &demos, &config.train, warm_iter, &mut |_| {})
            })
            .or_raise(py)?;
        let config =
            serde_json::to_value(&config).map_err(|e| tpgp_error(py, format!("config: {e}")))?;
        // The old model's recordings stay its sources (the new demonstrations come from arrays).
        let mut provenance = Provenance::new(config);
        if let Some(old) = &self.model.provenance {
            (provenance.sources, provenance.validation) =
                (old.sources.clone(), old.validation.clone());
        }
        model.provenance = Some(Box::new(provenance));
        Ok(PyModel { model: Arc::new(model), report: Some(report) })
    }

    /// A :class:`Policy` for stepping this model in a control loop called ``rate`` times a
    /// second (default: the demonstrations' rate, ``1 / timing.sample_period``): every rate of
    /// the step scales with the period, so the skill lasts as long as demonstrated.
    #[pyo3(signature = (rate=None))]
    fn policy(&self, py: Python<'_>, rate: Option<f64>) -> PyResult<PyPolicy> {
        let period = crate::policy::period(rate, &self.model)?;
        PyPolicy::new(py, Arc::clone(&self.model), period)
    }

    fn __repr__(&self) -> String {
        format!(
            "Model(dim={}, frames={}, train_points={})",
            self.model.dim,
            convert::py_list(&self.model.frame_names),
            self.model.train_points()
        )
    }
}

/// Step options of :meth:`Model.rollout` and :meth:`Model.rollout_batch`.
fn rollout_options(
    max_steps: Option<usize>,
    settle: Option<usize>,
    settle_tolerance: f64,
    rate: Option<f64>,
    model: &Model,
) -> PyResult<RolloutOptions> {
    if !(settle_tolerance.is_finite() && settle_tolerance >= 0.0) {
        return Err(crate::errors::value_error(
            "settle_tolerance",
            "a finite length >= 0",
            &settle_tolerance.to_string(),
        ));
    }
    let settle = settle.map(|max_steps| Settle { tolerance: settle_tolerance, max_steps });
    let period = Some(crate::policy::period(rate, model)?);
    Ok(RolloutOptions { max_steps, settle, period })
}

/// A generated trajectory: row ``i`` is the state before step ``i`` (row 0 the start, the last
/// row where the rollout stopped); ``alpha`` and ``variance`` are evaluated at each row. A
/// :class:`TpGmmModel`'s rollout has no relevance weights or variances: ``alpha`` and
/// ``variance`` then have no columns.
#[pyclass(module = "tpgp", name = "Rollout", frozen)]
pub struct PyRollout {
    positions: Py<PyArray2<f64>>,
    phi: Py<PyArray1<f64>>,
    alpha: Py<PyArray2<f64>>,
    variance: Py<PyArray2<f64>>,
    gripper: Option<Py<PyArray1<f64>>>,
    orientations: Option<Py<PyArray2<f64>>>,
    frame_names: Vec<String>,
    rows: usize,
}

impl PyRollout {
    /// A rollout of `t`; one without relevance weights (a TP-GMM's) gets `(S, 0)` arrays.
    pub fn new(
        py: Python<'_>,
        dim: usize,
        frame_names: &[String],
        t: &Trajectory,
    ) -> PyResult<Self> {
        let m = frame_names.len();
        let rows = t.positions.len();
        let per_frame = |v: &[Vec<f64>]| -> PyResult<Py<PyArray2<f64>>> {
            if v.is_empty() {
                Ok(PyArray2::zeros(py, [rows, 0], false).unbind())
            } else {
                Ok(convert::rows_out(py, m, v)?.unbind())
            }
        };
        Ok(Self {
            positions: convert::points_out(py, dim, &t.positions)?.unbind(),
            phi: PyArray1::from_slice(py, &t.phi).unbind(),
            alpha: per_frame(&t.alpha)?,
            variance: per_frame(&t.variance)?,
            gripper: t.gripper.as_ref().map(|g| PyArray1::from_slice(py, g).unbind()),
            orientations: t
                .orientations
                .as_ref()
                .map(|q| convert::quaternions_out(py, q).map(Bound::unbind))
                .transpose()?,
            frame_names: frame_names.to_vec(),
            rows: t.positions.len(),
        })
    }
}

#[pymethods]
impl PyRollout {
    /// World-frame positions, shape (S, dim).
    #[getter]
    fn positions(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.positions.clone_ref(py)
    }
    /// Progress phi per step, shape (S,).
    #[getter]
    fn phi(&self, py: Python<'_>) -> Py<PyArray1<f64>> {
        self.phi.clone_ref(py)
    }
    /// Relevance of each frame per step, shape (S, m); (S, 0) for a TP-GMM.
    #[getter]
    fn alpha(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.alpha.clone_ref(py)
    }
    /// Predictive variance of each frame's local policy per step, shape (S, m); (S, 0) for a
    /// TP-GMM.
    #[getter]
    fn variance(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.variance.clone_ref(py)
    }
    /// Gripper value per step, shape (S,), when the model has a gripper channel.
    #[getter]
    fn gripper(&self, py: Python<'_>) -> Option<Py<PyArray1<f64>>> {
        self.gripper.as_ref().map(|g| g.clone_ref(py))
    }
    /// Orientation ``[qx, qy, qz, qw]`` per step, shape (S, 4), when the model has them.
    #[getter]
    fn orientations(&self, py: Python<'_>) -> Option<Py<PyArray2<f64>>> {
        self.orientations.as_ref().map(|q| q.clone_ref(py))
    }
    /// Names of the frames, the columns of ``alpha`` and ``variance``.
    #[getter]
    fn frame_names(&self) -> Vec<String> {
        self.frame_names.clone()
    }
    /// Number of steps taken (one less than the rows: the last row is where it stopped).
    #[getter]
    fn steps(&self) -> usize {
        self.rows.saturating_sub(1)
    }
    /// Number of rows (states), ``steps + 1``.
    fn __len__(&self) -> usize {
        self.rows
    }
    fn __repr__(&self) -> String {
        format!("Rollout(steps={}, frames={})", self.steps(), convert::py_list(&self.frame_names))
    }
}
