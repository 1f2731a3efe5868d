//! Synthetic demonstration sets: determinism, validity, the task definitions, human-likeness.

use std::f64::consts::PI;

use nalgebra::{UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tpgp_core::Pose;
use tpgp_core::demo::{Demonstration, validate_set};
use tpgp_core::metrics::{frechet, goal_distances, ordered_success};
use tpgp_lab::synth::{
    FRAME_BOUND, IRRELEVANT_CLEARANCE, LETTER_RADIUS, MIN_FRAME_SPACING, MIN_TABLE_SPACING,
    SynthError, TABLE_CENTRE, TABLE_MAX_HEIGHT, TABLE_SIDE, Task, TaskSet, demonstrate, generate,
    letter_outline, random_frames,
};

fn set(task: Task, n_train: usize, n_test: usize, seed: u64) -> TaskSet {
    generate(task, n_train, n_test, seed).unwrap()
}

fn all_demos(s: &TaskSet) -> impl Iterator<Item = &Demonstration> {
    s.train.iter().chain(&s.test)
}

#[test]
fn names_round_trip() {
    assert_eq!(Task::ALL.len(), 5);
    for t in Task::ALL {
        assert_eq!(t.to_string().parse::<Task>().unwrap(), t);
    }
    assert_eq!("two-frame".parse::<Task>().unwrap(), Task::TwoFrame);
    assert_eq!("pick_place".parse::<Task>().unwrap(), Task::PickPlace);
    let err = "square".parse::<Task>().unwrap_err();
    assert!(err.to_string().contains("\"square\""), "{err}");
}

#[test]
fn deterministic_in_the_seed() {
    for t in Task::ALL {
        let a = set(t, 4, 3, 17);
        assert_eq!(a, set(t, 4, 3, 17), "{t}");
        let b = set(t, 4, 3, 18);
        assert_ne!(a.train[0].positions(), b.train[0].positions(), "{t}");
        assert_ne!(a.test[0].frames(), b.test[0].frames(), "{t}");
        // Each demonstration has its own stream: more demonstrations leave the first alone.
        let small = set(t, 2, 1, 17);
        assert_eq!(small.train[..], a.train[..2]);
        assert_eq!(small.test[..], a.test[..1]);
    }
}

#[test]
fn test_configurations_are_disjoint_from_training() {
    for t in Task::ALL {
        let s = set(t, 10, 20, 5);
        for test in &s.test {
            for train in &s.train {
                assert_ne!(test.frames(), train.frames(), "{t}");
            }
        }
    }
}

#[test]
fn every_demo_validates_and_fits_the_task() {
    for t in Task::ALL {
        let s = set(t, 10, 20, 3);
        assert_eq!(s.dim, t.dim());
        assert_eq!(s.frame_names.len(), t.frame_count());
        validate_set(&s.train, 10).unwrap();
        validate_set(&s.test, 20).unwrap();
        for d in all_demos(&s) {
            assert_eq!(d.dim(), s.dim);
            assert_eq!(d.frames().len(), s.frame_names.len());
            assert_eq!(d.positions()[0], t.start());
            let pick_place = t == Task::PickPlace;
            assert_eq!(d.orientations().is_some(), pick_place);
            assert_eq!(d.gripper().is_some(), pick_place);
            // Uniform times at 50-100 Hz.
            let dt = d.times()[1] - d.times()[0];
            assert!((0.01 - 1e-12..=0.02 + 1e-12).contains(&dt), "{t}: dt {dt}");
            for w in d.times().windows(2) {
                assert!(((w[1] - w[0]) - dt).abs() < 1e-9);
            }
        }
    }
}

#[test]
fn demos_reach_their_goals_in_order() {
    for t in Task::ALL {
        let s = set(t, 10, 20, 9);
        assert_eq!(s.goals.len(), if t == Task::ThreeFrame { 3 } else { 2 });
        for d in all_demos(&s) {
            let goals = s.world_goals(d.frames());
            assert!(ordered_success(d.positions(), &goals, s.tolerance), "{t}");
            // The landing error is small against the tolerance, and the goals are distinct.
            for g in goal_distances(d.positions(), &goals) {
                assert!(g <= 0.25 * s.tolerance, "{t}: {g}");
            }
            assert!(!ordered_success(d.positions(), &goals, 0.0));
        }
    }
}

#[test]
fn planar_frames_respect_bounds_and_spacing() {
    for t in [Task::TwoFrame, Task::ThreeFrame, Task::TwoFrameIrrelevant, Task::Letter] {
        let s = set(t, 30, 30, 21);
        for d in all_demos(&s) {
            let origins: Vec<Vector3<f64>> = d.frames().iter().map(|f| f.translation).collect();
            for (i, o) in origins.iter().enumerate() {
                assert!(o.x.abs() <= FRAME_BOUND && o.y.abs() <= FRAME_BOUND && o.z == 0.0);
                assert!(o.norm() >= MIN_FRAME_SPACING, "{t}: frame {i} at {o:?}");
                for q in &origins[..i] {
                    assert!((o - q).norm() >= MIN_FRAME_SPACING);
                }
                assert!(d.frames()[i].is_planar(1e-12));
            }
        }
        // Yaws cover the circle: not all in one half.
        let yaws: Vec<f64> = s.train.iter().map(|d| d.frames()[0].yaw()).collect();
        assert!(yaws.iter().any(|y| *y > 1.0) && yaws.iter().any(|y| *y < -1.0));
    }
}

#[test]
fn pick_place_frames_lie_on_the_table() {
    let s = set(Task::PickPlace, 30, 30, 4);
    let half = TABLE_SIDE / 2.0;
    for d in all_demos(&s) {
        let f = d.frames();
        for p in f {
            let o = p.translation;
            assert!((o.x - TABLE_CENTRE[0]).abs() <= half && (o.y - TABLE_CENTRE[1]).abs() <= half);
            assert!((0.0..=TABLE_MAX_HEIGHT).contains(&o.z));
            // Yaw only: the frame's z axis stays vertical.
            assert!((p.rotation * Vector3::z() - Vector3::z()).norm() < 1e-12);
        }
        assert!((f[0].translation - f[1].translation).xy().norm() >= MIN_TABLE_SPACING);
    }
}

#[test]
fn irrelevant_frame_is_never_approached() {
    let s = set(Task::TwoFrameIrrelevant, 100, 100, 8);
    let mut closest = f64::INFINITY;
    for d in all_demos(&s) {
        let third = d.frames()[2].translation;
        for p in d.positions() {
            closest = closest.min((p - third).norm());
        }
    }
    assert!(closest >= IRRELEVANT_CLEARANCE, "closest approach {closest}");
    assert!(closest >= 2.0);
}

/// The part of a letter demonstration from the pen-down point on, in frame-2 coordinates.
fn letter_in_canvas(d: &Demonstration) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
    let canvas = d.frames()[1];
    let pen_down = letter_outline()[0];
    let local: Vec<_> = d.positions().iter().map(|p| canvas.point_to_local(p)).collect();
    let start = (0..local.len())
        .min_by(|&i, &j| (local[i] - pen_down).norm().total_cmp(&(local[j] - pen_down).norm()))
        .unwrap();
    // Also return the same part only translated, to show the rotation matters.
    let shifted = d.positions()[start..].iter().map(|p| p - canvas.translation).collect();
    (local[start..].to_vec(), shifted)
}

