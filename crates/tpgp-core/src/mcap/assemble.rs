//! Assembly: from what the decoders collected to a [`Demonstration`]: the trajectory topic,
//! its samples in time order, the task frames at the first sample, the dimension, the gripper.

use std::path::Path;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use super::McapError;
use super::RawPose;
use super::decode::{Collected, Sample};
use super::frames::{choose_frames, moving_frames};
use super::read::{ReadOptions, Recording};
use super::sources::Source;
use super::tf::{self, frame_pose};
use crate::demo::Demonstration;
use crate::geometry::Pose;

pub(super) fn hold_at(samples: &[(i64, f64)], t: i64) -> f64 {
    // Zero-order hold; before the first message, its value.
    let i = samples.partition_point(|(s, _)| *s <= t);
    samples.get(i.saturating_sub(1)).map_or(0.0, |(_, v)| *v)
}

/// The trajectory topic: the one asked for, else the only candidate (PoseStamped and
/// PoseInFrame topics before Odometry, PoseWithCovarianceStamped and TransformStamped).
pub(super) fn trajectory_topic(
    path: &Path,
    options: &ReadOptions,
    c: &Collected,
) -> Result<String, McapError> {
    if let Some(t) = &options.pose_topic {
        if !c.poses.contains_key(t) {
            return Err(McapError::PoseTopicNotFound {
                path: path.to_path_buf(),
                topic: t.clone(),
                topics: c.topics(),
            });
        }
        return Ok(t.clone());
    }
    let candidates: Vec<String> = if c.primary_poses.is_empty() {
        c.poses.keys().cloned().collect()
    } else {
        c.primary_poses.iter().cloned().collect()
    };
    match candidates.as_slice() {
        [] => Err(McapError::NoPoseTopic { path: path.to_path_buf(), topics: c.topics() }),
        [one] => Ok(one.clone()),
        _ => Err(McapError::AmbiguousPoseTopic { path: path.to_path_buf(), candidates }),
    }
}

/// The trajectory of a TF frame (`--pose-frame`) as samples in the root of its tree.
pub(super) fn pose_frame_samples(
    path: &Path,
    c: &Collected,
    name: &str,
) -> Result<Vec<Sample>, McapError> {
    if !c.transforms.contains_key(name) {
        return Err(McapError::FrameNotFound {
            path: path.to_path_buf(),
            frame: name.to_string(),
            available: c.transforms.keys().cloned().collect(),
        });
    }
    let (root, poses) = tf::frame_trajectory(&c.transforms, name).map_err(|chain| {
        McapError::FrameNotConnected {
            path: path.to_path_buf(),
            frame: name.to_string(),
            trajectory_frame: "(the root of its tree)".to_string(),
            chain: chain.join(" -> "),
        }
    })?;
    Ok(poses
        .into_iter()
        .enumerate()
        .map(|(index, (time_ns, p))| {
            let q = p.rotation.quaternion();
            Sample {
                time_ns,
                index,
                pose: RawPose {
                    frame_id: root.clone(),
                    position: [p.translation.x, p.translation.y, p.translation.z],
                    orientation: [q.i, q.j, q.k, q.w],
                },
            }
        })
        .collect())
}

