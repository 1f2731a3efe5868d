//! The committed model file of format version 1 (`tests/golden/model-v1.json`, trained once
//! from `data/two_frame/train`) must keep loading (upgraded to the current version) and keep
//! rolling out to where it did when it was committed; a file from a future format version must
//! fail with an explicit message.
//!
//! Regenerate the expected rollout (only when a change of the rollout is intended):
//! `cargo test -p tpgp-core --test golden -- --ignored bless`.

use std::path::{Path, PathBuf};

use serde_json::{Value, json};
use tpgp_core::mcap::{ReadOptions, read_demonstration};
use tpgp_core::model::{FORMAT_VERSION, Model, ModelError};
use tpgp_core::rollout::{RolloutOptions, rollout};
use tpgp_core::{Pose, policy::Vector3};

fn golden(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/golden").join(name)
}

fn model() -> Model {
    Model::load(&golden("model-v1.json")).expect("the golden model file loads")
}

fn numbers(v: &Value) -> Vec<f64> {
    v.as_array().expect("an array").iter().map(|x| x.as_f64().expect("a number")).collect()
}

/// Start and planar frames `[x, y, yaw]` of the expected rollout, as stored.
fn case(expected: &Value) -> (Vector3<f64>, Vec<Pose>) {
    let s = numbers(&expected["start"]);
    let frames = expected["frames"]
        .as_array()
        .expect("frames")
        .iter()
        .map(|f| {
            let f = numbers(f);
            Pose::planar(f[0], f[1], f[2]).expect("a valid frame")
        })
        .collect();
    (Vector3::new(s[0], s[1], s[2]), frames)
}

#[test]
fn golden_model_keeps_its_rollout() {
    let model = model();
    assert_eq!(model.frame_names, ["frame1", "frame2"]);
    let text = std::fs::read_to_string(golden("model-v1.rollout.json")).expect("expected rollout");
    let expected: Value = serde_json::from_str(&text).expect("JSON");
    let (start, frames) = case(&expected);
    let traj = rollout(&model, &start, &frames, &RolloutOptions::default()).expect("rollout");
    let end = traj.positions.last().expect("a final row");
    let want = numbers(&expected["final_position"]);
    for k in 0..3 {
        assert!(
            (end[k] - want[k]).abs() <= 1e-12,
            "final position [{k}] = {:.17}, committed {:.17}",
            end[k],
            want[k]
        );
    }
    assert_eq!(traj.positions.len() as u64, expected["rows"].as_u64().expect("rows"));
    // And it still does the task: it ends near frame2's origin, where every demonstration ended.
    assert!((end - frames[1].translation).norm() < 0.5, "ends at {end:?}");
}

#[test]
fn future_format_version_is_refused_by_name() {
    let text = std::fs::read_to_string(golden("model-v1.json")).expect("golden model");
    let future = FORMAT_VERSION + 1;
    let old = "\"version\":1".to_string();
    assert!(text.contains(&old), "the golden file stores {old}");
    let bumped = text.replacen(&old, &format!("\"version\":{future}"), 1);
    let path = Path::new("model-v2.json");
    let err = Model::from_json(&bumped, path).expect_err("a future version must not load");
    assert!(
        matches!(err, ModelError::UnsupportedVersion { found, .. } if found == u64::from(future))
    );
    let message = err.to_string();
    let want = format!(
        "model file format version {future}, this tpgp reads versions 1 to {FORMAT_VERSION}"
    );
    assert!(message.contains(&want), "{message}");
    assert!(message.starts_with("model-v2.json: "), "{message}");
}

/// Write `model-v1.rollout.json` from the golden model, for the frames and start of
/// `data/two_frame/test/demo_000.mcap`.
#[test]
#[ignore = "regenerates the committed expectation"]
fn bless() {
    let model = model();
    let demo =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/two_frame/test/demo_000.mcap");
    let options = ReadOptions {
        frames: Some(model.frame_names.clone()),
        dim: Some(2),
        ..ReadOptions::default()
    };
    let r = read_demonstration(&demo, &options).expect("test demonstration");
    let start = r.demo.positions()[0];
    let frames: Vec<Value> = r
        .demo
        .frames()
        .iter()
        .map(|f| json!([f.translation.x, f.translation.y, f.yaw()]))
        .collect();
    let mut expected = json!({
        "model": "model-v1.json",
        "source": "frames and start of data/two_frame/test/demo_000.mcap",
        "start": [start.x, start.y, start.z],
        "frames": frames,
    });
    let (start, frames) = case(&expected);
    let traj = rollout(&model, &start, &frames, &RolloutOptions::default()).expect("rollout");
    let end = traj.positions.last().expect("a final row");
    expected["final_position"] = json!([end.x, end.y, end.z]);
    expected["rows"] = json!(traj.positions.len());
    let text = serde_json::to_string_pretty(&expected).expect("JSON") + "\n";
    std::fs::write(golden("model-v1.rollout.json"), text).expect("write");
}

#[test]
fn saving_round_trips_and_is_atomic_under_concurrent_writers() {
    let model = model();
    // The upgraded version 1 file: c_phi became the phi grid bit for bit, no attractor so no
    // attractor gains, the legacy timing, and it round-trips in the current format.
    let text = std::fs::read_to_string(golden("model-v1.json")).expect("golden model");
    let v1: Value = serde_json::from_str(&text).expect("JSON");
    let c_phi = v1["model"]["gains"]["c_phi"].as_f64().expect("c_phi");
    assert_eq!((model.phi_grid, model.c_phi().to_bits()), (40, c_phi.to_bits()));
    assert_eq!(
        (model.gains.pull, model.gains.feedforward, model.gains.confidence),
        (0.0, 0.0, 0.0)
    );
    assert!(!model.gains.monotone_phi);
    let legacy = tpgp_core::model::Timing::LEGACY_GRID_PERIOD;
    assert!((model.grid_period() - legacy).abs() < 1e-15, "{}", model.grid_period());
    let written = model.to_json();
    assert!(written.contains(&format!("\"version\":{FORMAT_VERSION}")));
    assert_eq!(Model::from_json(&written, Path::new("m.json")).expect("reads back"), model);
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("m.json");
    std::thread::scope(|s| {
        for _ in 0..8 {
            s.spawn(|| {
                for _ in 0..10 {
                    model.save(&path, &[]).expect("save");
                }
            });
        }
    });
    assert_eq!(Model::load(&path).expect("a complete file"), model);
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .expect("list")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["m.json"], "temporary files left behind");
    // A failed save (no such directory) leaves nothing and reports the path.
    let missing = dir.path().join("no/such/m.json");
    let e = model.save(&missing, &[]).expect_err("cannot save there").to_string();
    assert!(e.contains("no/such/m.json"), "{e}");
}

#[test]
fn hostile_step_cap_is_refused() {
    let text = std::fs::read_to_string(golden("model-v1.json")).expect("golden model");
    let model = model();
    let old = format!("\"max_steps\":{}", model.max_steps);
    assert!(text.contains(&old));
    let huge = text.replacen(&old, "\"max_steps\":1000000000000", 1);
    let e = Model::from_json(&huge, Path::new("m.json")).expect_err("refused").to_string();
    assert!(e.contains("max_steps is 1000000000000, at most 1000000"), "{e}");
}
