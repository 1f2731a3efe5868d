//! Writing demonstrations (ROS 2 CDR) and rollouts (foxglove JSON) as MCAP, atomically.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use nalgebra::{UnitQuaternion, Vector3};

use super::{McapError, RawTransform, cdr, json};
use crate::demo::Demonstration;
use crate::geometry::Pose;

/// Chunk compression of a written file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Compression {
    /// Chunks stored as they are.
    None,
    /// zstd-compressed chunks (what `ros2 bag record` writes by default with MCAP storage
    /// presets).
    #[default]
    Zstd,
    /// lz4-compressed chunks.
    Lz4,
}

/// How [`write_demonstration_ros2`] lays out a file.
#[derive(Debug, Clone, PartialEq)]
pub struct Ros2WriteOptions {
    /// Topic of the `geometry_msgs/msg/PoseStamped` trajectory.
    pub pose_topic: String,
    /// Frame id of the trajectory and parent of every task frame.
    pub world_frame: String,
    /// Absolute time of the first sample, nanoseconds.
    pub start_ns: i64,
    /// Chunk compression (ignored when `chunked` is false).
    pub compression: Compression,
    /// `false` writes messages straight into the data section, with no chunks and no
    /// message index, like rosbag2's "fastwrite" preset.
    pub chunked: bool,
}

impl Default for Ros2WriteOptions {
    fn default() -> Self {
        Self {
            pose_topic: "/pose".to_string(),
            world_frame: "world".to_string(),
            start_ns: 1_700_000_000_000_000_000,
            compression: Compression::Zstd,
            chunked: true,
        }
    }
}

/// A rollout to write with [`write_rollout_foxglove`].
#[derive(Debug, Clone, Copy)]
pub struct FoxgloveRollout<'a> {
    /// World positions, one per step (the first is the start).
    pub positions: &'a [Vector3<f64>],
    /// Orientations, one per step, when the model has them.
    pub orientations: Option<&'a [UnitQuaternion<f64>]>,
    /// Task frame poses in the world.
    pub frames: &'a [Pose],
    /// Their names (child frame ids).
    pub frame_names: &'a [String],
    /// Seconds between steps (message time stamps).
    pub dt: f64,
    /// Frame id of the positions and parent of the task frames.
    pub world_frame: &'a str,
    /// Absolute time of the first step, nanoseconds.
    pub start_ns: i64,
    /// Publish the task frames on `/tf` as children of `world_frame`. Off for a rollout
    /// beside its recording, which already holds the frames under their own parents.
    pub publish_frames: bool,
    /// Per-step progress, relevance, variance and gripper, for a Foxglove Plot panel.
    pub state: Option<RolloutState<'a>>,
}

/// Per-step values of a rollout besides its poses, written as `/rollout/state`
/// (`{"phi", "alpha": {frame: w}, "variance": {frame: v}, "gripper"}` per step).
#[derive(Debug, Clone, Copy)]
pub struct RolloutState<'a> {
    /// Progress per step.
    pub phi: &'a [f64],
    /// Relevance per step and frame (empty for a model without them).
    pub alpha: &'a [Vec<f64>],
    /// Local-policy variance per step and frame (empty for a model without them).
    pub variance: &'a [Vec<f64>],
    /// Gripper command per step, when the model has one.
    pub gripper: Option<&'a [f64]>,
}

type FileWriter<'a> = ::mcap::Writer<BufWriter<&'a mut File>>;

