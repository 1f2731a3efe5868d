//! The recordings ROS users have, written by ROS tools (rosbags, mcap-ros2-support), never by
//! tpgp: sqlite3 bags, compressed bags, Odometry trajectories, the end effector as a TF
//! frame, a JointState gripper, frames that move. The recordings are made at test time by
//! `tests/ros/make_recordings.py` with the tools venv's Python (`TPGP_PYTHON`, as
//! `scripts/test.sh` sets it); without one the tests skip, and with
//! `TPGP_REQUIRE_PYTHON_MCAP=1` they fail instead.

mod support;

use std::path::Path;
use std::process::{Command, Output};
use std::sync::OnceLock;

use tpgp_core::mcap::{ReadOptions, read_demonstration};

/// A Python that can import rosbags and mcap_ros2, if there is one.
fn python() -> Option<String> {
    support::python_with("rosbags.rosbag2, mcap_ros2.writer", "rosbags and mcap-ros2-support")
}

const SCENARIOS: [&str; 12] = [
    "sqlite",
    "sqlite_file_zstd",
    "sqlite_message_zstd",
    "mcap_file_zstd",
    "moving",
    "map",
    "odometry",
    "pose_frame",
    "joint_gripper",
    "pose_cov",
    "transform",
    "ros1",
];

/// The recordings, made once per test run; `None` when there is no Python to make them.
fn recordings() -> Option<&'static Path> {
    static DIR: OnceLock<Option<tempfile::TempDir>> = OnceLock::new();
    DIR.get_or_init(|| {
        let py = python()?;
        let dir = tempfile::tempdir().expect("temp dir");
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/ros/make_recordings.py");
        let out = Command::new(py)
            .arg(script)
            .arg(dir.path())
            .args(SCENARIOS)
            .output()
            .expect("run make_recordings.py");
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        Some(dir)
    })
    .as_ref()
    .map(|d| d.path())
}

fn truth(dir: &Path, key: &str) -> serde_json::Value {
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).unwrap()).unwrap();
    t[key].clone()
}

fn tpgp(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tpgp")).arg("-q").args(args).output().expect("run tpgp")
}

