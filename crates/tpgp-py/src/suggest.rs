//! `tpgp.suggest`: frame configurations to demonstrate next (core `suggest`).

use nalgebra::Vector3;
use numpy::PyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use tpgp_core::suggest::{Around, FrameBounds, FrameBox, SuggestConfig, suggest as core_suggest};

use crate::convert::{self, py_list};
use crate::demo::PyDemonstration;
use crate::errors::IntoPyResult;
use crate::model::PyModel;

/// Frame configurations where ``model`` is least reliable, to demonstrate next.
///
/// Draws ``candidates`` configurations (a pose per frame) from the range of the demonstrated
/// frame poses, or from ``box``, or near ``around``; rolls the model out for each from the
/// start and scores it: the mean over the rollout of the predictive variance relative to the
/// prior (0 at the data, 1 with none), plus 1 and the excess distance in data scales (at most
/// 1) for each goal the rollout misses. Returns the ``n`` highest scores, no two within
/// ``min_separation`` of the searched region.
///
/// Parameters
/// ----------
/// model : Model
///     A model that keeps its training demonstrations (any trained by this version), or give
///     ``box`` for every frame and ``start``.
/// n : int
///     Suggestions to return.
/// candidates : int
///     Configurations drawn and rolled out.
/// seed : int
/// around : Demonstration or frames, optional
///     Search near this configuration: a :class:`Demonstration` (its frames; its first
///     position is the start) or frames as :meth:`Model.rollout` takes them.
/// box : dict, optional
///     ``name -> [xmin, xmax, ymin, ymax(, yawmin, yawmax)]`` (2D) or ``[xmin, xmax, ymin,
///     ymax, zmin, zmax(, yawmin, yawmax)]`` (3D; yaw about z turns the first demonstrated
///     rotation); frames left out keep their demonstrated range.
/// start : array_like, optional
///     Start position (default: ``around``'s, else the demonstrations' mean start).
/// radius : float
///     With ``around``, half the neighbourhood's width as a share of the region (0..1).
/// min_separation : float
///     Least distance between two suggestions as a share of the region on some axis (0..1).
///
/// Returns
/// -------
/// list of dict
///     Least reliable first: ``rank``, ``score`` (``total``, ``variance``,
///     ``out_of_distribution``, ``goals_missed``, ``goals``, ``miss_distance``, ``steps``,
///     ``finished``), ``frames`` (name -> pose array), ``start``.
///
/// The GIL is released while rolling out.
#[pyfunction]
#[pyo3(signature = (model, n=5, candidates=256, seed=0, around=None, r#box=None, start=None, radius=0.25, min_separation=0.1))]
#[allow(clippy::too_many_arguments)]
pub fn suggest<'py>(
    py: Python<'py>,
    model: &PyModel,
    n: usize,
    candidates: usize,
    seed: u64,
    around: Option<&Bound<'py, PyAny>>,
    r#box: Option<&Bound<'py, PyDict>>,
    start: Option<&Bound<'py, PyAny>>,
    radius: f64,
    min_separation: f64,
) -> PyResult<Bound<'py, PyList>> {
    let m = &model.model;
    let dim = m.dim;
    let start = start.map(|s| convert::point(s, "start", dim)).transpose()?;
    let around = match around {
        None => None,
        Some(obj) => Some(match obj.cast::<PyDemonstration>() {
            Ok(d) => {
                let d = d.borrow();
                let first = d.demo.positions().first().copied().unwrap_or_else(Vector3::zeros);
                Around { start: start.unwrap_or(first), frames: d.demo.frames().to_vec() }
            }
            Err(_) => {
                let frames = convert::model_frames(py, obj, "around", dim, &m.frame_names)?;
                let Some(s) = start.or_else(|| mean_start(m)) else {
                    return Err(PyValueError::new_err(
                        "start: the model keeps no demonstrations; give start= with around=",
                    ));
                };
                Around { start: s, frames }
            }
        }),
    };
    let bounds = r#box.map(|b| bounds(m, b)).transpose()?;
    let config =
        SuggestConfig { n, candidates, seed, bounds, around, start, radius, min_separation };
    let model_arc = std::sync::Arc::clone(m);
    let found = py.detach(move || core_suggest(&model_arc, &config)).or_raise(py)?;
    let out = PyList::empty(py);
    for s in &found.suggestions {
        let d = PyDict::new(py);
        d.set_item("rank", s.rank)?;
        let sc = PyDict::new(py);
        sc.set_item("total", s.score.total)?;
        sc.set_item("variance", s.score.variance)?;
        sc.set_item("out_of_distribution", s.score.out_of_distribution)?;
        sc.set_item("goals_missed", s.score.goals_missed)?;
        sc.set_item("goals", s.score.goals)?;
        sc.set_item("miss_distance", s.score.miss_distance)?;
        sc.set_item("steps", s.score.steps)?;
        sc.set_item("finished", s.score.finished)?;
        d.set_item("score", sc)?;
        let frames = PyDict::new(py);
        for (name, pose) in m.frame_names.iter().zip(&s.frames) {
            frames.set_item(name, PyArray1::from_vec(py, pose.to_vec(dim)))?;
        }
        d.set_item("frames", frames)?;
        d.set_item("start", PyArray1::from_vec(py, found.start.as_slice()[..dim].to_vec()))?;
        out.append(d)?;
    }
    Ok(out)
}

fn mean_start(m: &tpgp_core::model::Model) -> Option<Vector3<f64>> {
    let demos = m.demonstrations.as_deref().filter(|d| !d.is_empty())?;
    Some(tpgp_core::suggest::mean_start(demos))
}

/// `box=` as bounds: given frames' boxes, the others' demonstrated ranges.
fn bounds(m: &tpgp_core::model::Model, given: &Bound<'_, PyDict>) -> PyResult<FrameBounds> {
    let names = &m.frame_names;
    let demonstrated = FrameBounds::of_model(m).or_raise(given.py())?;
    let mut frames: Vec<Option<FrameBox>> = vec![None; names.len()];
    for (key, value) in given.iter() {
        let name: String = key.extract().map_err(|_| {
            PyValueError::new_err(format!("box: keys must be frame names, got {key}"))
        })?;
        let Some(i) = names.iter().position(|n| n == &name) else {
            return Err(PyValueError::new_err(format!(
                "box: the model has no frame '{name}'; its frames are {}",
                py_list(names)
            )));
        };
        let values = convert::vector(&value, &format!("box['{name}']"), None)?;
        let shown = demonstrated.as_ref().and_then(|d| d.frames.get(i));
        let b = FrameBox::from_ranges(m.dim, i, &values, shown)
            .map_err(|e| PyValueError::new_err(format!("box['{name}']: {e}")))?;
        frames[i] = Some(b);
    }
    FrameBounds::filled(frames, demonstrated.as_ref()).map_err(|i| {
        PyValueError::new_err(format!(
            "box: '{}' is missing; the model keeps no demonstrations to take its range from, so \
             box= must give every frame",
            names[i]
        ))
    })
}
