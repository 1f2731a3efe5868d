//! The real-time policy against brute force and a straightforward reference step.

use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tpgp_core::Pose;
use tpgp_core::model::InvalidModel;
use tpgp_core::model::Model;
use tpgp_core::policy::{Policy, StepError, StepInput};
use tpgp_core::rollout::{RolloutOptions, Run, drive};
use tpgp_core::testing::{
    random_frames, random_model, random_training_positions, step_naive, step_naive_with,
};

/// A random state around the training data: a training position and phi plus noise, with
/// the frames moved a little from where the training data was seen (or far, sometimes).
fn random_state(
    rng: &mut ChaCha8Rng,
    model: &Model,
    base: &[Pose],
    train: &[(Vector3<f64>, f64)],
) -> (Vector3<f64>, Vec<Pose>, f64) {
    let dim = model.dim;
    let (p, phi) = train[rng.random_range(0..train.len())];
    let spread = if rng.random_bool(0.1) { 2.0 } else { 0.05 };
    let mut noise = || rng.random_range(-spread..spread);
    let mut dp = Vector3::new(noise(), noise(), if dim == 3 { noise() } else { 0.0 });
    let dphi = noise();
    let poses = base
        .iter()
        .map(|pose| {
            let turn = if dim == 3 {
                UnitQuaternion::from_scaled_axis(Vector3::new(noise(), noise(), noise()))
            } else {
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), noise())
            };
            let t = Vector3::new(noise(), noise(), if dim == 3 { noise() } else { 0.0 });
            Pose { translation: pose.translation + t, rotation: turn * pose.rotation }
        })
        .collect();
    if dim == 2 {
        dp.z = 0.0;
    }
    (p + dp, poses, phi + dphi)
}

/// Brute-force top-k in lengthscale-scaled space, ties to the lower index.
fn brute_top_k(model: &Model, frame: usize, x: &[f64], k: usize) -> Vec<usize> {
    let lp = &model.local_policies[frame];
    let l = &lp.gp.lengthscales;
    let d = model.dim + 1;
    let mut all: Vec<(f64, usize)> = lp
        .inputs
        .chunks_exact(d)
        .enumerate()
        .map(|(i, row)| {
            let mut s = 0.0;
            for c in 0..d {
                let diff = x[c] / l[c] - row[c] / l[c];
                s += diff * diff;
            }
            (s, i)
        })
        .collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    all.into_iter().take(k).map(|p| p.1).collect()
}

fn local_input(model: &Model, pose: &Pose, p: &Vector3<f64>, phi: f64) -> Vec<f64> {
    let q = pose.point_to_local(p);
    let mut x: Vec<f64> = q.as_slice()[..model.dim].to_vec();
    x.push(phi);
    x
}

#[test]
fn nearest_training_points_equal_brute_force() {
    for (dim, frames, n) in [(2, 2, 3000), (3, 3, 4000)] {
        let model = random_model(dim, frames, 20, n, 11);
        let policy = Policy::new(&model).unwrap();
        let mut ws = policy.workspace();
        let base = random_frames(dim, frames, 11);
        let train = random_training_positions(dim, n, 11);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let k = model.gains.k_corr;
        let mut got = vec![0; k];
        for _ in 0..2000 {
            let (p, poses, phi) = random_state(&mut rng, &model, &base, &train);
            for (m, pose) in poses.iter().enumerate() {
                let x = local_input(&model, pose, &p, phi);
                let found = policy.nearest_training_points(&mut ws, m, &x, &mut got).unwrap();
                assert_eq!(&got[..found], &brute_top_k(&model, m, &x, k)[..]);
            }
        }
    }
}