fn ok(args: &[&str]) -> (String, String) {
    let out = tpgp(args);
    let (so, se) = (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    );
    assert!(out.status.success(), "tpgp {args:?} failed:\n{so}\n{se}");
    (so, se)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The first and last positions and the frames match what the writer was given.
fn check_against_truth(path: &Path, options: &ReadOptions, t: &serde_json::Value) {
    let r = read_demonstration(path, options).unwrap_or_else(|e| panic!("{e}"));
    let f = |v: &serde_json::Value, i: usize| v[i].as_f64().unwrap();
    let first = r.demo.positions()[0];
    let last = r.demo.positions()[r.demo.len() - 1];
    assert!((first.x - f(&t["first"], 0)).abs() < 1e-9, "{}: first {first:?}", path.display());
    assert!((last.y - f(&t["last"], 1)).abs() < 1e-9, "{}: last {last:?}", path.display());
    assert_eq!(r.demo.len(), 40, "{}", path.display());
    for (k, name) in r.frame_names.iter().enumerate() {
        let g = &t["frames"][name];
        assert!((r.demo.frames()[k].translation.x - f(g, 0)).abs() < 1e-9, "{name}");
    }
}

#[test]
fn sqlite3_bags_train_and_evaluate() {
    let Some(dir) = recordings() else { return };
    let bags = dir.join("sqlite");
    for i in 0..4 {
        let bag = bags.join(format!("bag_{i}"));
        check_against_truth(&bag, &ReadOptions::default(), &truth(dir, &format!("sqlite/bag_{i}")));
    }
    let (inspect, _) = ok(&["inspect", s(&bags.join("bag_0"))]);
    assert!(
        inspect.contains("/pose") && inspect.contains("geometry_msgs/msg/PoseStamped"),
        "{inspect}"
    );
    assert!(inspect.contains("trajectory: /pose in frame 'world', 40 samples"), "{inspect}");
    let out = tempfile::tempdir().unwrap();
    let model = out.path().join("m.json");
    ok(&["train", s(&bags), "-o", s(&model), "--no-select"]);
    let (eval, _) = ok(&["eval", s(&model), s(&bags)]);
    assert!(eval.contains("bag_3"), "{eval}");
}

#[test]
fn compressed_bags_read_like_plain_ones() {
    let Some(dir) = recordings() else { return };
    for scenario in ["sqlite_file_zstd", "sqlite_message_zstd", "mcap_file_zstd"] {
        let bag = dir.join(scenario).join("bag");
        check_against_truth(&bag, &ReadOptions::default(), &truth(dir, &format!("{scenario}/bag")));
        let (inspect, _) = ok(&["inspect", s(&bag)]);
        assert!(inspect.contains("40 samples"), "{scenario}: {inspect}");
    }
}

#[test]
fn odometry_is_a_trajectory() {
    let Some(dir) = recordings() else { return };
    let bag = dir.join("odometry/bag");
    check_against_truth(&bag, &ReadOptions::default(), &truth(dir, "odometry/bag"));
    let (inspect, _) = ok(&["inspect", s(&bag)]);
    assert!(inspect.contains("trajectory: /odom"), "{inspect}");
}

#[test]
fn pose_with_covariance_and_transform_stamped_are_trajectories() {
    let Some(dir) = recordings() else { return };
    for (scenario, topic) in [("pose_cov", "/amcl_pose"), ("transform", "/ee")] {
        let bag = dir.join(scenario).join("bag");
        check_against_truth(&bag, &ReadOptions::default(), &truth(dir, &format!("{scenario}/bag")));
        let (inspect, _) = ok(&["inspect", s(&bag)]);
        assert!(inspect.contains(&format!("trajectory: {topic} in frame 'world'")), "{inspect}");
    }
}

#[test]
fn bool_gripper_on_the_default_topic() {
    let Some(dir) = recordings() else { return };
    let bag = dir.join("pose_cov/bag");
    let r = read_demonstration(&bag, &ReadOptions::default()).unwrap();
    let g = r.demo.gripper().expect("a gripper channel from std_msgs/Bool");
    assert_eq!((g[0], g[19], g[20], g[39]), (0.0, 0.0, 1.0, 1.0));
}

#[test]
fn ros1_bag_is_refused_naming_the_converter() {
    let Some(dir) = recordings() else { return };
    let out = tpgp(&["inspect", s(&dir.join("ros1/demo.bag"))]);
    let text =
        format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(!out.status.success());
    assert!(text.contains("is a ROS 1 bag") && text.contains("rosbags-convert"), "{text}");
    assert_eq!(text.matches("ROS 1").count(), 1, "said once: {text}");
}

#[test]
fn pose_frame_reads_the_end_effector_from_tf() {
    let Some(dir) = recordings() else { return };
    let file = dir.join("pose_frame/demo.mcap");
    // No pose topic: without --pose-frame this is an error that names the channels.
    let out = tpgp(&["inspect", s(&file)]);
    assert!(!out.status.success());
    let options = ReadOptions { pose_frame: Some("tool0".into()), ..ReadOptions::default() };
    check_against_truth(&file, &options, &truth(dir, "pose_frame/demo.mcap"));
    let r = read_demonstration(&file, &options).unwrap();
    // The robot's base is no task frame.
    assert_eq!(r.frame_names, ["drop", "pick"]);
    assert_eq!(r.trajectory_frame, "world");
    let (inspect, _) = ok(&["inspect", s(&file), "--pose-frame", "tool0"]);
    assert!(
        inspect.contains("trajectory: /tf (frame tool0) in frame 'world', 40 samples"),
        "{inspect}"
    );
}

#[test]
fn joint_state_gripper() {
    let Some(dir) = recordings() else { return };
    let file = dir.join("joint_gripper/demo.mcap");
    let options = ReadOptions {
        gripper_topic: Some("/gripper/joint_states".into()),
        gripper_joint: Some("finger_joint".into()),
        ..ReadOptions::default()
    };
    let r = read_demonstration(&file, &options).unwrap();
    let g = r.demo.gripper().expect("a gripper channel");
    assert_eq!(g[0], 0.0);
    assert_eq!(g[39], 0.04);
    assert_eq!(g.iter().filter(|v| **v > 0.0).count(), 20);
    let (inspect, _) = ok(&[
        "inspect",
        s(&file),
        "--gripper-topic",
        "/gripper/joint_states",
        "--gripper-joint",
        "finger_joint",
    ]);
    assert!(inspect.contains("gripper on /gripper/joint_states"), "{inspect}");
    // Two joints and none named: a clear error naming both and the flag.
    let out = tpgp(&["inspect", s(&file), "--gripper-topic", "/gripper/joint_states"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("finger_joint, wrist") && text.contains("--gripper-joint"), "{text}");
}

#[test]
fn moving_frame_is_reported_with_its_motion() {
    let Some(dir) = recordings() else { return };
    let bag = dir.join("moving/bag");
    // Not a task frame by default (only on /tf), and said so.
    let (inspect, _) = ok(&["inspect", s(&bag)]);
    assert!(inspect.contains("published only on /tf") && inspect.contains("pick"), "{inspect}");
    let (inspect, _) = ok(&["inspect", s(&bag), "--frame", "pick", "--frame", "drop"]);
    assert!(
        inspect.contains("frame 'pick' moves during the demonstration, up to 1.8000"),
        "{inspect}"
    );
    let options =
        ReadOptions { frames: Some(vec!["pick".into(), "drop".into()]), ..ReadOptions::default() };
    let r = read_demonstration(&bag, &options).unwrap();
    assert!(r.notes.iter().any(|n| n.contains("'pick' moves")), "{:?}", r.notes);
}

fn python_reads_rollout(file: &Path) -> Option<serde_json::Value> {
    let py = python()?;
    let script = r#"
import json, sys
from mcap.reader import make_reader
frames, parents = set(), set()
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages():
        if channel.message_encoding != "json":
            continue
        d = json.loads(message.data)
        if "frame_id" in d:
            frames.add(d["frame_id"])
        for t in d.get("transforms", []):
            parents.add(t["parent_frame_id"])
print(json.dumps({"frames": sorted(frames), "parents": sorted(parents)}))
"#;
    let out = Command::new(py).args(["-c", script, s(file)]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    Some(serde_json::from_slice(&out.stdout).unwrap())
}

#[test]
fn rollout_of_a_map_recording_stays_in_map() {
    let Some(dir) = recordings() else { return };
    let bags = dir.join("map");
    let out = tempfile::tempdir().unwrap();
    let model = out.path().join("m.json");
    ok(&["train", s(&bags), "-o", s(&model), "--no-select"]);
    let rollout = out.path().join("r.mcap");
    ok(&["rollout", s(&model), "--frames-from", s(&bags.join("bag_0")), "-o", s(&rollout)]);
    let Some(seen) = python_reads_rollout(&rollout) else { return };
    assert_eq!(seen["frames"], serde_json::json!(["map"]), "{seen}");
    // No frame of the recording is re-published under a parent it does not have there.
    assert!(seen["parents"].as_array().unwrap().iter().all(|p| p == "map"), "{seen}");
}
