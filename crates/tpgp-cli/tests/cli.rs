//! End-to-end tests of the `tpgp` binary: synth -> train -> rollout -> eval on the shipped data,
//! and bad inputs, each of which must exit non-zero with a message naming the file and the
//! problem, without a panic and without leaving an output file behind.

mod support;

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use nalgebra::Vector3;

use support::{entries, fails, ok, python_with_mcap, root, tpgp};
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
            &[
                "train",
                &data("two_frame/train"),
                "-o",
                path.to_str().expect("utf-8"),
                "--no-select",
            ],
        );
        assert!(out.contains("trained on 10 demonstrations"), "{out}");
        assert!(out.contains("frames: frame1, frame2"), "{out}");
        assert!(out.contains("local policy frame1"), "{out}");
        // The default training's additions to the paper, as `inspect` reports them.
        let shown = ok(dir.path(), &["inspect", path.to_str().expect("utf-8")]);
        assert!(shown.contains("progress votes: bounded"), "{shown}");
        assert!(
            shown.contains("gains: p_v 2 (fading out over the last 0.1 of phi), p_phi"),
            "the variance fade and no variance floor by default: {shown}"
        );
        assert!(shown.contains("at phi 1: the local GPs' step is off"), "{shown}");
        assert!(
            shown.contains(
                "phase attractor: gain 0.07, 25 knots over phi, relevance floor 0, feedforward 0.4"
            ),
            "{shown}"
        );
        assert!(
            shown.contains("phase gate: phi waits until within 4 radii of frame1 at phi"),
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
        assert!((p.x - r[3]).abs() < 1e-12 && (p.y - r[4]).abs() < 1e-12);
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
            assert!((p[0].as_f64().unwrap() - r[3]).abs() < 1e-12);
            assert!((p[1].as_f64().unwrap() - r[4]).abs() < 1e-12);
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
    // Orientation matters in 3D only (in 2D a zero quaternion is ignored).
    train_fails(&p("zero_q.mcap"), &["--dim", "3"], &["zero quaternion", "pose.orientation"]);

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

    // rosbag2 per-message zstd is unpacked message by message (issue 19), not refused.
    let bag = root().join("tests/interop/fixtures/bad/per_message_zstd");
    let listing = ok(tempfile::tempdir().unwrap().path(), &["inspect", s(&bag)]);
    assert!(listing.contains("trajectory: /pose"), "{listing}");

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
    let e = fails(dir.path(), 2, &["synth", "two_frame", "-o", "s", "--train", "100000000"]);
    assert!(e.contains("--train 100000000 is more than 10000"), "{e}");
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

#[test]
fn bench_step_lines_allocate_nothing_and_the_gate_holds_some_states() {
    // Timing is the benchmark's business; the test checks what every run must show: no
    // allocation on any real-time line (the naive reference allocates), and the gate's series
    // on states where the gate holds phi for some and lets it go for others.
    let dir = tempfile::tempdir().unwrap();
    let args = ["bench", "step", "--calls", "60", "--naive-calls", "3", "--warmup", "5"];
    let out = ok(dir.path(), &args);
    let lines: Vec<&str> = out.lines().collect();
    for kind in ["step ", "step-far ", "step-cold ", "step-gate ", "step-gate-off ", "rollout "] {
        let of_kind: Vec<&&str> = lines.iter().filter(|l| l.starts_with(kind)).collect();
        assert!(!of_kind.is_empty(), "no '{kind}' line: {out}");
        for l in of_kind {
            assert!(l.ends_with("allocs_per_step=0") || l.ends_with("allocs=0"), "{l}");
        }
    }
    let naive = lines.iter().find(|l| l.starts_with("step-naive ")).expect("a naive line");
    assert!(!naive.ends_with("allocs_per_step=0"), "the reference allocates: {naive}");
    let gate = lines.iter().find(|l| l.starts_with("step-gate ")).unwrap();
    let held = gate.split_whitespace().find_map(|w| w.strip_prefix("held=")).expect("held=");
    let (k, n) = held.split_once('/').unwrap();
    let (k, n): (usize, usize) = (k.parse().unwrap(), n.parse().unwrap());
    assert!(k > 0 && k < n, "held {k} of {n}");
}

// ---------------------------------------------------------------------------------------------
// Shell manners: pipes, one message per error, standard output, JSON, exit codes.

#[test]
fn closed_pipe_is_not_a_panic() {
    use std::process::{Command, Stdio};
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(support::tpgp_bin())
        .current_dir(dir.path())
        .args(["eval", s(model()), &data("two_frame/test")])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Close the reading end before tpgp has printed anything (reading and rolling out 20
    // recordings comes first), as `tpgp eval ... | head -0` would.
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_ne!(out.status.code(), Some(101), "{stderr}");
    #[cfg(unix)]
    {
        use std::os::unix::process::ExitStatusExt;
        // Ended by SIGPIPE as other Unix tools are (or, had it printed first, exit 0).
        assert!(out.status.signal() == Some(13) || out.status.success(), "{:?}", out.status);
    }
}

#[test]
fn errors_are_said_once_and_long_names_shortened() {
    let dir = tempfile::tempdir().unwrap();
    let e =
        fails(dir.path(), 1, &["rollout", "/no/such/model.json", "--start", "0,0", "-o", "r.csv"]);
    assert!(e.contains("/no/such/model.json"), "{e}");
    assert_eq!(e.matches("No such file or directory").count(), 1, "{e}");
    assert_eq!(e.lines().count(), 1, "{e}");
    let long = "n".repeat(100_000);
    let spec = format!("{long}=1,2");
    let e = fails(dir.path(), 2, &["rollout", s(model()), "--frame", &spec, "-o", "r.csv"]);
    assert!(e.contains("no frame 'nnn") && e.contains("(100003 characters)"), "{e}");
    assert!(e.len() < 1000, "{} bytes", e.len());
    let bad = format!("{long}=1,x");
    let e = fails(dir.path(), 2, &["rollout", s(model()), "--frame", &bad, "-o", "r.csv"]);
    assert!(e.contains("characters)") && e.len() < 2000, "{} bytes: {}", e.len(), &e[..200]);
    assert!(entries(dir.path()).is_empty());
}

#[test]
fn start_must_match_the_model_dimension() {
    let dir = tempfile::tempdir().unwrap();
    let (m, demo) = (s(model()), data("two_frame/test/demo_000.mcap"));
    let e = fails(
        dir.path(),
        2,
        &["rollout", m, "--frames-from", &demo, "--start", "0,0,0", "-o", "r.csv"],
    );
    assert!(e.contains("--start has 3 values but the model is 2D"), "{e}");
    assert!(entries(dir.path()).is_empty());
}

#[test]
fn rollout_to_standard_output() {
    let dir = tempfile::tempdir().unwrap();
    let (m, demo) = (s(model()), data("two_frame/test/demo_000.mcap"));
    let file = dir.path().join("r.csv");
    ok(dir.path(), &["rollout", m, "--frames-from", &demo, "-o", s(&file)]);
    let csv = tpgp(dir.path(), &["rollout", m, "--frames-from", &demo, "-o", "-"]);
    assert!(csv.status.success());
    // Standard output is the CSV the file would hold; the summary goes to standard error.
    assert_eq!(String::from_utf8_lossy(&csv.stdout), std::fs::read_to_string(&file).unwrap());
    assert!(String::from_utf8_lossy(&csv.stderr).contains("final phi"));
    let json =
        ok(dir.path(), &["rollout", m, "--frames-from", &demo, "-o", "-", "--format", "json"]);
    let doc: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(doc["frame_names"], serde_json::json!(["frame1", "frame2"]));
    let e = fails(
        dir.path(),
        2,
        &["rollout", m, "--frames-from", &demo, "-o", "-", "--format", "mcap"],
    );
    assert!(e.contains("-o -") && e.contains("MCAP"), "{e}");
    assert_eq!(entries(dir.path()), ["r.csv"]);
}

#[test]
fn eval_fail_under_and_recursive_folders() {
    let dir = tempfile::tempdir().unwrap();
    let nested = dir.path().join("runs/day1");
    std::fs::create_dir_all(&nested).unwrap();
    for (i, to) in [(0, nested.join("a.mcap")), (1, dir.path().join("runs/b.mcap"))] {
        std::fs::copy(data(&format!("two_frame/test/demo_00{i}.mcap")), to).unwrap();
    }
    let runs = dir.path().join("runs");
    let m = s(model());
    let text = ok(dir.path(), &["eval", m, s(&runs), "--fail-under", "1"]);
    assert!(text.contains("day1/a.mcap") && text.contains("runs/b.mcap"), "{text}");
    assert!(text.contains("2/2"), "{text}");
    // The wrong goal order fails every recording: below --fail-under is exit 1, after the table.
    let out =
        tpgp(dir.path(), &["eval", m, s(&runs), "--goals", "frame2,frame1", "--fail-under", "0.5"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stdout).contains("0/2"));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("success rate 0.000 (0/2) is below --fail-under 0.5"), "{e}");
    let e = fails(dir.path(), 2, &["eval", m, s(&runs), "--fail-under", "2"]);
    assert!(e.contains("--fail-under"), "{e}");
}

#[test]
fn inspect_json_describes_models_and_recordings() {
    let dir = tempfile::tempdir().unwrap();
    let demo = data("two_frame/test/demo_000.mcap");
    let out = ok(dir.path(), &["inspect", "--json", s(model()), &demo]);
    let doc: serde_json::Value = serde_json::from_str(&out).unwrap();
    let m = &doc["models"][0];
    assert_eq!((m["method"].as_str(), m["dim"].as_u64()), (Some("tpgp"), Some(2)));
    assert_eq!(m["frame_names"], serde_json::json!(["frame1", "frame2"]));
    let r = &doc["recordings"][0];
    assert_eq!(r["path"], demo.as_str());
    let d = &r["demonstration"];
    assert_eq!(d["trajectory_topic"], "/pose");
    assert!(d["samples"].as_u64().unwrap() > 10, "{d}");
    assert_eq!(d["frames"]["frame1"].as_array().unwrap().len(), 3, "{d}");
}

/// Frames named so that name order is the wrong goal order: `pick` is visited first, `drop`
/// second (the shipped two-frame demonstrations with their frames renamed), and the model
/// lists `drop` first.
fn pick_drop_recordings(dir: &Path, split: &str, n: usize) -> Vec<PathBuf> {
    (0..n)
        .map(|i| {
            let src = data(&format!("two_frame/{split}/demo_00{i}.mcap"));
            let r = read_demonstration(Path::new(&src), &ReadOptions::default()).unwrap();
            let d = &r.demo;
            let poses: Vec<(u64, Vec<u8>)> = d
                .times()
                .iter()
                .zip(d.positions())
                .map(|(t, p)| {
                    let ns = 1_000_000_000 + (t * 1e9).round() as i64;
                    (
                        ns as u64,
                        encode_pose_stamped(ns, "world", [p.x, p.y, 0.0], [0.0, 0.0, 0.0, 1.0]),
                    )
                })
                .collect();
            let named =
                vec![("pick".to_string(), d.frames()[0]), ("drop".to_string(), d.frames()[1])];
            let tf = vec![(1, encode_tf_message(1, "world", &named))];
            let path = dir.join(format!("{split}_{i}.mcap"));
            build(&path, &[("/pose", "cdr", PS, poses), ("/tf_static", "cdr", TF, tf)]);
            path
        })
        .collect()
}

/// The provenance `tpgp train` wrote for `sources`: sizes and SHA-256 as `sha256sum` computes
/// them, topics, frame ids, durations, the configuration and the version.
fn check_provenance(p: &serde_json::Value, sources: &[PathBuf]) {
    assert_eq!(p["tpgp_version"], env!("CARGO_PKG_VERSION"), "{p}");
    assert_eq!(p["config"]["phi_grid"], 40, "{p}");
    let recorded = p["sources"].as_array().unwrap();
    assert_eq!(recorded.len(), sources.len());
    for (r, path) in recorded.iter().zip(sources) {
        assert_eq!(r["path"], s(path));
        assert_eq!(r["trajectory_topic"], "/pose");
        assert_eq!(r["trajectory_frame"], "world");
        assert_eq!(r["frame_names"], serde_json::json!(["drop", "pick"]));
        let demo = read_demonstration(path, &ReadOptions::default()).unwrap().demo;
        assert_eq!(r["samples"], demo.len());
        assert!((r["duration_s"].as_f64().unwrap() - demo.times().last().unwrap()).abs() < 1e-9);
        let file = &r["files"][0];
        assert_eq!(file["bytes"], std::fs::metadata(path).unwrap().len());
        // An independent digest, where the tool exists.
        if let Ok(out) = std::process::Command::new("sha256sum").arg(path).output() {
            let text = String::from_utf8_lossy(&out.stdout);
            assert_eq!(file["sha256"], text.split_whitespace().next().unwrap(), "{path:?}");
        }
    }
}

#[test]
fn eval_orders_goals_by_the_skill() {
    let dir = tempfile::tempdir().unwrap();
    let train = pick_drop_recordings(dir.path(), "train", 4);
    let test = pick_drop_recordings(dir.path(), "test", 2);
    let config = dir.path().join("config.json");
    std::fs::write(
        &config,
        r#"{"phi_grid": 40, "align": {"samples": 40}, "gp": {"inducing": 15, "max_iter": 30},
            "classifier": {"max_iter": 60}, "split": {"cross_fit": {"folds": 2}}}"#,
    )
    .unwrap();
    let model = dir.path().join("m.json");
    let mut args = vec![
        "train",
        "--frame",
        "drop",
        "--frame",
        "pick",
        "--config",
        s(&config),
        "-o",
        s(&model),
    ];
    args.extend(train.iter().map(|p| s(p)));
    ok(dir.path(), &args);
    let shown = ok(dir.path(), &["inspect", "--json", s(&model)]);
    let shown: serde_json::Value = serde_json::from_str(&shown).unwrap();
    assert_eq!(shown["models"][0]["frame_names"], serde_json::json!(["drop", "pick"]));
    check_provenance(&shown["models"][0]["provenance"], &train);
    let text = ok(dir.path(), &["inspect", s(&model)]);
    assert!(text.contains("trained by tpgp ") && text.contains("on 4 recording(s)"), "{text}");
    assert!(text.contains("sha256 ") && text.contains("/pose in frame 'world'"), "{text}");

    let mut eval = vec!["eval", s(&model), "--json"];
    eval.extend(test.iter().map(|p| s(p)));
    let doc: serde_json::Value = serde_json::from_str(&ok(dir.path(), &eval)).unwrap();
    assert_eq!(doc["goals"], serde_json::json!(["pick", "drop"]), "{doc}");
    assert_eq!(doc["goal_order_from"], "the training data's visiting order");
    let mut text = eval.clone();
    text.retain(|a| *a != "--json");
    let out = ok(dir.path(), &text);
    assert!(out.starts_with("goals in order: pick, drop"), "{out}");
    // --goals overrides, and the order decides success: the skill's order is --goals pick,drop.
    let with = |goals: &str| {
        let mut a = eval.clone();
        a.extend(["--goals", goals]);
        let d: serde_json::Value = serde_json::from_str(&ok(dir.path(), &a)).unwrap();
        assert_eq!(d["goal_order_from"], "--goals");
        d["mean"]["success_rate"].as_f64().unwrap()
    };
    let rate = doc["mean"]["success_rate"].as_f64().unwrap();
    assert_eq!(rate, with("pick,drop"));
    assert!(rate > with("drop,pick"), "the skill's order should succeed where name order fails");
}

