//! End-to-end tests of the `tpgp` binary: synth -> train -> rollout -> eval on the shipped data,
//! and bad inputs, each of which must exit non-zero with a message naming the file and the
//! problem, without a panic and without leaving an output file behind.

#[path = "cli_support.rs"]
mod cli_support;

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use cli_support::{entries, fails, ok, python_with_mcap, root, tpgp};
use tpgp_core::Pose;
use tpgp_core::mcap::{ReadOptions, encode_pose_stamped, encode_tf_message, read_demonstration};
use tpgp_core::model::Model;

fn data(rel: &str) -> String {
    root().join("data").join(rel).display().to_string()
}

/// One model trained on data/two_frame/train, shared by the tests (training is the slow part).
fn model() -> &'static Path {
    static MODEL: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    let (_, path) = MODEL.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("two_frame.model.json");
        let out = ok(
            dir.path(),
            &["train", &data("two_frame/train"), "-o", path.to_str().expect("utf-8")],
        );
        assert!(out.contains("trained on 10 demonstrations"), "{out}");
        assert!(out.contains("frames: frame1, frame2"), "{out}");
        assert!(out.contains("local policy frame1"), "{out}");
        // The default training's additions to the paper, as `inspect` reports them.
        let shown = ok(dir.path(), &["inspect", path.to_str().expect("utf-8")]);
        assert!(shown.contains("progress votes: bounded"), "{shown}");
        assert!(
            shown.contains(
                "phase attractor: gain 0.07, 25 knots over phi, relevance floor 0, feedforward 0.4"
            ),
            "{shown}"
        );
        (dir, path)
    });
    path
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

#[test]
fn train_rollout_eval_on_shipped_data() {
    let model = model();
    let dir = tempfile::tempdir().unwrap();
    let demo = data("two_frame/test/demo_000.mcap");
    let recording = read_demonstration(Path::new(&demo), &ReadOptions::default()).unwrap();

    let csv = dir.path().join("r.csv");
    ok(dir.path(), &["rollout", s(model), "--frames-from", &demo, "-o", s(&csv)]);
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("step,t,phi,x,y,alpha_frame1,alpha_frame2"));
    let rows: Vec<Vec<f64>> =
        lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    assert!(rows.len() > 10);
    // First row is the start, phi 0; the weights are a distribution; t is the step times the
    // demonstrations' sample period (the default rate).
    let start = recording.demo.positions()[0];
    assert_eq!(rows[0][0], 0.0);
    assert_eq!(rows[0][2], 0.0);
    assert!((rows[0][3] - start.x).abs() < 1e-12 && (rows[0][4] - start.y).abs() < 1e-12);
    let period = Model::load(model).unwrap().timing.sample_period;
    for (i, r) in rows.iter().enumerate() {
        assert!(((r[5] + r[6]) - 1.0).abs() < 1e-9, "{r:?}");
        assert!((r[1] - i as f64 * period).abs() < 1e-9, "t of row {i}: {r:?}");
    }

    let json_out = dir.path().join("r.json");
    ok(dir.path(), &["rollout", s(model), "--frames-from", &demo, "-o", s(&json_out)]);
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json_out).unwrap()).unwrap();
    assert_eq!(doc["positions"].as_array().unwrap().len(), rows.len());
    assert_eq!(doc["frame_names"], serde_json::json!(["frame1", "frame2"]));

    // The same rollout from explicit frames and start.
    let f = recording.demo.frames();
    let spec = |name: &str, p: &Pose| {
        format!("{name}={},{},{}", p.translation.x, p.translation.y, p.yaw())
    };
    let explicit = dir.path().join("e.csv");
    ok(
        dir.path(),
        &[
            "rollout",
            s(model),
            "--frame",
            &spec("frame2", &f[1]),
            "--frame",
            &spec("frame1", &f[0]),
            "--start",
            &format!("{},{}", start.x, start.y),
            "-o",
            s(&explicit),
        ],
    );
    let a = std::fs::read_to_string(&explicit).unwrap();
    let last = |t: &str| {
        t.lines().last().unwrap().split(',').map(|v| v.parse::<f64>().unwrap()).collect::<Vec<_>>()
    };
    let (la, lb) = (last(&a), last(&text));
    assert_eq!(la.len(), lb.len());
    for (x, y) in la.iter().zip(&lb) {
        assert!((x - y).abs() < 1e-6, "{la:?} vs {lb:?}");
    }

    // MCAP for Foxglove: read back by tpgp's reader, and by the Python mcap package when present.
    let mcap_out = dir.path().join("r.mcap");
    ok(dir.path(), &["rollout", s(model), "--frames-from", &demo, "-o", s(&mcap_out)]);
    let back = read_demonstration(&mcap_out, &ReadOptions::default()).unwrap();
    assert_eq!(back.demo.len(), rows.len());
    assert_eq!(back.frame_names, ["frame1", "frame2"]);
    for (p, r) in back.demo.positions().iter().zip(&rows) {
        assert!((p.x - r[2]).abs() < 1e-12 && (p.y - r[3]).abs() < 1e-12);
    }
    if let Some(py) = python_with_mcap() {
        let script = root().join("tests/interop/read_rollout.py");
        let out = std::process::Command::new(py).arg(&script).arg(&mcap_out).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["topics"]["/rollout/pose"]["schema"], "foxglove.PoseInFrame");
        assert_eq!(v["topics"]["/rollout/pose"]["encoding"], "json");
        assert_eq!(v["topics"]["/rollout/pose"]["count"], rows.len());
        assert_eq!(v["topics"]["/rollout/path"]["schema"], "foxglove.PosesInFrame");
        assert_eq!(v["topics"]["/tf"]["schema"], "foxglove.FrameTransforms");
        assert_eq!(v["path"].as_array().unwrap().len(), rows.len());
        let poses = v["poses"].as_array().unwrap();
        for (p, r) in poses.iter().zip(&rows) {
            assert!((p[0].as_f64().unwrap() - r[2]).abs() < 1e-12);
            assert!((p[1].as_f64().unwrap() - r[3]).abs() < 1e-12);
        }
        let f1 = &v["frames"]["frame1"];
        assert!((f1[0].as_f64().unwrap() - f[0].translation.x).abs() < 1e-12);
    }

    let out = ok(dir.path(), &["eval", s(model), &data("two_frame/test"), "--json"]);
    let doc: serde_json::Value = serde_json::from_str(&out).unwrap();
    let recs = doc["recordings"].as_array().unwrap();
    assert_eq!(recs.len(), 20);
    for r in recs {
        assert_eq!(r["goal_distance"].as_array().unwrap().len(), 2);
        assert!(r["frechet"].as_f64().unwrap().is_finite());
    }
    let rate = doc["mean"]["success_rate"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&rate));
    // Pictures (tests/plot.rs checks their contents).
    let svg = dir.path().join("relevance.svg");
    ok(dir.path(), &["plot", s(model), "--kind", "relevance", "-o", s(&svg)]);
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
    let png = dir.path().join("rollout.png");
    ok(dir.path(), &["plot", s(model), "--rollout-on", &demo, "-o", s(&png)]);
    assert_eq!(&std::fs::read(&png).unwrap()[..4], b"\x89PNG");
    fails(dir.path(), 2, &["plot", s(model), "--kind", "relevance", "-o", "r.gif"]);

    let table = ok(dir.path(), &["eval", s(model), &data("two_frame/test/demo_000.mcap")]);
    assert!(table.contains("d_frame1") && table.contains("mean"), "{table}");
}