#[test]
fn nearest_training_points_break_ties_by_index() {
    // Inputs and queries on a coarse grid: many training points coincide or sit at equal
    // distance, so only the index tie-break decides the set.
    let mut model = random_model(2, 1, 10, 2000, 2);
    for v in model.local_policies[0].inputs.iter_mut() {
        *v = (*v * 4.0).round() / 4.0;
    }
    let policy = Policy::new(&model).unwrap();
    let mut ws = policy.workspace();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut got = vec![0; 10];
    let mut ties = 0;
    for _ in 0..2000 {
        let x: Vec<f64> =
            (0..3).map(|_| (rng.random_range(-1.5..1.5f64) * 4.0).round() / 4.0).collect();
        let found = policy.nearest_training_points(&mut ws, 0, &x, &mut got).unwrap();
        let want = brute_top_k(&model, 0, &x, 11);
        assert_eq!(&got[..found], &want[..10]);
        // The 11th point at the same distance as the 10th means the tie-break mattered.
        let d = |i: usize| {
            let row = &model.local_policies[0].inputs[i * 3..i * 3 + 3];
            let l = &model.local_policies[0].gp.lengthscales;
            (0..3).map(|c| (x[c] / l[c] - row[c] / l[c]).powi(2)).sum::<f64>()
        };
        if d(want[9]) == d(want[10]) {
            ties += 1;
        }
    }
    assert!(ties > 100, "only {ties} tied states; the test would not exercise tie-breaking");
}

#[test]
fn k_corr_larger_than_n_uses_all_points() {
    let mut model = random_model(2, 2, 5, 4, 1);
    model.gains.k_corr = 10;
    let policy = Policy::new(&model).unwrap();
    let mut ws = policy.workspace();
    let mut out = policy.output();
    let frames = random_frames(2, 2, 1);
    let input = StepInput { position: Vector3::new(0.2, 0.1, 0.0), frames: &frames, phi: 0.3 };
    policy.step(&mut ws, &input, &mut out).unwrap();
    let mean_phi: f64 = model.local_policies[0].inputs.chunks(3).map(|r| r[2]).sum::<f64>() / 4.0;
    for pc in out.phi_corr() {
        assert!((pc - mean_phi).abs() < 1e-15);
    }
}

fn assert_close(what: &str, a: f64, b: f64) {
    assert!((a - b).abs() <= 1e-12, "{what}: {a} vs {b} (diff {:e})", (a - b).abs());
}

#[test]
fn step_matches_reference() {
    // At one grid step per tick, and at control periods of a third, a hundredth and 2.5 grid
    // steps (every rate of the step scales with dt).
    for (dim, frames, inducing, n, ticks) in
        [(2, 2, 40, 1500, 1.0), (3, 3, 61, 2500, 0.37), (2, 1, 30, 500, 0.01), (3, 2, 3, 300, 2.5)]
    {
        let model = random_model(dim, frames, inducing, n, 21);
        let policy = Policy::with_period(&model, ticks * model.grid_period()).unwrap();
        let mut ws = policy.workspace();
        let mut out = policy.output();
        let base = random_frames(dim, frames, 21);
        let train = random_training_positions(dim, n, 21);
        let mut rng = ChaCha8Rng::seed_from_u64(17);
        let mut corrected = 0;
        for _ in 0..2000 {
            let (p, poses, phi) = random_state(&mut rng, &model, &base, &train);
            let input = StepInput { position: p, frames: &poses, phi };
            let previous_gripper = out.gripper();
            policy.step(&mut ws, &input, &mut out).unwrap();
            let want = step_naive_with(&model, &input, policy.period(), previous_gripper).unwrap();
            for i in 0..3 {
                assert_close("displacement", out.displacement()[i], want.displacement[i]);
            }
            assert_close("phi", out.phi(), want.phi);
            assert_close("std", out.std(), want.std);
            assert_eq!(out.out_of_distribution(), want.out_of_distribution);
            assert_eq!(out.alpha(), &want.alpha[..]);
            for m in 0..frames {
                assert_close("variance", out.variance()[m], want.variance[m]);
                // Same neighbours summed in the same order: bit-identical.
                assert_eq!(out.phi_corr()[m], want.phi_corr[m]);
            }
            assert_eq!(out.nearest_training_point(), want.nearest);
            let (q, want_q) = (out.orientation().unwrap(), want.orientation.unwrap());
            for (a, b) in q.iter().zip(&want_q) {
                assert_close("orientation", *a, *b);
            }
            assert_eq!(out.gripper(), want.gripper);
            if dim == 2 {
                assert_eq!(out.displacement().z, 0.0);
            }
            if want.grad.iter().any(|g| g.iter().any(|v| v.abs() > 1e-300)) {
                corrected += 1;
            }
        }
        assert!(corrected > 1000, "variance correction active in only {corrected} states");
    }
}