/// Without --config, `train` chooses the variant and the gains by leave-demonstrations-out
/// validation, prints the table and records it in the model (`inspect` shows it); the recorded
/// configuration trains the same model again without a search, and --no-select skips it.
#[test]
fn train_chooses_its_configuration_by_validation_and_records_the_table() {
    let dir = tempfile::tempdir().unwrap();
    // Five of the shipped demonstrations keep the search (12 models) short.
    let demos = dir.path().join("demos");
    std::fs::create_dir(&demos).unwrap();
    for i in 0..5 {
        let name = format!("demo_00{i}.mcap");
        std::fs::copy(root().join("data/two_frame/train").join(&name), demos.join(&name)).unwrap();
    }
    let m = dir.path().join("m.json");
    let out = ok(dir.path(), &["train", s(&demos), "-o", s(&m)]);
    assert!(out.contains("validation: 4 variant(s) x 27 gains on 5 demonstrations"), "{out}");
    let rows = |text: &str, label: &str| {
        text.lines().filter(|l| l.trim_start().starts_with(label)).count()
    };
    for label in ["as configured ", "disjoint split ", "no additions ", "disjoint, no additions "] {
        assert_eq!(rows(&out, label), 1, "{label}: {out}");
    }
    assert_eq!(out.matches("chosen: ").count(), 1, "{out}");
    let shown = ok(dir.path(), &["inspect", s(&m)]);
    assert!(shown.contains("validation: 4 variant(s) x 27 gains"), "{shown}");
    assert_eq!(shown.matches("chosen: ").count(), 1, "{shown}");

    let mut model = Model::load(&m).unwrap();
    let provenance = model.provenance.take().unwrap();
    assert_eq!(provenance.validation.as_ref().map(|v| v.table.len()), Some(4));
    let config = dir.path().join("chosen.json");
    std::fs::write(&config, provenance.config.to_string()).unwrap();
    let again = dir.path().join("again.json");
    let out = ok(dir.path(), &["train", s(&demos), "--config", s(&config), "-o", s(&again)]);
    assert!(!out.contains("validation:"), "{out}");
    let mut retrained = Model::load(&again).unwrap();
    retrained.provenance = None;
    assert_eq!(retrained, model);

    let plain = dir.path().join("plain.json");
    let out = ok(dir.path(), &["-q", "train", s(&demos), "-o", s(&plain), "--no-select"]);
    assert!(!out.contains("validation:"), "{out}");
    let plain = Model::load(&plain).unwrap();
    assert!(plain.provenance.unwrap().validation.is_none());
}