#[test]
fn letter_is_drawn_in_frame_two_coordinates() {
    let s = set(Task::Letter, 10, 10, 13);
    let outline = letter_outline();
    // The outline itself: a G of radius 1.5 ending at the centre.
    assert_eq!(*outline.last().unwrap(), Vector3::zeros());
    assert!(outline.iter().all(|p| p.norm() <= LETTER_RADIUS + 1e-12));
    let crops: Vec<_> = all_demos(&s).map(letter_in_canvas).collect();
    let mut max_local = 0.0_f64;
    let mut max_world = 0.0_f64;
    for (i, (local, world)) in crops.iter().enumerate() {
        assert!(local.len() > 100);
        let to_outline = frechet(local, &outline);
        assert!(to_outline < 0.2, "demo {i}: Frechet to the outline {to_outline}");
        for (other_local, other_world) in &crops[..i] {
            max_local = max_local.max(frechet(local, other_local));
            max_world = max_world.max(frechet(world, other_world));
        }
    }
    assert!(max_local < 0.3, "same shape up to noise: {max_local}");
    assert!(max_world > 1.0, "rotated with the frame: {max_world}");
}

#[test]
fn motion_looks_human() {
    let s = set(Task::TwoFrame, 20, 0, 2);
    for d in &s.train {
        let p = d.positions();
        let dt = d.times()[1] - d.times()[0];
        // First segment: from the start until the first sample where the hand stops (dwell).
        let stop = (1..p.len()).find(|&i| p[i] == p[i - 1]).unwrap() - 1;
        let duration = stop as f64 * dt;
        assert!((1.5 - dt..=3.0 + dt).contains(&duration), "duration {duration}");
        let dwell = (stop..p.len() - 1).take_while(|&i| p[i + 1] == p[stop]).count();
        assert!((0.2 - dt..=0.5 + dt).contains(&(dwell as f64 * dt)), "dwell {dwell}");
        // Bowed sideways by 10-25 % of the chord (give or take the tremor).
        let chord = p[stop] - p[0];
        let normal = Vector3::new(-chord.y, chord.x, 0.0).normalize();
        let bow = p[..=stop].iter().map(|q| (q - p[0]).dot(&normal).abs()).fold(0.0, f64::max);
        let ratio = bow / chord.norm();
        assert!((0.08..=0.28).contains(&ratio), "bow {ratio}");
        // Bell-shaped speed: slow at both ends, peak in between.
        let speed: Vec<f64> = p[..=stop].windows(2).map(|w| (w[1] - w[0]).norm() / dt).collect();
        let (peak_at, peak) = speed
            .iter()
            .enumerate()
            .fold((0, 0.0), |acc, (i, v)| if *v > acc.1 { (i, *v) } else { acc });
        let frac = peak_at as f64 / speed.len() as f64;
        assert!((0.2..=0.8).contains(&frac), "peak at {frac}");
        assert!(speed[0] < 0.1 * peak && speed[speed.len() - 1] < 0.1 * peak);
        // Smooth, not white, tremor: second differences stay far below first differences.
        let first: f64 = p[..=stop].windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        let second: f64 = p[..=stop].windows(3).map(|w| (w[2] - 2.0 * w[1] + w[0]).norm()).sum();
        assert!(second < 0.1 * first, "roughness {}", second / first);
    }
    // Speeds and durations vary between demonstrations.
    let lengths: Vec<usize> = s.train.iter().map(|d| d.len()).collect();
    assert!(lengths.iter().any(|n| *n != lengths[0]));
}

