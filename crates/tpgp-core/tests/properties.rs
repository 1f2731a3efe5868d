//! Property tests (proptest): frame transforms round-trip, the policy step is total on finite
//! input, alignment warps are monotone, and relevance weights are a distribution.

use std::sync::OnceLock;

use nalgebra::Vector3;
use proptest::prelude::*;
use tpgp_core::align::{AlignConfig, align};
use tpgp_core::classifier::Classifier;
use tpgp_core::demo::Demonstration;
use tpgp_core::geometry::Pose;
use tpgp_core::model::Model;
use tpgp_core::policy::{Policy, StepError, StepInput};
use tpgp_core::testing::random_model;
use tpgp_core::train::{TrainConfig, train};
use tpgp_lab::synth::{Task, TaskSet, generate};

fn vec3(range: f64, dim: usize) -> impl Strategy<Value = Vector3<f64>> {
    (-range..range, -range..range, -range..range)
        .prop_map(move |(x, y, z)| Vector3::new(x, y, if dim == 3 { z } else { 0.0 }))
}

fn planar_pose(range: f64) -> impl Strategy<Value = Pose> {
    (-range..range, -range..range, -100.0..100.0f64)
        .prop_map(|(x, y, yaw)| Pose::planar(x, y, yaw).unwrap())
}

fn spatial_pose(range: f64) -> impl Strategy<Value = Pose> {
    (vec3(range, 3), prop::array::uniform4(-1.0..1.0f64))
        .prop_filter("quaternion of norm > 1e-3", |(_, q)| {
            q.iter().map(|v| v * v).sum::<f64>() > 1e-6
        })
        .prop_map(|(t, q)| Pose::spatial([t.x, t.y, t.z], q).unwrap())
}

fn any_pose(range: f64) -> impl Strategy<Value = Pose> {
    prop_oneof![planar_pose(range), spatial_pose(range)]
}

/// Round-off allowed for a rigid transform of a point of size `size`: a handful of ulps.
fn tol(size: f64) -> f64 {
    64.0 * f64::EPSILON * (1.0 + size)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn point_round_trips(pose in any_pose(1e6), p in vec3(1e6, 3)) {
        let size = p.norm() + pose.translation.norm();
        let back = pose.point_to_world(&pose.point_to_local(&p));
        prop_assert!((back - p).norm() <= tol(size), "{back:?} vs {p:?}");
        let back = pose.point_to_local(&pose.point_to_world(&p));
        prop_assert!((back - p).norm() <= tol(size), "{back:?} vs {p:?}");
        // Displacements rotate only: the difference of two points, in either frame.
        let d = pose.vector_to_local(&(p - pose.translation));
        prop_assert!((d - pose.point_to_local(&p)).norm() <= tol(size));
        prop_assert!((pose.vector_to_world(&d) - (p - pose.translation)).norm() <= tol(size));
        prop_assert!((pose.vector_to_local(&p).norm() - p.norm()).abs() <= tol(p.norm()));
    }

    #[test]
    fn planar_stays_planar(pose in planar_pose(1e6), p in vec3(1e6, 2)) {
        let local = pose.point_to_local(&p);
        prop_assert!(local.z.abs() <= tol(p.norm() + pose.translation.norm()));
        prop_assert!(pose.is_planar(1e-9));
        let flat = pose.to_vec(2);
        let back = Pose::from_slice(2, &flat).unwrap();
        let size = p.norm() + pose.translation.norm();
        prop_assert!((back.point_to_world(&p) - pose.point_to_world(&p)).norm() <= tol(size));
    }

    #[test]
    fn compose_and_inverse(a in any_pose(1e3), b in any_pose(1e3), p in vec3(1e3, 3)) {
        let size = p.norm() + a.translation.norm() + b.translation.norm();
        let ab = a.compose(&b);
        let direct = a.point_to_world(&b.point_to_world(&p));
        prop_assert!((ab.point_to_world(&p) - direct).norm() <= tol(size));
        let inv = a.inverse();
        prop_assert!((inv.point_to_world(&p) - a.point_to_local(&p)).norm() <= tol(size));
        let id = a.compose(&inv);
        prop_assert!(id.translation.norm() <= tol(a.translation.norm()));
        prop_assert!(id.rotation.angle() <= 1e-7);
        let back = inv.inverse();
        prop_assert!((back.point_to_world(&p) - a.point_to_world(&p)).norm() <= tol(size));
    }
}

/// A small model trained on the two-frame task (debug-build sizes), built once.
fn trained_set() -> &'static TaskSet {
    static SET: OnceLock<TaskSet> = OnceLock::new();
    SET.get_or_init(|| generate(Task::TwoFrame, 3, 0, 31).unwrap())
}

fn trained_model() -> &'static Model {
    static MODEL: OnceLock<Model> = OnceLock::new();
    MODEL.get_or_init(|| {
        let set = trained_set();
        let mut c = TrainConfig::default();
        c.gp.inducing = 20;
        c.gp.max_iter = 20;
        c.classifier.max_iter = 50;
        train(&set.train, &set.frame_names, &c).unwrap().0
    })
}

