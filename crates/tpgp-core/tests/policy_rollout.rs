//! On trained models (2D, and 3D with gripper and orientation): the real-time policy's step
//! agrees with the straightforward reference `step_naive` (tests/policy.rs does the same on
//! random models), and the offline rollout is exactly what a controller calling `Policy::step`
//! every tick gets.

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tpgp_core::policy::{Policy, StepInput, step_naive};
use tpgp_core::rollout::{RolloutOptions, rollout};
use tpgp_core::synth::{Task, generate};
use tpgp_core::train::{TrainConfig, train};

/// Relative agreement with the reference. Not 1e-15: the latent variance `s^2 - k^T Q k`
/// cancels near the data, so its last digits depend on the summation order (the policy sums
/// in SIMD blocks), and `sqrt(variance)` carries that into the displacement.
const TOL: f64 = 1e-11;

fn close(what: &str, a: f64, b: f64, tol: f64) {
    assert!((a - b).abs() <= tol * (1.0 + b.abs()), "{what}: policy {a} vs reference {b}");
}

fn check(task: Task) {
    let set = generate(task, 4, 3, 21).unwrap();
    let mut config = TrainConfig::default();
    config.gp.max_iter = 40;
    config.gp.inducing = 40;
    let (model, _) = train(&set.train, &set.frame_names, &config).unwrap();
    let policy = Policy::new(&model).unwrap();
    let mut ws = policy.workspace();
    let mut out = policy.output();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for demo in &set.test {
        // States along and around the recorded demonstration, at off-grid progress values.
        for (i, p) in demo.positions().iter().enumerate().step_by(7) {
            let mut p = *p;
            let scale = if model.dim == 3 { 0.05 } else { 1.0 };
            p.x += scale * rng.random_range(-1.0..1.0);
            p.y += scale * rng.random_range(-1.0..1.0);
            if model.dim == 3 {
                p.z += scale * rng.random_range(-1.0..1.0);
            }
            let phi = (i as f64 / demo.len() as f64 + rng.random_range(-0.05..0.05)).max(0.0);
            let input = StepInput { position: p, frames: demo.frames(), phi };
            let want = step_naive(&model, &input).unwrap();
            policy.step(&mut ws, &input, &mut out).unwrap();
            for k in 0..3 {
                close("displacement", out.displacement()[k], want.displacement[k], TOL);
            }
            close("phi", out.phi(), want.phi, TOL);
            for m in 0..model.frames() {
                close("alpha", out.alpha()[m], want.alpha[m], TOL);
                close("variance", out.variance()[m], want.variance[m], TOL);
            }
            assert_eq!(out.gripper(), want.gripper);
            let q = want.orientation;
            if let (Some(a), Some(b)) = (out.orientation(), q) {
                for k in 0..4 {
                    close("orientation", a[k], b[k], TOL);
                }
            } else {
                assert_eq!(out.orientation().is_some(), q.is_some());
            }
        }
        // The offline rollout and the stepping policy: the same path, bit for bit.
        let start = demo.positions()[0];
        let reference = rollout(&model, &start, demo.frames(), &RolloutOptions::default()).unwrap();
        let mut path: Vec<Vector3<f64>> = Vec::new();
        let summary = policy
            .rollout_into(&mut ws, &mut out, start, demo.frames(), model.max_steps, |p, _| {
                path.push(*p)
            })
            .unwrap();
        path.push(summary.position);
        assert_eq!(path.len(), reference.positions.len());
        assert_eq!(path, reference.positions);
    }
}

#[test]
fn policy_matches_reference_rollout_2d() {
    check(Task::TwoFrame);
}

#[test]
fn policy_matches_reference_rollout_3d_with_gripper() {
    check(Task::PickPlace);
}