#[test]
fn pick_place_grasps_from_above_and_carries() {
    let s = set(Task::PickPlace, 10, 10, 6);
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI);
    let tool = |yaw: f64| UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * down;
    for d in all_demos(&s) {
        let (object, place) = (d.frames()[0], d.frames()[1]);
        let p = d.positions();
        let g = d.gripper().unwrap();
        let q = d.orientations().unwrap();
        assert_eq!((g[0], *g.last().unwrap()), (0.0, 0.0));
        let closed = g.iter().position(|v| *v >= 0.5).unwrap();
        let opened = closed + g[closed..].iter().position(|v| *v < 0.5).unwrap();
        assert!(g[closed..opened].iter().all(|v| *v >= 0.5));
        assert!(g.contains(&1.0));
        // Closing happens at the object, opening at the place.
        assert!((p[closed] - object.translation).norm() <= s.tolerance);
        assert!((p[opened] - place.translation).norm() <= s.tolerance);
        // Straight down from the pre-grasp point: every sample within 10 cm of the object in
        // height before the grasp is within 1 cm of it horizontally.
        for (k, v) in p[..closed].iter().enumerate() {
            if v.z - object.translation.z < 0.095 {
                assert!((v - object.translation).xy().norm() < 0.01, "sample {k}");
            }
        }
        // Gripper points down throughout; yaw is the object's while grasping, the place's at
        // release.
        for o in q {
            assert!((o * Vector3::z() + Vector3::z()).norm() < 1e-9);
        }
        assert!(q[closed].angle_to(&tool(object.yaw())) < 1e-9);
        assert!(q[opened].angle_to(&tool(place.yaw())) < 1e-9);
        // Carried: between grasp and release the hand rises above the approach height.
        let top = p[closed..opened].iter().map(|v| v.z).fold(f64::MIN, f64::max);
        assert!(top > object.translation.z.max(place.translation.z) + 0.099);
    }
}

