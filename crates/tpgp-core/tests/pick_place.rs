//! A pick-and-place skill a robot can use, held out: the grasp turns with the object (the
//! orientation is kept relative to each frame and blended by relevance), and the gripper
//! closes once at the object and opens once at the place target (a hysteretic vote, not the
//! nearest sample's value).

use std::f64::consts::PI;
use std::sync::OnceLock;

use nalgebra::{UnitQuaternion, Vector3};
use tpgp_core::Pose;
use tpgp_core::model::Model;
use tpgp_core::policy::{Policy, StepInput};
use tpgp_core::rollout::{RolloutOptions, Trajectory, rollout};
use tpgp_core::train::{TrainConfig, train};
use tpgp_lab::synth::{Task, TaskSet, generate};

/// Held-out configurations checked (the set's first ones).
const HELD_OUT: usize = 6;

/// Trained once per test binary: 8 demonstrations of the synthetic pick-and-place (gripper
/// yaw = the object's yaw at the grasp, the place's at the release), default configuration.
fn trained() -> &'static (Model, TaskSet) {
    static CELL: OnceLock<(Model, TaskSet)> = OnceLock::new();
    CELL.get_or_init(|| {
        let set = generate(Task::PickPlace, 8, HELD_OUT, 31).unwrap();
        let model = train(&set.train, &set.frame_names, &TrainConfig::default()).unwrap().0;
        (model, set)
    })
}

fn run(model: &Model, frames: &[Pose], start: &Vector3<f64>) -> Trajectory {
    let options = RolloutOptions::default();
    let traj = rollout(model, start, frames, &options).unwrap();
    assert!(traj.orientations.is_some() && traj.gripper.is_some(), "no orientation or gripper");
    traj
}

/// Yaw of a gripper pointing down (`Rz(yaw) * Rx(pi)`): where it turns the x axis.
fn yaw(q: &UnitQuaternion<f64>) -> f64 {
    let x = q * Vector3::x();
    x.y.atan2(x.x)
}

fn angle_between(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(2.0 * PI);
    d.min(2.0 * PI - d)
}

/// Index of the row closest to `target`, and its distance.
fn closest(path: &[Vector3<f64>], target: &Vector3<f64>) -> (usize, f64) {
    path.iter()
        .map(|p| (p - target).norm())
        .enumerate()
        .fold((0, f64::INFINITY), |best, (i, d)| if d < best.1 { (i, d) } else { best })
}

#[test]
fn the_grasp_turns_with_the_object() {
    let (model, set) = trained();
    for demo in &set.test[..3] {
        for turn_deg in [0.0f64, 90.0, -120.0] {
            let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), turn_deg.to_radians());
            let mut frames = demo.frames().to_vec();
            frames[0].rotation = turn * frames[0].rotation;
            let traj = run(model, &frames, &demo.positions()[0]);
            let object = frames[0].translation;
            let (at, distance) = closest(&traj.positions, &object);
            assert!(
                distance <= 2.0 * set.tolerance,
                "{turn_deg} deg: the grasp missed by {distance}"
            );
            let commanded = yaw(&traj.orientations.as_ref().unwrap()[at]);
            let wanted = yaw(&frames[0].rotation);
            let off = angle_between(commanded, wanted).to_degrees();
            assert!(
                off <= 5.0,
                "object turned {turn_deg} deg: the grasp's yaw is {off:.1} deg off"
            );
        }
    }
}

#[test]
fn the_gripper_closes_at_the_object_and_opens_at_the_place() {
    let (model, set) = trained();
    for (i, demo) in set.test.iter().enumerate() {
        let traj = run(model, demo.frames(), &demo.positions()[0]);
        let gripper = traj.gripper.as_ref().unwrap();
        let changes: Vec<usize> =
            (1..gripper.len()).filter(|&k| (gripper[k] > 0.5) != (gripper[k - 1] > 0.5)).collect();
        assert_eq!(changes.len(), 2, "configuration {i}: the gripper switched at rows {changes:?}");
        let (close, open) = (changes[0], changes[1]);
        assert!(gripper[close] > 0.5 && gripper[open] <= 0.5, "configuration {i}: opened first");
        let [object, place] = [0, 1].map(|f| demo.frames()[f].translation);
        for (what, row, target) in [("closed", close, object), ("opened", open, place)] {
            let d = (traj.positions[row] - target).norm();
            assert!(d <= 2.0 * set.tolerance, "configuration {i}: {what} {d:.3} from the target");
        }
    }
}

/// Confidence for the controller: along held-out rollouts the step is mostly in distribution, and
/// half a metre away from the data it says so, with a larger blended standard deviation.
#[test]
fn steps_far_from_the_data_are_flagged_out_of_distribution() {
    let (model, set) = trained();
    let policy = Policy::with_period(model, 0.001).unwrap();
    let (mut ws, mut out) = (policy.workspace(), policy.output());
    let (mut near, mut flagged, mut far_flagged, mut far) = (0, 0, 0, 0);
    for demo in &set.test {
        let traj = run(model, demo.frames(), &demo.positions()[0]);
        for (p, phi) in traj.positions.iter().zip(&traj.phi).step_by(10) {
            let input = StepInput { position: *p, frames: demo.frames(), phi: *phi };
            policy.step(&mut ws, &input, &mut out).unwrap();
            let (std_near, ood_near) = (out.std(), out.out_of_distribution());
            let away = StepInput { position: p + Vector3::new(0.5, -0.5, 0.3), ..input };
            policy.step(&mut ws, &away, &mut out).unwrap();
            assert!(out.std() > std_near, "std {} away, {std_near} on the path", out.std());
            near += 1;
            flagged += usize::from(ood_near);
            far += 1;
            far_flagged += usize::from(out.out_of_distribution());
        }
    }
    // Measured: 4 of 61.
    assert!(flagged * 10 <= near, "{flagged} of {near} steps on held-out paths flagged");
    assert_eq!(far_flagged, far, "only {far_flagged} of {far} steps far from the data flagged");
}
