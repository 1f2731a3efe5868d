//! Training on bad or degenerate input: an error naming the problem, or a documented behaviour.

use nalgebra::Vector3;
use tpgp_core::demo::{DemoError, Demonstration};
use tpgp_core::geometry::Pose;
use tpgp_core::train::{TrainConfig, TrainError, train};
use tpgp_lab::synth::{Task, generate};

fn names(n: usize) -> Vec<String> {
    tpgp_core::train::default_frame_names(n)
}

fn quick() -> TrainConfig {
    let mut c = TrainConfig::default();
    c.gp.max_iter = 30;
    c
}

#[test]
fn empty_set_is_an_error() {
    let err = train(&[], &names(2), &quick()).unwrap_err();
    assert!(matches!(err, TrainError::Demo(DemoError::Empty)), "{err}");
    assert!(err.to_string().contains("no demonstrations"));
}

#[test]
fn one_demo_is_an_error() {
    let set = generate(Task::TwoFrame, 1, 0, 1).unwrap();
    let err = train(&set.train, &set.frame_names, &quick()).unwrap_err();
    assert!(matches!(err, TrainError::Demo(DemoError::TooFew { got: 1, .. })), "{err}");
}

#[test]
fn mismatched_frames_are_an_error() {
    let set = generate(Task::TwoFrame, 3, 0, 1).unwrap();
    let mut demos = set.train.clone();
    let d = &demos[1];
    demos[1] =
        Demonstration::new(2, d.times().to_vec(), d.positions().to_vec(), vec![d.frames()[0]])
            .unwrap();
    let err = train(&demos, &set.frame_names, &quick()).unwrap_err();
    assert!(err.to_string().contains("frame count"), "{err}");
    let err = train(&set.train, &names(3), &quick()).unwrap_err();
    assert!(err.to_string().contains("3 frame names"), "{err}");
}

#[test]
fn nan_is_rejected_at_construction() {
    let mut positions: Vec<Vector3<f64>> =
        (0..10).map(|i| Vector3::new(i as f64, 0.0, 0.0)).collect();
    positions[3].x = f64::NAN;
    let err = Demonstration::uniform(2, 0.1, positions, vec![Pose::identity()]).unwrap_err();
    assert!(err.to_string().contains("not finite"), "{err}");
}

/// Two identical demonstrations carry no variation: training still succeeds (the GP sees
/// duplicate points) and the skill reproduces the demonstration for its own frames.
#[test]
fn identical_demos_train_and_reproduce() {
    let set = generate(Task::TwoFrame, 1, 0, 5).unwrap();
    let demos = vec![set.train[0].clone(), set.train[0].clone()];
    let (model, _) = train(&demos, &set.frame_names, &quick()).expect("identical demos train");
    let d = &demos[0];
    let traj =
        tpgp_core::rollout::rollout(&model, &d.positions()[0], d.frames(), &Default::default())
            .unwrap();
    let end = traj.positions.last().unwrap();
    let goal = d.frames()[1].translation;
    assert!((end - goal).norm() < 1.0, "ended {:.2} from the goal", (end - goal).norm());
}

/// Coincident frames (two frames with the same pose in every demo) are indistinguishable:
/// training succeeds and the weights split between them, which leaves the skill unchanged.
#[test]
fn coincident_frames_train() {
    let set = generate(Task::TwoFrame, 4, 0, 9).unwrap();
    let demos: Vec<Demonstration> = set
        .train
        .iter()
        .map(|d| {
            let f = d.frames();
            Demonstration::new(
                2,
                d.times().to_vec(),
                d.positions().to_vec(),
                vec![f[0], f[1], f[1]],
            )
            .unwrap()
        })
        .collect();
    let (model, _) = train(&demos, &names(3), &quick()).expect("coincident frames train");
    let mut a = vec![0.0; 3];
    model.classifier.weights(0.9, &mut a);
    assert!((a.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    assert!(a[1] + a[2] > 0.5, "late weight should sit on the (duplicated) second frame: {a:?}");
}

#[test]
fn bad_config_names_the_field() {
    let set = generate(Task::TwoFrame, 3, 0, 1).unwrap();
    let mut c = quick();
    c.gains.p_v = f64::NAN;
    let err = train(&set.train, &set.frame_names, &c).unwrap_err();
    assert!(err.to_string().contains("gains.p_v"), "{err}");
}

#[test]
fn progress_reports_every_stage_in_order() {
    let set = generate(Task::ThreeFrame, 3, 0, 2).unwrap();
    let mut seen: Vec<(usize, usize, String)> = Vec::new();
    let (_, report) =
        tpgp_core::train::train_with_progress(&set.train, &set.frame_names, &quick(), &mut |s| {
            seen.push((s.index, s.total, s.name.to_string()))
        })
        .unwrap();
    let names: Vec<&str> = seen.iter().map(|s| s.2.as_str()).collect();
    assert_eq!(names, ["alignment", "local policies", "classifier"]);
    for (i, s) in seen.iter().enumerate() {
        assert_eq!((s.0, s.1), (i, 3));
    }
    // The report times each frame's local policy on its own (the fits run side by side).
    let reported: Vec<&str> = report.stages.iter().map(|s| s.0.as_str()).collect();
    let expected =
        ["alignment", "local policy frame1", "local policy frame2", "local policy frame3"];
    assert_eq!(reported, [&expected[..], &["classifier"]].concat());
    assert!(report.stages.iter().all(|(_, s)| s.is_finite() && *s >= 0.0), "{:?}", report.stages);
}
