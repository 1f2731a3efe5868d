//! Support shared by integration tests (a module, not a test binary of its own). Each test
//! that includes it uses a part of it.
#![allow(dead_code)]

use std::path::Path;

use tpgp_core::model::{Model, StepGains};
use tpgp_core::policy::{Policy, StepInput, StepOutput, Workspace};
use tpgp_core::rollout::{RolloutOptions, rollout};
use tpgp_core::testing::{NaiveStep, step_naive_with};
use tpgp_core::train::{TrainConfig, train};
use tpgp_lab::synth::{Task, TaskSet, generate};

/// A quick two_frame model with one step gain's file rules checked: `kept` set on the model
/// survives a save and load; each of `bad` is refused by the loader (naming `gains.KEY`;
/// NaN only by training, JSON has none) and by training (its message starts with it); a file
/// without the key reads it as 0. Returns the trained model and the one read without the key.
pub fn check_gain_in_files(
    key: &str,
    gain: fn(&mut StepGains) -> &mut f64,
    kept: f64,
    bad: &[f64],
) -> (Model, Model) {
    let set = generate(Task::TwoFrame, 3, 0, 2).unwrap();
    let mut config = TrainConfig::default();
    config.gp.max_iter = 20;
    config.phi_grid = 40;
    let (model, _) = train(&set.train, &set.frame_names, &config).unwrap();
    let path = Path::new("m.json");
    let name = format!("gains.{key}");
    let mut m = model.clone();
    *gain(&mut m.gains) = kept;
    let mut read = Model::from_json(&m.to_json(), path).unwrap();
    assert_eq!(*gain(&mut read.gains), kept, "{name} kept");
    for &value in bad {
        if !value.is_nan() {
            let mut m = model.clone();
            *gain(&mut m.gains) = value;
            let err = Model::from_json(&m.to_json(), path).unwrap_err();
            assert!(err.to_string().contains(&name), "{value}: {err}");
        }
        let mut c = config.clone();
        *gain(&mut c.gains) = value;
        let err = train(&set.train, &set.frame_names, &c).unwrap_err();
        assert!(err.to_string().starts_with(&name), "{value}: {err}");
    }
    let mut json: serde_json::Value = serde_json::from_str(&model.to_json()).unwrap();
    json["model"]["gains"].as_object_mut().unwrap().remove(key).expect("written");
    let mut old = Model::from_json(&json.to_string(), path).unwrap();
    assert_eq!(*gain(&mut old.gains), 0.0, "{name} missing reads 0");
    (model, old)
}

/// A task's set (10 training demonstrations, `n_test` held out) and the model the default
/// training gives.
pub fn default_model(task: Task, n_test: usize, seed: u64) -> (TaskSet, Model) {
    let set = generate(task, 10, n_test, seed).unwrap();
    let (model, _) = train(&set.train, &set.frame_names, &TrainConfig::default()).unwrap();
    (set, model)
}

/// three_frame, dev seed 1, 20 held-out configurations, the default training: the via-point
/// model the end-of-skill tests (variance floor and fade, hold at phi 1) measure on.
pub fn three_frame() -> (TaskSet, Model) {
    default_model(Task::ThreeFrame, 20, 1)
}

/// One step of `policy` (built from `model`) at `input`, its displacement checked against the
/// reference step's (trained models' kernels sum many terms: the two agree to about 1e-10).
/// Returns the reference's output for further checks.
pub fn step_against_reference(
    policy: &Policy,
    model: &Model,
    (ws, out): (&mut Workspace, &mut StepOutput),
    input: &StepInput<'_>,
) -> NaiveStep {
    policy.step(ws, input, out).unwrap();
    let want = step_naive_with(model, input, policy.period(), None).unwrap();
    let tol = 1e-9 * (1.0 + input.position.norm());
    for i in 0..3 {
        let (a, b) = (out.displacement()[i], want.displacement[i]);
        assert!((a - b).abs() <= tol, "phi {}: displacement {a} vs {b}", input.phi);
    }
    want
}

/// Every held-out configuration of `set` rolled out with `model` (each must reach its goals):
/// the mean distance of the ends to the attractor's target at phi 1 (with the last row's
/// weights) and the mean final error (to the configuration's demonstration's end).
pub fn ends_against_target(set: &TaskSet, model: &Model) -> (f64, f64) {
    let attractor = model.attractor.as_ref().expect("the default training has one");
    let n = set.test.len() as f64;
    let (mut off_target, mut final_error) = (0.0, 0.0);
    for c in &set.test {
        let t = rollout(model, &c.positions()[0], c.frames(), &RolloutOptions::default()).unwrap();
        let goals = set.world_goals(c.frames());
        assert!(tpgp_core::metrics::ordered_success(&t.positions, &goals, set.tolerance));
        let end = *t.positions.last().unwrap();
        let alpha = t.alpha.last().unwrap();
        let floor = model.gains.relevance_floor;
        let target = attractor.target(c.frames(), 1.0, alpha, floor).unwrap().unwrap();
        off_target += (end - target).norm() / n;
        final_error += (end - c.positions().last().unwrap()).norm() / n;
    }
    (off_target, final_error)
}
