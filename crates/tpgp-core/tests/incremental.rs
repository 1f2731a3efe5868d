//! Incremental training (issue 21): a model keeps its demonstrations, and adding new ones is
//! training on all of them with every local GP started from the model's.

use std::path::Path;

use tpgp_core::metrics::ordered_success;
use tpgp_core::model::Model;
use tpgp_core::rollout::{RolloutOptions, rollout};
use tpgp_core::train::{TrainConfig, TrainError, WarmStart, add_demonstrations, train, train_warm};
use tpgp_lab::synth::{Task, TaskSet, generate};

fn quick() -> TrainConfig {
    let mut c = TrainConfig { phi_grid: 50, ..TrainConfig::default() };
    (c.gp.inducing, c.gp.max_iter) = (30, 40);
    c
}

fn set() -> TaskSet {
    generate(Task::TwoFrame, 6, 6, 21).unwrap()
}

#[test]
fn adding_equals_training_on_all_with_the_same_warm_start() {
    let set = set();
    let config = quick();
    let (first, _) = train(&set.train[..5], &set.frame_names, &config).unwrap();
    assert_eq!(first.demonstrations.as_deref(), Some(&set.train[..5]));
    // Through the model file: what it keeps is enough to continue exactly.
    let loaded = Model::from_json(&first.to_json(), Path::new("first.json")).unwrap();
    assert_eq!(loaded, first);

    let (added, report) =
        add_demonstrations(&loaded, &set.train[5..], &config, 10, &mut |_| {}).unwrap();
    let warm = WarmStart { model: &first, max_iter: 10 };
    let (direct, _) =
        train_warm(&set.train, &set.frame_names, &config, &warm, &mut |_| {}).unwrap();
    assert_eq!(added, direct);
    assert_eq!(report.demos, 6);
    assert_eq!(added.demonstrations.as_deref(), Some(&set.train[..]));
    assert_eq!(added.train_points(), 6 * config.phi_grid);
    // It is a warm start, not a cold fit, and not the old model.
    let (cold, _) = train(&set.train, &set.frame_names, &config).unwrap();
    assert_ne!(added.local_policies[0].gp, cold.local_policies[0].gp);
    assert_ne!(added.local_policies[0].gp, first.local_policies[0].gp);
    // The inducing inputs the old model kept are still there (all but the new share).
    let d = first.dim + 1;
    let old_z = &first.local_policies[0].gp.inducing;
    let new_z = &added.local_policies[0].gp.inducing;
    let kept_rows = old_z.len() / d - (30.0_f64 / 6.0).round() as usize;
    assert_eq!(new_z.len(), old_z.len());
    // learn_inducing moves them during the short optimisation, but not far.
    let moved = old_z[..kept_rows * d]
        .iter()
        .zip(&new_z[..kept_rows * d])
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(moved < 1.0, "kept inducing inputs moved by up to {moved}");
}

#[test]
fn the_grown_model_reaches_the_goals_as_the_cold_one() {
    let set = set();
    let config = quick();
    let (first, _) = train(&set.train[..5], &set.frame_names, &config).unwrap();
    let (added, _) = add_demonstrations(
        &first,
        &set.train[5..],
        &config,
        tpgp_core::train::WARM_MAX_ITER,
        &mut |_| {},
    )
    .unwrap();
    let (cold, _) = train(&set.train, &set.frame_names, &config).unwrap();
    let reached = |m: &Model| {
        set.test
            .iter()
            .filter(|t| {
                let path = rollout(m, &t.positions()[0], t.frames(), &RolloutOptions::default())
                    .unwrap()
                    .positions;
                ordered_success(&path, &set.world_goals(t.frames()), set.tolerance)
            })
            .count()
    };
    let (warm_reached, cold_reached) = (reached(&added), reached(&cold));
    assert!(
        warm_reached >= cold_reached.saturating_sub(1) && warm_reached >= 5,
        "held out: warm start reached {warm_reached}/6, cold training {cold_reached}/6"
    );
}

#[test]
fn a_model_without_its_demonstrations_cannot_be_extended() {
    let set = set();
    let (mut model, _) = train(&set.train[..3], &set.frame_names, &quick()).unwrap();
    model.demonstrations = None;
    let err = add_demonstrations(&model, &set.train[3..], &quick(), 5, &mut |_| {}).unwrap_err();
    assert!(matches!(err, TrainError::NoKeptDemonstrations), "{err}");
    assert!(err.to_string().contains("keeps no training demonstrations"), "{err}");
}

#[test]
fn a_warm_start_must_fit_the_demonstrations() {
    let set = set();
    let (model, _) = train(&set.train[..3], &set.frame_names, &quick()).unwrap();
    let three = generate(Task::ThreeFrame, 3, 0, 1).unwrap();
    let warm = WarmStart { model: &model, max_iter: 5 };
    let err =
        train_warm(&three.train, &three.frame_names, &quick(), &warm, &mut |_| {}).unwrap_err();
    assert!(err.to_string().contains("frame count 2, but the demonstrations have 3"), "{err}");
    let none = WarmStart { model: &model, max_iter: 0 };
    let err = train_warm(&set.train, &set.frame_names, &quick(), &none, &mut |_| {}).unwrap_err();
    assert!(err.to_string().contains("at least 1 warm-start iteration"), "{err}");
}

#[test]
fn kept_demonstrations_are_validated_on_load() {
    let set = set();
    let (model, _) = train(&set.train[..3], &set.frame_names, &quick()).unwrap();
    let mut value: serde_json::Value = serde_json::from_str(&model.to_json()).unwrap();
    let demo = &mut value["model"]["demonstrations"][1];
    demo["times"][3] = demo["times"][2].clone();
    let err = Model::from_json(&value.to_string(), Path::new("m.json")).unwrap_err();
    let msg = tpgp_core::error_message(&err);
    assert!(msg.contains("m.json") && msg.contains("demonstration 1: times must"), "{msg}");

    let mut value: serde_json::Value = serde_json::from_str(&model.to_json()).unwrap();
    value["model"]["demonstrations"][0]["frames"][0]["rotation"] = serde_json::json!([0, 0, 0, 2]);
    let err = Model::from_json(&value.to_string(), Path::new("m.json")).unwrap_err();
    let msg = tpgp_core::error_message(&err);
    assert!(msg.contains("unit quaternion"), "{msg}");

    // A set that does not fit the model: one frame fewer.
    let mut value: serde_json::Value = serde_json::from_str(&model.to_json()).unwrap();
    for d in value["model"]["demonstrations"].as_array_mut().unwrap() {
        d["frames"].as_array_mut().unwrap().pop();
    }
    let err = Model::from_json(&value.to_string(), Path::new("m.json")).unwrap_err();
    let msg = tpgp_core::error_message(&err);
    assert!(msg.contains("demonstrations' frames"), "{msg}");
}