/// Issue 16's front door: a pick-and-place model driven at 1 kHz from a recording lasts as
/// long as the training demonstrations (median, within 10 %), the gripper closing once near
/// the object and opening once near the place target; the `t` column is in seconds.
#[test]
fn pick_place_at_one_kilohertz_lasts_as_demonstrated() {
    let dir = tempfile::tempdir().unwrap();
    let m = dir.path().join("pp.model.json");
    ok(dir.path(), &["train", &data("pick_place/train"), "-o", s(&m), "--no-select"]);
    let model = Model::load(&m).unwrap();
    let demo = data("pick_place/test/demo_000.mcap");
    let frames = read_demonstration(Path::new(&demo), &ReadOptions::default()).unwrap();
    let csv = dir.path().join("r.csv");
    let said = ok(
        dir.path(),
        &["rollout", s(&m), "--frames-from", &demo, "--rate", "1000", "-o", s(&csv)],
    );
    assert!(said.contains("at 1000 Hz"), "{said}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (t, x, g) = (col("t"), col("x"), col("gripper"));
    let rows: Vec<Vec<f64>> =
        lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    let lasted = rows.last().unwrap()[t];
    let duration = model.timing.duration();
    assert!(
        (lasted - duration).abs() <= 0.1 * duration,
        "lasted {lasted} s, demonstrated {duration} s"
    );
    assert!((rows[1][t] - 0.001).abs() < 1e-12, "t is not in seconds: {}", rows[1][t]);
    let changes: Vec<usize> =
        (1..rows.len()).filter(|&i| (rows[i][g] > 0.5) != (rows[i - 1][g] > 0.5)).collect();
    assert_eq!(changes.len(), 2, "the gripper switched at rows {changes:?}");
    let task: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data("pick_place/task.json")).unwrap())
            .unwrap();
    let tolerance = task["tolerance"].as_f64().unwrap();
    for (row, frame) in [(changes[0], 0), (changes[1], 1)] {
        let p = Vector3::new(rows[row][x], rows[row][x + 1], rows[row][x + 2]);
        let d = (p - frames.demo.frames()[frame].translation).norm();
        assert!(d <= 2.0 * tolerance, "the gripper switched {d:.3} from frame {frame}");
    }
}

