//! `tpgp train --method tpgmm` end to end: the TP-GMM file the CLI writes, and what `eval`,
//! `rollout` and `inspect` report for it, checked against the library called directly; bad
//! TP-GMM files fail with exit 1 naming the file, and TPGP-only uses exit 2.

mod support;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use support::{entries, fails, ok, root};
use tpgp_core::mcap::{ReadOptions, Recording, read_demonstrations};
use tpgp_core::policy::Vector3;
use tpgp_lab::baseline::{Reproduction, TpGmm, TpGmmConfig, TpGmmModel};

fn data(rel: &str) -> PathBuf {
    root().join("data").join(rel)
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// The TP-GMM the CLI trains on data/two_frame/train, shared by the tests.
fn cli_model() -> &'static Path {
    static MODEL: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    let (_, path) = MODEL.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("two_frame.tpgmm.json");
        let out = ok(
            dir.path(),
            &["train", "--method", "tpgmm", s(&data("two_frame/train")), "-o", s(&path)],
        );
        assert!(out.contains("trained a TP-GMM on 10 demonstrations"), "{out}");
        assert!(out.contains("frames: frame1, frame2"), "{out}");
        (dir, path)
    });
    path
}

/// The same model fitted by the library directly, with the default configuration.
fn library_model() -> &'static (TpGmm, Vec<String>) {
    static GMM: OnceLock<(TpGmm, Vec<String>)> = OnceLock::new();
    GMM.get_or_init(|| {
        let recs = read(&data("two_frame/train"));
        let demos: Vec<_> = recs.iter().map(|r| r.demo.clone()).collect();
        let gmm = TpGmm::fit(&demos, &TpGmmConfig::default()).expect("fit");
        (gmm, recs[0].frame_names.clone())
    })
}

fn read(dir: &Path) -> Vec<Recording> {
    read_demonstrations(&[dir.to_path_buf()], &ReadOptions::default()).expect("read")
}

/// Ordered success written out here rather than taken from `metrics`: goal `g` must be
/// within `tol` at some index at or after the index where goal `g - 1` was reached.
fn reaches_in_order(path: &[Vector3<f64>], goals: &[Vector3<f64>], tol: f64) -> bool {
    let mut from = 0;
    for g in goals {
        match (from..path.len()).find(|&i| (path[i] - g).norm() <= tol) {
            Some(i) => from = i,
            None => return false,
        }
    }
    true
}

#[test]
fn the_file_holds_the_library_fit() {
    let m = TpGmmModel::load(cli_model()).expect("load the CLI's file");
    let (gmm, names) = library_model();
    assert_eq!(&m.frame_names, names);
    assert_eq!(m.reproduction, Reproduction::Lqr);
    // Same inputs and settings, same deterministic EM: the same mixture, bit for bit.
    assert_eq!(&m.gmm, gmm);
}

#[test]
fn eval_success_rate_matches_an_independent_recomputation() {
    let dir = tempfile::tempdir().unwrap();
    let out = ok(dir.path(), &["eval", s(cli_model()), s(&data("two_frame/test")), "--json"]);
    let v: serde_json::Value = serde_json::from_str(&out).expect("eval --json");
    assert_eq!(v["method"], "tpgmm");
    let rate = v["mean"]["success_rate"].as_f64().expect("success_rate");

    let (gmm, _) = library_model();
    let tests = read(&data("two_frame/test"));
    assert_eq!(tests.len(), 20);
    let mut reached = 0;
    for (r, row) in tests.iter().zip(v["recordings"].as_array().expect("recordings")) {
        let start = r.demo.positions()[0];
        let path = gmm.reproduce(&start, r.demo.frames(), Reproduction::Lqr).expect("reproduce");
        let goals: Vec<_> = r.demo.frames().iter().map(|f| f.translation).collect();
        let ok = reaches_in_order(&path, &goals, 0.5);
        assert_eq!(row["success"].as_bool(), Some(ok), "{}", r.source.display());
        assert_eq!(row["steps"].as_u64(), Some(path.len() as u64 - 1));
        reached += ok as usize;
    }
    assert_eq!(rate, reached as f64 / 20.0);
    // What the baseline is offered for: it reaches the goals of the held-out configurations.
    assert!(rate >= 0.9, "TP-GMM success rate {rate}");
}

