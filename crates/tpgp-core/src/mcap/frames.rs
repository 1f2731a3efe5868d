//! Task frames: which TF frames become task frames when none are named, and what is said
//! about them (frames that move during a demonstration, frames that move with the robot).

use std::collections::BTreeSet;
use std::path::Path;

use nalgebra::Vector3;

use super::McapError;
use super::decode::{Collected, Sample};
use super::read::ReadOptions;
use super::tf::{Transforms, ancestry, descendants, frame_pose};
use crate::geometry::Pose;

/// Frame names of REP 105 that are never task frames by default: the world-fixed frames
/// and the robot's base, whose children (links, sensors) move with the robot.
const REP105_WORLD: [&str; 3] = ["map", "odom", "earth"];
const REP105_BASE: [&str; 2] = ["base_link", "base_footprint"];

/// Most task frames chosen by default; beyond this the frames must be named.
pub(super) const MAX_DEFAULT_FRAMES: usize = 8;

fn sample_list(v: &[String]) -> String {
    let mut s: Vec<&str> = v.iter().take(10).map(String::as_str).collect();
    if v.len() > 10 {
        s.push("...");
    }
    s.join(", ")
}

/// The task frames: those asked for, else every static child frame (every child frame when
/// none is static), less the trajectory frame and its ancestors, the pose frame's chain and
/// children, and the REP 105 frames of the world and the robot's base with everything under
/// the base.
pub(super) fn choose_frames(
    path: &Path,
    options: &ReadOptions,
    c: &Collected,
    trajectory_frame: &str,
    t0: i64,
    notes: &mut Vec<String>,
) -> Result<Vec<String>, McapError> {
    let available: Vec<String> = c.transforms.keys().cloned().collect();
    if let Some(names) = &options.frames {
        for n in names {
            if !c.transforms.contains_key(n) {
                return Err(McapError::FrameNotFound {
                    path: path.to_path_buf(),
                    frame: n.clone(),
                    available,
                });
            }
        }
        return Ok(names.clone());
    }
    let mut exclude: BTreeSet<String> =
        ancestry(&c.transforms, trajectory_frame, t0).into_iter().collect();
    if let Some(pf) = &options.pose_frame {
        exclude.extend(ancestry(&c.transforms, pf, t0));
        exclude.extend(descendants(&c.transforms, pf, t0));
    }
    let pool: Vec<String> = if c.static_children.is_empty() {
        available.clone()
    } else {
        let moving: Vec<String> = available
            .iter()
            .filter(|n| !c.static_children.contains(*n) && !exclude.contains(*n))
            .cloned()
            .collect();
        if !moving.is_empty() {
            notes.push(format!(
                "frames published only on /tf (they may move) are no task frames by default: {}; name them with --frame to use them",
                sample_list(&moving)
            ));
        }
        c.static_children.iter().cloned().collect()
    };
    let mut robot = Vec::new();
    let mut chosen = Vec::new();
    for n in pool.into_iter().filter(|n| !exclude.contains(n)) {
        let chain = ancestry(&c.transforms, &n, t0);
        let on_base = chain.iter().any(|f| REP105_BASE.contains(&f.as_str()));
        if on_base || REP105_WORLD.contains(&n.as_str()) {
            robot.push(n);
        } else {
            chosen.push(n);
        }
    }
    if chosen.is_empty() {
        return Err(McapError::NoFrames { path: path.to_path_buf(), available });
    }
    if !robot.is_empty() {
        notes.push(format!(
            "left out {} frame(s) of the world or the robot (REP 105 map/odom/earth, base_link, base_footprint and frames under them): {}; name task frames with --frame to use them",
            robot.len(),
            sample_list(&robot)
        ));
    }
    if chosen.len() > MAX_DEFAULT_FRAMES {
        return Err(McapError::TooManyFrames {
            path: path.to_path_buf(),
            count: chosen.len(),
            frames: sample_list(&chosen),
            limit: MAX_DEFAULT_FRAMES,
        });
    }
    if chosen.len() > 3 {
        notes.push(format!(
            "{} task frames taken by default ({}); if fewer matter, name them with --frame",
            chosen.len(),
            chosen.join(", ")
        ));
    }
    Ok(chosen)
}

/// Times at which frames are checked for motion: at most this many samples.
const MOTION_CHECKS: usize = 32;

/// Say which task frames move during the demonstration (they are taken at the first
/// sample) and which move with the trajectory (attached to the robot, not task frames).
#[allow(clippy::too_many_arguments)]
pub(super) fn moving_frames(
    path: &Path,
    transforms: &Transforms,
    names: &[String],
    frames: &[Pose],
    trajectory_frame: &str,
    samples: &[Sample],
    positions: &[Vector3<f64>],
    notes: &mut Vec<String>,
) {
    let (lo, hi) = positions.iter().fold(
        (Vector3::repeat(f64::INFINITY), Vector3::repeat(f64::NEG_INFINITY)),
        |(lo, hi), p| (lo.inf(p), hi.sup(p)),
    );
    let extent = (hi - lo).norm();
    if !extent.is_finite() {
        return;
    }
    let tol = (1e-3 * extent).max(1e-9);
    let step = samples.len().div_ceil(MOTION_CHECKS).max(1);
    for (name, first) in names.iter().zip(frames) {
        // Only frames with stamped transforms somewhere on their chain can move.
        let chain = ancestry(transforms, name, samples[0].time_ns);
        let dynamic = chain
            .iter()
            .any(|f| transforms.get(f).is_some_and(|l| l.iter().any(|t| t.time_ns.is_some())));
        if !dynamic {
            continue;
        }
        let mut moved: f64 = 0.0;
        let mut offset_change: f64 = 0.0;
        let offset0 = first.translation - positions[0];
        for k in (0..samples.len()).step_by(step).chain([samples.len() - 1]) {
            let t = samples[k].time_ns;
            let Ok(p) = frame_pose(path, transforms, name, trajectory_frame, t) else { continue };
            moved = moved.max((p.translation - first.translation).norm());
            offset_change = offset_change.max((p.translation - positions[k] - offset0).norm());
        }
        if moved <= tol {
            continue;
        }
        if offset_change < 0.1 * moved {
            notes.push(format!(
                "frame '{name}' moves with the trajectory ({moved:.4} while keeping its offset to it within {offset_change:.4}): it looks attached to the robot, not a task frame; name the task frames with --frame"
            ));
        } else {
            notes.push(format!(
                "frame '{name}' moves during the demonstration, up to {moved:.4} from its pose at the first sample; tpgp takes it at the first sample"
            ));
        }
    }
}
