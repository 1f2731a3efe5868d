//! Round trips through the writers and the reader, and hostile inputs.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};

use nalgebra::{UnitQuaternion, Vector3};

use super::*;
use crate::demo::Demonstration;
use crate::geometry::Pose;

fn names(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

fn planar_demo(n: usize, gripper: bool) -> Demonstration {
    let positions: Vec<Vector3<f64>> =
        (0..n).map(|i| Vector3::new(i as f64 * 0.1, (i as f64 * 0.3).sin(), 0.0)).collect();
    let frames = vec![Pose::planar(1.0, 2.0, 0.5).unwrap(), Pose::planar(-1.0, 0.5, -2.0).unwrap()];
    let d = Demonstration::uniform(2, 0.01, positions, frames).unwrap();
    if gripper {
        d.with_gripper((0..n).map(|i| (i % 7) as f64 / 7.0).collect()).unwrap()
    } else {
        d
    }
}

fn spatial_demo(n: usize) -> Demonstration {
    let positions: Vec<Vector3<f64>> =
        (0..n).map(|i| Vector3::new(i as f64 * 0.1, 0.2, 0.05 * i as f64)).collect();
    let frames = vec![Pose::spatial([0.3, 0.1, 0.5], [0.1, 0.2, 0.3, 0.9]).unwrap()];
    let orientations =
        (0..n).map(|i| UnitQuaternion::from_euler_angles(0.1 * i as f64, 0.2, 0.0)).collect();
    Demonstration::uniform(3, 0.002, positions, frames)
        .unwrap()
        .with_orientations(orientations)
        .unwrap()
}

fn assert_same(a: &Demonstration, b: &Demonstration) {
    assert_eq!(a.dim(), b.dim());
    assert_eq!(a.len(), b.len());
    for (x, y) in a.times().iter().zip(b.times()) {
        assert!((x - y).abs() < 1e-9, "{x} vs {y}");
    }
    for (x, y) in a.positions().iter().zip(b.positions()) {
        assert!((x - y).norm() < 1e-12);
    }
    for (x, y) in a.frames().iter().zip(b.frames()) {
        assert!((x.translation - y.translation).norm() < 1e-12);
        assert!(x.rotation.angle_to(&y.rotation) < 1e-9);
    }
    assert_eq!(a.gripper(), b.gripper());
    match (a.orientations(), b.orientations()) {
        (Some(x), Some(y)) => {
            for (p, q) in x.iter().zip(y) {
                assert!(p.angle_to(q) < 1e-9);
            }
        }
        (None, None) => {}
        _ => panic!("orientation channel differs"),
    }
}

#[test]
fn ros2_round_trip_every_layout() {
    let dir = tempfile::tempdir().unwrap();
    let demo = planar_demo(40, true);
    let frame_names = names(&["shelf", "cup"]);
    for (i, (compression, chunked)) in [
        (Compression::Zstd, true),
        (Compression::Lz4, true),
        (Compression::None, true),
        (Compression::None, false),
    ]
    .into_iter()
    .enumerate()
    {
        let path = dir.path().join(format!("d{i}.mcap"));
        let o = Ros2WriteOptions { compression, chunked, ..Default::default() };
        write_demonstration_ros2(&path, &demo, &frame_names, &o).unwrap();
        let r = read_demonstration(&path, &ReadOptions::default()).unwrap();
        // Default frames come sorted by name.
        assert_eq!(r.frame_names, names(&["cup", "shelf"]));
        assert_eq!(r.trajectory_topic, "/pose");
        assert_eq!(r.gripper_topic.as_deref(), Some("/gripper"));
        let picked = ReadOptions { frames: Some(frame_names.clone()), ..Default::default() };
        let r = read_demonstration(&path, &picked).unwrap();
        assert_same(&r.demo, &demo);
        assert_eq!(r.start_ns, o.start_ns);
    }
    // No temporary file is left beside the outputs.
    let left: Vec<_> =
        std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(left.len(), 4, "{left:?}");
}

#[test]
fn spatial_round_trip_and_forced_planar() {
    let dir = tempfile::tempdir().unwrap();
    let demo = spatial_demo(30);
    let path = dir.path().join("s.mcap");
    write_demonstration_ros2(&path, &demo, &names(&["bin"]), &Ros2WriteOptions::default()).unwrap();
    let r = read_demonstration(&path, &ReadOptions::default()).unwrap();
    assert_same(&r.demo, &demo);
    let flat =
        read_demonstration(&path, &ReadOptions { dim: Some(2), ..Default::default() }).unwrap();
    assert_eq!(flat.demo.dim(), 2);
    assert!(flat.demo.positions().iter().all(|p| p.z == 0.0));
    assert!(matches!(
        read_demonstration(&path, &ReadOptions { dim: Some(4), ..Default::default() }),
        Err(McapError::BadDimension(4))
    ));
}

#[test]
fn foxglove_rollout_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let demo = spatial_demo(20);
    let path = dir.path().join("r.mcap");
    let frame_names = names(&["bin"]);
    let rollout = FoxgloveRollout {
        positions: demo.positions(),
        orientations: demo.orientations(),
        frames: demo.frames(),
        frame_names: &frame_names,
        dt: 0.002,
        world_frame: "world",
        start_ns: 5_000_000_000,
        publish_frames: true,
        state: None,
    };
    write_rollout_foxglove(&path, &rollout).unwrap();
    let r = read_demonstration(&path, &ReadOptions::default()).unwrap();
    assert_eq!(r.trajectory_topic, "/rollout/pose");
    assert_eq!(r.frame_names, frame_names);
    assert_same(&r.demo, &demo);
    let inv = inspect(&expand_inputs(&[path]).unwrap()[0]).unwrap();
    let topics: Vec<_> = inv.channels.iter().map(|c| c.topic.as_str()).collect();
    assert_eq!(topics, ["/rollout/path", "/rollout/pose", "/tf"]);
    assert_eq!(inv.messages(), 22);
    assert!((inv.duration_s() - 19.0 * 0.002).abs() < 1e-9);
}