#[test]
fn demonstrate_rejects_bad_frames() {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let frames = random_frames(Task::TwoFrame, &mut rng);
    assert_eq!(frames.len(), 2);
    assert!(matches!(
        demonstrate(Task::ThreeFrame, &frames, &mut rng),
        Err(SynthError::WrongFrameCount { got: 2, expected: 3, .. })
    ));
    let tilted = Pose::spatial([1.0, 5.0, 0.0], [0.3, 0.0, 0.0, 1.0]).unwrap();
    assert!(matches!(
        demonstrate(Task::TwoFrame, &[frames[0], tilted], &mut rng),
        Err(SynthError::NotPlanar { frame: 1, .. })
    ));
    let mut bad = frames[0];
    bad.translation.x = f64::NAN;
    assert!(matches!(
        demonstrate(Task::TwoFrame, &[frames[0], bad], &mut rng),
        Err(SynthError::NonFiniteFrame { frame: 1, .. })
    ));
    // Frames a user chose work too, and a missing frame's goal is infinitely far.
    let mine = [Pose::planar(5.0, 5.0, 0.3).unwrap(), Pose::planar(-6.0, 2.0, 2.0).unwrap()];
    let d = demonstrate(Task::Letter, &mine, &mut rng).unwrap();
    let s = set(Task::Letter, 0, 0, 1);
    assert!(ordered_success(d.positions(), &s.world_goals(&mine), s.tolerance));
    assert!(s.world_goals(&mine[..1])[1].x.is_infinite());
}

mod shifted {
    use tpgp_core::metrics::ordered_success;
    use tpgp_lab::synth::{
        MIN_FRAME_SPACING, MIN_TABLE_SPACING, Shift, SynthError, TABLE_CENTRE, TABLE_SIDE, Task,
        generate, generate_shifted,
    };

    /// Distance of each frame origin to the previous origin (the start for the first).
    fn spacings(task: Task, d: &tpgp_core::Demonstration) -> Vec<f64> {
        let mut prev = task.start();
        let mut out = Vec::new();
        for f in d.frames().iter().take(if task == Task::TwoFrameIrrelevant { 2 } else { 9 }) {
            out.push((f.translation - prev).xy().norm());
            prev = f.translation;
        }
        out
    }