/// A rate slower than one step per skill (which would also stamp an MCAP past year 2262) or
/// not positive is refused with the reason, the number readable, and nothing is written.
#[test]
fn rates_an_mcap_cannot_stamp_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (m, demo) = (s(model()), data("two_frame/test/demo_000.mcap"));
    for (rate, needle) in [
        ("1e-300", "e299 s; expected a number > 0 and at most the skill's duration"),
        ("0", "--rate must be a positive"),
    ] {
        let args = ["rollout", m, "--frames-from", &demo, "--rate", rate, "-o", "r.mcap"];
        let e = tpgp(dir.path(), &args);
        assert!(!e.status.success(), "--rate {rate} was accepted");
        let e = String::from_utf8_lossy(&e.stderr);
        assert!(e.contains(needle), "--rate {rate}: {e}");
        assert!(entries(dir.path()).is_empty(), "--rate {rate} left {:?}", entries(dir.path()));
    }
}

#[test]
fn training_gives_the_same_model_on_one_thread_and_on_several() {
    // The frames' local policies and the fold refits are fitted side by side
    // (tpgp_core::parallel); each fit is deterministic, so the thread count must not show.
    let dir = tempfile::tempdir().unwrap();
    let train = |threads: &str| {
        let out = dir.path().join(format!("m{threads}.json"));
        let status = std::process::Command::new(support::tpgp_bin())
            .current_dir(dir.path())
            .env(tpgp_core::parallel::THREADS_VAR, threads)
            .args([
                "train",
                &data("three_frame/train"),
                "-o",
                s(&out),
                "--seed",
                "3",
                "-q",
                "--no-select",
            ])
            .status()
            .unwrap();
        assert!(status.success(), "train on {threads} threads");
        let model = Model::load(&out).unwrap();
        (model.local_policies, model.classifier)
    };
    assert!(train("1") == train("3"), "a model trained on 1 thread differs from one on 3");
}

