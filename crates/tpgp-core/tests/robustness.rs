//! Numerical robustness of training: units and offsets do not matter, and degenerate
//! demonstration sets have a defined behaviour (each test's comment states it).

use nalgebra::Vector3;
use tpgp_core::classifier::{Classifier, ClassifierConfig, ClassifierError, RelevanceData};
use tpgp_core::demo::{DemoError, Demonstration};
use tpgp_core::geometry::Pose;
use tpgp_core::gp::{GpError, Hyperparameters, SparseGp, SparseGpConfig, collapsed_bound};
use tpgp_core::metrics::ordered_success;
use tpgp_core::model::Model;
use tpgp_core::rollout::{RolloutOptions, rollout};
use tpgp_core::train::{TrainConfig, TrainError, TrainReport, train};
use tpgp_lab::synth::{Task, TaskSet, generate};

/// A configuration small enough for debug builds; the behaviour under test does not depend on
/// the sizes.
fn quick() -> TrainConfig {
    let mut c = TrainConfig::default();
    c.gp.inducing = 30;
    c.gp.max_iter = 40;
    c.classifier.max_iter = 100;
    c.normalise = true;
    c
}

/// Every parameter of the model is finite.
fn assert_finite(model: &Model) {
    for (m, lp) in model.local_policies.iter().enumerate() {
        let gp = &lp.gp;
        let all = [
            &lp.inputs[..],
            &gp.lengthscales[..],
            &gp.inducing[..],
            &gp.weights[..],
            &gp.var_matrix[..],
            &[gp.signal_var, gp.noise_var, gp.output_scale, gp.jitter][..],
        ];
        for (k, a) in all.iter().enumerate() {
            assert!(a.iter().all(|v| v.is_finite()), "frame {m}: array {k} has a non-finite value");
        }
    }
    assert!(model.classifier.coefficients.iter().all(|v| v.is_finite()));
}

/// A copy of `demo` with positions and frame origins mapped by `p -> scale p + offset`.
fn transformed(demo: &Demonstration, scale: f64, offset: Vector3<f64>) -> Demonstration {
    let map = |p: &Vector3<f64>| p * scale + offset;
    let frames = demo
        .frames()
        .iter()
        .map(|f| Pose { translation: map(&f.translation), rotation: f.rotation })
        .collect();
    let d = Demonstration::new(
        demo.dim(),
        demo.times().to_vec(),
        demo.positions().iter().map(map).collect(),
        frames,
    )
    .unwrap();
    let d = match demo.orientations() {
        Some(o) => d.with_orientations(o.to_vec()).unwrap(),
        None => d,
    };
    match demo.gripper() {
        Some(g) => d.with_gripper(g.to_vec()).unwrap(),
        None => d,
    }
}

fn fit(demos: &[Demonstration], names: &[String]) -> (Model, TrainReport) {
    train(demos, names, &quick()).expect("training succeeds")
}

/// `set` with every position and frame origin rounded to a multiple of 2^-30 (about 1e-9), so
/// that adding an offset of up to 2^22 is exact in floating point.
fn quantised(set: &TaskSet) -> TaskSet {
    let q = |v: f64| (v * 2f64.powi(30)).round() / 2f64.powi(30);
    let map = |d: &Demonstration| {
        let p: Vec<Vector3<f64>> = d.positions().iter().map(|p| p.map(q)).collect();
        let frames = d
            .frames()
            .iter()
            .map(|f| Pose { translation: f.translation.map(q), rotation: f.rotation })
            .collect();
        let out = Demonstration::new(d.dim(), d.times().to_vec(), p, frames).unwrap();
        let out = match d.orientations() {
            Some(o) => out.with_orientations(o.to_vec()).unwrap(),
            None => out,
        };
        match d.gripper() {
            Some(g) => out.with_gripper(g.to_vec()).unwrap(),
            None => out,
        }
    };
    TaskSet {
        train: set.train.iter().map(map).collect(),
        test: set.test.iter().map(map).collect(),
        ..set.clone()
    }
}

