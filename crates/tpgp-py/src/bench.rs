//! Hidden timing helpers for `examples/python/bench_overhead.py`: the same core calls as
//! `Policy.step` and `Model.rollout`, timed in a Rust loop, so the Python binding's overhead
//! is measured against the Rust cost on the same model and inputs.

use std::hint::black_box;
use std::sync::Arc;
use std::time::Instant;

use pyo3::prelude::*;
use tpgp_core::policy::StepInput;
use tpgp_core::rollout::{RolloutOptions, Settle, rollout};

use crate::convert;
use crate::errors::IntoPyResult;
use crate::model::PyModel;
use crate::policy::PyPolicy;

/// Seconds per call of the core `Policy::step`, over `calls` calls at a fixed input.
#[pyfunction]
#[pyo3(name = "_bench_step", signature = (policy, position, frames, calls, phi=0.5))]
pub fn bench_step(
    py: Python<'_>,
    policy: &Bound<'_, PyPolicy>,
    position: &Bound<'_, PyAny>,
    frames: &Bound<'_, PyAny>,
    calls: usize,
    phi: f64,
) -> PyResult<f64> {
    let mut guard = policy.borrow_mut();
    let p = &mut *guard;
    let dim = p.model.dim;
    let position = convert::point(position, "position", dim)?;
    let frames = convert::model_frames(py, frames, "frames", dim, &p.model.frame_names)?;
    let input = StepInput { position, frames: &frames, phi };
    let start = Instant::now();
    for _ in 0..calls {
        p.policy.step(&mut p.workspace, black_box(&input), &mut p.output).or_raise(py)?;
        black_box(&p.output);
    }
    Ok(start.elapsed().as_secs_f64() / calls.max(1) as f64)
}

/// Seconds per core `rollout` (no conversion to Python), over `repeats` rollouts.
#[pyfunction]
#[pyo3(name = "_bench_rollout", signature = (model, start, frames, max_steps=None, settle=None, settle_tolerance=1e-3, repeats=1))]
#[allow(clippy::too_many_arguments)] // mirrors Model.rollout's keywords
pub fn bench_rollout(
    py: Python<'_>,
    model: &Bound<'_, PyModel>,
    start: &Bound<'_, PyAny>,
    frames: &Bound<'_, PyAny>,
    max_steps: Option<usize>,
    settle: Option<usize>,
    settle_tolerance: f64,
    repeats: usize,
) -> PyResult<f64> {
    let model = Arc::clone(&model.get().model);
    let dim = model.dim;
    let start = convert::point(start, "start", dim)?;
    let frames = convert::model_frames(py, frames, "frames", dim, &model.frame_names)?;
    let settle = settle.map(|max_steps| Settle { tolerance: settle_tolerance, max_steps });
    let options = RolloutOptions { max_steps, settle, period: None };
    let t0 = Instant::now();
    for _ in 0..repeats {
        black_box(rollout(&model, &start, &frames, &options).or_raise(py)?);
    }
    Ok(t0.elapsed().as_secs_f64() / repeats.max(1) as f64)
}
