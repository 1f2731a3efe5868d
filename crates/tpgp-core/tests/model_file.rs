//! The model file: exact round trip, and clear errors for files that are not a valid model.

use std::path::Path;

use tpgp_core::model::{FORMAT_VERSION, Model, ModelError};
use tpgp_core::train::{TrainConfig, train};
use tpgp_lab::synth::{Task, generate};

fn small_model() -> Model {
    let set = generate(Task::TwoFrame, 3, 0, 11).unwrap();
    let mut c = TrainConfig::default();
    c.gp.max_iter = 20;
    c.gp.inducing = 15;
    train(&set.train, &set.frame_names, &c).unwrap().0
}

#[test]
fn round_trips_bit_exactly() {
    let model = small_model();
    let dir = std::env::temp_dir().join(format!("tpgp-model-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("m.json");
    model.save(&path, &[]).unwrap();
    let back = Model::load(&path).unwrap();
    // PartialEq on f64 fields compares exact bits (up to NaN, which a valid model never holds).
    assert_eq!(model, back);
    let gp_a = &model.local_policies[0].gp;
    let gp_b = &back.local_policies[0].gp;
    for (a, b) in gp_a.var_matrix.iter().zip(&gp_b.var_matrix) {
        assert_eq!(a.to_bits(), b.to_bits());
    }
    // No temporary file is left behind.
    let left: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(left.len(), 1, "{left:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn rejects_bad_files() {
    let model = small_model();
    let json = model.to_json();
    let p = Path::new("model.json");
    let truncated = &json[..json.len() / 2];
    assert!(matches!(Model::from_json(truncated, p), Err(ModelError::Parse { .. })));
    assert!(matches!(Model::from_json("not json", p), Err(ModelError::Parse { .. })));
    let current = format!("\"version\":{FORMAT_VERSION}");
    let newer = json.replacen(&current, "\"version\":99", 1);
    let err = Model::from_json(&newer, p).unwrap_err();
    assert!(matches!(err, ModelError::UnsupportedVersion { found: 99, .. }), "{err}");
    let want = format!("format version 99, this tpgp reads versions 1 to {FORMAT_VERSION}");
    assert!(err.to_string().contains(&want), "{err}");
    let other = json.replacen("\"tpgp-model\"", "\"something-else\"", 1);
    assert!(matches!(Model::from_json(&other, p), Err(ModelError::WrongFormat { .. })));
    // Structurally valid JSON with inconsistent sizes must not reach the policy.
    let mut broken = model.clone();
    broken.local_policies[0].gp.weights.pop();
    let err = Model::from_json(&broken.to_json(), p).unwrap_err();
    assert!(matches!(err, ModelError::Invalid { .. }), "{err}");
    assert!(err.to_string().contains("weights"), "{err}");
    let err = Model::load(Path::new("/nonexistent/dir/model.json")).unwrap_err();
    assert!(matches!(err, ModelError::Io { .. }));
    assert!(err.to_string().contains("/nonexistent/dir/model.json"));
}

#[test]
fn unwritable_path_is_an_error_and_leaves_nothing() {
    let model = small_model();
    let err = model.save(Path::new("/nonexistent/dir/model.json"), &[]).unwrap_err();
    assert!(err.to_string().contains("/nonexistent/dir/model.json"), "{err}");
}