/// How a model trained on transformed demonstrations compares with the original's.
struct Comparison {
    /// Largest distance between the transformed original rollout and the rollout of the
    /// transformed model (same step), in units of the original data scale; phi differences
    /// count too.
    rollout: f64,
    /// Largest distance between the transformed original end point and the transformed
    /// model's, in data scales.
    end: f64,
    /// Largest difference of the frame-local training inputs, in data scales.
    inputs: f64,
    /// Largest relative difference of the lengthscales (spatial ones transformed).
    lengthscales: f64,
    /// Test configurations whose rollout reaches every goal (original, transformed).
    successes: (usize, usize),
}

/// Train on `set` as given and transformed by `p -> scale p + offset` (positions and frame
/// origins), roll out from every test configuration (transformed alike) and compare.
fn compare(set: &TaskSet, config: &TrainConfig, scale: f64, offset: Vector3<f64>) -> Comparison {
    let (a, ra) = train(&set.train, &set.frame_names, config).unwrap();
    let moved: Vec<Demonstration> =
        set.train.iter().map(|d| transformed(d, scale, offset)).collect();
    let (b, rb) = train(&moved, &set.frame_names, config).unwrap();
    assert_finite(&a);
    assert_finite(&b);
    assert!(
        (rb.data_scale / (ra.data_scale * scale) - 1.0).abs() < 1e-12,
        "data scale {} vs {} x {scale}",
        rb.data_scale,
        ra.data_scale
    );
    let unit = scale * ra.data_scale;
    let dim = a.dim;
    let mut c =
        Comparison { rollout: 0.0, end: 0.0, inputs: 0.0, lengthscales: 0.0, successes: (0, 0) };
    for (la, lb) in a.local_policies.iter().zip(&b.local_policies) {
        for (i, (u, v)) in la.inputs.iter().zip(&lb.inputs).enumerate() {
            let diff =
                if i % (dim + 1) == dim { (u - v).abs() } else { (u * scale - v).abs() / unit };
            c.inputs = c.inputs.max(diff);
        }
        for (k, (u, v)) in la.gp.lengthscales.iter().zip(&lb.gp.lengthscales).enumerate() {
            let u = if k < dim { u * scale } else { *u };
            c.lengthscales = c.lengthscales.max(((u - v) / u).abs());
        }
    }
    let opts = RolloutOptions::default();
    for d in &set.test {
        let t = transformed(d, scale, offset);
        let ta = rollout(&a, &d.positions()[0], d.frames(), &opts).unwrap();
        let tb = rollout(&b, &t.positions()[0], t.frames(), &opts).unwrap();
        c.successes.0 += usize::from(ordered_success(
            &ta.positions,
            &set.world_goals(d.frames()),
            set.tolerance,
        ));
        let goals: Vec<Vector3<f64>> =
            set.world_goals(d.frames()).iter().map(|g| g * scale + offset).collect();
        c.successes.1 += usize::from(ordered_success(&tb.positions, &goals, set.tolerance * scale));
        if let (Some(ea), Some(eb)) = (ta.positions.last(), tb.positions.last()) {
            c.end = c.end.max((eb - (ea * scale + offset)).norm() / unit);
        }
        if ta.positions.len() != tb.positions.len() {
            c.rollout = f64::INFINITY;
        }
        for (pa, pb) in ta.positions.iter().zip(&tb.positions) {
            c.rollout = c.rollout.max((pb - (pa * scale + offset)).norm() / unit);
        }
        for (fa, fb) in ta.phi.iter().zip(&tb.phi) {
            c.rollout = c.rollout.max((fa - fb).abs());
        }
    }
    c
}

/// Scaling by 2^-10 (about 1e-3: millimetres to metres) is exact in floating point, and
/// training divides by a data scale computed so that it scales exactly too: the normalised
/// demonstrations, hence the whole fit, are bit-identical, and the model differs by the scale
/// folded into its lengths. The scaled policy's rollouts are then the scaled rollouts exactly.
/// Any scale-dependent threshold left in training would break this.
#[test]
fn power_of_two_scaling_gives_exactly_the_scaled_policy() {
    let set = generate(Task::TwoFrame, 4, 3, 22).unwrap();
    let c = compare(&set, &quick(), 2f64.powi(-10), Vector3::zeros());
    assert_eq!(c.rollout, 0.0, "scaled rollouts differ by {:e} data scales", c.rollout);
    assert_eq!(c.lengthscales, 0.0);
}