/// A hand-built file: each entry is (topic, message encoding, schema name, schema encoding,
/// payloads with log times).
type Channel<'a> = (&'a str, &'a str, &'a str, &'a str, Vec<(u64, Vec<u8>)>);

fn build(path: &Path, channels: &[Channel<'_>]) {
    let mut w = ::mcap::Writer::new(Cursor::new(Vec::new())).unwrap();
    let none = BTreeMap::new();
    let mut seq = 0;
    for (topic, enc, schema, schema_enc, messages) in channels {
        let s = w.add_schema(schema, schema_enc, b"").unwrap();
        let c = w.add_channel(s, topic, enc, &none).unwrap();
        for (t, data) in messages {
            let header = ::mcap::records::MessageHeader {
                channel_id: c,
                sequence: seq,
                log_time: *t,
                publish_time: *t,
            };
            seq += 1;
            w.write_to_known_channel(&header, data).unwrap();
        }
    }
    w.finish().unwrap();
    std::fs::write(path, w.into_inner().into_inner()).unwrap();
}

fn poses(n: usize, frame: &str, q: [f64; 4]) -> Vec<(u64, Vec<u8>)> {
    (0..n)
        .map(|i| {
            let ns = 1_000_000_000 + i as i64 * 10_000_000;
            (ns as u64, cdr::encode_pose_stamped(ns, frame, [i as f64 * 0.1, 0.0, 0.0], q))
        })
        .collect()
}

fn tf_static(children: &[(&str, &str, [f64; 3])]) -> Vec<(u64, Vec<u8>)> {
    let t: Vec<RawTransform> = children
        .iter()
        .map(|(p, c, x)| RawTransform {
            stamp_ns: Some(0),
            parent: p.to_string(),
            child: c.to_string(),
            translation: *x,
            rotation: Some([0.0, 0.0, 0.0, 1.0]),
        })
        .collect();
    vec![(1, cdr::encode_tf_message(0, &t))]
}

const ID: [f64; 4] = [0.0, 0.0, 0.0, 1.0];
const PS: &str = "geometry_msgs/msg/PoseStamped";
const TF: &str = "tf2_msgs/msg/TFMessage";

fn read(path: &Path) -> Result<Recording, McapError> {
    read_demonstration(path, &ReadOptions::default())
}

#[test]
fn bad_inputs_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n);
    let frames = tf_static(&[("world", "a", [1.0, 0.0, 0.0])]);

    build(&p("none.mcap"), &[("/tf_static", "cdr", TF, "ros2msg", frames.clone())]);
    let e = read(&p("none.mcap")).unwrap_err();
    assert!(matches!(e, McapError::NoPoseTopic { .. }), "{e}");
    assert!(e.to_string().contains("none.mcap") && e.to_string().contains("/tf_static"));

    let two = [
        ("/a", "cdr", PS, "ros2msg", poses(10, "world", ID)),
        ("/b", "cdr", PS, "ros2msg", poses(10, "world", ID)),
        ("/tf_static", "cdr", TF, "ros2msg", frames.clone()),
    ];
    build(&p("two.mcap"), &two);
    let e = read(&p("two.mcap")).unwrap_err();
    assert!(e.to_string().contains("/a, /b") && e.to_string().contains("--pose-topic"), "{e}");
    let chosen = ReadOptions { pose_topic: Some("/b".into()), ..Default::default() };
    assert!(read_demonstration(&p("two.mcap"), &chosen).is_ok());
    let missing = ReadOptions { pose_topic: Some("/c".into()), ..Default::default() };
    let e = read_demonstration(&p("two.mcap"), &missing).unwrap_err();
    assert!(matches!(e, McapError::PoseTopicNotFound { .. }), "{e}");

    // A selected topic with an unknown schema.
    build(
        &p("odd.mcap"),
        &[
            ("/odom", "cdr", "sensor_msgs/msg/Imu", "ros2msg", vec![(1, vec![0, 1, 0, 0])]),
            ("/pose", "cdr", PS, "ros2msg", poses(10, "world", ID)),
            ("/tf_static", "cdr", TF, "ros2msg", frames.clone()),
        ],
    );
    let odom = ReadOptions { pose_topic: Some("/odom".into()), ..Default::default() };
    let e = read_demonstration(&p("odd.mcap"), &odom).unwrap_err();
    assert!(
        matches!(&e, McapError::UnsupportedSchema { schema, .. } if schema == "sensor_msgs/msg/Imu"),
        "{e}"
    );
    // Unrelated channels are skipped without decoding: the garbage /odom payload is fine.
    assert!(read(&p("odd.mcap")).is_ok());

    let e = read_demonstration(
        &p("odd.mcap"),
        &ReadOptions { frames: Some(names(&["b"])), ..Default::default() },
    )
    .unwrap_err();
    assert!(e.to_string().contains("'b' not found") && e.to_string().contains(": a"), "{e}");

    build(
        &p("empty.mcap"),
        &[
            ("/pose", "cdr", PS, "ros2msg", vec![]),
            ("/tf_static", "cdr", TF, "ros2msg", frames.clone()),
        ],
    );
    assert!(matches!(read(&p("empty.mcap")), Err(McapError::EmptyTrajectory { .. })));

    build(
        &p("zero.mcap"),
        &[
            ("/pose", "cdr", PS, "ros2msg", poses(10, "world", [0.0; 4])),
            ("/tf_static", "cdr", TF, "ros2msg", frames.clone()),
        ],
    );
    // Orientation is unused in 2D: a zero quaternion is no error there, but is in 3D.
    assert_eq!(read(&p("zero.mcap")).unwrap().demo.dim(), 2);
    let spatial = ReadOptions { dim: Some(3), ..ReadOptions::default() };
    let e = read_demonstration(&p("zero.mcap"), &spatial).unwrap_err();
    assert!(matches!(e, McapError::ZeroQuaternion { index: 0, .. }), "{e}");

    let mut nan = poses(10, "world", ID);
    nan[3].1 = cdr::encode_pose_stamped(5, "world", [f64::NAN, 0.0, 0.0], ID);
    build(
        &p("nan.mcap"),
        &[
            ("/pose", "cdr", PS, "ros2msg", nan),
            ("/tf_static", "cdr", TF, "ros2msg", frames.clone()),
        ],
    );
    let e = read(&p("nan.mcap")).unwrap_err();
    assert!(
        matches!(&e, McapError::NonFinite { index: 3, field, .. } if field == "pose.position.x"),
        "{e}"
    );

    let mut zipped = poses(10, "world", ID);
    zipped[0].1 = [&ZSTD_MAGIC[..], &[1, 2, 3, 4]].concat();
    build(
        &p("zstd_msg.mcap"),
        &[
            ("/pose", "cdr", PS, "ros2msg", zipped),
            ("/tf_static", "cdr", TF, "ros2msg", frames.clone()),
        ],
    );
    // A zstd frame where the CDR payload belongs is unpacked; a broken one is an error.
    let e = read(&p("zstd_msg.mcap")).unwrap_err();
    assert!(matches!(&e, McapError::Decode { field, .. } if field.contains("zstd")), "{e}");

    build(&p("noframes.mcap"), &[("/pose", "cdr", PS, "ros2msg", poses(10, "world", ID))]);
    assert!(matches!(read(&p("noframes.mcap")), Err(McapError::NoFrames { .. })));

    // Truncated at every length: an error, never a panic.
    build(
        &p("good.mcap"),
        &[
            ("/pose", "cdr", PS, "ros2msg", poses(10, "world", ID)),
            ("/tf_static", "cdr", TF, "ros2msg", frames),
        ],
    );
    let good = std::fs::read(p("good.mcap")).unwrap();
    assert!(read(&p("good.mcap")).is_ok());
    for cut in (0..good.len()).step_by(7) {
        std::fs::write(p("cut.mcap"), &good[..cut]).unwrap();
        let e = read(&p("cut.mcap")).unwrap_err();
        assert!(e.to_string().contains("cut.mcap"), "{e}");
    }
    // Flipped bytes: any outcome but a panic.
    for i in 8..good.len() - 8 {
        let mut bad = good.clone();
        bad[i] ^= 0x5a;
        std::fs::write(p("flip.mcap"), &bad).unwrap();
        let _ = read(&p("flip.mcap"));
    }
    assert!(matches!(read(&p("missing.mcap")), Err(McapError::Io { .. })));
}

