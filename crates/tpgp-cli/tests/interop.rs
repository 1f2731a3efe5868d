//! Interoperability: demonstration logs written by third-party tools (mcap-ros2-support,
//! rosbags, foxglove-sdk, the plain Python mcap writer with json, and three container layouts)
//! are decoded correctly (checked against the generator's ground truth), train, and roll out.
//! The fixtures and `truth.json` come from `tests/interop/make_fixtures.py`.

mod support;

use std::path::{Path, PathBuf};

use support::{ok, root};
use tpgp_core::mcap::{ReadOptions, read_demonstration, read_demonstrations};

fn fixtures() -> PathBuf {
    root().join("tests/interop/fixtures")
}

fn truth() -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(fixtures().join("truth.json")).unwrap()).unwrap()
}

/// Every recording of `kind`, with the seeds the generator used for it.
fn check_decoding(rel: &str, seed: u64) {
    let t = &truth()[seed.to_string()];
    let path = fixtures().join(rel);
    let r = read_demonstration(&path, &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(r.demo.dim(), 2, "{rel}");
    assert_eq!(r.frame_names, ["frame1", "frame2"], "{rel}");
    assert_eq!(r.demo.len(), t["n"].as_u64().unwrap() as usize, "{rel}");
    let first = r.demo.positions()[0];
    let last = r.demo.positions()[r.demo.len() - 1];
    let f = |v: &serde_json::Value, i: usize| v[i].as_f64().unwrap();
    assert!(
        (first.x - f(&t["first"], 0)).abs() < 1e-12 && (first.y - f(&t["first"], 1)).abs() < 1e-12,
        "{rel}"
    );
    assert!(
        (last.x - f(&t["last"], 0)).abs() < 1e-12 && (last.y - f(&t["last"], 1)).abs() < 1e-12,
        "{rel}"
    );
    for (k, name) in ["frame1", "frame2"].iter().enumerate() {
        let g = &t["frames"][name];
        let p = r.demo.frames()[k];
        assert!((p.translation.x - f(g, 0)).abs() < 1e-12, "{rel} {name}");
        assert!((p.translation.y - f(g, 1)).abs() < 1e-12, "{rel} {name}");
        let dyaw = (p.yaw() - f(g, 2)).rem_euclid(std::f64::consts::TAU);
        let wrapped = dyaw.min(std::f64::consts::TAU - dyaw);
        assert!(wrapped < 1e-9, "{rel} {name} yaw {}", p.yaw());
    }
    let dt = r.demo.times()[1] - r.demo.times()[0];
    assert!((dt - 0.05).abs() < 1e-9, "{rel}: dt {dt}");
}

#[test]
fn third_party_files_decode_to_the_generated_values() {
    for i in 0..3 {
        check_decoding(&format!("mcap_ros2/demo_{i}.mcap"), 10 + i);
        check_decoding(&format!("rosbags/bag_{i}"), 20 + i);
        check_decoding(&format!("foxglove_protobuf/demo_{i}.mcap"), 30 + i);
        check_decoding(&format!("json_plain/demo_{i}.mcap"), 40 + i);
    }
    check_decoding("layouts/uncompressed.mcap", 50);
    check_decoding("layouts/zstd_chunked.mcap", 51);
    check_decoding("layouts/unchunked.mcap", 52);
    let json =
        read_demonstration(&fixtures().join("json_plain/demo_0.mcap"), &ReadOptions::default())
            .unwrap();
    let g = json.demo.gripper().expect("json gripper channel");
    assert_eq!((g[0], g[g.len() - 1]), (0.0, 1.0));
}

fn train_and_roll_out(kind: &str, demo: &Path) {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("m.json");
    let input = fixtures().join(kind);
    let out = ok(
        dir.path(),
        &[
            "train",
            input.to_str().unwrap(),
            "-o",
            model.to_str().unwrap(),
            "--quiet",
            "--no-select",
        ],
    );
    assert!(out.contains("trained on 3 demonstrations"), "{kind}: {out}");
    let rollout = dir.path().join("r.mcap");
    ok(
        dir.path(),
        &[
            "rollout",
            model.to_str().unwrap(),
            "--frames-from",
            demo.to_str().unwrap(),
            "-o",
            rollout.to_str().unwrap(),
        ],
    );
    let back = read_demonstration(&rollout, &ReadOptions::default()).unwrap();
    assert!(back.demo.len() > 5, "{kind}");
}

#[test]
fn every_writer_trains_and_rolls_out() {
    let f = fixtures();
    train_and_roll_out("mcap_ros2", &f.join("mcap_ros2/demo_0.mcap"));
    train_and_roll_out("rosbags", &f.join("rosbags/bag_1"));
    train_and_roll_out("foxglove_protobuf", &f.join("foxglove_protobuf/demo_2.mcap"));
    train_and_roll_out("json_plain", &f.join("json_plain/demo_1.mcap"));
    train_and_roll_out("layouts", &f.join("layouts/unchunked.mcap"));
    // A folder mixing writers reads as one set.
    let all = read_demonstrations(
        &[f.join("mcap_ros2"), f.join("rosbags"), f.join("layouts")],
        &ReadOptions::default(),
    )
    .unwrap();
    assert_eq!(all.len(), 9);
}