/// A world offset of 2^20 (about 1e6) on data that it leaves exact: training is bit-identical
/// (the data are centred on their first position first, and the policy works in frame-local
/// coordinates), so the models are the same. The rollouts then differ only by the rounding of
/// the rollout's own sums at 1e6 (one ulp is 2^-32, about 2.3e-10, per step, a few hundred
/// steps), which the policy, a smooth function of the frame-local state, does not amplify much:
/// 1e-6 data scales leaves a margin of several hundred.
#[test]
fn world_offset_gives_the_offset_policy() {
    let set = quantised(&generate(Task::TwoFrame, 4, 3, 21).unwrap());
    let c = compare(&set, &quick(), 1.0, Vector3::new(2f64.powi(20), -(2f64.powi(20)), 0.0));
    assert_eq!((c.inputs, c.lengthscales), (0.0, 0.0), "training saw different data");
    assert!(c.rollout < 1e-6, "offset rollouts differ by {:e} data scales", c.rollout);
    eprintln!("offset 2^20: rollouts differ by {:e} data scales", c.rollout);
}

/// The same in 3D, with spatial frame rotations, orientation and gripper channels, scaled by
/// 2^10 and offset at once.
#[test]
fn spatial_scaled_and_offset_gives_the_transformed_policy() {
    let set = quantised(&generate(Task::PickPlace, 4, 2, 23).unwrap());
    let offset = Vector3::new(-(2f64.powi(19)), 2f64.powi(18), 2f64.powi(17));
    let c = compare(&set, &quick(), 2f64.powi(10), offset);
    assert_eq!((c.inputs, c.lengthscales), (0.0, 0.0), "training saw different data");
    assert!(c.rollout < 1e-6, "transformed rollouts differ by {:e} data scales", c.rollout);
    eprintln!("3D 2^10 and offset: rollouts differ by {:e} data scales", c.rollout);
}

/// Offsets and scales that are not exact in floating point (1e6 and 1e-3) change the data by
/// rounding: the frame-local training inputs agree to 1e-9 data scales. The fit is not
/// continuous at that level: L-BFGS over the hyperparameters and inducing inputs stops after a
/// fixed number of iterations on a non-convex bound, and a line-search comparison that flips on
/// a last-bit difference sends it down another path, so hyperparameters can differ by about
/// 1e-2 relative (measured with the default configuration). What must hold is that the
/// skill is the same skill: every test configuration the original reaches, the transformed
/// one reaches, the rollouts end within 5% of the data scale of each other, and the
/// lengthscales agree to 10%.
#[test]
fn inexact_offset_and_scale_give_the_same_skill() {
    let set = generate(Task::TwoFrame, 6, 6, 29).unwrap();
    for (scale, offset) in [(1.0, Vector3::new(1e6, -1e6, 0.0)), (1e-3, Vector3::zeros())] {
        let config = TrainConfig { normalise: true, ..TrainConfig::default() };
        let c = compare(&set, &config, scale, offset);
        assert!(c.inputs < 1e-9, "scale {scale}: local inputs differ by {:e}", c.inputs);
        assert!(c.lengthscales < 0.1, "scale {scale}: lengthscales differ by {}", c.lengthscales);
        assert_eq!(c.successes.0, c.successes.1, "scale {scale}: successes differ");
        // Measured 2e-3: the skill ends in the same place.
        assert!(c.end < 0.05, "scale {scale}: end points differ by {} data scales", c.end);
        eprintln!(
            "scale {scale}: end points differ by {:e} data scales, lengthscales by {:e}, \
             successes {:?}",
            c.end, c.lengthscales, c.successes
        );
    }
}

/// Repeated samples (the same timestamp twice) are an error naming the sample and what to do:
/// timestamps must strictly increase.
#[test]
fn repeated_timestamps_are_an_error_that_says_what_to_do() {
    let set = generate(Task::TwoFrame, 1, 0, 3).unwrap();
    let d = &set.train[0];
    let mut times = d.times().to_vec();
    let mut positions = d.positions().to_vec();
    times.insert(10, times[10]);
    positions.insert(10, positions[10]);
    let err = Demonstration::new(2, times, positions, d.frames().to_vec()).unwrap_err();
    assert!(matches!(err, DemoError::TimesNotIncreasing { sample: 11, .. }), "{err}");
    let msg = err.to_string();
    assert!(msg.contains("times[11]") && msg.contains("drop repeated samples"), "{msg}");
}