#[test]
fn step_matches_reference_far_from_the_data() {
    // From on the data out to where every kernel value is subnormal or zero (the step's
    // vectorised exp hands those to the standard library), at progress values inside and
    // outside [0, 1]; distances in units of the largest spatial lengthscale.
    for (dim, frames, inducing, n) in [(2, 2, 40, 1500), (3, 3, 61, 2500)] {
        let model = random_model(dim, frames, inducing, n, 23);
        let policy = Policy::new(&model).unwrap();
        let mut ws = policy.workspace();
        let mut out = policy.output();
        let base = random_frames(dim, frames, 23);
        let train = random_training_positions(dim, n, 23);
        let reach = model
            .local_policies
            .iter()
            .flat_map(|lp| lp.gp.lengthscales[..dim].iter().copied())
            .fold(0.0f64, f64::max);
        let mut rng = ChaCha8Rng::seed_from_u64(29);
        let mut corrected = [0; 2];
        for far in [0.0, 1.0, 3.0, 6.0, 10.0, 20.0, 40.0, 100.0] {
            for _ in 0..100 {
                let (p, poses, _) = random_state(&mut rng, &model, &base, &train);
                let mut dir =
                    Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), 0.0);
                if dim == 3 {
                    dir.z = rng.random_range(-1.0..1.0);
                }
                let p = p + dir.normalize() * (far * reach);
                let phi = [-1.0, 0.5, 2.0][rng.random_range(0..3)];
                let input = StepInput { position: p, frames: &poses, phi };
                policy.step(&mut ws, &input, &mut out).unwrap();
                let want = step_naive(&model, &input).unwrap();
                // The attractor's pull is `pull (x* - p)`: coordinates of size |p| round to
                // about 1e-16 |p| each, so the two agree to 1e-12 of the position's size.
                let tol = 1e-12 * (1.0 + p.norm());
                for i in 0..3 {
                    let (a, b) = (out.displacement()[i], want.displacement[i]);
                    assert!((a - b).abs() <= tol, "displacement {a} vs {b} (tolerance {tol:e})");
                }
                assert_close("phi", out.phi(), want.phi);
                for m in 0..frames {
                    assert_close("variance", out.variance()[m], want.variance[m]);
                    assert_eq!(out.phi_corr()[m], want.phi_corr[m]);
                }
                assert_eq!(out.nearest_training_point(), want.nearest);
                let active = want.grad.iter().any(|g| g.iter().any(|v| v.abs() > 1e-300));
                corrected[usize::from(active)] += 1;
            }
        }
        // Both regimes occur: a variance correction, and none at all (every gradient term
        // underflows).
        assert!(corrected[0] > 50 && corrected[1] > 300, "{corrected:?}");
    }
}

