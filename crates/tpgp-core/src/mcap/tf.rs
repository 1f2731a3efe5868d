//! The TF tree: transforms over time, the pose of a frame at a time, chained through its
//! parents into another frame.

use std::collections::BTreeMap;
use std::path::Path;

use super::McapError;
use crate::geometry::Pose;

/// Child frame -> its transforms, sorted by [`sort_all`].
pub(super) type Transforms = BTreeMap<String, Vec<TimedTransform>>;

/// One transform with the time it holds from (`None`: static, always).
pub(super) struct TimedTransform {
    pub(super) time_ns: Option<i64>,
    pub(super) parent: String,
    pub(super) pose: Pose,
}

/// Sort every frame's transforms by time, static ones first, so that lookups bisect.
pub(super) fn sort_all(transforms: &mut BTreeMap<String, Vec<TimedTransform>>) {
    for list in transforms.values_mut() {
        list.sort_by_key(|t| t.time_ns.unwrap_or(i64::MIN));
    }
}

/// The transform that holds at `t0` in a list sorted by [`sort_all`]: the latest
/// static-or-earlier one; when all come later, the earliest (a frame first published just
/// after the recording starts).
pub(super) fn pick(list: &[TimedTransform], t0: i64) -> Option<&TimedTransform> {
    let i = list.partition_point(|t| t.time_ns.is_none_or(|s| s <= t0));
    if i > 0 { list.get(i - 1) } else { list.first() }
}

/// The pose of a transform at `t`, interpolated between the two stamped transforms around it
/// (linear in translation, slerp in rotation) when both have the same parent; otherwise as
/// [`pick`] holds it.
fn lookup(list: &[TimedTransform], t: i64) -> Option<(Pose, &str)> {
    let i = list.partition_point(|x| x.time_ns.is_none_or(|s| s <= t));
    let held = pick(list, t)?;
    let (Some(a), Some(b)) = (i.checked_sub(1).and_then(|k| list.get(k)), list.get(i)) else {
        return Some((held.pose, &held.parent));
    };
    match (a.time_ns, b.time_ns) {
        (Some(ta), Some(tb)) if tb > ta && a.parent == b.parent => {
            let s = (t - ta) as f64 / (tb - ta) as f64;
            let translation = a.pose.translation.lerp(&b.pose.translation, s);
            let rotation =
                a.pose.rotation.try_slerp(&b.pose.rotation, s, 1e-12).unwrap_or(a.pose.rotation);
            Some((Pose { translation, rotation }, &a.parent))
        }
        _ => Some((held.pose, &held.parent)),
    }
}

/// The root of a frame's tree and the frame's stamped poses in it.
pub(super) type FrameTrajectory = (String, Vec<(i64, Pose)>);

/// The trajectory of a TF frame: its pose in the root of its tree at each of its own
/// stamps, its parents interpolated there. Returns the root's name and the stamped poses;
/// `Err(chain)` when the chain loops or the root changes.
pub(super) fn frame_trajectory(
    transforms: &BTreeMap<String, Vec<TimedTransform>>,
    frame: &str,
) -> Result<FrameTrajectory, Vec<String>> {
    let list = transforms.get(frame).map(Vec::as_slice).unwrap_or_default();
    let mut stamps: Vec<i64> = list.iter().filter_map(|t| t.time_ns).collect();
    stamps.dedup();
    let mut root = None;
    let mut out = Vec::with_capacity(stamps.len());
    for t in stamps {
        let mut pose = Pose::identity();
        let mut current = frame.to_string();
        let mut chain = vec![current.clone()];
        while let Some(list) = transforms.get(&current) {
            let Some((p, parent)) = lookup(list, t) else { break };
            pose = p.compose(&pose);
            current = parent.to_string();
            if chain.contains(&current) || chain.len() > 256 {
                chain.push(current);
                return Err(chain);
            }
            chain.push(current.clone());
        }
        match &root {
            None => root = Some(current),
            Some(r) if *r != current => return Err(chain),
            Some(_) => {}
        }
        out.push((t, pose));
    }
    Ok((root.unwrap_or_default(), out))
}

/// Frames whose chain to the root passes through `frame` (at `t0`), `frame` excluded.
pub(super) fn descendants(
    transforms: &BTreeMap<String, Vec<TimedTransform>>,
    frame: &str,
    t0: i64,
) -> Vec<String> {
    transforms
        .keys()
        .filter(|k| k.as_str() != frame)
        .filter(|k| ancestry(transforms, k, t0).iter().any(|c| c == frame))
        .cloned()
        .collect()
}

/// Walk from `frame` to the root of its tree at time `t0`: the pose of `frame` in the root,
/// the root's name, and the chain followed.
pub(super) fn chain_to_root(
    transforms: &BTreeMap<String, Vec<TimedTransform>>,
    frame: &str,
    t0: i64,
) -> Result<(Pose, String, Vec<String>), Vec<String>> {
    let mut pose = Pose::identity();
    let mut current = frame.to_string();
    let mut chain = vec![current.clone()];
    while let Some(list) = transforms.get(&current) {
        let Some(t) = pick(list, t0) else { break };
        pose = t.pose.compose(&pose);
        current = t.parent.clone();
        if chain.contains(&current) || chain.len() > 256 {
            chain.push(current);
            return Err(chain);
        }
        chain.push(current.clone());
    }
    Ok((pose, current, chain))
}

