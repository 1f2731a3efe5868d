//! The end of the skill (`StepGains::hold_at_end`): once phi has reached 1 the local GPs' step
//! is off and only the attractor's pull acts, so a controller that keeps stepping holds the
//! robot at the end target. Without it the local GPs' mean at phi = 1, which the phase
//! lengthscale mixes with the last arrival's motion, drives the robot off the end.

mod common;

use tpgp_core::model::Model;
use tpgp_core::policy::{Policy, StepInput};
use tpgp_core::rollout::{RolloutOptions, rollout};
use tpgp_core::train::TrainConfig;

/// Ticks stepped at phi = 1 after the rollout's end.
const HELD: usize = 30;

#[test]
fn stepping_on_at_phi_1_holds_the_robot_at_the_end_target() {
    let (set, model) = common::three_frame();
    assert!(model.gains.hold_at_end, "the default training's");
    let attractor = model.attractor.clone().expect("the default training has one");
    let mut free = model.clone();
    free.gains.hold_at_end = false;
    let n = set.test.len() as f64;
    // Mean distance to the target where the rollout ends, and after HELD more ticks at phi 1.
    let (mut at_end, mut held, mut drifted) = (0.0, 0.0, 0.0);
    for c in &set.test {
        let t = rollout(&model, &c.positions()[0], c.frames(), &RolloutOptions::default()).unwrap();
        let end = *t.positions.last().unwrap();
        let target = attractor.target(c.frames(), 1.0, t.alpha.last().unwrap(), 0.0);
        let target = target.unwrap().unwrap();
        at_end += (end - target).norm() / n;
        for (m, sum) in [(&model, &mut held), (&free, &mut drifted)] {
            let policy = Policy::new(m).unwrap();
            let (mut ws, mut out) = (policy.workspace(), policy.output());
            let mut p = end;
            for _ in 0..HELD {
                let input = StepInput { position: p, frames: c.frames(), phi: 1.0 };
                policy.step(&mut ws, &input, &mut out).unwrap();
                assert_eq!(out.phi(), 1.0);
                p += out.displacement();
            }
            *sum += (p - target).norm() / n;
        }
    }
    // The tolerance is 0.5; the demonstrations land within 0.1 of the goal.
    assert!(held < 0.5 * at_end, "held at phi 1: {held} from the target, {at_end} at the end");
    assert!(drifted > at_end + 0.02, "without the hold: {drifted} (at the end {at_end})");
}

#[test]
fn step_matches_reference_at_phi_1() {
    // At phi = 1 the step is the attractor's pull alone, and the reference computes the same
    // on its own; without the hold the two agree too, on a different step.
    let (set, model) = common::three_frame();
    let mut free = model.clone();
    free.gains.hold_at_end = false;
    for m in [&model, &free] {
        let policy = Policy::new(m).unwrap();
        let (mut ws, mut out) = (policy.workspace(), policy.output());
        for d in &set.train {
            for p in d.positions().iter().rev().take(40) {
                let input = StepInput { position: *p, frames: d.frames(), phi: 1.0 };
                common::step_against_reference(&policy, m, (&mut ws, &mut out), &input);
            }
        }
    }
    // The hold changes the step where the local GPs move the robot at phi 1.
    let (a, b) = (Policy::new(&model).unwrap(), Policy::new(&free).unwrap());
    let (mut ws, mut oa, mut ob) = (a.workspace(), a.output(), b.output());
    let d = &set.train[0];
    let input = StepInput { position: d.positions()[d.len() / 2], frames: d.frames(), phi: 1.0 };
    a.step(&mut ws, &input, &mut oa).unwrap();
    b.step(&mut ws, &input, &mut ob).unwrap();
    assert_ne!(oa.displacement(), ob.displacement());
}

/// Files keep the hold; a file written before it reads false (the local GPs' step at phi 1,
/// as it rolled out then); the paper's rollout has none.
#[test]
fn files_keep_the_hold_and_older_files_read_none() {
    let (_, model) = common::three_frame();
    let path = std::path::Path::new("m.json");
    let mut off = model.clone();
    off.gains.hold_at_end = false;
    assert!(!Model::from_json(&off.to_json(), path).unwrap().gains.hold_at_end);
    assert!(Model::from_json(&model.to_json(), path).unwrap().gains.hold_at_end);
    let mut json: serde_json::Value = serde_json::from_str(&model.to_json()).unwrap();
    json["model"]["gains"].as_object_mut().unwrap().remove("hold_at_end").expect("written");
    assert!(!Model::from_json(&json.to_string(), path).unwrap().gains.hold_at_end);
    assert!(!TrainConfig::paper().gains.hold_at_end, "the paper's rollout");
}
