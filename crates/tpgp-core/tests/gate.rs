//! The phase gate (`StepGains::gate`) on a trained model: with frames farther apart than in
//! any demonstration, a frame's progress vote drives phi past the via-point while the robot is
//! still on its way and the via-point is skipped; the gate holds phi at the via frame's goal
//! until the robot is there, so the next frame's relevance rises only once that goal is
//! reached; and it lets go of a goal the step does not close in on.

mod common;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tpgp_core::geometry::Pose;
use tpgp_core::model::Model;
use tpgp_core::policy::{Policy, StepInput};
use tpgp_core::rollout::{RolloutOptions, Trajectory, rollout};
use tpgp_core::train::{TrainConfig, train};
use tpgp_lab::approach::Scene;
use tpgp_lab::synth::{Shift, Task, TaskSet, generate_shifted};

/// three_frame, dev seed 1: the far configurations the default missed without the gate
/// (found scanning dev seeds 1-6, the only three far misses there; docs/generalisation.md).
const SKIPPED: [usize; 3] = [1, 7, 12];

fn via_point_model() -> (TaskSet, Model) {
    common::default_model(Task::ThreeFrame, 0, 1)
}

/// The first row where the frame after the via frame (frame 2) leads, and the first where the
/// robot is within tolerance of the via-point (goal 1).
fn hand_over_and_arrival(
    set: &TaskSet,
    frames: &[Pose],
    t: &Trajectory,
) -> (Option<usize>, Option<usize>) {
    let via = set.world_goals(frames)[1];
    let rise = t.alpha.iter().position(|a| a[2] > 0.5);
    let arrival = t.positions.iter().position(|p| (p - via).norm() <= set.tolerance);
    (rise, arrival)
}

#[test]
fn the_gate_keeps_the_via_point_the_phase_would_skip() {
    let (set, mut model) = via_point_model();
    assert!(model.gains.gate > 0.0, "on by default");
    let far = generate_shifted(Task::ThreeFrame, Shift::Far, 20, 1).unwrap();
    let gate = Policy::new(&model).unwrap().gates().iter().find(|g| g.frame == 1).cloned();
    let gate = gate.expect("the via frame leads at its goal");
    for j in SKIPPED {
        let c = &far[j];
        let start = c.positions()[0];
        let mut run = |g: f64| {
            model.gains.gate = g;
            rollout(&model, &start, c.frames(), &RolloutOptions::default()).unwrap()
        };
        let free = run(0.0);
        let (rise, arrival) = hand_over_and_arrival(&set, c.frames(), &free);
        assert!(arrival.is_none() && rise.is_some(), "config {j}: not skipped without the gate");
        let gated = run(TrainConfig::default().gains.gate);
        let (rise, arrival) = hand_over_and_arrival(&set, c.frames(), &gated);
        let (rise, arrival) = (rise.expect("the last frame leads"), arrival.expect("via reached"));
        assert!(arrival < rise, "config {j}: hand-over at row {rise}, via-point at {arrival}");
        // phi waited at the gate: some rows sit exactly at its phi, and it never went back.
        assert!(gated.phi.iter().filter(|&&p| p == gate.phi).count() > 3, "config {j}");
        assert!(gated.phi.windows(2).all(|w| w[1] >= w[0]), "config {j}");
        assert!(*gated.phi.last().unwrap() >= 1.0, "config {j}");
        let goals = set.world_goals(c.frames());
        assert!(tpgp_core::metrics::ordered_success(&gated.positions, &goals, set.tolerance));
    }
}