#[test]
fn reference_gradient_matches_finite_differences_and_lowers_variance() {
    // With the frame at the world origin the local input is the world position, so moving the
    // position moves the GP input.
    let dim = 3;
    let mut model = random_model(dim, 1, 40, 800, 4);
    model.gains.p_v = 1e-3;
    let frames = [Pose::identity()];
    let train = random_training_positions(dim, 800, 4);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..200 {
        let (p0, phi) = train[rng.random_range(0..train.len())];
        let p = p0 + Vector3::new(0.1, -0.05, 0.07) * rng.random_range(-1.0..1.0);
        let at = |p: Vector3<f64>| {
            step_naive(&model, &StepInput { position: p, frames: &frames, phi }).unwrap()
        };
        let s = at(p);
        let h = 1e-6;
        for i in 0..dim {
            let mut e = Vector3::zeros();
            e[i] = h;
            let fd = (at(p + e).variance[0] - at(p - e).variance[0]) / (2.0 * h);
            let g = s.grad[0][i];
            assert!((fd - g).abs() <= 1e-6 * g.abs().max(1e-9), "axis {i}: fd {fd} vs grad {g}");
        }
        // The correction is a small step against the gradient: the variance goes down.
        let v: Vector3<f64> = s.displacement - Vector3::from_column_slice(&s.mean[0]);
        if v.norm() > 0.0 {
            let step = v * (1e-4 / v.norm());
            assert!(at(p + step).variance[0] < s.variance[0]);
        }
    }
}

#[test]
fn invalid_input_is_an_error_and_the_workspace_still_works() {
    let model = random_model(3, 2, 30, 600, 8);
    let policy = Policy::new(&model).unwrap();
    let mut ws = policy.workspace();
    let mut out = policy.output();
    let frames = random_frames(3, 2, 8);
    let good = StepInput { position: Vector3::new(0.1, 0.2, -0.1), frames: &frames, phi: 0.4 };
    let mut fresh_ws = policy.workspace();
    let mut expected = policy.output();
    policy.step(&mut fresh_ws, &good, &mut expected).unwrap();

    let nan_pos = StepInput { position: Vector3::new(0.0, f64::NAN, 0.0), ..good };
    assert!(matches!(
        policy.step(&mut ws, &nan_pos, &mut out),
        Err(StepError::NonFinitePosition { axis: 1, .. })
    ));
    let inf_phi = StepInput { phi: f64::INFINITY, ..good };
    assert!(matches!(
        policy.step(&mut ws, &inf_phi, &mut out),
        Err(StepError::NonFinitePhi { .. })
    ));
    let one_frame = StepInput { frames: &frames[..1], ..good };
    assert!(matches!(
        policy.step(&mut ws, &one_frame, &mut out),
        Err(StepError::WrongFrameCount { expected: 2, got: 1 })
    ));
    let mut bad_frames = frames.clone();
    bad_frames[1].translation.z = f64::NAN;
    let bad = StepInput { frames: &bad_frames, ..good };
    assert!(matches!(
        policy.step(&mut ws, &bad, &mut out),
        Err(StepError::NonFiniteFrame { frame: 1, what: "z", .. })
    ));
    let other = Policy::new(&random_model(3, 3, 30, 600, 8)).unwrap();
    let mut other_ws = other.workspace();
    assert!(matches!(policy.step(&mut other_ws, &good, &mut out), Err(StepError::Mismatch { .. })));
    let msg = policy.step(&mut ws, &nan_pos, &mut out).unwrap_err().to_string();
    assert!(msg.contains("position[1]") && msg.contains("NaN"), "{msg}");

    let mut idx = [0; 3];
    assert!(matches!(
        policy.nearest_training_points(&mut ws, 2, &[0.0; 4], &mut idx),
        Err(StepError::NoSuchFrame { frame: 2, frames: 2 })
    ));
    assert!(matches!(
        policy.nearest_training_points(&mut ws, 0, &[0.0; 3], &mut idx),
        Err(StepError::InputLength { expected: 4, got: 3 })
    ));
    assert!(matches!(
        policy.nearest_training_points(&mut ws, 0, &[0.0, f64::NAN, 0.0, 0.0], &mut idx),
        Err(StepError::NonFinitePosition { axis: 1, .. })
    ));

    policy.step(&mut ws, &good, &mut out).unwrap();
    assert_eq!(out, expected);
}