/// `demo` with the robot standing still (the same position at new times) for `still` samples
/// at the start, in the middle and at the end.
fn with_standstills(demo: &Demonstration, still: usize) -> Demonstration {
    let (t, p) = (demo.times(), demo.positions());
    let dt = t[1] - t[0];
    let mid = p.len() / 2;
    let mut positions = Vec::new();
    positions.extend(std::iter::repeat_n(p[0], still));
    positions.extend_from_slice(&p[..mid]);
    positions.extend(std::iter::repeat_n(p[mid], still));
    positions.extend_from_slice(&p[mid..]);
    positions.extend(std::iter::repeat_n(p[p.len() - 1], still));
    Demonstration::uniform(demo.dim(), dt, positions, demo.frames().to_vec()).unwrap()
}

/// Zero-length segments (the robot standing still, so consecutive positions are identical)
/// train: the GP sees repeated inputs, the dwell rule takes them out of the classifier's loss,
/// and the model is finite. Short standstills (20 samples at the start, the middle and the end,
/// about 15% of the recording) leave the skill intact: every goal is reached in order.
/// Standstills take their share of the progress phi (the warp is uniform in time between
/// alignment points), so when the robot stands still for most of the recording (400 samples
/// three times, about 75%) the motion is learned on a quarter of the grid: training still
/// succeeds with a finite model and finite rollouts, but the skill is not usable (measured: it
/// barely leaves the start). Trim long standstills before training.
#[test]
fn zero_length_segments_train_and_reach_the_goals() {
    let set = generate(Task::TwoFrame, 4, 0, 24).unwrap();
    for still in [20, 400] {
        let demos: Vec<Demonstration> =
            set.train.iter().map(|d| with_standstills(d, still)).collect();
        let (model, _) = fit(&demos, &set.frame_names);
        assert_finite(&model);
        for d in &set.train {
            let traj =
                rollout(&model, &d.positions()[0], d.frames(), &RolloutOptions::default()).unwrap();
            assert!(traj.positions.iter().all(|p| p.iter().all(|v| v.is_finite())));
            let goals = set.world_goals(d.frames());
            let reached = tpgp_core::metrics::goal_distances(&traj.positions, &goals);
            if still == 20 {
                assert!(ordered_success(&traj.positions, &goals, set.tolerance), "{reached:?}");
            }
            assert!(reached.iter().all(|r| r.is_finite()));
        }
    }
}

/// Two identical demonstrations train (alignment matches them exactly, the GP sees every
/// sample twice, cross-fitting refits each fold on the other copy) and the skill reproduces the
/// demonstration from its own start and frames.
#[test]
fn two_identical_demonstrations_reproduce_it() {
    let set = generate(Task::TwoFrame, 1, 0, 25).unwrap();
    let demos = vec![set.train[0].clone(), set.train[0].clone()];
    let (model, _) = fit(&demos, &set.frame_names);
    assert_finite(&model);
    let d = &demos[0];
    let traj = rollout(&model, &d.positions()[0], d.frames(), &RolloutOptions::default()).unwrap();
    let goals = set.world_goals(d.frames());
    assert!(ordered_success(&traj.positions, &goals, set.tolerance), "missed {goals:?}");
    let fr = tpgp_core::metrics::frechet(&traj.positions, d.positions());
    let length = d.path_length();
    assert!(fr < 0.05 * length, "Frechet distance {fr} to the demonstration (length {length})");
}

