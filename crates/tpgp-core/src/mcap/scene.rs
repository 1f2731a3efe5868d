//! Scene snapshots: the task frames of a recording and, when it has any pose, the first one
//! as a start, for a rollout in a scene that holds too little to be a demonstration (the
//! frames and a single pose, or the frames alone).

use std::path::{Path, PathBuf};

use nalgebra::Vector3;

use super::McapError;
use super::assemble::{pose_frame_samples, trajectory_topic, yaw_of};
use super::decode::Collected;
use super::frames::choose_frames;
use super::read::ReadOptions;
use super::scan::scan;
use super::sources::expand_inputs;
use super::sqlite::scan_db3;
use super::storage::{Opened, open_recording};
use super::tf::{self, frame_pose};
use crate::geometry::Pose;

/// The frames of a scene and where the robot starts in it.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// Task frame poses, in the order of `frame_names`, in the frame `frame_id`.
    pub frames: Vec<Pose>,
    /// Their names.
    pub frame_names: Vec<String>,
    /// The first pose of the trajectory topic (or pose frame), when the recording has one.
    pub start: Option<Vector3<f64>>,
    /// The frame id of the trajectory (the root of the frames' tree when it has none).
    pub frame_id: String,
    /// Whether every task frame is a direct child of `frame_id` in the recording (so that
    /// publishing them under it repeats the recording instead of contradicting it).
    pub frames_are_children: bool,
    /// Absolute time of the snapshot (the first pose, else the first transform), ns.
    pub start_ns: i64,
    /// The file or bag directory.
    pub source: PathBuf,
    /// What the reader noticed (see [`super::Recording::notes`]).
    pub notes: Vec<String>,
}

/// Read the scene of one `.mcap` file or rosbag2 directory: its task frames at the first
/// pose (or at its first transform when it has no pose) and that first pose.
pub fn read_scene(path: &Path, options: &ReadOptions) -> Result<Scene, McapError> {
    let sources = expand_inputs(std::slice::from_ref(&path.to_path_buf()))?;
    let [source] = sources.as_slice() else {
        return Err(McapError::NoInputs {
            path: path.to_path_buf(),
            what: format!("one recording, but this holds {}", sources.len()),
        });
    };
    let mut c = Collected::default();
    for file in &source.files {
        match open_recording(file, &options.limits)? {
            Opened::Mcap(input) => scan(file, input, options, &mut c)?,
            Opened::Db3(db, _temp) => scan_db3(file, &db, options, &mut c)?,
        }
    }
    tf::sort_all(&mut c.transforms);
    let path = source.path.as_path();
    let mut samples = match &options.pose_frame {
        Some(name) => pose_frame_samples(path, &c, name)?,
        None => match trajectory_topic(path, options, &c) {
            Ok(topic) => {
                if let Some(e) = c.pose_errors.remove(&topic) {
                    return Err(e);
                }
                c.poses.remove(&topic).unwrap_or_default()
            }
            // Frames only: fine, the start comes from elsewhere.
            Err(McapError::NoPoseTopic { .. }) => Vec::new(),
            Err(e) => return Err(e),
        },
    };
    samples.sort_by_key(|s| s.time_ns);
    let first = samples.first();
    let frame_id = first.map(|s| s.pose.frame_id.clone()).unwrap_or_default();
    let first_transform = c.transforms.values().flatten().filter_map(|t| t.time_ns).min();
    let t0 = first.map(|s| s.time_ns).or(first_transform).unwrap_or(0);
    let mut notes = Vec::new();
    let frame_names = choose_frames(path, options, &c, &frame_id, t0, &mut notes)?;
    let mut frames = Vec::with_capacity(frame_names.len());
    for n in &frame_names {
        let f = frame_pose(path, &c.transforms, n, &frame_id, t0)?;
        frames.push(if options.dim == Some(2) {
            Pose::planar(f.translation.x, f.translation.y, yaw_of(&f.rotation)).map_err(|e| {
                McapError::Inconsistent { path: path.to_path_buf(), what: e.to_string() }
            })?
        } else {
            f
        });
    }
    let start = first.map(|s| {
        let p = Vector3::from(s.pose.position);
        if options.dim == Some(2) { Vector3::new(p.x, p.y, 0.0) } else { p }
    });
    let frame_id = if frame_id.is_empty() {
        // Frames with no trajectory frame are in the root of their tree.
        frame_names
            .first()
            .map(|n| tf::ancestry(&c.transforms, n, t0).last().cloned().unwrap_or_default())
            .unwrap_or_default()
    } else {
        frame_id
    };
    let frames_are_children = frame_names.iter().all(|n| {
        c.transforms.get(n).and_then(|l| tf::pick(l, t0)).is_some_and(|t| t.parent == frame_id)
    });
    Ok(Scene {
        frames,
        frame_names,
        start,
        frame_id,
        frames_are_children,
        start_ns: t0,
        source: source.path.clone(),
        notes,
    })
}
