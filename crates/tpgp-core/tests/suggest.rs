//! `suggest`: candidate configurations lie in their bounds, the score ranks configurations no
//! demonstration resembles above demonstrated ones, a seed fixes the result, bad settings are
//! errors.

use std::f64::consts::{PI, TAU};
use std::sync::OnceLock;

use nalgebra::Vector3;
use tpgp_core::Pose;
use tpgp_core::model::Model;
use tpgp_core::suggest::{
    Around, FrameBounds, FrameBox, Scorer, SuggestConfig, SuggestError, score, suggest,
};
use tpgp_core::train::{TrainConfig, train};
use tpgp_lab::synth::{Task, TaskSet, generate};

/// A small two-frame model on 8 demonstrations, trained once for the whole file.
fn fixture() -> &'static (TaskSet, Model) {
    static CELL: OnceLock<(TaskSet, Model)> = OnceLock::new();
    CELL.get_or_init(|| {
        let set = generate(Task::TwoFrame, 8, 0, 5).unwrap();
        let mut c = TrainConfig::default();
        (c.phi_grid, c.gp.inducing, c.gp.max_iter) = (40, 30, 20);
        let model = train(&set.train, &set.frame_names, &c).unwrap().0;
        (set, model)
    })
}

fn quick(n: usize) -> SuggestConfig {
    SuggestConfig { n, candidates: 48, seed: 3, ..SuggestConfig::default() }
}

/// The demonstrated range of each frame's origin, computed here from the task set itself.
fn origin_range(set: &TaskSet, frame: usize) -> (Vector3<f64>, Vector3<f64>) {
    let ts = set.train.iter().map(|d| d.frames()[frame].translation);
    let lo = ts.clone().fold(Vector3::repeat(f64::INFINITY), |a, t| a.inf(&t));
    let hi = ts.fold(Vector3::repeat(f64::NEG_INFINITY), |a, t| a.sup(&t));
    (lo, hi)
}

#[test]
fn goals_are_where_the_demonstrations_converge() {
    let (set, model) = fixture();
    let scorer = Scorer::new(model).unwrap();
    assert_eq!(scorer.goals().len(), set.goals.len(), "{:?}", scorer.goals());
    for (found, truth) in scorer.goals().iter().zip(&set.goals) {
        assert_eq!(found.frame, truth.frame);
        let off = (found.local - truth.local).norm();
        assert!(off < 0.2, "goal of frame {} found {off} from the task's: {found:?}", found.frame);
    }
    // Frame 1 is visited before frame 2.
    assert!(scorer.goals()[0].phi < scorer.goals()[1].phi, "{:?}", scorer.goals());
}

#[test]
fn suggestions_lie_in_the_demonstrated_range() {
    let (set, model) = fixture();
    let found = suggest(model, &quick(5)).unwrap();
    assert_eq!(found.suggestions.len(), 5);
    for s in &found.suggestions {
        for (m, pose) in s.frames.iter().enumerate() {
            let (lo, hi) = origin_range(set, m);
            let t = pose.translation;
            assert!(t.x >= lo.x && t.x <= hi.x && t.y >= lo.y && t.y <= hi.y, "{m}: {t:?}");
            assert!(pose.is_planar(1e-9), "frame {m} not planar: {pose:?}");
        }
        assert!(found.bounds.contains(&s.frames), "{:?}", s.frames);
    }
    let totals: Vec<f64> = found.suggestions.iter().map(|s| s.score.total).collect();
    assert!(totals.windows(2).all(|w| w[0] >= w[1]), "not ranked: {totals:?}");
    let ranks: Vec<usize> = found.suggestions.iter().map(|s| s.rank).collect();
    assert_eq!(ranks, [1, 2, 3, 4, 5]);
    // No two suggestions are near duplicates.
    for (i, a) in found.suggestions.iter().enumerate() {
        for b in &found.suggestions[..i] {
            let d = found.region.separation(&a.frames, &b.frames);
            assert!(d >= SuggestConfig::default().min_separation, "{i}: separation {d}");
        }
    }
}

#[test]
fn suggestions_lie_in_a_given_box() {
    let (_, model) = fixture();
    let boxes = vec![
        FrameBox::planar((2.0, 4.0), (-1.0, 1.0), (3.0, 3.5)),
        FrameBox::planar((-6.0, -5.0), (5.0, 7.0), (-0.2, 0.2)),
    ];
    let config = SuggestConfig { bounds: Some(FrameBounds { frames: boxes.clone() }), ..quick(4) };
    let found = suggest(model, &config).unwrap();
    assert_eq!(found.suggestions.len(), 4);
    for s in &found.suggestions {
        for (pose, b) in s.frames.iter().zip(&boxes) {
            let t = pose.translation;
            assert!((b.min.x..=b.max.x).contains(&t.x) && (b.min.y..=b.max.y).contains(&t.y));
            // The yaw in (-pi, pi] that the range [3.0, 3.5] wraps into.
            let yaw = pose.yaw();
            let inside = |y: f64| (b.yaw.0 - 1e-9..=b.yaw.1 + 1e-9).contains(&y);
            assert!(inside(yaw) || inside(yaw + TAU), "yaw {yaw} outside {:?}", b.yaw);
        }
    }
}

