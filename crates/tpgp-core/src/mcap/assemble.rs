//! Assembly: from what the decoders collected to a [`Demonstration`]: the trajectory topic,
//! its samples in time order, the task frames at the first sample, the dimension, the gripper.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use super::McapError;
use super::decode::Collected;
use super::read::{ReadOptions, Recording};
use super::sources::Source;
use super::tf::{ancestry, frame_pose};
use crate::demo::Demonstration;
use crate::geometry::Pose;

pub(super) fn hold_at(samples: &[(i64, f64)], t: i64) -> f64 {
    // Zero-order hold; before the first message, its value.
    let i = samples.partition_point(|(s, _)| *s <= t);
    samples.get(i.saturating_sub(1)).map_or(0.0, |(_, v)| *v)
}

pub(super) fn assemble(
    source: &Source,
    options: &ReadOptions,
    mut c: Collected,
) -> Result<Recording, McapError> {
    let path = source.path.as_path();
    if let Some(dim) = options.dim {
        if dim != 2 && dim != 3 {
            return Err(McapError::BadDimension(dim));
        }
    }
    let topic = match &options.pose_topic {
        Some(t) => {
            if !c.poses.contains_key(t) {
                return Err(McapError::PoseTopicNotFound {
                    path: path.to_path_buf(),
                    topic: t.clone(),
                    topics: c.topics(),
                });
            }
            t.clone()
        }
        None => {
            let candidates: Vec<String> = c.poses.keys().cloned().collect();
            match candidates.as_slice() {
                [] => {
                    return Err(McapError::NoPoseTopic {
                        path: path.to_path_buf(),
                        topics: c.topics(),
                    });
                }
                [one] => one.clone(),
                _ => {
                    return Err(McapError::AmbiguousPoseTopic {
                        path: path.to_path_buf(),
                        candidates,
                    });
                }
            }
        }
    };
    let mut samples = c.poses.remove(&topic).unwrap_or_default();
    if samples.is_empty() {
        return Err(McapError::EmptyTrajectory { path: path.to_path_buf(), topic });
    }
    samples.sort_by_key(|s| s.time_ns);
    let before = samples.len();
    samples.dedup_by_key(|s| s.time_ns);
    let duplicates_dropped = before - samples.len();
    let trajectory_frame = samples[0].pose.frame_id.clone();
    if let Some(s) = samples.iter().find(|s| s.pose.frame_id != trajectory_frame) {
        return Err(McapError::MixedTrajectoryFrames {
            path: path.to_path_buf(),
            topic,
            index: s.index,
            got: s.pose.frame_id.clone(),
            expected: trajectory_frame,
        });
    }
    let t0 = samples[0].time_ns;

    let available: Vec<String> = c.transforms.keys().cloned().collect();
    let frame_names: Vec<String> = match &options.frames {
        Some(names) => {
            for n in names {
                if !c.transforms.contains_key(n) {
                    return Err(McapError::FrameNotFound {
                        path: path.to_path_buf(),
                        frame: n.clone(),
                        available,
                    });
                }
            }
            names.clone()
        }
        None => {
            let exclude = ancestry(&c.transforms, &trajectory_frame, t0);
            let pool: Vec<String> = if c.static_children.is_empty() {
                available.clone()
            } else {
                c.static_children.iter().cloned().collect()
            };
            pool.into_iter().filter(|n| !exclude.contains(n)).collect()
        }
    };
    if frame_names.is_empty() {
        return Err(McapError::NoFrames { path: path.to_path_buf(), available });
    }
    let mut frames = Vec::with_capacity(frame_names.len());
    for n in &frame_names {
        frames.push(frame_pose(path, &c.transforms, n, &trajectory_frame, t0)?);
    }

    let positions: Vec<Vector3<f64>> =
        samples.iter().map(|s| Vector3::from(s.pose.position)).collect();
    let planar =
        positions.iter().all(|p| p.z.abs() <= 1e-9) && frames.iter().all(|f| f.is_planar(1e-9));
    let dim = options.dim.unwrap_or(if planar { 2 } else { 3 });
    let times: Vec<f64> = samples.iter().map(|s| (s.time_ns - t0) as f64 * 1e-9).collect();
    let demo_err = |source| McapError::Demo { path: path.to_path_buf(), source };
    let mut demo = if dim == 2 {
        let flat: Vec<Vector3<f64>> =
            positions.iter().map(|p| Vector3::new(p.x, p.y, 0.0)).collect();
        let mut planar_frames = Vec::with_capacity(frames.len());
        for f in &frames {
            let yaw = yaw_of(&f.rotation);
            planar_frames.push(Pose::planar(f.translation.x, f.translation.y, yaw).map_err(
                |e| McapError::Inconsistent { path: path.to_path_buf(), what: e.to_string() },
            )?);
        }
        Demonstration::new(2, times, flat, planar_frames).map_err(demo_err)?
    } else {
        let orientations: Vec<UnitQuaternion<f64>> = samples
            .iter()
            .map(|s| {
                let q = s.pose.orientation;
                UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2]))
            })
            .collect();
        Demonstration::new(3, times, positions, frames)
            .and_then(|d| d.with_orientations(orientations))
            .map_err(demo_err)?
    };
    let gripper_topic = if c.gripper.is_empty() { None } else { c.gripper_topic.clone() };
    if !c.gripper.is_empty() {
        c.gripper.sort_by_key(|g| g.0);
        let g: Vec<f64> = samples.iter().map(|s| hold_at(&c.gripper, s.time_ns)).collect();
        demo = demo.with_gripper(g).map_err(demo_err)?;
    }
    Ok(Recording {
        demo,
        frame_names,
        trajectory_topic: topic,
        trajectory_frame,
        gripper_topic,
        source: source.path.clone(),
        files: source.files.clone(),
        start_ns: t0,
        duplicates_dropped,
    })
}

/// Heading of a rotation: the angle of its x axis in the plane (robust for near-planar input).
pub(super) fn yaw_of(q: &UnitQuaternion<f64>) -> f64 {
    let x = q * Vector3::x();
    x.y.atan2(x.x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hold() {
        let g = [(10, 1.0), (20, 2.0)];
        assert_eq!(hold_at(&g, 5), 1.0);
        assert_eq!(hold_at(&g, 10), 1.0);
        assert_eq!(hold_at(&g, 19), 1.0);
        assert_eq!(hold_at(&g, 25), 2.0);
    }
}