#[test]
fn synth_writes_readable_sets_and_inspect_describes_them() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("set");
    ok(
        dir.path(),
        &["synth", "pick_place", "-o", s(&out), "--train", "2", "--test", "1", "--seed", "3"],
    );
    assert_eq!(entries(&out.join("train")), ["demo_000.mcap", "demo_001.mcap"]);
    assert_eq!(entries(&out.join("test")), ["demo_000.mcap"]);
    let task: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("task.json")).unwrap()).unwrap();
    assert_eq!(task["task"], "pick_place");
    let text = ok(dir.path(), &["inspect", s(&out.join("train"))]);
    assert!(text.contains("geometry_msgs/msg/PoseStamped"), "{text}");
    assert!(text.contains("trajectory: /pose in frame 'world'"), "{text}");
    assert!(text.contains("3D, orientations, gripper on /gripper"), "{text}");
    assert!(text.contains("frame object:") && text.contains("frame place:"), "{text}");
    let e = fails(dir.path(), 2, &["synth", "juggling", "-o", "x"]);
    assert!(e.contains("juggling"), "{e}");
}

// ---------------------------------------------------------------------------------------------
// Bad inputs.

type Channel<'a> = (&'a str, &'a str, &'a str, Vec<(u64, Vec<u8>)>);