/// Write `path` with the file layer's atomic write ([`crate::file::write_with`]): the body
/// writes the messages, then the file is finished (summary and footer) and flushed. On any
/// error `path` is untouched.
fn write_atomically(
    path: &Path,
    options: ::mcap::WriteOptions,
    body: impl FnOnce(&mut FileWriter<'_>) -> Result<(), ::mcap::McapError>,
) -> Result<(), McapError> {
    crate::file::write_with(path, &[], |file| {
        let write_err = |source| McapError::Write { path: path.to_path_buf(), source };
        let mut writer = options.create(BufWriter::new(file)).map_err(write_err)?;
        body(&mut writer).map_err(write_err)?;
        // Drop would swallow a failure here; finish explicitly and check.
        writer.finish().map_err(write_err)?;
        writer.into_inner().into_inner().map_err(|e| McapError::Io {
            path: path.to_path_buf(),
            action: "cannot write",
            source: e.into_error(),
        })?;
        Ok(())
    })
}

fn mcap_options(compression: Compression, chunked: bool) -> ::mcap::WriteOptions {
    let c = match compression {
        Compression::None => None,
        Compression::Zstd => Some(::mcap::Compression::Zstd),
        Compression::Lz4 => Some(::mcap::Compression::Lz4),
    };
    let o = ::mcap::WriteOptions::new().library(format!("tpgp/{}", env!("CARGO_PKG_VERSION")));
    if chunked {
        o.compression(c)
    } else {
        o.use_chunks(false).compression(None).emit_message_indexes(false).emit_chunk_indexes(false)
    }
}

fn time_ns(start_ns: i64, seconds: f64) -> i64 {
    start_ns.saturating_add((seconds * 1e9).round() as i64)
}

fn log_time(ns: i64) -> u64 {
    u64::try_from(ns).unwrap_or(0)
}

fn message(
    w: &mut FileWriter,
    channel: u16,
    seq: &mut u32,
    ns: i64,
    data: &[u8],
) -> Result<(), ::mcap::McapError> {
    let header = ::mcap::records::MessageHeader {
        channel_id: channel,
        sequence: *seq,
        log_time: log_time(ns),
        publish_time: log_time(ns),
    };
    *seq += 1;
    w.write_to_known_channel(&header, data)
}

fn quat_array(q: &UnitQuaternion<f64>) -> [f64; 4] {
    let q = q.quaternion();
    [q.i, q.j, q.k, q.w]
}

fn frame_transforms(names: &[String], frames: &[Pose], parent: &str) -> Vec<RawTransform> {
    names
        .iter()
        .zip(frames)
        .map(|(n, f)| RawTransform {
            stamp_ns: None,
            parent: parent.to_string(),
            child: n.clone(),
            translation: [f.translation.x, f.translation.y, f.translation.z],
            rotation: Some(quat_array(&f.rotation)),
        })
        .collect()
}

/// Write a demonstration the way a ROS 2 recording holds it: the trajectory as
/// `geometry_msgs/msg/PoseStamped` on `options.pose_topic`, the task frames as one
/// `tf2_msgs/msg/TFMessage` on `/tf_static` (children of `options.world_frame`), and the
/// gripper, when present, as `std_msgs/msg/Float64` on `/gripper`; all CDR with `ros2msg`
/// schemas. The file appears complete or not at all.
pub fn write_demonstration_ros2(
    path: &Path,
    demo: &Demonstration,
    frame_names: &[String],
    options: &Ros2WriteOptions,
) -> Result<(), McapError> {
    if frame_names.len() != demo.frames().len() {
        return Err(McapError::InvalidInput {
            path: path.to_path_buf(),
            what: format!(
                "{} frame names given for a demonstration with {} frames",
                frame_names.len(),
                demo.frames().len()
            ),
        });
    }
    let start = options.start_ns;
    write_atomically(path, mcap_options(options.compression, options.chunked), |w| {
        let none = BTreeMap::new();
        let tf_schema =
            w.add_schema("tf2_msgs/msg/TFMessage", "ros2msg", cdr::TF_MESSAGE_MSG.as_bytes())?;
        let tf = w.add_channel(tf_schema, "/tf_static", "cdr", &none)?;
        let pose_schema = w.add_schema(
            "geometry_msgs/msg/PoseStamped",
            "ros2msg",
            cdr::POSE_STAMPED_MSG.as_bytes(),
        )?;
        let pose = w.add_channel(pose_schema, &options.pose_topic, "cdr", &none)?;
        let gripper = match demo.gripper() {
            Some(_) => {
                let s =
                    w.add_schema("std_msgs/msg/Float64", "ros2msg", cdr::FLOAT64_MSG.as_bytes())?;
                Some(w.add_channel(s, "/gripper", "cdr", &none)?)
            }
            None => None,
        };
        let mut seq = 0;
        let transforms = frame_transforms(frame_names, demo.frames(), &options.world_frame);
        message(w, tf, &mut seq, start, &cdr::encode_tf_message(start, &transforms))?;
        for (i, (t, p)) in demo.times().iter().zip(demo.positions()).enumerate() {
            let ns = time_ns(start, *t);
            let q =
                demo.orientations().and_then(|o| o.get(i)).map_or([0.0, 0.0, 0.0, 1.0], quat_array);
            let data = cdr::encode_pose_stamped(ns, &options.world_frame, [p.x, p.y, p.z], q);
            message(w, pose, &mut seq, ns, &data)?;
            if let (Some(ch), Some(g)) = (gripper, demo.gripper().and_then(|g| g.get(i))) {
                message(w, ch, &mut seq, ns, &cdr::encode_float64(*g))?;
            }
        }
        Ok(())
    })
}

/// Write a rollout that opens in Foxglove: `foxglove.PoseInFrame` per step on
/// `/rollout/pose`, the whole path as one `foxglove.PosesInFrame` on `/rollout/path`, and
/// the task frames as `foxglove.FrameTransforms` on `/tf`; JSON encoding with `jsonschema`
/// schemas. The file appears complete or not at all.
pub fn write_rollout_foxglove(path: &Path, rollout: &FoxgloveRollout<'_>) -> Result<(), McapError> {
    let invalid = |what: String| McapError::InvalidInput { path: path.to_path_buf(), what };
    if rollout.frame_names.len() != rollout.frames.len() {
        return Err(invalid(format!(
            "{} frame names for {} frames",
            rollout.frame_names.len(),
            rollout.frames.len()
        )));
    }
    if let Some(o) = rollout.orientations {
        if o.len() != rollout.positions.len() {
            return Err(invalid(format!(
                "{} orientations for {} positions",
                o.len(),
                rollout.positions.len()
            )));
        }
    }
    // Stamps are whole nanoseconds: a shorter step would repeat them, and the last must fit
    // an i64 (year 2262), or the file would not read back.
    if !(rollout.dt.is_finite() && rollout.dt >= 1e-9) {
        return Err(invalid(format!(
            "step time dt must be at least 1 ns and finite, got {} s",
            rollout.dt
        )));
    }
    let last = rollout.start_ns as f64 + rollout.positions.len() as f64 * rollout.dt * 1e9;
    if last >= i64::MAX as f64 {
        return Err(invalid(format!(
            "{} steps of {} s from the start stamp end past the last MCAP time stamp (year 2262)",
            rollout.positions.len(),
            rollout.dt
        )));
    }
    let start = rollout.start_ns;
    let frame = rollout.world_frame;
    let poses: Vec<([f64; 3], [f64; 4])> = rollout
        .positions
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let q = rollout
                .orientations
                .and_then(|o| o.get(i))
                .map_or([0.0, 0.0, 0.0, 1.0], quat_array);
            ([p.x, p.y, p.z], q)
        })
        .collect();
    write_atomically(path, mcap_options(Compression::Zstd, true), |w| {
        let none = BTreeMap::new();
        let s = w.add_schema(
            "foxglove.FrameTransforms",
            "jsonschema",
            json::frame_transforms_schema().as_bytes(),
        )?;
        let tf = if rollout.publish_frames {
            Some(w.add_channel(s, "/tf", "json", &none)?)
        } else {
            None
        };
        let s = w.add_schema(
            "foxglove.PoseInFrame",
            "jsonschema",
            json::pose_in_frame_schema().as_bytes(),
        )?;
        let pose = w.add_channel(s, "/rollout/pose", "json", &none)?;
        let s = w.add_schema(
            "foxglove.PosesInFrame",
            "jsonschema",
            json::poses_in_frame_schema().as_bytes(),
        )?;
        let path_ch = w.add_channel(s, "/rollout/path", "json", &none)?;
        let state = match rollout.state {
            Some(_) => {
                let s = w.add_schema(
                    "tpgp.RolloutState",
                    "jsonschema",
                    json::rollout_state_schema(rollout.frame_names).as_bytes(),
                )?;
                Some(w.add_channel(s, "/rollout/state", "json", &none)?)
            }
            None => None,
        };
        let mut seq = 0;
        if let Some(tf) = tf {
            let transforms = frame_transforms(rollout.frame_names, rollout.frames, frame);
            message(w, tf, &mut seq, start, &json::encode_frame_transforms(start, &transforms))?;
        }
        // The path first, so a viewer shows it from the first instant.
        message(w, path_ch, &mut seq, start, &json::encode_poses_in_frame(start, frame, &poses))?;
        for (i, (p, q)) in poses.iter().enumerate() {
            let ns = time_ns(start, i as f64 * rollout.dt);
            message(w, pose, &mut seq, ns, &json::encode_pose_in_frame(ns, frame, *p, *q))?;
            if let (Some(ch), Some(st)) = (state, rollout.state) {
                let data = json::encode_rollout_state(ns, rollout.frame_names, &st, i);
                message(w, ch, &mut seq, ns, &data)?;
            }
        }
        Ok(())
    })
}
