//! End-to-end: train on the synthetic training demonstrations, roll out on held-out frame
//! configurations, and check the skill reaches every goal in order (issue 2's acceptance bar).

use tpgp_core::metrics;
use tpgp_core::model::Model;
use tpgp_core::rollout::{RolloutOptions, rollout};
use tpgp_core::train::{TrainConfig, train};
use tpgp_lab::synth;
use tpgp_lab::synth::{Task, TaskSet, generate};

/// Seed of the shipped evaluation sets; the thresholds below come from an independent reference.
const SEED: u64 = 7;

fn fit(set: &TaskSet, config: &TrainConfig) -> Model {
    train(&set.train, &set.frame_names, config).expect("training succeeds").0
}

/// Share of held-out configurations where the rollout reaches every goal in order.
fn held_out_success(model: &Model, set: &TaskSet) -> f64 {
    let mut ok = 0;
    for demo in &set.test {
        let traj = rollout(model, &demo.positions()[0], demo.frames(), &RolloutOptions::default())
            .expect("rollout succeeds");
        let goals = set.world_goals(demo.frames());
        if metrics::ordered_success(&traj.positions, &goals, set.tolerance) {
            ok += 1;
        }
    }
    ok as f64 / set.test.len() as f64
}

#[test]
fn two_frame_reaches_held_out_goals() {
    let set = generate(Task::TwoFrame, 10, 20, SEED).unwrap();
    let model = fit(&set, &TrainConfig::default());
    let s = held_out_success(&model, &set);
    assert!(s >= 0.90, "two_frame held-out success {s:.2} < 0.90");
}

#[test]
fn three_frame_reaches_held_out_goals() {
    let set = generate(Task::ThreeFrame, 10, 20, SEED).unwrap();
    let model = fit(&set, &TrainConfig::default());
    let s = held_out_success(&model, &set);
    assert!(s >= 0.85, "three_frame held-out success {s:.2} < 0.85");
}

#[test]
fn irrelevant_frame_gets_no_weight() {
    let set = generate(Task::TwoFrameIrrelevant, 10, 20, SEED).unwrap();
    let model = fit(&set, &TrainConfig::default());
    let irrelevant = set.frame_names.iter().position(|n| n == "frame3").expect("frame3 exists");
    let mut alpha = vec![0.0; model.frames()];
    for k in 0..=200 {
        let phi = k as f64 / 200.0;
        model.classifier.weights(phi, &mut alpha);
        assert!(alpha[irrelevant] < 0.05, "irrelevant weight {} at phi {phi}", alpha[irrelevant]);
    }
}

/// Leaving a start fixed in the world no frame's local policy predicts the motion, and on some
/// sets the noise there favours the frame no demonstration visits (dev seed 22 of the
/// generator: weight 0.99 from phi 0 to 0.05). By default the classifier's prior holds a frame
/// without a goal below the others (`unvisited_offset`), which keeps it out; so does the
/// per-frame constant (`bias_var`, off by default) without that offset.
#[test]
fn classifier_keeps_the_frame_without_goal_out_at_the_start() {
    let set = generate(Task::TwoFrameIrrelevant, 10, 0, 22).unwrap();
    let irrelevant = set.frame_names.iter().position(|n| n == "frame3").expect("frame3 exists");
    let largest = |config: &TrainConfig| {
        let model = fit(&set, config);
        let mut alpha = vec![0.0; model.frames()];
        (0..=200).fold(0.0f64, |w, k| {
            model.classifier.weights(k as f64 / 200.0, &mut alpha);
            w.max(alpha[irrelevant])
        })
    };
    let mut plain = TrainConfig::default();
    plain.classifier.unvisited_offset = 0.0;
    let mut constant = plain.clone();
    constant.classifier.bias_var = 4.0;
    let default = largest(&TrainConfig::default());
    assert!(default < 0.05, "the frame without a goal's largest weight by default: {default}");
    let off = largest(&plain);
    assert!(off > 0.5, "without the offset the start is given to it: {off}");
    let on = largest(&constant);
    assert!(on < 0.05, "its largest weight with the constant instead: {on}");
}

/// Pick-and-place dwells at the grasp; only the object matters from the start until the lift.
/// On dev seed 33 of the generator the place frame took the classifier's weight during the
/// approach and the grasp (phi 0.18-0.36) and 15 of 20 held-out rollouts missed the object:
/// there the object frame is certain and its variance does not change, which the variance
/// sign g read as 0, while the place frame's variance fell along its prediction (-1). Now no
/// change reads as staying certain. Along every held-out rollout the place frame keeps at most
/// half the weight until the object is reached, and the rollouts reach both goals.
#[test]
fn pick_place_relevance_stays_on_the_object_until_the_grasp() {
    let set = generate(Task::PickPlace, 10, 20, 33).unwrap();
    let model = fit(&set, &TrainConfig::default());
    let place = set.frame_names.iter().position(|n| n == "place").expect("a place frame");
    let mut ok = 0;
    for demo in &set.test {
        let r = rollout(&model, &demo.positions()[0], demo.frames(), &RolloutOptions::default())
            .unwrap();
        let goals = set.world_goals(demo.frames());
        ok += usize::from(metrics::ordered_success(&r.positions, &goals, set.tolerance));
        let grasp = r.positions.iter().position(|p| (p - goals[0]).norm() <= set.tolerance);
        let until = grasp.unwrap_or(r.positions.len());
        if let Some(i) = r.alpha[..until].iter().position(|a| a[place] > 0.5) {
            panic!(
                "the place frame takes over at phi {:.2}, {:.3} from the object (reached: {})",
                r.phi[i],
                (r.positions[i] - goals[0]).norm(),
                grasp.is_some()
            );
        }
    }
    assert!(ok >= 19, "held-out success {ok}/20");
}

/// The paper's Fig. 9 claim, on the method without the attractor: there variance minimisation
/// is what keeps a rollout near the demonstrations. The default's attractor (gain 0.07) does
/// much of that job too: on this set it reaches every held-out goal with p_v = 0 as well, so
/// the claim is tested where it is the paper's.
#[test]
fn variance_minimisation_matters() {
    let set = generate(Task::ThreeFrame, 10, 20, SEED).unwrap();
    let with = fit(&set, &TrainConfig { attractor: None, ..TrainConfig::default() });
    let mut without = with.clone();
    without.gains.p_v = 0.0;
    let (a, b) = (held_out_success(&with, &set), held_out_success(&without, &set));
    assert!(a >= b + 0.3, "p_v = 0 should lower held-out success: with {a:.2}, without {b:.2}");
}

#[test]
fn training_is_deterministic() {
    let set = synth::generate(Task::TwoFrame, 6, 1, 3).unwrap();
    let a = fit(&set, &TrainConfig::default());
    let b = fit(&set, &TrainConfig::default());
    assert_eq!(a.to_json(), b.to_json());
}