#[test]
fn invalid_models_are_rejected() {
    let good = random_model(2, 2, 10, 100, 1);
    assert!(Policy::new(&good).is_ok());
    let mut m = good.clone();
    m.local_policies[1].gp.lengthscales[0] = -1.0;
    assert!(matches!(
        Policy::new(&m),
        Err(InvalidModel::FrameNotPositive { frame: 1, what: "gp.lengthscales", .. })
    ));
    let mut m = good.clone();
    m.local_policies[0].gp.weights[3] = f64::NAN;
    let err = Policy::new(&m).unwrap_err();
    assert!(matches!(err, InvalidModel::FrameNonFinite { frame: 0, index: 3, .. }), "{err}");
    let mut m = good.clone();
    m.local_policies.pop();
    assert!(matches!(Policy::new(&m), Err(InvalidModel::FrameCount { .. })));
    let mut m = good.clone();
    m.gains.k_corr = 0;
    assert!(matches!(Policy::new(&m), Err(InvalidModel::ZeroKCorr)));
    for bad in [-0.5, f64::NAN, f64::INFINITY] {
        let mut m = good.clone();
        m.gains.confidence = bad;
        let err = Policy::new(&m).unwrap_err();
        assert!(matches!(err, InvalidModel::Setting { what: "gains.confidence", .. }), "{bad}");
    }
    let mut m = good.clone();
    m.local_policies[1].inputs.truncate(30);
    assert!(matches!(
        Policy::new(&m),
        Err(InvalidModel::FrameShape { frame: 1, what: "inputs", .. })
    ));
    let mut m = good.clone();
    m.local_policies[0].gp.var_matrix.pop();
    assert!(matches!(Policy::new(&m), Err(InvalidModel::FrameShape { .. })));
    let mut m = good.clone();
    m.dim = 4;
    assert!(matches!(Policy::new(&m), Err(InvalidModel::Dim { dim: 4 })));
    let mut m = good.clone();
    m.local_policies[0].gp.var_matrix[1] += 1.0;
    assert!(matches!(
        Policy::new(&m),
        Err(InvalidModel::AsymmetricVarMatrix { frame: 0, row: 0, col: 1, .. })
    ));
    // Symmetric but indefinite: the latent variance could exceed the prior.
    let mut m = good.clone();
    let q = &mut m.local_policies[1].gp.var_matrix;
    let n = (q.len() as f64).sqrt() as usize;
    let largest = q.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    q[0] = -largest;
    let err = Policy::new(&m).unwrap_err();
    assert!(matches!(err, InvalidModel::IndefiniteVarMatrix { frame: 1, .. }), "{err}");
    assert!(err.to_string().contains("positive semi-definite"), "{err}");
    // Rounding-sized negative eigenvalues pass: -1e-9 of the largest entry on the diagonal of
    // a matrix with a zero eigenvalue (the random model's Q minus its smallest eigenvalue).
    let mut m = good.clone();
    let q = &mut m.local_policies[0].gp.var_matrix;
    let qm = nalgebra::DMatrix::from_row_slice(n, n, q);
    let lowest = qm.symmetric_eigenvalues().min();
    let largest = q.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    for i in 0..n {
        q[i * n + i] -= lowest + 1e-9 * largest;
    }
    assert!(Policy::new(&m).is_ok(), "a rounding-sized negative eigenvalue is refused");
    let mut m = good;
    m.auxiliary.gripper = Some(vec![0.0; 3]);
    assert!(matches!(Policy::new(&m), Err(InvalidModel::Shape { .. })));
}