#[test]
fn step_matches_reference_at_the_phase_gate() {
    // States just short of a gate's phi, the robot near to far from its goal: the gate holds
    // phi (and then the step closes in on the goal), lets go of a goal the step does not
    // close in on (phi goes on), or is not reached, and the step agrees with the reference in
    // every case. Planar via-points (three_frame, dev seed 1)
    // and 3D reaches (the approach scene, dev seed 64), at one grid step per tick and at 0.37.
    let (planar, planar_model) = via_point_model();
    let planar_frames: Vec<Vec<Pose>> = generate_shifted(Task::ThreeFrame, Shift::Far, 5, 1)
        .unwrap()
        .iter()
        .chain(&planar.train)
        .map(|d| d.frames().to_vec())
        .collect();
    let reach = tpgp_lab::approach::generate(Scene::Reach, 6, 5, 64).unwrap();
    let (reach_model, _) =
        train(&reach.train, &reach.frame_names, &TrainConfig::default()).unwrap();
    let reach_frames: Vec<Vec<Pose>> = reach.test.iter().map(|d| d.frames().to_vec()).collect();
    // With the least progress at 1 the step must close in at the pull's full rate: there the
    // gate lets go where the target or the feedforward lead off the goal.
    let mut eager = planar_model.clone();
    eager.gains.min_progress = 1.0;
    let mut seen = [0usize; 3];
    for (model, scenes, ticks) in [
        (&planar_model, &planar_frames, 1.0),
        (&reach_model, &reach_frames, 0.37),
        (&eager, &planar_frames, 0.37),
    ] {
        let policy = Policy::with_period(model, ticks * model.grid_period()).unwrap();
        let gates = policy.gates();
        assert!(!gates.is_empty(), "{}D: no gate", model.dim);
        let (mut ws, mut out) = (policy.workspace(), policy.output());
        let mut rng = ChaCha8Rng::seed_from_u64(37);
        for _ in 0..1000 {
            let poses = &scenes[rng.random_range(0..scenes.len())];
            let gate = &gates[rng.random_range(0..gates.len())];
            let goal = poses[gate.frame].point_to_world(&gate.goal);
            let mut dir = Vector3::zeros();
            for v in dir.iter_mut().take(model.dim) {
                *v = rng.random_range(-1.0..1.0);
            }
            let p = goal + dir.normalize() * gate.radius * rng.random_range(0.0..60.0);
            // Within the least progress of one tick: every step from here reaches the gate.
            let least = policy.c_phi() * ticks * model.gains.min_progress;
            let phi = gate.phi - least * rng.random_range(0.0..1.0);
            let input = StepInput { position: p, frames: poses, phi };
            let want = common::step_against_reference(&policy, model, (&mut ws, &mut out), &input);
            assert!((out.phi() - want.phi).abs() <= 1e-12, "{} vs {}", out.phi(), want.phi);
            let outcome = match want.gate {
                Some(true) => 0,
                Some(false) => 1,
                None => 2,
            };
            let to_goal = goal - p;
            let share = model.gains.min_progress * model.gains.pull * ticks;
            if outcome == 0 {
                assert_eq!(out.phi(), gate.phi, "held at the gate's phi");
                let closing = to_goal.dot(&out.displacement());
                assert!(closing >= share * to_goal.norm_squared(), "held, not closing in");
            } else if outcome == 1 {
                assert!(out.phi() > gate.phi, "let go, yet phi stays at the gate");
            }
            seen[outcome] += 1;
        }
    }
    assert!(seen.iter().all(|&s| s > 20), "held, let go, not reached: {seen:?}");
}

/// Files keep the gate and refuse one out of range; without a least progress or a pull it is
/// off; a file written before it (no such key) reads 0, so it rolls out as it did; training
/// refuses what the file would.
#[test]
fn files_keep_the_gate_and_older_files_read_none() {
    let (model, old) =
        common::check_gain_in_files("gate", |g| &mut g.gate, 2.5, &[-1.0, 1001.0, f64::NAN]);
    let path = std::path::Path::new("m.json");
    // Without a least progress or a pull the gate would have no way out: it is off.
    for (least, pull) in [(0.0, 0.07), (0.1, 0.0)] {
        let mut m = model.clone();
        (m.gains.min_progress, m.gains.pull) = (least, pull);
        let read = Model::from_json(&m.to_json(), path).unwrap();
        assert!(Policy::new(&read).unwrap().gates().is_empty(), "{least} {pull}");
    }
    assert!(!Policy::new(&model).unwrap().gates().is_empty(), "the default is on");
    assert!(Policy::new(&old).unwrap().gates().is_empty());
}