#[test]
fn around_stays_near_its_configuration_and_starts_there() {
    let (set, model) = fixture();
    let d = &set.train[2];
    let start = d.positions()[0] + Vector3::new(0.5, -0.25, 0.0);
    let around = Around { start, frames: d.frames().to_vec() };
    let config = SuggestConfig { around: Some(around), radius: 0.1, ..quick(3) };
    let found = suggest(model, &config).unwrap();
    assert_eq!(found.start, start);
    for s in &found.suggestions {
        for (m, pose) in s.frames.iter().enumerate() {
            let (lo, hi) = origin_range(set, m);
            let c = d.frames()[m].translation;
            for k in 0..2 {
                let reach = 0.1 * (hi[k] - lo[k]) + 1e-9;
                let off = (pose.translation[k] - c[k]).abs();
                assert!(off <= reach, "frame {m} axis {k}: {off} from the centre, radius {reach}");
            }
        }
        assert!(found.bounds.contains(&s.frames));
    }
}

#[test]
fn poorly_covered_configurations_score_as_less_reliable() {
    let (set, model) = fixture();
    let scorer = Scorer::new(model).unwrap();
    let demonstrated: Vec<f64> = set
        .train
        .iter()
        .map(|d| scorer.score(&d.positions()[0], d.frames()).unwrap().total)
        .collect();
    let worst_demonstrated = demonstrated.iter().copied().fold(f64::MIN, f64::max);
    // The frames at opposite corners of their demonstrated boxes, farther apart than in any
    // demonstration, headings turned away from the start: still inside the box.
    let (_, hi0) = origin_range(set, 0);
    let (lo1, _) = origin_range(set, 1);
    let start = set.train[0].positions()[0];
    let corners =
        [Pose::planar(hi0.x, hi0.y, 0.0).unwrap(), Pose::planar(lo1.x, lo1.y, 0.0).unwrap()];
    let bounds = FrameBounds::demonstrated(&set.train, 2).unwrap();
    assert!(bounds.contains(&corners));
    let poor = score(model, &start, &corners).unwrap();
    let well = score(model, &start, set.train[0].frames()).unwrap();
    assert!(
        poor.total > worst_demonstrated && poor.total > well.total,
        "corners {poor:?} vs demonstrated {demonstrated:?}"
    );
    assert!(poor.variance > well.variance, "{poor:?} vs {well:?}");
    // The search finds configurations less reliable than every demonstrated one.
    let top = &suggest(model, &quick(1)).unwrap().suggestions[0];
    assert!(top.score.total > worst_demonstrated, "{top:?} vs {demonstrated:?}");
}

#[test]
fn a_missed_goal_outweighs_any_variance() {
    let (set, model) = fixture();
    let start = set.train[0].positions()[0];
    // Beyond what the step cap lets the robot travel at the speed limit: the rollout cannot
    // reach both goals. (With the phase gate it reaches goals at (60, 60) and (-60, 60).)
    let far = [Pose::planar(600.0, 600.0, 0.0).unwrap(), Pose::planar(-600.0, 600.0, PI).unwrap()];
    let s = score(model, &start, &far).unwrap();
    assert!(s.goals_missed >= 1 && s.goals == 2, "{s:?}");
    assert!(s.total > 1.0 && s.total > s.variance, "{s:?}");
    assert!(s.out_of_distribution > 0.0, "{s:?}");
    let well = score(model, &start, set.train[0].frames()).unwrap();
    assert_eq!(well.goals_missed, 0, "{well:?}");
}

#[test]
fn a_seed_fixes_the_suggestions() {
    let (_, model) = fixture();
    let a = suggest(model, &quick(3)).unwrap();
    let b = suggest(model, &quick(3)).unwrap();
    assert_eq!(a, b);
    let c = suggest(model, &SuggestConfig { seed: 4, ..quick(3) }).unwrap();
    assert_ne!(a.suggestions[0].frames, c.suggestions[0].frames);
}

