//! The moving-frame set on trained models: a rollout that is given the frame poses tick by
//! tick reaches the goal on the moving frame, one that keeps the poses of tick 0 misses it, and
//! the moving rollout is the ordinary rollout when nothing moves.

use tpgp_core::Pose;
use tpgp_core::model::Model;
use tpgp_core::policy::StepError;
use tpgp_core::rollout::{RolloutError, RolloutOptions, rollout, rollout_moving};
use tpgp_core::train::{TrainConfig, train};
use tpgp_lab::evaluation::{score_moving, tpgp_moving};
use tpgp_lab::synth::{Task, TaskSet, generate, generate_moving};

fn trained() -> (Model, TaskSet) {
    let set = generate(Task::TwoFrame, 10, 2, 7).unwrap();
    let (model, _) = train(&set.train, &set.frame_names, &TrainConfig::default()).unwrap();
    (model, set)
}

#[test]
fn following_the_frame_reaches_it_and_ignoring_the_motion_misses_it() {
    let (model, set) = trained();
    let goal = *set.goals.last().unwrap();
    let mut frozen_hits = 0;
    for (j, c) in generate_moving(Task::TwoFrame, 5, 7).unwrap().iter().enumerate() {
        let rest = c.final_frames()[goal.frame].point_to_world(&goal.local);
        // Frames frozen at their tick-0 poses: the rollout ends where the frame was.
        let frozen = rollout(&model, &c.start(), &c.frames_at(0.0), &RolloutOptions::default())
            .unwrap()
            .positions;
        let missed = (frozen[frozen.len() - 1] - rest).norm();
        assert!(missed > 2.0, "configuration {j}: frozen rollout ends {missed} from the goal");
        let frozen_times: Vec<f64> = (0..frozen.len()).map(|k| k as f64 * model.c_phi()).collect();
        frozen_hits += usize::from(score_moving(&set, c, &frozen, &frozen_times).success);
        // Tick by tick: it gets there.
        let (traj, times) = tpgp_moving(&model, c).unwrap();
        let end = traj.positions[traj.positions.len() - 1];
        let reached = (end - rest).norm();
        assert!(reached < 0.5 * set.tolerance, "configuration {j}: ends {reached} from the goal");
        assert!(score_moving(&set, c, &traj.positions, &times).success, "configuration {j}");
        // The clock: row k at time k c_phi, running at least the nominal skill.
        assert_eq!(times.len(), traj.positions.len());
        assert!(times.iter().enumerate().all(|(k, t)| *t == k as f64 * model.c_phi()));
        assert!(times[times.len() - 1] >= 1.0 - 1e-9);
    }
    // The frozen rollout may still pass the moving goal by chance where the frame slides across
    // its path at the right moment (configuration 3 here, with confidence-weighted blending:
    // 0.19 from the goal at that instant, 0.82 without); it must not do so on the others.
    assert!(frozen_hits <= 1, "{frozen_hits} of 5 frozen rollouts scored as reaching the goal");
}

#[test]
fn with_frames_at_rest_the_moving_rollout_is_the_rollout() {
    let (model, set) = trained();
    for d in &set.test {
        let start = d.positions()[0];
        for options in [
            RolloutOptions::default(),
            RolloutOptions {
                settle: Some(tpgp_core::rollout::Settle { tolerance: 1e-3, max_steps: 50 }),
                ..RolloutOptions::default()
            },
        ] {
            let plain = rollout(&model, &start, d.frames(), &options).unwrap();
            let mut ticks = Vec::new();
            let at_rest = |tick: usize, poses: &mut [Pose]| {
                ticks.push(tick);
                poses.copy_from_slice(d.frames());
            };
            let moving = rollout_moving(&model, &start, at_rest, 0, &options).unwrap();
            assert_eq!(moving, plain);
            // Each row's poses are asked for once, in order, and only up to that row.
            assert_eq!(ticks, (0..plain.positions.len()).collect::<Vec<_>>());
        }
    }
}

#[test]
fn the_rollout_runs_at_least_min_steps_with_phi_held_at_one() {
    let (model, set) = trained();
    let d = &set.test[0];
    let start = d.positions()[0];
    let plain = rollout(&model, &start, d.frames(), &RolloutOptions::default()).unwrap();
    let steps = plain.positions.len() - 1;
    let at_rest = |_: usize, poses: &mut [Pose]| poses.copy_from_slice(d.frames());
    let held =
        rollout_moving(&model, &start, at_rest, steps + 20, &RolloutOptions::default()).unwrap();
    assert_eq!(held.positions.len(), steps + 21);
    assert_eq!(held.positions[..steps], plain.positions[..steps]);
    assert!(held.phi[steps..].iter().all(|p| *p == 1.0), "{:?}", &held.phi[steps..]);
    // Never past the step cap.
    let capped = RolloutOptions { max_steps: Some(steps + 5), ..RolloutOptions::default() };
    let at_rest = |_: usize, poses: &mut [Pose]| poses.copy_from_slice(d.frames());
    let held = rollout_moving(&model, &start, at_rest, steps + 20, &capped).unwrap();
    assert_eq!(held.positions.len(), steps + 6);
}

#[test]
fn a_bad_pose_mid_rollout_is_an_error_not_a_panic() {
    let (model, set) = trained();
    let d = &set.test[0];
    let bad = |tick: usize, poses: &mut [Pose]| {
        poses.copy_from_slice(d.frames());
        if tick >= 10 {
            poses[1].translation.y = f64::INFINITY;
        }
    };
    let e = rollout_moving(&model, &d.positions()[0], bad, 0, &RolloutOptions::default());
    assert!(
        matches!(e, Err(RolloutError::Step(StepError::NonFiniteFrame { frame: 1, what: "y", .. }))),
        "{e:?}"
    );
    let tilted = |_: usize, poses: &mut [Pose]| {
        poses.copy_from_slice(d.frames());
        poses[0].translation.z = 1.0;
    };
    let e = rollout_moving(&model, &d.positions()[0], tilted, 0, &RolloutOptions::default());
    assert!(matches!(e, Err(RolloutError::NotPlanarFrame { frame: 0 })), "{e:?}");
}