pub(super) fn frame_pose(
    path: &Path,
    transforms: &BTreeMap<String, Vec<TimedTransform>>,
    frame: &str,
    trajectory_frame: &str,
    t0: i64,
) -> Result<Pose, McapError> {
    let not_connected = |chain: Vec<String>| McapError::FrameNotConnected {
        path: path.to_path_buf(),
        frame: frame.to_string(),
        trajectory_frame: trajectory_frame.to_string(),
        chain: chain.join(" -> "),
    };
    let (root_from_frame, root, chain) =
        chain_to_root(transforms, frame, t0).map_err(not_connected)?;
    if trajectory_frame.is_empty() {
        // A trajectory without a frame id lives in the root of the frame tree.
        return Ok(root_from_frame);
    }
    if chain.iter().any(|c| c == trajectory_frame) {
        // The trajectory frame sits on the frame's own chain: compose only up to it.
        let (to_traj, _, _) = chain_to_root_until(transforms, frame, trajectory_frame, t0);
        return Ok(to_traj);
    }
    let (root_from_traj, traj_root, traj_chain) =
        chain_to_root(transforms, trajectory_frame, t0).map_err(not_connected)?;
    if traj_root != root {
        let mut all = chain;
        all.push(format!("(trajectory frame chain: {})", traj_chain.join(" -> ")));
        return Err(not_connected(all));
    }
    Ok(root_from_traj.inverse().compose(&root_from_frame))
}

pub(super) fn chain_to_root_until(
    transforms: &BTreeMap<String, Vec<TimedTransform>>,
    frame: &str,
    stop: &str,
    t0: i64,
) -> (Pose, String, Vec<String>) {
    let mut pose = Pose::identity();
    let mut current = frame.to_string();
    let mut chain = vec![current.clone()];
    while current != stop {
        let Some(list) = transforms.get(&current) else { break };
        let Some(t) = pick(list, t0) else { break };
        pose = t.pose.compose(&pose);
        current = t.parent.clone();
        chain.push(current.clone());
        if chain.len() > 256 {
            break;
        }
    }
    (pose, current, chain)
}

/// Names of the trajectory frame and its ancestors: never task frames by default.
pub(super) fn ancestry(
    transforms: &BTreeMap<String, Vec<TimedTransform>>,
    frame: &str,
    t0: i64,
) -> Vec<String> {
    match chain_to_root(transforms, frame, t0) {
        Ok((_, _, chain)) | Err(chain) => chain,
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;

    use super::*;

    #[test]
    fn chains_frames_through_parents() {
        let mut t = BTreeMap::new();
        let world_a = Pose::planar(1.0, 0.0, std::f64::consts::FRAC_PI_2).unwrap();
        let a_b = Pose::planar(2.0, 0.0, 0.0).unwrap();
        let world_base = Pose::planar(0.0, 5.0, 0.0).unwrap();
        t.insert(
            "a".to_string(),
            vec![TimedTransform { time_ns: None, parent: "world".into(), pose: world_a }],
        );
        t.insert(
            "b".to_string(),
            vec![
                TimedTransform { time_ns: Some(0), parent: "a".into(), pose: a_b },
                // A later pose must not be used for t0 = 5.
                TimedTransform { time_ns: Some(10), parent: "a".into(), pose: Pose::identity() },
            ],
        );
        t.insert(
            "base".to_string(),
            vec![TimedTransform { time_ns: None, parent: "world".into(), pose: world_base }],
        );
        let p = frame_pose(Path::new("x"), &t, "b", "world", 5).unwrap();
        // b's origin: world_a applied to (2, 0) = (1, 2).
        assert!((p.translation - Vector3::new(1.0, 2.0, 0.0)).norm() < 1e-12);
        let q = frame_pose(Path::new("x"), &t, "b", "base", 5).unwrap();
        assert!((q.translation - Vector3::new(1.0, -3.0, 0.0)).norm() < 1e-12);
        let r = frame_pose(Path::new("x"), &t, "b", "a", 5).unwrap();
        assert!((r.translation - Vector3::new(2.0, 0.0, 0.0)).norm() < 1e-12);
        assert!(matches!(
            frame_pose(Path::new("x"), &t, "b", "elsewhere", 5),
            Err(McapError::FrameNotConnected { .. })
        ));
        // A cycle is an error, not a hang.
        t.insert(
            "world".to_string(),
            vec![TimedTransform { time_ns: None, parent: "b".into(), pose: Pose::identity() }],
        );
        assert!(frame_pose(Path::new("x"), &t, "b", "zzz", 5).is_err());
    }

    #[test]
    fn frame_trajectory_interpolates_parents_at_the_frames_stamps() {
        let mut t = BTreeMap::new();
        // The base moves from x = 0 (t = 0) to x = 10 (t = 100); the tool, one unit ahead of
        // it, is stamped at t = 25 and 50 only.
        t.insert(
            "base".to_string(),
            vec![
                TimedTransform { time_ns: Some(0), parent: "map".into(), pose: Pose::identity() },
                TimedTransform {
                    time_ns: Some(100),
                    parent: "map".into(),
                    pose: Pose::planar(10.0, 0.0, 0.0).unwrap(),
                },
            ],
        );
        let ahead = Pose::planar(1.0, 0.0, 0.0).unwrap();
        t.insert(
            "tool".to_string(),
            vec![
                TimedTransform { time_ns: Some(25), parent: "base".into(), pose: ahead },
                TimedTransform { time_ns: Some(50), parent: "base".into(), pose: ahead },
            ],
        );
        let (root, poses) = frame_trajectory(&t, "tool").unwrap();
        assert_eq!(root, "map");
        let xs: Vec<(i64, f64)> = poses.iter().map(|(s, p)| (*s, p.translation.x)).collect();
        assert_eq!(xs.len(), 2);
        assert_eq!(xs[0].0, 25);
        assert!((xs[0].1 - 3.5).abs() < 1e-12, "{xs:?}");
        assert!((xs[1].1 - 6.0).abs() < 1e-12, "{xs:?}");
        assert_eq!(descendants(&t, "base", 30), vec!["tool".to_string()]);
    }
}