#[test]
fn rosbag_directories_and_folders() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("bag");
    std::fs::create_dir(&bag).unwrap();
    let frames = tf_static(&[("world", "a", [1.0, 0.0, 0.0]), ("a", "b", [0.0, 2.0, 0.0])]);
    let all = poses(20, "world", ID);
    build(
        &bag.join("bag_0.mcap"),
        &[
            ("/tf_static", "cdr", TF, "ros2msg", frames),
            ("/pose", "cdr", PS, "ros2msg", all[..12].to_vec()),
        ],
    );
    build(&bag.join("bag_1.mcap"), &[("/pose", "cdr", PS, "ros2msg", all[12..].to_vec())]);
    std::fs::write(
        bag.join("metadata.yaml"),
        "rosbag2_bagfile_information:\n  version: 8\n  storage_identifier: mcap\n  relative_file_paths:\n    - bag_0.mcap\n    - bag_1.mcap\n",
    )
    .unwrap();
    let r = read_demonstration(&bag, &ReadOptions::default()).unwrap();
    assert_eq!(r.demo.len(), 20);
    assert_eq!(r.files.len(), 2);
    assert_eq!(r.frame_names, names(&["a", "b"]));
    // b chains through a: (1, 0) + (0, 2).
    assert!((r.demo.frames()[1].translation - Vector3::new(1.0, 2.0, 0.0)).norm() < 1e-12);

    // A folder holding the bag and a file reads both, sorted.
    let demo = planar_demo(10, false);
    write_demonstration_ros2(
        &dir.path().join("a.mcap"),
        &demo,
        &names(&["a", "b"]),
        &Default::default(),
    )
    .unwrap();
    let set = read_demonstrations(&[dir.path().to_path_buf()], &ReadOptions::default()).unwrap();
    assert_eq!(set.len(), 2);
    assert_eq!(set[0].source, dir.path().join("a.mcap"));
    assert_eq!(set[1].source, bag);

    let sqlite = dir.path().join("sq");
    std::fs::create_dir(&sqlite).unwrap();
    std::fs::write(sqlite.join("metadata.yaml"), "storage_identifier: sqlite3\n").unwrap();
    let e = read_demonstration(&sqlite, &ReadOptions::default()).unwrap_err();
    assert!(e.to_string().contains("no recording files (.mcap, .db3)"), "{e}");
    std::fs::write(sqlite.join("metadata.yaml"), "storage_identifier: rosbag_v2\n").unwrap();
    let e = read_demonstration(&sqlite, &ReadOptions::default()).unwrap_err();
    assert!(e.to_string().contains("'rosbag_v2'; tpgp reads mcap and sqlite3"), "{e}");
    let empty = dir.path().join("nothing");
    std::fs::create_dir(&empty).unwrap();
    assert!(matches!(
        read_demonstrations(&[empty], &ReadOptions::default()),
        Err(McapError::NoInputs { .. })
    ));
}