#[test]
fn rollout_is_the_step_loop() {
    let model = random_model(2, 2, 30, 1000, 6);
    let policy = Policy::new(&model).unwrap();
    let frames = random_frames(2, 2, 6);
    let start = random_training_positions(2, 1000, 6)[0].0;
    let mut ws = policy.workspace();
    let mut out = policy.output();
    let mut seen = Vec::new();
    let mut poses = frames.clone();
    let capped = |max_steps| Run {
        start,
        min_steps: 0,
        options: RolloutOptions { max_steps: Some(max_steps), ..RolloutOptions::default() },
    };
    let on_row = |p: &Vector3<f64>, phi: f64, o: &tpgp_core::policy::StepOutput| {
        seen.push((*p, phi, o.phi()))
    };
    let summary =
        drive(&policy, (&mut ws, &mut out), &mut poses, |_, _| {}, &capped(5000), on_row).unwrap();
    assert!(summary.finished && summary.phi >= 1.0);
    // One row per step, and the final evaluation.
    assert_eq!(seen.len(), summary.steps + 1);
    // The same by hand, with the reference step.
    let (mut p, mut phi) = (start, 0.0);
    for (i, (sp, sphi, next)) in seen.iter().enumerate() {
        assert!((p - sp).norm() <= 1e-10 && (phi - sphi).abs() <= 1e-10, "step {i}");
        let s = step_naive(&model, &StepInput { position: p, frames: &frames, phi }).unwrap();
        assert!((s.phi - next).abs() <= 1e-10);
        p += s.displacement;
        phi = s.phi;
    }
    let short = capped(7);
    let summary =
        drive(&policy, (&mut ws, &mut out), &mut poses, |_, _| {}, &short, |_, _, _| {}).unwrap();
    assert_eq!(summary.steps, 7);
    assert!(!summary.finished);
}

#[test]
fn policy_is_send_and_sync() {
    fn check<T: Send + Sync>() {}
    check::<Policy>();
}

#[test]
fn monotone_progress_bounds_each_frames_vote_and_the_paper_does_not() {
    // p_phi 10 (the trained default) so that a lag of more than 0.1 makes a vote below -1:
    // random states put phi up to 2 away from phi_corr, so the bound is often active.
    let mut model = random_model(2, 2, 40, 1500, 31);
    model.gains.p_phi = 10.0;
    assert!(model.gains.min_progress > 0.0, "the default training's least progress");
    let base = random_frames(2, 2, 31);
    let train = random_training_positions(2, 1500, 31);
    let mut raised = 0;
    let mut backwards = 0;
    for monotone in [true, false] {
        model.gains.monotone_phi = monotone;
        let policy = Policy::new(&model).unwrap();
        let mut ws = policy.workspace();
        let mut out = policy.output();
        let g = model.gains;
        let mut rng = ChaCha8Rng::seed_from_u64(37);
        for _ in 0..2000 {
            let (p, poses, phi) = random_state(&mut rng, &model, &base, &train);
            // Progress lives in [0, 1] (the step clamps it), and so does the test.
            let phi = phi.clamp(0.0, 1.0);
            let input = StepInput { position: p, frames: &poses, phi };
            policy.step(&mut ws, &input, &mut out).unwrap();
            let want = step_naive(&model, &input).unwrap();
            assert_close("phi", out.phi(), want.phi);
            // eq. 18 from the step's own outputs, each vote bounded below by min_progress - 1
            // when monotone.
            let least = g.min_progress - 1.0;
            let mut sum = 0.0;
            for m in 0..2 {
                let vote = g.p_phi * (out.phi_corr()[m] - phi);
                if monotone && vote < least {
                    raised += 1;
                }
                sum += out.alpha()[m] * if monotone { vote.max(least) } else { vote };
            }
            assert_close("eq. 18", out.phi(), (phi + model.c_phi() * (1.0 + sum)).clamp(0.0, 1.0));
            if monotone {
                // Every vote at its bound gives the increment c_phi min_progress (up to
                // rounding), the least there is.
                let least_next = (phi + model.c_phi() * g.min_progress).min(1.0) - 1e-15;
                assert!(out.phi() >= least_next, "phi went from {phi} only to {}", out.phi());
            } else if out.phi() < phi {
                backwards += 1;
            }
        }
    }
    // Both regimes were exercised: votes raised, and the paper's rule running phi backwards.
    assert!(raised > 100 && backwards > 50, "raised {raised}, backwards {backwards}");
}