#[test]
fn bad_settings_are_errors() {
    let (set, model) = fixture();
    let err = |c: SuggestConfig| suggest(model, &c).unwrap_err();
    assert_eq!(err(quick(0)), SuggestError::Zero { what: "n" });
    let few = SuggestConfig { candidates: 2, ..quick(3) };
    assert_eq!(err(few), SuggestError::TooFewCandidates { n: 3, candidates: 2 });
    let mut boxes = FrameBounds::demonstrated(&set.train, 2).unwrap();
    boxes.frames[1].max.y = boxes.frames[1].min.y - 1.0;
    let e = err(SuggestConfig { bounds: Some(boxes.clone()), ..quick(1) });
    assert!(matches!(e, SuggestError::BadBox { frame: 1, axis: "y", .. }), "{e}");
    assert!(e.to_string().contains("frame 1") && e.to_string().contains("y range"), "{e}");
    boxes.frames.pop();
    let e = err(SuggestConfig { bounds: Some(boxes), ..quick(1) });
    assert_eq!(e, SuggestError::FrameCount { what: "the box", expected: 2, got: 1 });
    let around = Around { start: Vector3::zeros(), frames: vec![Pose::identity()] };
    let e = err(SuggestConfig { around: Some(around), ..quick(1) });
    assert!(matches!(e, SuggestError::FrameCount { got: 1, .. }), "{e}");
    let e = err(SuggestConfig { radius: 2.0, ..quick(1) });
    assert!(matches!(e, SuggestError::BadSetting { what: "radius", .. }), "{e}");
    let e = err(SuggestConfig { start: Some(Vector3::new(0.0, 0.0, 1.0)), ..quick(1) });
    assert!(matches!(e, SuggestError::BadStart { .. }), "{e}");

    // A model that keeps no demonstrations needs the box and the start given.
    let bare = Model { demonstrations: None, ..model.clone() };
    let e = suggest(&bare, &quick(1)).unwrap_err();
    assert_eq!(e, SuggestError::NoDemonstrations { needed: "the box" });
    let bounds = Some(FrameBounds::demonstrated(&set.train, 2).unwrap());
    let e = suggest(&bare, &SuggestConfig { bounds: bounds.clone(), ..quick(1) }).unwrap_err();
    assert_eq!(e, SuggestError::NoDemonstrations { needed: "the start" });
    let start = Some(set.train[0].positions()[0]);
    assert!(suggest(&bare, &SuggestConfig { bounds, start, ..quick(1) }).is_ok());
}

/// In 3D (the second generator's grasp-and-place: millimetres, frames tilted up to 45
/// degrees): the goals are found at the frames' origins in order, suggestions lie in the
/// demonstrated range with the first demonstration's tilt turned about the vertical, and a
/// configuration with the frames at opposite corners of that range is less reliable than
/// every demonstrated one.
#[test]
fn in_3d_suggestions_keep_the_demonstrated_tilt_and_find_the_uncovered() {
    use tpgp_lab::approach::{GRASP_TOLERANCE, Scene, generate};
    let set = generate(Scene::GraspPlace, 8, 0, 5).unwrap();
    let mut c = TrainConfig::default();
    (c.phi_grid, c.gp.inducing, c.gp.max_iter) = (40, 30, 20);
    let model = train(&set.train, &set.frame_names, &c).unwrap().0;
    let scorer = Scorer::new(&model).unwrap();
    let frames: Vec<usize> = scorer.goals().iter().map(|g| g.frame).collect();
    assert_eq!(frames, [0, 1], "{:?}", scorer.goals());
    for g in scorer.goals() {
        assert!(g.local.norm() < GRASP_TOLERANCE, "goal {g:?} off the frame's origin");
    }
    let found = suggest(&model, &quick(4)).unwrap();
    assert_eq!(found.suggestions.len(), 4);
    let tilt = |p: &Pose| (p.rotation * Vector3::z()).angle(&Vector3::z());
    for s in &found.suggestions {
        assert!(found.bounds.contains(&s.frames), "{:?}", s.frames);
        for (m, pose) in s.frames.iter().enumerate() {
            let ts = set.train.iter().map(|d| d.frames()[m].translation);
            let lo = ts.clone().fold(Vector3::repeat(f64::INFINITY), |a, t| a.inf(&t));
            let hi = ts.fold(Vector3::repeat(f64::NEG_INFINITY), |a, t| a.sup(&t));
            let t = pose.translation;
            assert!((0..3).all(|k| t[k] >= lo[k] - 1e-9 && t[k] <= hi[k] + 1e-9), "{m}: {t:?}");
            let reference = tilt(&set.train[0].frames()[m]);
            assert!((tilt(pose) - reference).abs() < 1e-9, "frame {m}: tilt {}", tilt(pose));
        }
    }
    let demonstrated = set
        .train
        .iter()
        .map(|d| scorer.score(&d.positions()[0], d.frames()).unwrap().total)
        .fold(f64::MIN, f64::max);
    let bounds = FrameBounds::demonstrated(&set.train, 2).unwrap();
    let mut corners = set.train[0].frames().to_vec();
    (corners[0].translation, corners[1].translation) = (bounds.frames[0].max, bounds.frames[1].min);
    assert!(bounds.contains(&corners));
    let poor = scorer.score(&set.train[0].positions()[0], &corners).unwrap();
    assert!(poor.total > demonstrated, "corners {poor:?}, demonstrated at most {demonstrated}");
}