#[test]
fn protobuf_and_json_channels() {
    use super::protobuf::tests as pb;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fox.mcap");
    let traj: Vec<(u64, Vec<u8>)> = (0..10)
        .map(|i| {
            let ns = 2_000_000_000 + i * 1_000_000;
            (ns as u64, pb::encode_pose_in_frame(ns, "map", [i as f64, 1.0, 0.0], ID))
        })
        .collect();
    let mut tfs = Vec::new();
    pb::msg(
        1,
        &pb::encode_frame_transform("map", "goal", [3.0, 4.0, 0.0], [0.0, 0.0, 1.0, 0.0]),
        &mut tfs,
    );
    build(
        &path,
        &[
            ("/ee", "protobuf", "foxglove.PoseInFrame", "protobuf", traj),
            ("/tf", "protobuf", "foxglove.FrameTransforms", "protobuf", vec![(2_000_000_000, tfs)]),
            ("/gripper", "json", "", "", vec![(2_000_000_000, br#"{"value": 0.5}"#.to_vec())]),
        ],
    );
    let r = read(&path).unwrap();
    assert_eq!(r.frame_names, names(&["goal"]));
    assert_eq!(r.trajectory_frame, "map");
    assert_eq!(r.demo.dim(), 2);
    assert!((r.demo.frames()[0].yaw().abs() - std::f64::consts::PI).abs() < 1e-12);
    assert_eq!(r.demo.gripper().unwrap(), &[0.5; 10]);
    assert!((r.demo.times()[9] - 0.009).abs() < 1e-12);
}

#[test]
fn inventory_lists_channels_without_messages() {
    let dir = tempfile::tempdir().unwrap();
    let path: PathBuf = dir.path().join("e.mcap");
    build(
        &path,
        &[
            ("/pose", "cdr", PS, "ros2msg", vec![]),
            ("/x", "json", "X", "jsonschema", vec![(5, b"{}".to_vec())]),
        ],
    );
    let inv = inspect(&expand_inputs(std::slice::from_ref(&path)).unwrap()[0]).unwrap();
    assert_eq!(inv.channels.len(), 2);
    assert_eq!(inv.channels[0].messages, 0);
    assert_eq!(inv.messages(), 1);
}

#[test]
fn limits_refuse_oversized_recordings_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("big.mcap");
    let frames = tf_static(&[("world", "a", [1.0, 0.0, 0.0])]);
    let camera = (0..3).map(|i| (i, vec![7u8; 64 << 10])).collect();
    build(
        &path,
        &[
            ("/pose", "cdr", PS, "ros2msg", poses(50, "world", ID)),
            ("/tf_static", "cdr", TF, "ros2msg", frames),
            ("/camera", "cdr", "sensor_msgs/msg/Image", "ros2msg", camera),
        ],
    );
    let with = |limits: ReadLimits| ReadOptions { limits, ..ReadOptions::default() };
    let base = ReadLimits::default();
    // At the limits exactly: 50 samples, 51 decoded messages, 64 KiB + header records.
    let exact = ReadLimits {
        max_samples: 50,
        max_messages: 51,
        max_record_bytes: (64 << 10) + 22,
        ..ReadLimits::default()
    };
    assert_eq!(read_demonstration(&path, &with(exact)).unwrap().demo.len(), 50);

    let e = read_demonstration(&path, &with(ReadLimits { max_samples: 49, ..base })).unwrap_err();
    let m = e.to_string();
    assert!(matches!(e, McapError::LimitExceeded { field: "max_samples", limit: 49, .. }), "{m}");
    assert!(m.contains("big.mcap") && m.contains("/pose") && m.contains("--max-samples"), "{m}");

    let e = read_demonstration(&path, &with(ReadLimits { max_messages: 50, ..base })).unwrap_err();
    let m = e.to_string();
    assert!(matches!(e, McapError::LimitExceeded { field: "max_messages", .. }), "{m}");
    assert!(m.contains("50 messages") && m.contains("--max-messages"), "{m}");

    // The camera images are never decoded, but a record over the byte limit is still refused.
    let small = ReadLimits { max_record_bytes: 32 << 10, ..base };
    let e = read_demonstration(&path, &with(small)).unwrap_err();
    let m = e.to_string();
    assert!(matches!(e, McapError::LimitExceeded { field: "max_record_bytes", .. }), "{m}");
    assert!(m.contains("32768 bytes") && m.contains("--max-record-bytes"), "{m}");
    let source = expand_inputs(std::slice::from_ref(&path)).unwrap().remove(0);
    assert!(matches!(inspect_with(&source, &small), Err(McapError::LimitExceeded { .. })));
    assert_eq!(inspect(&source).unwrap().messages(), 54);
}

#[test]
fn bytes_entry_points_match_the_file_readers() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("d.mcap");
    let demo = planar_demo(30, true);
    let o = Ros2WriteOptions::default();
    write_demonstration_ros2(&path, &demo, &names(&["shelf", "cup"]), &o).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let from_file = read(&path).unwrap();
    let from_bytes = read_demonstration_bytes(&bytes, &path, &ReadOptions::default()).unwrap();
    assert_eq!(from_file, from_bytes);
    let source = expand_inputs(std::slice::from_ref(&path)).unwrap().remove(0);
    assert_eq!(inspect(&source).unwrap(), inspect_bytes(&bytes, &path).unwrap());
    // Every truncation is an error naming the file, never a panic.
    for n in (0..bytes.len()).step_by(97) {
        let e = read_demonstration_bytes(&bytes[..n], &path, &ReadOptions::default());
        assert!(e.unwrap_err().to_string().contains("d.mcap"), "cut at {n}");
    }
}

#[test]
fn oversized_bag_metadata_is_refused_unread() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("bag");
    std::fs::create_dir(&bag).unwrap();
    // Sparse: 17 MiB on paper, nothing on disk.
    let f = std::fs::File::create(bag.join("metadata.yaml")).unwrap();
    f.set_len(17 << 20).unwrap();
    let e = expand_inputs(&[bag]).unwrap_err().to_string();
    assert!(e.contains("metadata.yaml is 17825792 bytes"), "{e}");
}