/// Refuse a trajectory whose stamps jump far beyond its sampling period (a stamp from
/// another clock, a recording paused for minutes); note smaller irregular gaps.
fn check_time_gaps(
    path: &Path,
    topic: &str,
    samples: &[Sample],
    notes: &mut Vec<String>,
) -> Result<(), McapError> {
    if samples.len() < 3 {
        return Ok(());
    }
    let mut gaps: Vec<i128> =
        samples.windows(2).map(|w| i128::from(w[1].time_ns) - i128::from(w[0].time_ns)).collect();
    let (k, gap) = gaps.iter().copied().enumerate().max_by_key(|(_, g)| *g).unwrap_or((0, 0));
    gaps.sort_unstable();
    let median = gaps[gaps.len() / 2].max(1);
    let secs = |ns: i128| ns as f64 * 1e-9;
    // Far beyond any pause in a demonstration: refuse. Merely irregular: say so.
    if gap > 1000 * median && gap > 60_000_000_000 {
        return Err(McapError::Inconsistent {
            path: path.to_path_buf(),
            what: format!(
                "topic {topic}: {:.3} s pass between samples {k} and {} (stamps {} and {} ns) while the median sampling period is {:.6} s; is one stamp from another clock? Remove the stray message or restamp the recording",
                secs(gap),
                k + 1,
                samples[k].time_ns,
                samples[k + 1].time_ns,
                secs(median)
            ),
        });
    }
    if gap > 20 * median {
        notes.push(format!(
            "{topic}: a gap of {:.3} s between samples {k} and {} ({}x the median sampling period of {:.6} s)",
            secs(gap),
            k + 1,
            gap / median,
            secs(median)
        ));
    }
    Ok(())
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
    tf::sort_all(&mut c.transforms);
    let mut notes = Vec::new();
    let (topic, mut samples) = match &options.pose_frame {
        Some(name) => (format!("/tf (frame {name})"), pose_frame_samples(path, &c, name)?),
        None => {
            let topic = trajectory_topic(path, options, &c)?;
            if let Some(e) = c.pose_errors.remove(&topic) {
                return Err(e);
            }
            let samples = c.poses.remove(&topic).unwrap_or_default();
            (topic, samples)
        }
    };
    if samples.is_empty() {
        return Err(McapError::EmptyTrajectory { path: path.to_path_buf(), topic });
    }
    samples.sort_by_key(|s| s.time_ns);
    let before = samples.len();
    samples.dedup_by_key(|s| s.time_ns);
    let duplicates_dropped = before - samples.len();
    if duplicates_dropped > 0 {
        notes.push(format!(
            "{duplicates_dropped} of {before} samples on {topic} repeat the previous sample's time stamp and were dropped"
        ));
    }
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
    check_time_gaps(path, &topic, &samples, &mut notes)?;
    let t0 = samples[0].time_ns;

    let frame_names = choose_frames(path, options, &c, &trajectory_frame, t0, &mut notes)?;
    let mut frames = Vec::with_capacity(frame_names.len());
    for n in &frame_names {
        frames.push(frame_pose(path, &c.transforms, n, &trajectory_frame, t0)?);
    }
    let positions: Vec<Vector3<f64>> =
        samples.iter().map(|s| Vector3::from(s.pose.position)).collect();
    moving_frames(
        path,
        &c.transforms,
        &frame_names,
        &frames,
        &trajectory_frame,
        &samples,
        &positions,
        &mut notes,
    );

    let planar =
        positions.iter().all(|p| p.z.abs() <= 1e-9) && frames.iter().all(|f| f.is_planar(1e-9));
    let dim = options.dim.unwrap_or(if planar { 2 } else { 3 });
    let mut times = Vec::with_capacity(samples.len());
    for s in &samples {
        let dt = s.time_ns.checked_sub(t0).ok_or_else(|| McapError::Inconsistent {
            path: path.to_path_buf(),
            what: format!(
                "topic {topic}, message {}: stamp {} ns is more than 292 years after the first sample's {t0} ns; are the stamps from one clock?",
                s.index, s.time_ns
            ),
        })?;
        times.push(dt as f64 * 1e-9);
    }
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
        let mut orientations = Vec::with_capacity(samples.len());
        for s in &samples {
            let q = s.pose.orientation;
            let quat = Quaternion::new(q[3], q[0], q[1], q[2]);
            // Orientation matters in 3D only: a zero quaternion is an error here, not in 2D.
            if quat.norm() < 1e-9 {
                return Err(McapError::ZeroQuaternion {
                    path: path.to_path_buf(),
                    topic: topic.clone(),
                    index: s.index,
                    field: "pose.orientation".to_string(),
                });
            }
            orientations.push(UnitQuaternion::from_quaternion(quat));
        }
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
        notes,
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