/// Coincident frames (two frames with the same pose in every demonstration) cannot be told
/// apart: training succeeds, the two frames' weights sum to what one frame would get, the skill
/// reaches the goals from every training configuration, and on held-out configurations it
/// does as well as the model without the duplicate (up to one configuration: the duplicate's
/// GP starts from other inducing points).
#[test]
fn coincident_frames_train_and_reach_the_goals() {
    let set = generate(Task::TwoFrame, 4, 6, 26).unwrap();
    let dup = |d: &Demonstration| {
        let f = d.frames();
        Demonstration::new(2, d.times().to_vec(), d.positions().to_vec(), vec![f[0], f[1], f[1]])
            .unwrap()
    };
    let demos: Vec<Demonstration> = set.train.iter().map(dup).collect();
    let names: Vec<String> = ["a", "b", "b_again"].iter().map(|s| s.to_string()).collect();
    let (model, _) = fit(&demos, &names);
    let (plain, _) = fit(&set.train, &set.frame_names);
    assert_finite(&model);
    let mut alpha = [0.0; 3];
    model.classifier.weights(0.95, &mut alpha);
    assert!(alpha[1] + alpha[2] > 0.8, "weight near the end should be on frame b: {alpha:?}");
    let reaches = |m: &Model, d: &Demonstration| {
        let traj = rollout(m, &d.positions()[0], d.frames(), &RolloutOptions::default()).unwrap();
        ordered_success(&traj.positions, &set.world_goals(d.frames()), set.tolerance)
    };
    for d in &set.train {
        assert!(reaches(&model, &dup(d)), "missed the goals of a training configuration");
    }
    let with_dup = set.test.iter().filter(|d| reaches(&model, &dup(d))).count();
    let without = set.test.iter().filter(|d| reaches(&plain, d)).count();
    assert!(with_dup + 1 >= without, "held out: {with_dup} with the duplicate, {without} without");
}

/// A single demonstration is an error that names the problem and says what to do (alignment
/// and the classifier compare demonstrations with each other).
#[test]
fn single_demonstration_is_an_error_that_says_what_to_do() {
    let set = generate(Task::TwoFrame, 1, 0, 27).unwrap();
    let err = train(&set.train, &set.frame_names, &quick()).unwrap_err();
    assert!(matches!(err, TrainError::Demo(DemoError::TooFew { got: 1, min: 2 })), "{err}");
    let msg = err.to_string();
    assert!(msg.contains("at least 2") && msg.contains("record more"), "{msg}");
}

/// A demonstration that moves by no more than the rounding of its coordinates is stationary, at
/// any offset: at 1e6 a jitter of one ulp is not motion.
#[test]
fn rounding_noise_is_not_motion_at_any_offset() {
    let base = 1e6;
    let ulp = base * f64::EPSILON;
    let positions: Vec<Vector3<f64>> = (0..20)
        .map(|i| Vector3::new(base + if i % 2 == 0 { 0.0 } else { ulp }, base, 0.0))
        .collect();
    let err = Demonstration::uniform(2, 0.1, positions, vec![Pose::identity()]).unwrap_err();
    assert!(matches!(err, DemoError::Stationary { .. }), "{err}");
    // While a motion of a micrometre in a unit of metres is motion at the origin.
    let positions: Vec<Vector3<f64>> =
        (0..20).map(|i| Vector3::new(1e-6 * i as f64, 0.0, 0.0)).collect();
    assert!(Demonstration::uniform(2, 0.1, positions, vec![Pose::identity()]).is_ok());
}

fn assert_gp_finite(gp: &SparseGp) {
    let all = [&gp.weights[..], &gp.var_matrix[..], &gp.lengthscales[..], &gp.inducing[..]];
    assert!(all.iter().all(|a| a.iter().all(|v| v.is_finite())), "non-finite GP: {gp:?}");
    assert!(gp.signal_var.is_finite() && gp.noise_var.is_finite() && gp.jitter.is_finite());
}

/// Every input identical (the robot standing still for the whole data set, outputs noisy): the
/// inducing initialisation finds one distinct input, K(Z,Z) is 1 x 1, and the fit succeeds with
/// finite parameters that predict the mean output there.
#[test]
fn gp_with_all_inputs_identical_fits() {
    let n = 50;
    let x: Vec<f64> = (0..n).flat_map(|_| [0.3, -0.2, 0.5]).collect();
    let y: Vec<f64> = (0..n).flat_map(|i| [1.0 + 1e-3 * (i as f64).sin(), -2.0]).collect();
    let cfg = SparseGpConfig { inducing: 20, max_iter: 50, ..Default::default() };
    let gp = SparseGp::fit(&x, &y, 3, 2, &cfg).unwrap();
    assert_eq!(gp.num_inducing(), 1);
    assert_gp_finite(&gp);
    let mut mean = [0.0; 2];
    let var = gp.predict(&[0.3, -0.2, 0.5], &mut mean);
    assert!(var.is_finite() && var >= 0.0);
    assert!((mean[0] - 1.0).abs() < 0.05 && (mean[1] + 2.0).abs() < 0.05, "{mean:?}");
}