#[test]
fn rollout_writes_the_library_reproduction() {
    let dir = tempfile::tempdir().unwrap();
    let demo = data("two_frame/test/demo_003.mcap");
    let csv = dir.path().join("r.csv");
    ok(dir.path(), &["rollout", s(cli_model()), "--frames-from", s(&demo), "-o", s(&csv)]);
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    // No relevance weights: the alpha columns are left out.
    assert_eq!(lines.next(), Some("step,t,phi,x,y"));
    let rows: Vec<Vec<f64>> =
        lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();

    let (gmm, _) = library_model();
    let rec = &read(&demo)[0];
    let want =
        gmm.reproduce(&rec.demo.positions()[0], rec.demo.frames(), Reproduction::Lqr).unwrap();
    assert_eq!(rows.len(), want.len());
    let last = (rows.len() - 1) as f64;
    for (i, (row, p)) in rows.iter().zip(&want).enumerate() {
        assert_eq!(row[0], i as f64);
        assert!((row[2] - i as f64 / last).abs() < 1e-15, "phi at row {i}");
        assert!((row[3] - p.x).abs() < 1e-12 && (row[4] - p.y).abs() < 1e-12, "row {i}");
    }

    // The same with the frames and start given on the command line, as JSON.
    let f = rec.demo.frames();
    let frame = |n: &str, p: &tpgp_core::Pose| {
        format!("{n}={},{},{}", p.translation.x, p.translation.y, p.yaw())
    };
    let start = rec.demo.positions()[0];
    let json_out = dir.path().join("r.json");
    ok(
        dir.path(),
        &[
            "rollout",
            s(cli_model()),
            "--frame",
            &frame("frame1", &f[0]),
            "--frame",
            &frame("frame2", &f[1]),
            "--start",
            &format!("{},{}", start.x, start.y),
            "-o",
            s(&json_out),
        ],
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json_out).unwrap()).unwrap();
    assert_eq!(v["method"], "tpgmm");
    assert!(v["alpha"].is_null() && v["variance"].is_null());
    let positions = v["positions"].as_array().unwrap();
    assert_eq!(positions.len(), want.len());
    for (p, w) in positions.iter().zip(&want) {
        // yaw() and the printed poses round-trip to within a few ulps, not exactly.
        assert!((p[0].as_f64().unwrap() - w.x).abs() < 1e-9);
        assert!((p[1].as_f64().unwrap() - w.y).abs() < 1e-9);
    }

    let out = ok(dir.path(), &["inspect", s(cli_model())]);
    assert!(out.contains("TP-GMM model, 2D, frames: frame1, frame2"), "{out}");
    assert!(out.contains("12 components"), "{out}");
}