#[test]
fn train_from_adds_demonstrations_to_a_model() {
    let dir = tempfile::tempdir().unwrap();
    let train = root().join("data/two_frame/train");
    let demo = |i: usize| train.join(format!("demo_00{i}.mcap")).display().to_string();
    let config = dir.path().join("quick.json");
    std::fs::write(&config, r#"{"phi_grid": 40, "gp": {"inducing": 30, "max_iter": 20}}"#).unwrap();
    let m4 = dir.path().join("m4.json");
    let first: Vec<String> = (0..4).map(demo).collect();
    let mut args: Vec<&str> = vec!["-q", "train"];
    args.extend(first.iter().map(String::as_str));
    args.extend(["--config", s(&config), "-o", s(&m4)]);
    ok(dir.path(), &args);

    let m5 = dir.path().join("m5.json");
    let new = demo(4);
    let out = ok(dir.path(), &["train", "--from", s(&m4), &new, "-o", s(&m5)]);
    assert!(out.contains("added 1 demonstration to") && out.contains("(4 kept)"), "{out}");
    assert!(out.contains("(30 iterations)"), "{out}");
    let (old, grown) = (Model::load(&m4).unwrap(), Model::load(&m5).unwrap());
    assert_eq!(grown.demonstrations.as_ref().map(Vec::len), Some(5));
    assert_eq!(grown.train_points(), old.train_points() * 5 / 4);
    let (p4, p5) = (old.provenance.unwrap(), grown.provenance.unwrap());
    assert_eq!(p5.sources.len(), 5);
    assert_eq!(p5.sources[4].path, new);
    assert_eq!(p5.config, p4.config, "the recorded configuration carries over");
    // Deterministic: the same addition writes the same file.
    let again = dir.path().join("again.json");
    ok(dir.path(), &["-q", "train", "--from", s(&m4), &new, "-o", s(&again)]);
    assert_eq!(std::fs::read(&again).unwrap(), std::fs::read(&m5).unwrap());
    let shown = ok(dir.path(), &["inspect", s(&m5)]);
    assert!(shown.contains("keeps its 5 training demonstrations"), "{shown}");

    // Refused: writing over the model it starts from, one that keeps no demonstrations,
    // and flags that do not go with --from.
    let e = fails(dir.path(), 2, &["train", "--from", s(&m4), &new, "-o", s(&m4)]);
    assert!(e.contains("m4.json"), "{e}");
    let mut bare = Model::load(&m4).unwrap();
    bare.demonstrations = None;
    let bare_path = dir.path().join("bare.json");
    bare.save(&bare_path, &[]).unwrap();
    let e = fails(dir.path(), 2, &["train", "--from", s(&bare_path), &new, "-o", "x.json"]);
    assert!(e.contains("bare.json") && e.contains("keeps no training demonstrations"), "{e}");
    let e = fails(dir.path(), 2, &["train", "--from", s(&m4), &new, "--no-select", "-o", "x.json"]);
    assert!(e.contains("--no-select"), "{e}");
    let e = fails(dir.path(), 2, &["train", &new, "--warm-iter", "3", "-o", "x.json"]);
    assert!(e.contains("--from"), "{e}");
    assert!(!dir.path().join("x.json").exists());
}
