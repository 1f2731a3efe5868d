//! `tpgp.read_demonstrations`: demonstrations from MCAP files and rosbag2 directories.

use std::path::PathBuf;

use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use tpgp_core::mcap::{ReadLimits, ReadOptions, read_demonstrations, read_scene};

use crate::demo::PyDemonstration;
use crate::errors::{IntoPyResult, python_names};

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
/// pose_frame : str, optional
///     Take the trajectory from this TF frame (e.g. the end effector) instead of a pose topic.
/// gripper_topic : str, optional
///     Topic of the gripper (``std_msgs/msg/Float64``, ``Float32``, ``Bool`` or
///     ``sensor_msgs/msg/JointState``); default ``/gripper`` when present.
/// gripper_joint : str, optional
///     The joint of a JointState gripper topic.
/// max_samples, max_messages, max_record_bytes, max_message_entries, max_entries, max_decoded_bytes : int, optional
///     Caps on what one recording may hold or decode to (the CLI's ``--max-...`` options,
///     same defaults); a recording over one raises ``TpgpError`` naming it.
/// check_crcs : bool, default True
///     Check MCAP chunk and data-section CRCs.
///
/// What the reader noticed (dropped samples, moving frames, frames left out, time gaps) is
/// reported with :func:`warnings.warn`.
///
/// Returns
/// -------
/// list of Demonstration
///     Each with ``frame_names`` set from the recording.
///
/// The GIL is released while reading.
#[pyfunction]
#[pyo3(name = "read_demonstrations", signature = (
    paths, pose_topic=None, frames=None, dim=None, *, pose_frame=None, gripper_topic=None,
    gripper_joint=None, max_samples=ReadLimits::DEFAULT_MAX_SAMPLES,
    max_messages=ReadLimits::DEFAULT_MAX_MESSAGES,
    max_record_bytes=ReadLimits::DEFAULT_MAX_RECORD_BYTES,
    max_message_entries=ReadLimits::DEFAULT_MAX_MESSAGE_ENTRIES,
    max_entries=ReadLimits::DEFAULT_MAX_ENTRIES,
    max_decoded_bytes=ReadLimits::DEFAULT_MAX_DECODED_BYTES, check_crcs=true
))]
#[allow(clippy::too_many_arguments)]
pub fn py_read_demonstrations(
    py: Python<'_>,
    paths: &Bound<'_, PyAny>,
    pose_topic: Option<String>,
    frames: Option<Vec<String>>,
    dim: Option<usize>,
    pose_frame: Option<String>,
    gripper_topic: Option<String>,
    gripper_joint: Option<String>,
    max_samples: usize,
    max_messages: usize,
    max_record_bytes: usize,
    max_message_entries: usize,
    max_entries: usize,
    max_decoded_bytes: u64,
    check_crcs: bool,
) -> PyResult<Vec<PyDemonstration>> {
    let inputs = self::paths(paths)?;
    let options = ReadOptions {
        pose_topic,
        frames,
        dim,
        gripper_topic,
        gripper_joint,
        pose_frame,
        limits: ReadLimits {
            max_samples,
            max_messages,
            max_record_bytes,
            max_message_entries,
            max_entries,
            max_decoded_bytes,
            check_crcs,
        },
    };
    let recordings = py.detach(|| read_demonstrations(&inputs, &options)).or_raise(py)?;
    let warn = py.import("warnings")?.getattr("warn")?;
    for r in &recordings {
        for n in &r.notes {
            warn.call1((python_names(&format!("{}: {n}", r.source.display())),))?;
        }
    }
    Ok(recordings
        .into_iter()
        .map(|r| PyDemonstration { demo: r.demo, frame_names: r.frame_names })
        .collect())
}

/// Read a scene snapshot: the task frames of one recording and, when it has a pose, the
/// first one as the start (a recording with the frames alone is fine: give the start
/// yourself).
///
/// Parameters
/// ----------
/// path : str or os.PathLike
///     One ``.mcap`` file or rosbag2 directory.
/// frames : sequence of str, optional
///     Task frames to read, in this order (e.g. ``model.frame_names``); default: as
///     :func:`read_demonstrations` picks them.
/// dim : int, optional
///     2 (frames as ``[x, y, yaw]``) or 3 (``[x, y, z, qx, qy, qz, qw]``); default: 2 when
///     every frame is planar.
/// pose_topic, pose_frame : str, optional
///     Where the trajectory is, as in :func:`read_demonstrations`.
///
/// Returns
/// -------
/// dict
///     ``{"frames": {name: pose}, "start": [x, y(, z)] or None, "frame_id": str}``.
#[pyfunction]
#[pyo3(name = "read_scene", signature = (path, frames=None, dim=None, pose_topic=None, *, pose_frame=None))]
pub fn py_read_scene<'py>(
    py: Python<'py>,
    path: PathBuf,
    frames: Option<Vec<String>>,
    dim: Option<usize>,
    pose_topic: Option<String>,
    pose_frame: Option<String>,
) -> PyResult<Bound<'py, PyDict>> {
    let options = ReadOptions { pose_topic, frames, dim, pose_frame, ..ReadOptions::default() };
    let scene = py.detach(|| read_scene(&path, &options)).or_raise(py)?;
    let dim = dim.unwrap_or(if scene.frames.iter().all(|f| f.is_planar(1e-9)) { 2 } else { 3 });
    let frames = PyDict::new(py);
    for (name, pose) in scene.frame_names.iter().zip(&scene.frames) {
        frames.set_item(name, pose.to_vec(dim))?;
    }
    let out = PyDict::new(py);
    out.set_item("frames", frames)?;
    out.set_item("start", scene.start.map(|s| s.as_slice()[..dim].to_vec()))?;
    out.set_item("frame_id", scene.frame_id)?;
    Ok(out)
}