/// Duplicated inducing points make K(Z,Z) exactly singular. Without jitter the bound is the
/// Cholesky error, which says what to change; the posterior with jitter 0 escalates (from
/// 1e-10, x10 per try) and succeeds with the jitter it needed recorded, all finite.
#[test]
fn duplicated_inducing_points_escalate_the_jitter_or_fail_clearly() {
    let n = 30;
    let x: Vec<f64> = (0..n).flat_map(|i| [i as f64 / n as f64, 0.5]).collect();
    let y: Vec<f64> = (0..n).map(|i| (i as f64 / 5.0).sin()).collect();
    let z = [0.4, 0.5, 0.4, 0.5];
    let h = Hyperparameters { signal_var: 1.0, lengthscales: vec![0.3, 1.0], noise_var: 1e-4 };
    let params = tpgp_core::gp::pack_params(&h, None).unwrap();
    let err = collapsed_bound(&x, &y, 2, 1, &params, Some(&z), 0.0).unwrap_err();
    assert!(matches!(err, GpError::Cholesky { .. }), "{err}");
    assert!(err.to_string().contains("max_jitter_tries"), "{err}");

    let gp = SparseGp::with_hyperparameters(&x, &y, 2, 1, &h, &z, 0.0).unwrap();
    assert!(gp.jitter > 0.0 && gp.jitter <= 1e-6, "jitter {}", gp.jitter);
    assert_gp_finite(&gp);
}

/// Inputs that nearly coincide with the inducing points at their number (M = N): with a single
/// factorisation attempt and no jitter the fit either succeeds (finite) or returns the Cholesky
/// error; with the default escalation it succeeds. Never a panic, never a NaN in the model.
#[test]
fn near_duplicate_inputs_fit_or_fail_clearly() {
    let n = 12;
    let x: Vec<f64> = (0..n).flat_map(|i| [(i / 2) as f64 + 1e-13 * i as f64, 0.0]).collect();
    let y: Vec<f64> = (0..n).map(|i| ((i / 2) as f64).cos()).collect();
    let strict = SparseGpConfig {
        inducing: n,
        max_iter: 20,
        jitter: 0.0,
        max_jitter_tries: 1,
        ..Default::default()
    };
    match SparseGp::fit(&x, &y, 2, 1, &strict) {
        Ok(gp) => assert_gp_finite(&gp),
        Err(e) => {
            assert!(matches!(e, GpError::Cholesky { .. }), "{e}");
            assert!(e.to_string().contains("jitter"), "{e}");
        }
    }
    let gp = SparseGp::fit(
        &x,
        &y,
        2,
        1,
        &SparseGpConfig { inducing: n, max_iter: 20, ..Default::default() },
    )
    .unwrap();
    assert_gp_finite(&gp);
}

/// The classifier's K(Z,Z) for a lengthscale far longer than the inducing grid is numerically
/// rank one: the jitter escalation makes it factorisable, or the error names the settings to
/// change. Either way no NaN reaches the coefficients.
#[test]
fn classifier_with_a_very_long_lengthscale_fits_or_fails_clearly() {
    let n = 60;
    let mut data = RelevanceData::default();
    for i in 0..n {
        let phi = i as f64 / (n - 1) as f64;
        data.phi.push(phi);
        data.similarity.extend([if phi < 0.5 { 0.9 } else { 0.1 }, 0.5]);
        data.variance_sign.extend([-1.0, 1.0]);
        data.uncertainty.extend([0.2, 0.2]);
        data.weight.push(1.0);
    }
    for lengthscale in [1e2, 1e4, 1e8] {
        let cfg = ClassifierConfig { lengthscale, inducing: 40, ..Default::default() };
        match Classifier::fit(&data, 2, &cfg) {
            Ok(c) => {
                assert!(c.coefficients.iter().all(|v| v.is_finite()));
                let mut a = [0.0; 2];
                c.weights(0.3, &mut a);
                assert!((a[0] + a[1] - 1.0).abs() < 1e-12);
            }
            Err(e) => {
                assert!(matches!(e, ClassifierError::NotPositiveDefinite { .. }), "{e}");
                assert!(e.to_string().contains("lengthscale"), "{e}");
            }
        }
    }
}