/// Positions up to 1e6 from the origin, or near it (where the data are).
fn position(dim: usize) -> impl Strategy<Value = Vector3<f64>> {
    prop_oneof![vec3(1e6, dim), vec3(20.0, dim)]
}

/// phi in [0, 1] or well outside it.
fn phi() -> impl Strategy<Value = f64> {
    prop_oneof![0.0..=1.0f64, -1e6..1e6f64, -3.0..3.0f64]
}

fn frames(dim: usize, n: usize) -> BoxedStrategy<Vec<Pose>> {
    let pose = if dim == 2 { planar_pose(1e6).boxed() } else { spatial_pose(1e6).boxed() };
    let near = if dim == 2 { planar_pose(10.0).boxed() } else { spatial_pose(10.0).boxed() };
    prop::collection::vec(prop_oneof![pose, near], n).boxed()
}

/// The step on finite input either gives finite output (weights a distribution, variances
/// non-negative) or says the result was not finite; it never panics or returns NaN.
fn check_step(policy: &Policy, position: Vector3<f64>, frames: &[Pose], phi: f64) {
    let mut ws = policy.workspace();
    let mut out = policy.output();
    let mut p = position;
    let mut phi = phi;
    // A few steps from there, so the state the step itself produces is exercised too.
    for _ in 0..5 {
        match policy.step(&mut ws, &StepInput { position: p, frames, phi }, &mut out) {
            Ok(()) => {
                let d = out.displacement();
                assert!(d.iter().all(|v| v.is_finite()), "displacement {d:?}");
                // The limits: no tick beyond the speed limit times dt, phi in [0, 1].
                let most = policy.speed_limit() * policy.period();
                assert!(d.norm() <= most * (1.0 + 1e-12), "step {} > limit {most}", d.norm());
                assert!((0.0..=1.0).contains(&out.phi()), "phi {}", out.phi());
                assert!(out.std().is_finite() && out.std() >= 0.0, "std {}", out.std());
                let sum: f64 = out.alpha().iter().sum();
                assert!((sum - 1.0).abs() < 1e-12, "alpha {:?}", out.alpha());
                assert!(out.alpha().iter().all(|a| (0.0..=1.0).contains(a)));
                assert!(out.variance().iter().all(|v| v.is_finite() && *v >= 0.0));
                assert!(out.phi_corr().iter().all(|v| v.is_finite()));
                if policy.dim() == 2 {
                    assert_eq!(d.z, 0.0);
                }
                p += d;
                phi = out.phi();
            }
            Err(StepError::NonFiniteResult { .. }) => return,
            Err(e) => panic!("finite input refused: {e}"),
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn step_is_total_on_random_models(
        (dim, nf, m, n, seed) in (2usize..=3, 1usize..=3, 1usize..=40, 1usize..=300, 0u64..1000),
        raw in prop::collection::vec((position(3), phi()), 1..4),
        poses in frames(3, 3),
    ) {
        let model = random_model(dim, nf, m, n, seed);
        let policy = Policy::new(&model).unwrap();
        let poses: Vec<Pose> = poses
            .into_iter()
            .take(nf)
            .map(|f| if dim == 2 {
                Pose::planar(f.translation.x, f.translation.y, f.yaw()).unwrap()
            } else { f })
            .collect();
        for (p, phi) in raw {
            let p = if dim == 2 { Vector3::new(p.x, p.y, 0.0) } else { p };
            check_step(&policy, p, &poses, phi);
        }
    }

    #[test]
    fn step_is_total_on_a_trained_model(
        p in position(2),
        phi in phi(),
        poses in frames(2, 2),
    ) {
        let policy = Policy::new(trained_model()).unwrap();
        check_step(&policy, p, &poses, phi);
    }

    /// From random states up to 10 times the data's extent away from the training frames'
    /// data, at control rates from 10 Hz to 10 kHz: every step within the speed limit times
    /// dt, every output finite (check_step).
    #[test]
    fn steps_stay_within_the_limits_far_from_the_data(
        offset in vec3(1.0, 2),
        reach in 0.0..10.0f64,
        phi in phi(),
        rate in 10.0..10_000.0f64,
        demo in 0usize..3,
    ) {
        let model = trained_model();
        let policy = Policy::with_period(model, 1.0 / rate).unwrap();
        let demo = &trained_set().train[demo];
        let positions = demo.positions();
        let centre = positions.iter().sum::<Vector3<f64>>() / positions.len() as f64;
        let extent = positions.iter().map(|p| (p - centre).norm()).fold(0.0, f64::max);
        let p = centre + offset.try_normalize(1e-9).unwrap_or(Vector3::x()) * reach * extent;
        check_step(&policy, Vector3::new(p.x, p.y, 0.0), demo.frames(), phi);
    }
}

/// A random demonstration: a random walk with random step sizes (some zero: standing still),
/// random sample spacing in time, and random frame poses near the path.
fn demonstration(dim: usize, frames: usize) -> impl Strategy<Value = Demonstration> {
    let steps = prop::collection::vec(
        (vec3(1.0, dim), prop_oneof![Just(0.0), 0.0..1.0f64], 0.001..0.1f64),
        8..80,
    );
    let poses = prop::collection::vec(
        if dim == 2 { planar_pose(5.0).boxed() } else { spatial_pose(5.0).boxed() },
        frames,
    );
    (steps, poses, vec3(5.0, dim)).prop_filter_map("moves", move |(steps, poses, start)| {
        let mut p = start;
        let mut t = 0.0;
        let mut times = Vec::new();
        let mut positions = Vec::new();
        for (dir, len, dt) in steps {
            times.push(t);
            positions.push(p);
            p += dir * len;
            t += dt;
        }
        Demonstration::new(dim, times, positions, poses).ok()
    })
}

fn demo_set() -> impl Strategy<Value = Vec<Demonstration>> {
    (2usize..=3, 1usize..=3, 2usize..=5)
        .prop_flat_map(|(dim, frames, n)| prop::collection::vec(demonstration(dim, frames), n))
}

fn align_config() -> impl Strategy<Value = AlignConfig> {
    (5usize..60, 0.005..0.5f64, 0.05..=1.0f64, 0.1..=1.0f64, any::<bool>()).prop_map(
        |(samples, threshold, band, min_share, departure)| AlignConfig {
            samples,
            threshold,
            band,
            min_share,
            departure,
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    /// Every warp runs from (0, first time) to (1, last time), strictly increasing through its
    /// knots, and phi_at inverts time_at.
    #[test]
    fn alignment_warps_are_monotone(demos in demo_set(), config in align_config()) {
        let a = align(&demos, &config).unwrap();
        prop_assert_eq!(a.warps.len(), demos.len());
        for phi in a.knot_phi.iter().flatten() {
            prop_assert!((0.0..=1.0).contains(phi));
        }
        for (w, d) in a.warps.iter().zip(&demos) {
            let k = w.knots();
            let (t0, t1) = (d.times()[0], d.times()[d.len() - 1]);
            prop_assert_eq!(k[0], (0.0, t0));
            prop_assert_eq!(k[k.len() - 1], (1.0, t1));
            for pair in k.windows(2) {
                prop_assert!(pair[1].0 > pair[0].0 && pair[1].1 > pair[0].1, "{:?}", k);
            }
            let mut last = f64::NEG_INFINITY;
            for i in 0..=200 {
                let phi = i as f64 / 200.0;
                let t = w.time_at(phi);
                prop_assert!(t >= last, "time_at decreases at phi {}: {} < {}", phi, t, last);
                let back = w.phi_at(t);
                prop_assert!((back - phi).abs() < 1e-9 * (1.0 + t.abs()), "{} -> {} -> {}", phi, t, back);
                last = t;
            }
        }
    }
}

fn classifier() -> impl Strategy<Value = Classifier> {
    let magnitude = prop_oneof![Just(1.0), Just(1e3), Just(1e300)];
    (1usize..=5, 1usize..=30, -3.0..3.0f64, -3.0..3.0f64, magnitude).prop_flat_map(
        |(frames, m, log_ls, log_sv, mag)| {
            (
                prop::collection::vec(-0.5..1.5f64, m),
                prop::collection::vec(-1.0..1.0f64, frames * m),
            )
                .prop_map(move |(inducing, c)| Classifier {
                    frames,
                    inducing,
                    lengthscale: 10f64.powf(log_ls),
                    signal_var: 10f64.powf(log_sv),
                    coefficients: c.into_iter().map(|v| v * mag).collect(),
                    bias: Vec::new(),
                })
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Relevance weights are finite, in [0, 1] and sum to 1 for any phi (inside [0, 1] or far
    /// outside) and any parameters, including overflowing latent values.
    #[test]
    fn classifier_weights_are_a_distribution(
        c in classifier(),
        phis in prop::collection::vec(prop_oneof![0.0..=1.0f64, -1e6..1e6f64], 1..8),
    ) {
        let mut a = vec![0.0; c.frames];
        for phi in phis.into_iter().chain([f64::MAX, -f64::MAX, f64::INFINITY, f64::NAN]) {
            c.weights(phi, &mut a);
            prop_assert!(a.iter().all(|v| v.is_finite() && (0.0..=1.0).contains(v)), "{:?} at {}", a, phi);
            let sum: f64 = a.iter().sum();
            prop_assert!((sum - 1.0).abs() < 1e-12, "sum {} at phi {}", sum, phi);
        }
    }

    /// The same for the trained classifier.
    #[test]
    fn trained_classifier_weights_are_a_distribution(phi in prop_oneof![0.0..=1.0f64, -1e6..1e6f64]) {
        let c = &trained_model().classifier;
        let mut a = vec![0.0; c.frames];
        c.weights(phi, &mut a);
        prop_assert!(a.iter().all(|v| v.is_finite() && (0.0..=1.0).contains(v)));
        prop_assert!((a.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }
}
