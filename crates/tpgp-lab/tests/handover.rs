//! Clean hand-overs (issue 17, item 2) on demonstrations that dwell at their goals, from the
//! approach generator (`tpgp_lab::approach`): long rests, approach axes, millimetres.
//!
//! Along every held-out rollout of default training:
//! - a frame no demonstration visits keeps its relevance weight at most 0.05;
//! - relevance hands over from one goal's frame to the next exactly once, and only after the
//!   current goal is reached (pick-and-place: not during the approach, the grasp's dwell or
//!   before the lift is under way, where only the object matters);
//! - pick-and-place reaches both targets within 2 cm.
//!
//! One model per scene, trained once and shared by the tests (a `OnceLock`).

use std::sync::OnceLock;

use nalgebra::Vector3;
use tpgp_core::model::Model;
use tpgp_core::rollout::{RolloutOptions, Trajectory, rollout};
use tpgp_core::train::{TrainConfig, train};
use tpgp_lab::approach::{GRASP_STANDOFF, GRASP_TOLERANCE, Scene, SceneSet, generate};

/// Seeds of these tests: dev seeds of the approach generator (docs/results.md).
const REACH_SEED: u64 = 2;
const GRASP_SEED: u64 = 3;

struct Fitted {
    set: SceneSet,
    model: Model,
    rollouts: Vec<Trajectory>,
}

fn fit(scene: Scene, seed: u64) -> Fitted {
    let set = generate(scene, 8, 6, seed).unwrap();
    let (model, _) = train(&set.train, &set.frame_names, &TrainConfig::default()).unwrap();
    let rollouts = set
        .test
        .iter()
        .map(|d| rollout(&model, &d.positions()[0], d.frames(), &RolloutOptions::default()))
        .collect::<Result<_, _>>()
        .unwrap();
    Fitted { set, model, rollouts }
}

fn reach() -> &'static Fitted {
    static F: OnceLock<Fitted> = OnceLock::new();
    F.get_or_init(|| fit(Scene::Reach, REACH_SEED))
}

fn grasp_place() -> &'static Fitted {
    static F: OnceLock<Fitted> = OnceLock::new();
    F.get_or_init(|| fit(Scene::GraspPlace, GRASP_SEED))
}

/// First row within `tol` of `goal`.
fn reached(path: &[Vector3<f64>], goal: &Vector3<f64>, tol: f64) -> Option<usize> {
    path.iter().position(|p| (p - goal).norm() <= tol)
}

/// Checks that goal frame `next`'s weight stays at most 0.5 until goal `current` is first
/// within `tol`. Returns why not.
fn rises_after_arrival(
    r: &Trajectory,
    goal: &Vector3<f64>,
    tol: f64,
    next: usize,
) -> Result<(), String> {
    let arrival = reached(&r.positions, goal, tol)
        .ok_or_else(|| format!("goal never reached (closest approach outside {tol})"))?;
    match r.alpha[..arrival].iter().position(|a| a[next] > 0.5) {
        Some(i) => Err(format!(
            "frame {next} takes over at phi {:.2}, {:.1} from the goal, which is reached at phi \
             {:.2}",
            r.phi[i],
            (r.positions[i] - goal).norm(),
            r.phi[arrival]
        )),
        None => Ok(()),
    }
}

#[test]
fn a_frame_no_demonstration_visits_stays_out_of_every_rollout() {
    let f = reach();
    let unvisited = Scene::Reach.unvisited_frames();
    assert!(!unvisited.is_empty());
    for (j, r) in f.rollouts.iter().enumerate() {
        for &m in unvisited {
            let (row, worst) = r
                .alpha
                .iter()
                .map(|a| a[m])
                .enumerate()
                .fold((0, 0.0), |b, (i, v)| if v > b.1 { (i, v) } else { b });
            assert!(
                worst <= 0.05,
                "configuration {j}: frame {m}'s alpha {worst:.3} at phi {:.2}",
                r.phi[row]
            );
        }
    }
    // And the classifier's own curve, between the rollouts' samples.
    let mut a = vec![0.0; f.model.frames()];
    for k in 0..=200 {
        f.model.classifier.weights(k as f64 / 200.0, &mut a);
        for &m in unvisited {
            assert!(a[m] <= 0.05, "phi {}: alpha {a:?}", k as f64 / 200.0);
        }
    }
}

#[test]
fn reach_hands_over_only_once_the_first_goal_is_reached() {
    let f = reach();
    for (j, (r, d)) in f.rollouts.iter().zip(&f.set.test).enumerate() {
        let goals = f.set.world_goals(d.frames());
        rises_after_arrival(r, &goals[0], f.set.tolerance, 1)
            .unwrap_or_else(|e| panic!("configuration {j}: {e}"));
        assert!(
            tpgp_core::metrics::ordered_success(&r.positions, &goals, f.set.tolerance),
            "configuration {j}: goals not reached in order"
        );
    }
}

#[test]
fn pick_and_place_keeps_the_object_through_the_grasp_and_reaches_both_targets() {
    let f = grasp_place();
    for (j, (r, d)) in f.rollouts.iter().zip(&f.set.test).enumerate() {
        let goals = f.set.world_goals(d.frames());
        let closest = tpgp_core::metrics::goal_distances(&r.positions, &goals);
        assert!(
            closest.iter().all(|&c| c <= GRASP_TOLERANCE),
            "configuration {j}: closest approach {closest:?} mm"
        );
        // From the approach (inside the standoff) through the grasp's dwell to the end of the
        // lift (back out at three quarters of the standoff) only the object matters.
        let object = &goals[0];
        let distance = |i: usize| (r.positions[i] - object).norm();
        let begin = (0..r.positions.len()).position(|i| distance(i) <= GRASP_STANDOFF).unwrap();
        let grasp = reached(&r.positions, object, GRASP_TOLERANCE).unwrap();
        let end = (grasp..r.positions.len())
            .find(|&i| distance(i) > 0.75 * GRASP_STANDOFF)
            .unwrap_or(r.positions.len());
        if let Some(i) = (begin..end).find(|&i| r.alpha[i][0] < 0.5) {
            panic!(
                "configuration {j}: the object's weight is {:.2} at phi {:.2}, {:.1} mm from it \
                 (approach from phi {:.2}, grasp at {:.2}, lift done at {:.2})",
                r.alpha[i][0],
                r.phi[i],
                distance(i),
                r.phi[begin],
                r.phi[grasp],
                r.phi[end.min(r.phi.len() - 1)]
            );
        }
    }
}