    #[test]
    fn each_shift_leaves_the_training_range_and_is_still_demonstrable() {
        for task in Task::ALL {
            let train = generate(task, 30, 0, 5).unwrap().train;
            for shift in Shift::ALL {
                if shift.is_moving() {
                    // Its configurations carry a motion: generate_moving, tested below.
                    let e = generate_shifted(task, shift, 3, 5).unwrap_err();
                    assert_eq!(e, SynthError::MovingShift { task });
                    continue;
                }
                if !shift.applies_to(task) {
                    let e = generate_shifted(task, shift, 3, 5).unwrap_err();
                    assert!(matches!(e, SynthError::ShiftNotApplicable { .. }), "{e}");
                    continue;
                }
                let set = generate_shifted(task, shift, 12, 5).unwrap();
                assert_eq!(set, generate_shifted(task, shift, 12, 5).unwrap(), "deterministic");
                let probe = tpgp_lab::synth::generate(task, 1, 0, 5).unwrap();
                for d in &set {
                    // The demonstrator still solves the shifted configuration.
                    let goals = probe.world_goals(d.frames());
                    assert!(
                        ordered_success(d.positions(), &goals, probe.tolerance),
                        "{task} {shift}"
                    );
                    let start = d.positions()[0];
                    let off = (start - task.start()).norm();
                    let planar = task != Task::PickPlace;
                    match shift {
                        Shift::Start if planar => assert!((2.0..=4.0).contains(&off)),
                        Shift::Start => assert!((0.08..=0.15).contains(&off)),
                        _ => assert_eq!(off, 0.0),
                    }
                    match (shift, planar) {
                        (Shift::Far, true) => {
                            for f in d.frames().iter().take(2) {
                                assert!(f.translation.norm() >= 15.0, "{task}: {f:?}");
                            }
                        }
                        (Shift::Far, false) => {
                            for f in d.frames() {
                                let rel =
                                    f.translation.xy() - nalgebra::Vector2::from(TABLE_CENTRE);
                                assert!(rel.amax() >= TABLE_SIDE / 2.0 + 0.1 - 1e-12, "{f:?}");
                            }
                        }
                        (Shift::Close, true) => {
                            assert!(spacings(task, d).iter().all(|s| *s < MIN_FRAME_SPACING));
                        }
                        (Shift::Close, false) => {
                            let gap = (d.frames()[0].translation - d.frames()[1].translation).xy();
                            assert!(gap.norm() < MIN_TABLE_SPACING);
                        }
                        (Shift::Rotated, _) => {
                            for f in d.frames() {
                                let z = f.rotation * nalgebra::Vector3::z();
                                let tilt = z.z.clamp(-1.0, 1.0).acos().to_degrees();
                                assert!((15.0 - 1e-9..=30.0 + 1e-9).contains(&tilt), "{tilt}");
                            }
                        }
                        _ => {}
                    }
                }
                // None of the training configurations would pass the same test.
                if shift == Shift::Close && task != Task::PickPlace {
                    for d in &train {
                        assert!(spacings(task, d).iter().all(|s| *s >= MIN_FRAME_SPACING));
                    }
                }
            }
        }
    }
}

mod moving {
    use tpgp_core::Pose;
    use tpgp_core::metrics::ordered_success;
    use tpgp_lab::synth::{
        FRAME_BOUND, FrameMotion, MIN_FRAME_SPACING, MIN_TABLE_SPACING, MOTION_END,
        PICK_PLACE_MOTION, PLANAR_MOTION, TABLE_CENTRE, TABLE_SIDE, Task, YAW_DRIFT_DEGREES,
        generate, generate_moving,
    };

    fn wrapped(a: f64) -> f64 {
        let w = (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU);
        w - std::f64::consts::PI
    }

    #[test]
    fn deterministic_by_seed_and_stable_under_more_configurations() {
        for task in Task::ALL {
            let a = generate_moving(task, 6, 9).unwrap();
            assert_eq!(a, generate_moving(task, 6, 9).unwrap(), "{task}");
            assert_eq!(a[..3], generate_moving(task, 3, 9).unwrap()[..], "{task}");
            let b = generate_moving(task, 6, 10).unwrap();
            assert!(a.iter().zip(&b).all(|(x, y)| x.motion != y.motion), "{task}: seeds differ");
            assert!(generate_moving(task, 0, 9).unwrap().is_empty());
        }
    }

    /// Does the moving frame's origin `p` keep the training rules of `random_frames`?
    fn in_training_range(task: Task, p: &nalgebra::Vector3<f64>, others: &[Pose]) -> bool {
        if task == Task::PickPlace {
            let rel = p.xy() - nalgebra::Vector2::from(TABLE_CENTRE);
            rel.amax() <= TABLE_SIDE / 2.0
                && others.iter().all(|f| (p - f.translation).xy().norm() >= MIN_TABLE_SPACING)
        } else {
            p.x.abs() <= FRAME_BOUND
                && p.y.abs() <= FRAME_BOUND
                && p.norm() >= MIN_FRAME_SPACING
                && others.iter().all(|f| (p - f.translation).norm() >= MIN_FRAME_SPACING)
        }
    }

