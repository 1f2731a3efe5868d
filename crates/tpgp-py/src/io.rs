//! `tpgp.read_demonstrations`: demonstrations from MCAP files and rosbag2 directories.

use std::path::PathBuf;

use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use tpgp_core::mcap::{ReadLimits, ReadOptions, read_demonstrations};

use crate::demo::PyDemonstration;
use crate::errors::IntoPyResult;

/// One path or a sequence of them.
fn paths(obj: &Bound<'_, PyAny>) -> PyResult<Vec<PathBuf>> {
    if let Ok(p) = obj.extract::<PathBuf>() {
        return Ok(vec![p]);
    }
    obj.try_iter()
        .and_then(|it| it.map(|p| p?.extract::<PathBuf>()).collect::<PyResult<Vec<_>>>())
        .map_err(|_| {
            PyTypeError::new_err(
                "paths: expected a path or a sequence of paths (str or os.PathLike)",
            )
        })
}

/// Read demonstrations: one per ``.mcap`` file or rosbag2 directory.
///
/// Parameters
/// ----------
/// paths : str, os.PathLike or sequence of them
/// pose_topic : str, optional
///     Topic of the trajectory (``geometry_msgs/msg/PoseStamped`` or ``foxglove.PoseInFrame``);
///     default: the only pose topic in the file.
/// frames : sequence of str, optional
///     Task frames to use (``child_frame_id`` of the transforms), in this order; default: all.
/// dim : int, optional
///     2 or 3; default: inferred from the data.
/// max_samples, max_messages, max_record_bytes : int, optional
///     Guards against huge or hostile recordings, as the CLI's ``--max-samples``,
///     ``--max-messages`` and ``--max-record-bytes`` (same defaults): most trajectory samples
///     in one demonstration, most messages decoded from one recording, largest MCAP record.
///
/// Returns
/// -------
/// list of Demonstration
///     Each with ``frame_names`` set from the recording.
///
/// The GIL is released while reading.
#[pyfunction]
#[pyo3(
    name = "read_demonstrations",
    signature = (
        paths,
        pose_topic=None,
        frames=None,
        dim=None,
        *,
        max_samples=ReadLimits::DEFAULT_MAX_SAMPLES,
        max_messages=ReadLimits::DEFAULT_MAX_MESSAGES,
        max_record_bytes=ReadLimits::DEFAULT_MAX_RECORD_BYTES
    )
)]
#[allow(clippy::too_many_arguments)] // the Python signature: keyword arguments with defaults
pub fn py_read_demonstrations(
    py: Python<'_>,
    paths: &Bound<'_, PyAny>,
    pose_topic: Option<String>,
    frames: Option<Vec<String>>,
    dim: Option<usize>,
    max_samples: usize,
    max_messages: usize,
    max_record_bytes: usize,
) -> PyResult<Vec<PyDemonstration>> {
    let inputs = self::paths(paths)?;
    let limits = ReadLimits { max_samples, max_messages, max_record_bytes };
    let options = ReadOptions { pose_topic, frames, dim, limits };
    let recordings = py.detach(|| read_demonstrations(&inputs, &options)).or_raise(py)?;
    Ok(recordings
        .into_iter()
        .map(|r| PyDemonstration { demo: r.demo, frame_names: r.frame_names })
        .collect())
}