/// One `/tf` message per pose time, `child` of `parent` at `at(i)`.
fn tf_moving(
    parent: &str,
    child: &str,
    n: usize,
    at: impl Fn(usize) -> [f64; 3],
) -> Vec<(u64, Vec<u8>)> {
    (0..n)
        .map(|i| {
            let ns = 1_000_000_000 + i as i64 * 10_000_000;
            let t = RawTransform {
                stamp_ns: Some(ns),
                parent: parent.to_string(),
                child: child.to_string(),
                translation: at(i),
                rotation: Some(ID),
            };
            (ns as u64, cdr::encode_tf_message(ns, &[t]))
        })
        .collect()
}

#[test]
fn default_frames_leave_out_the_world_and_the_robot() {
    // Issue 19: a realistic TF tree (map, odom, the robot's base and camera) beside two task
    // frames. Only the task frames are taken, and what was left out is said.
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("tree.mcap");
    let tree = tf_static(&[
        ("map", "odom", [0.0; 3]),
        ("odom", "base_footprint", [0.1, 0.0, 0.0]),
        ("base_footprint", "base_link", [0.0, 0.0, 0.1]),
        ("base_link", "camera_link", [0.2, 0.0, 0.3]),
        ("map", "pick", [1.0, 1.0, 0.0]),
        ("map", "drop", [2.0, -1.0, 0.0]),
    ]);
    build(
        &file,
        &[
            ("/tf_static", "cdr", TF, "ros2msg", tree),
            ("/pose", "cdr", PS, "ros2msg", poses(10, "map", ID)),
        ],
    );
    let r = read(&file).unwrap();
    let mut names = r.frame_names.clone();
    names.sort();
    assert_eq!(names, ["drop", "pick"]);
    let note =
        r.notes.iter().find(|n| n.contains("left out")).expect("a note on the frames left out");
    for f in ["base_footprint", "camera_link", "--frame"] {
        assert!(note.contains(f), "{note}");
    }
}

