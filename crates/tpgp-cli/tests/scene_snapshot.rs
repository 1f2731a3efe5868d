//! `tpgp rollout --frames-from` on scene snapshots (issue 17, item 4): a recording with the
//! frames and a single pose (the start), and one with the frames alone plus `--start`.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;
use std::process::Command;

use tpgp_core::mcap::{
    POSE_STAMPED_SCHEMA, ReadOptions, TF_MESSAGE_SCHEMA, encode_pose_stamped, encode_tf_message,
    read_demonstration,
};

const T0: i64 = 1_700_000_000_000_000_000;

fn data(rel: &str) -> String {
    format!("{}/../../data/{rel}", env!("CARGO_MANIFEST_DIR"))
}

/// A snapshot with the frames of `demo_000` and `poses` poses at its start.
fn snapshot(path: &Path, poses: usize) {
    let r = read_demonstration(
        Path::new(&data("two_frame/test/demo_000.mcap")),
        &ReadOptions::default(),
    )
    .unwrap();
    let mut w = mcap::WriteOptions::new().create(Cursor::new(Vec::new())).unwrap();
    let none = BTreeMap::new();
    let ts =
        w.add_schema("tf2_msgs/msg/TFMessage", "ros2msg", TF_MESSAGE_SCHEMA.as_bytes()).unwrap();
    let tf = w.add_channel(ts, "/tf_static", "cdr", &none).unwrap();
    let ps = w
        .add_schema("geometry_msgs/msg/PoseStamped", "ros2msg", POSE_STAMPED_SCHEMA.as_bytes())
        .unwrap();
    let pose = w.add_channel(ps, "/pose", "cdr", &none).unwrap();
    let h = |ch, seq, ns: i64| mcap::records::MessageHeader {
        channel_id: ch,
        sequence: seq,
        log_time: ns as u64,
        publish_time: ns as u64,
    };
    let frames: Vec<(String, tpgp_core::Pose)> =
        r.frame_names.iter().cloned().zip(r.demo.frames().iter().copied()).collect();
    w.write_to_known_channel(&h(tf, 0, T0), &encode_tf_message(T0, "world", &frames)).unwrap();
    let p = r.demo.positions()[0];
    for i in 0..poses {
        let data = encode_pose_stamped(T0, "world", [p.x, p.y, 0.0], [0.0, 0.0, 0.0, 1.0]);
        w.write_to_known_channel(&h(pose, i as u32 + 1, T0 + i as i64), &data).unwrap();
    }
    w.finish().unwrap();
    std::fs::write(path, w.into_inner().into_inner()).unwrap();
}

fn tpgp(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_tpgp")).arg("-q").args(args).output().unwrap()
}

#[test]
fn rollout_from_a_snapshot_with_one_pose_or_none() {
    let dir = tempfile::tempdir().unwrap();
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let model = dir.path().join("m.json");
    let out = tpgp(&["train", &data("two_frame/train"), "-o", &s(&model), "--no-select"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));

    let one = dir.path().join("one.mcap");
    snapshot(&one, 1);
    let csv = dir.path().join("one.csv");
    let out = tpgp(&["rollout", &s(&model), "--frames-from", &s(&one), "-o", &s(&csv)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.lines().count() > 10, "{text}");

    let none = dir.path().join("none.mcap");
    snapshot(&none, 0);
    let out = tpgp(&["rollout", &s(&model), "--frames-from", &s(&none), "-o", &s(&csv)]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--start"));
    let out = tpgp(&[
        "rollout",
        &s(&model),
        "--frames-from",
        &s(&none),
        "--start",
        "0,0",
        "-o",
        &s(&csv),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // The rollout starts where --start says: columns step, phi, x, y.
    let first = std::fs::read_to_string(&csv).unwrap();
    let row: Vec<f64> =
        first.lines().nth(1).unwrap().split(',').map(|v| v.parse().unwrap()).collect();
    assert_eq!((row[2], row[3]), (0.0, 0.0), "{row:?}");
}