/// Write `text` to a file in `dir` and return its path.
fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn bad_tpgmm_files_fail_with_exit_1_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(cli_model()).unwrap();
    let demo = data("two_frame/test/demo_000.mcap");
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["format"], "tpgp-tpgmm");
    v["version"] = 2.into();
    let newer = write(dir.path(), "newer.json", &v.to_string());
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["model"]["gmm"]["components"][0][0]["cov"][0] = serde_json::json!(-1.0);
    let not_pd = write(dir.path(), "not_pd.json", &v.to_string());
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["model"]["frame_names"] = serde_json::json!(["frame1"]);
    let names = write(dir.path(), "names.json", &v.to_string());
    let cut = write(dir.path(), "cut.json", &text[..text.len() / 2]);
    for (file, needle) in [
        (&newer, "TP-GMM model file format version 2, this tpgp reads version 1"),
        (&not_pd, "invalid TP-GMM model: component 0, frame 0: covariance is not"),
        (&names, "invalid TP-GMM model: 1 frame names for a mixture of 2 task frames"),
        (&cut, "not a valid"),
    ] {
        let e =
            fails(dir.path(), 1, &["rollout", s(file), "--frames-from", s(&demo), "-o", "r.csv"]);
        assert!(e.contains(s(file)) && e.contains(needle), "{}: {e}", file.display());
        let e = fails(dir.path(), 1, &["eval", s(file), s(&demo)]);
        assert!(e.contains(s(file)) && e.contains(needle), "{}: {e}", file.display());
        let e = fails(dir.path(), 1, &["inspect", s(file)]);
        assert!(e.contains(s(file)), "{}: {e}", file.display());
    }
    let other = write(dir.path(), "other.json", r#"{"format":"tpgp-other","version":1}"#);
    let e = fails(dir.path(), 1, &["eval", s(&other), s(&demo)]);
    assert!(e.contains("format is 'tpgp-other', expected 'tpgp-model' or 'tpgp-tpgmm'"), "{e}");
    assert!(!entries(dir.path()).contains(&"r.csv".to_string()));
}

#[test]
fn tpgp_only_uses_of_a_tpgmm_model_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let m = s(cli_model());
    let demo = data("two_frame/test/demo_000.mcap");
    let e = fails(dir.path(), 2, &["plot", m, "--kind", "relevance", "-o", "p.png"]);
    assert!(e.contains(m) && e.contains("is a TP-GMM model") && e.contains("needs a TPGP"), "{e}");
    for flags in [&["--max-steps", "10"][..], &["--settle", "50"][..]] {
        let mut args = vec!["rollout", m, "--frames-from", s(&demo), "-o", "r.csv"];
        args.extend_from_slice(flags);
        let e = fails(dir.path(), 2, &args);
        assert!(e.contains("apply to TPGP models only"), "{flags:?}: {e}");
        let mut args = vec!["eval", m, s(&demo)];
        args.extend_from_slice(flags);
        let e = fails(dir.path(), 2, &args);
        assert!(e.contains("apply to TPGP models only"), "{flags:?}: {e}");
    }
    assert!(entries(dir.path()).is_empty());
}

#[test]
fn tpgmm_config_is_checked_before_reading() {
    let dir = tempfile::tempdir().unwrap();
    let train = data("two_frame/train");
    let cases = [
        (r#"{"gp": {"inducing": 50}}"#, "unknown field 'gp'"),
        (r#"{"components": 0}"#, "components = 0 is invalid"),
        (r#"{"reproduction": "spline"}"#, "reproduction must be \"lqr\" or \"gmr\""),
        ("[1, 2]", "expected a JSON object"),
    ];
    for (text, needle) in cases {
        let config = write(dir.path(), "c.json", text);
        let e = fails(
            dir.path(),
            1,
            &["train", "--method", "tpgmm", s(&train), "--config", s(&config), "-o", "m.json"],
        );
        assert!(e.contains(s(&config)) && e.contains(needle), "{text}: {e}");
    }
    assert!(!entries(dir.path()).contains(&"m.json".to_string()));
    // A working configuration: GMR reproduction, fewer components, fixed steps.
    let config =
        write(dir.path(), "c.json", r#"{"components": 6, "steps": 50, "reproduction": "gmr"}"#);
    let out = ok(
        dir.path(),
        &["train", "--method", "tpgmm", s(&train), "--config", s(&config), "-o", "m.json"],
    );
    assert!(out.contains("6 components") && out.contains("the GMR mean, 50 points"), "{out}");
    let m = TpGmmModel::load(&dir.path().join("m.json")).unwrap();
    assert_eq!((m.gmm.components(), m.gmm.steps(), m.reproduction), (6, 50, Reproduction::Gmr));
}