    #[test]
    fn the_last_goals_frame_moves_as_documented_and_ignoring_it_misses_the_goal() {
        for task in Task::ALL {
            let probe = generate(task, 1, 0, 0).unwrap();
            let last = probe.goals.last().unwrap().frame;
            let planar = task != Task::PickPlace;
            for c in generate_moving(task, 15, 3).unwrap() {
                let m = c.motion;
                assert_eq!((m.frame, m.end), (last, MOTION_END), "{task}");
                let [lo, hi] = if planar { PLANAR_MOTION } else { PICK_PLACE_MOTION };
                let d = m.translation.norm();
                assert!((lo..=hi).contains(&d) && m.translation.z == 0.0, "{task}: {d}");
                let yaw = m.yaw.abs().to_degrees();
                let [ylo, yhi] = YAW_DRIFT_DEGREES;
                assert!((ylo - 1e-9..=yhi + 1e-9).contains(&yaw), "{task}: {yaw}");
                // Time 0: the initial pose; from the end of the motion on: the final pose, the
                // demonstration's; halfway: half the translation and half the turn.
                assert_eq!(c.frames_at(0.0)[last], m.initial);
                assert_eq!(c.frames_at(1.0), c.final_frames());
                assert_eq!(c.frames_at(MOTION_END), c.final_frames());
                assert_eq!(c.final_frames()[last], m.final_pose());
                let half = c.frames_at(MOTION_END / 2.0)[last];
                let expect = m.initial.translation + m.translation / 2.0;
                assert!((half.translation - expect).norm() < 1e-12);
                if planar {
                    assert!(half.is_planar(1e-12) && c.final_frames()[last].is_planar(1e-12));
                    let turned = wrapped(half.yaw() - m.initial.yaw());
                    assert!((turned - m.yaw / 2.0).abs() < 1e-9, "{turned} vs {}", m.yaw);
                }
                // The other frames rest.
                for (i, f) in c.frames_at(0.3).iter().enumerate() {
                    if i != last {
                        assert_eq!(*f, c.final_frames()[i]);
                    }
                }
                // Both ends (and the middle) of the motion are training-like configurations.
                let others: Vec<Pose> = c
                    .final_frames()
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| *i != last)
                    .map(|(_, f)| *f)
                    .collect();
                for t in [0.0, 0.4, 0.8] {
                    let p = c.frames_at(t)[last].translation;
                    assert!(in_training_range(task, &p, &others), "{task} at {t}: {p:?}");
                }
                // The demonstration solves the final configuration, from the task's start...
                assert_eq!(c.start(), task.start());
                let goals_end = probe.world_goals(c.final_frames());
                let demo = c.demonstration.positions();
                assert!(ordered_success(demo, &goals_end, probe.tolerance), "{task}");
                // ...and the goal where the frame started is at least 6 tolerances from the
                // one where it rests: a method that ignores the motion misses it.
                let goals_start = probe.world_goals(&c.frames_at(0.0));
                let moved =
                    (goals_end[goals_end.len() - 1] - goals_start[goals_end.len() - 1]).norm();
                assert!(moved >= 6.0 * probe.tolerance, "{task}: {moved}");
            }
        }
    }

    #[test]
    fn frame_motion_is_constant_velocity_then_rest() {
        let initial = Pose::planar(1.0, 2.0, 0.3).unwrap();
        let translation = nalgebra::Vector3::new(2.0, 0.0, 0.0);
        let m = FrameMotion { frame: 0, initial, translation, yaw: 1.0, end: 0.5 };
        assert_eq!(m.pose_at(-1.0), initial);
        assert_eq!(m.pose_at(0.5), m.final_pose());
        assert_eq!(m.pose_at(0.7), m.final_pose());
        assert!(
            (m.final_pose().translation - nalgebra::Vector3::new(3.0, 2.0, 0.0)).norm() < 1e-15
        );
        assert!((m.final_pose().yaw() - 1.3).abs() < 1e-12);
        let quarter = m.pose_at(0.125);
        assert!((quarter.translation - nalgebra::Vector3::new(1.5, 2.0, 0.0)).norm() < 1e-15);
        assert!((quarter.yaw() - 0.55).abs() < 1e-12);
        // A NaN time is not guessed: it gives a non-finite pose, which rollouts refuse.
        assert!(m.pose_at(f64::NAN).translation.x.is_nan());
        // An instantaneous motion: at the final pose from time 0 on.
        let jump = FrameMotion { end: 0.0, ..m };
        assert_eq!(jump.pose_at(0.0), m.final_pose());
        assert_eq!(jump.pose_at(-0.1), initial);
    }
}