#[test]
fn fifty_static_links_are_refused_naming_frame() {
    // Issue 20 item 9: every static child frame was a task frame (50 URDF links took 18 s).
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("links.mcap");
    let names: Vec<String> = (0..50).map(|i| format!("link_{i}")).collect();
    let links: Vec<(&str, &str, [f64; 3])> = names
        .iter()
        .enumerate()
        .map(|(i, n)| ("world", n.as_str(), [i as f64, 0.0, 0.0]))
        .collect();
    build(
        &file,
        &[
            ("/tf_static", "cdr", TF, "ros2msg", tf_static(&links)),
            ("/pose", "cdr", PS, "ros2msg", poses(10, "world", ID)),
        ],
    );
    let e = read(&file).unwrap_err();
    assert!(matches!(e, McapError::TooManyFrames { count: 50, .. }), "{e}");
    assert!(e.to_string().contains("--frame NAME"), "{e}");
    // Named, two of them are read.
    let options = ReadOptions {
        frames: Some(vec!["link_3".into(), "link_7".into()]),
        ..ReadOptions::default()
    };
    assert_eq!(read_demonstration(&file, &options).unwrap().frame_names, ["link_3", "link_7"]);
}

#[test]
fn dropped_samples_gaps_and_identical_demos_are_noted() {
    let dir = tempfile::tempdir().unwrap();
    let frames = tf_static(&[("world", "a", [1.0, 0.0, 0.0])]);
    // Sample 3 sent twice with its stamp (a duplicate the reader drops), and a 0.5 s pause
    // (50 periods) between samples 6 and 7.
    let mut p = poses(12, "world", ID);
    p.insert(4, p[3].clone());
    for (t, data) in p.iter_mut().skip(8) {
        let ns = *t as i64 + 490_000_000;
        *t = ns as u64;
        let i = ((ns - 1_000_000_000 - 490_000_000) / 10_000_000) as f64;
        *data = cdr::encode_pose_stamped(ns, "world", [i * 0.1, 0.0, 0.0], ID);
    }
    let demos = dir.path().join("demos");
    std::fs::create_dir(&demos).unwrap();
    let a = demos.join("a.mcap");
    build(&a, &[("/tf_static", "cdr", TF, "ros2msg", frames), ("/pose", "cdr", PS, "ros2msg", p)]);
    std::fs::copy(&a, demos.join("b.mcap")).unwrap();
    let rs = read_demonstrations(&[demos], &ReadOptions::default()).unwrap();
    assert_eq!(rs.len(), 2);
    let r = &rs[0];
    assert_eq!((r.duplicates_dropped, r.demo.len()), (1, 12));
    let has = |r: &Recording, s: &str| r.notes.iter().any(|n| n.contains(s));
    assert!(
        has(r, "1 of 13 samples on /pose repeat the previous sample's time stamp"),
        "{:?}",
        r.notes
    );
    assert!(has(r, "a gap of 0.500 s between samples 6 and 7"), "{:?}", r.notes);
    assert!(!has(r, "same demonstration"), "{:?}", r.notes);
    assert!(has(&rs[1], "holds the same demonstration as"), "{:?}", rs[1].notes);
}

#[test]
fn a_frame_moving_with_the_trajectory_is_noted_as_attached() {
    // A camera on the arm, published on /tf at the arm's position plus a fixed offset, named
    // as a task frame: it is said to look attached to the robot.
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("attached.mcap");
    let cam = tf_moving("world", "wrist_cam", 10, |i| [i as f64 * 0.1 + 0.05, 0.2, 0.0]);
    let tree = tf_static(&[("world", "goal", [3.0, 0.0, 0.0])]);
    build(
        &file,
        &[
            ("/tf_static", "cdr", TF, "ros2msg", tree),
            ("/tf", "cdr", TF, "ros2msg", cam),
            ("/pose", "cdr", PS, "ros2msg", poses(10, "world", ID)),
        ],
    );
    let options = ReadOptions {
        frames: Some(vec!["goal".into(), "wrist_cam".into()]),
        ..ReadOptions::default()
    };
    let r = read_demonstration(&file, &options).unwrap();
    assert!(
        r.notes.iter().any(|n| n.contains("frame 'wrist_cam' moves with the trajectory")),
        "{:?}",
        r.notes
    );
    assert!(!r.notes.iter().any(|n| n.contains("'goal'")), "{:?}", r.notes);
}