/// A hand-built MCAP: (topic, message encoding, schema name, messages).
fn build(path: &Path, channels: &[Channel<'_>]) {
    let mut w = mcap::Writer::new(Cursor::new(Vec::new())).unwrap();
    let none = BTreeMap::new();
    let mut seq = 0;
    for (topic, enc, schema, messages) in channels {
        let sid = w.add_schema(schema, "ros2msg", b"").unwrap();
        let c = w.add_channel(sid, topic, enc, &none).unwrap();
        for (t, data) in messages {
            let header = mcap::records::MessageHeader {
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

const PS: &str = "geometry_msgs/msg/PoseStamped";
const TF: &str = "tf2_msgs/msg/TFMessage";

fn poses(n: usize, f: impl Fn(usize) -> ([f64; 3], [f64; 4])) -> Vec<(u64, Vec<u8>)> {
    (0..n)
        .map(|i| {
            let ns = 1_000_000_000 + i as i64 * 10_000_000;
            let (p, q) = f(i);
            (ns as u64, encode_pose_stamped(ns, "world", p, q))
        })
        .collect()
}

fn line(i: usize) -> ([f64; 3], [f64; 4]) {
    ([i as f64 * 0.1, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0])
}

fn frames() -> Vec<(u64, Vec<u8>)> {
    let f = vec![
        ("frame1".to_string(), Pose::planar(1.0, 0.0, 0.0).unwrap()),
        ("frame2".to_string(), Pose::planar(2.0, 1.0, 0.5).unwrap()),
    ];
    vec![(1, encode_tf_message(1, "world", &f))]
}

/// Train on `bad` plus a good demonstration; expect exit 1, a message naming `bad` and
/// containing every `needle`, and nothing written.
fn train_fails(bad: &Path, extra: &[&str], needles: &[&str]) {
    let out_dir = tempfile::tempdir().unwrap();
    let model = out_dir.path().join("m.json");
    let good = data("two_frame/train/demo_000.mcap");
    let mut args = vec!["train", s(bad), good.as_str(), "-o", s(&model)];
    args.extend_from_slice(extra);
    let e = fails(out_dir.path(), 1, &args);
    let name = bad.file_name().unwrap().to_string_lossy();
    assert!(e.contains(name.as_ref()), "message does not name {name}: {e}");
    for n in needles {
        assert!(e.contains(n), "message lacks '{n}': {e}");
    }
    assert!(entries(out_dir.path()).is_empty(), "left behind: {:?}", entries(out_dir.path()));
}

#[test]
fn bad_inputs_fail_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n);

    build(&p("no_pose.mcap"), &[("/tf_static", "cdr", TF, frames())]);
    train_fails(&p("no_pose.mcap"), &[], &["no trajectory topic", "/tf_static"]);

    build(
        &p("two_poses.mcap"),
        &[
            ("/a", "cdr", PS, poses(20, line)),
            ("/b", "cdr", PS, poses(20, line)),
            ("/tf_static", "cdr", TF, frames()),
        ],
    );
    train_fails(&p("two_poses.mcap"), &[], &["/a, /b", "--pose-topic"]);

    build(
        &p("odom.mcap"),
        &[
            ("/odom", "cdr", "nav_msgs/msg/Odometry", vec![(1, vec![0, 1, 0, 0])]),
            ("/pose", "cdr", PS, poses(20, line)),
            ("/tf_static", "cdr", TF, frames()),
        ],
    );
    train_fails(&p("odom.mcap"), &["--pose-topic", "/odom"], &["/odom", "nav_msgs/msg/Odometry"]);

    train_fails(
        &p("odom.mcap"),
        &["--frame", "frame1", "--frame", "table"],
        &["'table' not found", "frame1, frame2"],
    );

    build(&p("empty.mcap"), &[("/pose", "cdr", PS, vec![]), ("/tf_static", "cdr", TF, frames())]);
    train_fails(&p("empty.mcap"), &[], &["/pose", "no messages"]);

    build(
        &p("nan.mcap"),
        &[
            (
                "/pose",
                "cdr",
                PS,
                poses(20, |i| {
                    if i == 7 { ([f64::NAN, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]) } else { line(i) }
                }),
            ),
            ("/tf_static", "cdr", TF, frames()),
        ],
    );
    train_fails(&p("nan.mcap"), &[], &["message 7", "pose.position.x", "not finite"]);

    build(
        &p("zero_q.mcap"),
        &[
            ("/pose", "cdr", PS, poses(20, |i| ([i as f64, 0.0, 0.0], [0.0; 4]))),
            ("/tf_static", "cdr", TF, frames()),
        ],
    );
    train_fails(&p("zero_q.mcap"), &[], &["zero quaternion", "pose.orientation"]);

    let good = std::fs::read(data("two_frame/train/demo_001.mcap")).unwrap();
    std::fs::write(p("truncated.mcap"), &good[..good.len() * 2 / 3]).unwrap();
    train_fails(&p("truncated.mcap"), &[], &["truncated or corrupt"]);
    let mut corrupt = good.clone();
    for b in corrupt.iter_mut().skip(40).take(200) {
        *b = b.wrapping_mul(31).wrapping_add(7);
    }
    std::fs::write(p("corrupt.mcap"), &corrupt).unwrap();
    let out_dir = tempfile::tempdir().unwrap();
    let e = fails(
        out_dir.path(),
        1,
        &["train", s(&p("corrupt.mcap")), &data("two_frame/train"), "-o", "m.json"],
    );
    assert!(e.contains("corrupt.mcap"), "{e}");
    assert!(entries(out_dir.path()).is_empty());
    std::fs::write(p("text.mcap"), b"this is not an mcap file at all").unwrap();
    train_fails(&p("text.mcap"), &[], &["not a readable MCAP file"]);

    let bag = root().join("tests/interop/fixtures/bad/per_message_zstd");
    train_fails(&bag, &[], &["zstd-compressed one by one", "per-message"]);

    // Unwritable output: nothing is trained, the message names the path.
    let out_dir = tempfile::tempdir().unwrap();
    let e =
        fails(out_dir.path(), 1, &["train", &data("two_frame/train"), "-o", "missing/dir/m.json"]);
    assert!(e.contains("missing/dir/m.json") && e.contains("does not exist"), "{e}");
    let e = fails(
        out_dir.path(),
        1,
        &[
            "rollout",
            s(model()),
            "--frames-from",
            &data("two_frame/test/demo_000.mcap"),
            "-o",
            "missing/r.mcap",
        ],
    );
    assert!(e.contains("missing/r.mcap"), "{e}");
    assert!(entries(out_dir.path()).is_empty());

    // A file that is not a model.
    let e = fails(
        out_dir.path(),
        1,
        &["rollout", &data("two_frame/task.json"), "--frame", "frame1=0,0", "-o", "r.csv"],
    );
    assert!(e.contains("task.json"), "{e}");
    assert!(entries(out_dir.path()).is_empty());
}

#[test]
fn usage_errors_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let m = s(model());
    let demo = data("two_frame/test/demo_000.mcap");
    let e = fails(dir.path(), 2, &["rollout", m, "--frame", "frame1=1,nope", "-o", "r.csv"]);
    assert!(e.contains("frame1") && e.contains("nope"), "{e}");
    let e = fails(dir.path(), 2, &["rollout", m, "--frame", "frame1=1,2,3,4", "-o", "r.csv"]);
    assert!(e.contains("4 values"), "{e}");
    let e = fails(
        dir.path(),
        2,
        &["rollout", m, "--frame", "frame1=1,2", "--start", "0,0", "-o", "r.csv"],
    );
    assert!(e.contains("frame2"), "{e}");
    let e = fails(
        dir.path(),
        2,
        &[
            "rollout",
            m,
            "--frame",
            "cup=1,2",
            "--frame",
            "frame1=1,2",
            "--start",
            "0,0",
            "-o",
            "r.csv",
        ],
    );
    assert!(e.contains("no frame 'cup'") && e.contains("frame1, frame2"), "{e}");
    let e = fails(dir.path(), 2, &["rollout", m, "--frames-from", &demo, "-o", "r.txt"]);
    assert!(e.contains("r.txt") && e.contains(".csv"), "{e}");
    let e = fails(dir.path(), 2, &["rollout", m, "-o", "r.csv"]);
    assert!(e.contains("--frames-from"), "{e}");
    let e = fails(dir.path(), 2, &["train", "-o", "m.json"]);
    assert!(e.contains("INPUT"), "{e}");
    let e = fails(dir.path(), 2, &["train", &demo, "-o", "m.json", "--dim", "4"]);
    assert!(e.contains("4"), "{e}");
    assert!(entries(dir.path()).is_empty());
    let help = tpgp(dir.path(), &["--help"]);
    assert!(help.status.success());
}

#[test]
fn bench_read_runs_on_a_small_log() {
    let dir = tempfile::tempdir().unwrap();
    let keep = dir.path().join("logs");
    let out = ok(
        dir.path(),
        &[
            "bench",
            "read",
            "--seconds",
            "1",
            "--extra-mb",
            "1",
            "--repeat",
            "1",
            "--json",
            "--keep",
            s(&keep),
        ],
    );
    let doc: serde_json::Value = serde_json::from_str(&out).unwrap();
    let results = doc["results"].as_array().unwrap();
    assert_eq!(results.len(), 3);
    for r in results {
        assert_eq!(r["trajectory_samples"], 1000);
        assert!(r["read_mb_per_s"].as_f64().unwrap() > 0.0);
    }
    // The logs are ordinary recordings: 1000 poses, 1000 IMU messages, ~10 images, 1 transform.
    let r =
        read_demonstration(&keep.join("bench_unchunked.mcap"), &ReadOptions::default()).unwrap();
    assert_eq!(r.frame_names, ["frame1", "frame2"]);
}
