//! On trained models (2D, and 3D with gripper and orientation): the real-time policy's step
//! agrees with the straightforward reference `step_naive` (tests/policy.rs does the same on
//! random models), and the offline rollout is exactly what a controller calling `Policy::step`
//! every tick gets.

use std::sync::OnceLock;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tpgp_core::metrics::{frechet, ordered_success};
use tpgp_core::model::Model;
use tpgp_core::policy::{Policy, StepInput, StepOutput, Workspace};
use tpgp_core::rollout::{RolloutOptions, rollout};
use tpgp_core::testing::step_naive_with;
use tpgp_core::train::{TrainConfig, train};
use tpgp_lab::synth::{Task, TaskSet, generate};

/// Relative agreement with the reference for the well-conditioned outputs (mean, alpha, phi).
const TOL: f64 = 1e-11;

/// Unit roundoff of f64.
const U: f64 = f64::EPSILON / 2.0;

fn close(what: &str, a: f64, b: f64, tol: f64) {
    assert!((a - b).abs() <= tol, "{what}: policy {a} vs reference {b} (tolerance {tol:e})");
}

/// How far two correct f64 implementations of the variance correction may disagree at `x`.
///
/// The latent variance `s^2 - k^T Q k` cancels near the data: for a trained Q with entries
/// of 1e3 the terms `k_j Q_jl k_l` reach 1e3 times the result. Each implementation sums
/// them in its own order (the policy in SIMD blocks with fused multiply-adds, the reference
/// row by row), and the standard bound for a sum of n products puts each within about
/// `n u sum |terms|` of the exact value, so the two agree only to the *kernel's magnitude*
/// `os^2 (s^2 + sum_jl |k_j Q_jl k_l|)` times `4 M u`, not to a fixed relative tolerance.
/// The same holds for the gradient `2 os^2 / l_i^2 sum_l k_l (Q k)_l (x_i - z_li)`. This
/// returns those two bounds; [`check_step`] carries them through `sqrt` and the
/// normalisation of the gradient into the displacement. A wrong term (not rounding) is
/// orders of magnitude larger.
fn rounding_bounds(model: &Model, frame: usize, x: &[f64]) -> (f64, [f64; 3]) {
    let gp = &model.local_policies[frame].gp;
    let (dim, d) = (model.dim, model.dim + 1);
    let m = gp.inducing.len() / d;
    let k: Vec<f64> = (0..m)
        .map(|j| {
            let r2: f64 = (0..d)
                .map(|c| ((x[c] - gp.inducing[j * d + c]) / gp.lengthscales[c]).powi(2))
                .sum();
            gp.signal_var * (-0.5 * r2).exp()
        })
        .collect();
    // (|Q| k)_l
    let abs_qk: Vec<f64> =
        (0..m).map(|l| (0..m).map(|j| gp.var_matrix[l * m + j].abs() * k[j]).sum()).collect();
    let os2 = gp.output_scale * gp.output_scale;
    let gamma = 4.0 * (m + 2) as f64 * U;
    let quad: f64 = k.iter().zip(&abs_qk).map(|(a, b)| a * b).sum();
    let var = gamma * os2 * (gp.signal_var + quad);
    let mut grad = [0.0; 3];
    for (i, g) in grad.iter_mut().enumerate().take(dim) {
        let l2 = gp.lengthscales[i] * gp.lengthscales[i];
        let s: f64 = (0..m).map(|l| k[l] * abs_qk[l] * (x[i] - gp.inducing[l * d + i]).abs()).sum();
        *g = gamma * 2.0 * os2 * s / l2;
    }
    (var, grad)
}

/// One state: the policy's step against the reference, with the tolerances of
/// [`rounding_bounds`] on top of [`TOL`].
fn check_step(
    model: &Model,
    policy: &Policy,
    ws: &mut Workspace,
    out: &mut StepOutput,
    input: &StepInput<'_>,
) {
    let want = step_naive_with(model, input, policy.period(), out.gripper()).unwrap();
    policy.step(ws, input, out).unwrap();
    let p_v = model.gains.p_v;
    let mut disp_tol = TOL * (1.0 + want.displacement.norm());
    for (m, pose) in input.frames.iter().enumerate() {
        let local = pose.point_to_local(&input.position);
        let mut x: Vec<f64> = local.as_slice()[..model.dim].to_vec();
        x.push(input.phi);
        let (var_b, grad_b) = rounding_bounds(model, m, &x);
        let var = want.variance[m];
        close("variance", out.variance()[m], var, TOL * (1.0 + var) + var_b);
        // |sqrt a - sqrt b| <= min(sqrt|a - b|, |a - b| / sqrt b)
        let sigma = var.sqrt();
        let d_sigma = if sigma > 0.0 { var_b.sqrt().min(var_b / sigma) } else { var_b.sqrt() };
        // |a/|a| - b/|b|| <= 2 |a - b| / |b|, and at most 2; no freedom at all where every
        // term of the gradient underflows (far from the data).
        let g = Vector3::from_column_slice(&want.grad[m]).norm();
        let gb = Vector3::from_column_slice(&grad_b).norm();
        let d_dir = if g > 0.0 {
            (2.0 * gb / g).min(2.0)
        } else if gb > 0.0 {
            2.0
        } else {
            0.0
        };
        disp_tol += want.alpha[m] * p_v * (d_sigma + (sigma + d_sigma) * d_dir);
    }
    for k in 0..3 {
        close("displacement", out.displacement()[k], want.displacement[k], disp_tol);
    }
    close("phi", out.phi(), want.phi, TOL * (1.0 + want.phi.abs()));
    for m in 0..model.frames() {
        close("alpha", out.alpha()[m], want.alpha[m], TOL);
    }
    assert_eq!(out.phi_corr(), &want.phi_corr[..]);
    assert_eq!(out.nearest_training_point(), want.nearest);
    assert_eq!(out.gripper(), want.gripper);
    let pairs = out.orientation().into_iter().flatten().zip(want.orientation.into_iter().flatten());
    for (a, b) in pairs {
        close("orientation", a, b, TOL);
    }
}

/// A small model of `task` (4 demonstrations) and its set, trained once per test binary.
fn trained(task: Task) -> &'static (Model, TaskSet) {
    static TWO_FRAME: OnceLock<(Model, TaskSet)> = OnceLock::new();
    static PICK_PLACE: OnceLock<(Model, TaskSet)> = OnceLock::new();
    let cell = if task == Task::PickPlace { &PICK_PLACE } else { &TWO_FRAME };
    cell.get_or_init(|| {
        let set = generate(task, 4, 3, 21).unwrap();
        let mut config = TrainConfig::default();
        config.gp.max_iter = 40;
        config.gp.inducing = 40;
        // The unblended weights: the tolerances above bound the variance's rounding, and
        // blending carries that rounding into alpha (to the power beta) and everything alpha
        // weighs. tests/blending.rs compares the blended step (the default) with its own
        // tolerance.
        config.gains.confidence = 0.0;
        (train(&set.train, &set.frame_names, &config).unwrap().0, set)
    })
}

fn check(task: Task) {
    let (model, set) = trained(task);
    let policy = Policy::new(model).unwrap();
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
            check_step(model, &policy, &mut ws, &mut out, &input);
        }
        // Far from the data: far outside the workspace (in units of the largest spatial
        // lengthscale, up to where every kernel value underflows) and at progress values
        // outside [0, 1].
        let reach = model
            .local_policies
            .iter()
            .flat_map(|lp| lp.gp.lengthscales[..model.dim].iter().copied())
            .fold(0.0f64, f64::max);
        for (i, far) in [2.0, 5.0, 10.0, 20.0, 40.0, 100.0].iter().enumerate() {
            let dir = Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), 0.0);
            let mut dir = dir
                + if model.dim == 3 {
                    Vector3::z() * rng.random_range(-1.0..1.0)
                } else {
                    Vector3::zeros()
                };
            dir /= dir.norm();
            let p = demo.positions()[i * 13 % demo.len()] + dir * (far * reach);
            for phi in [-0.5, 0.3, 1.7] {
                let input = StepInput { position: p, frames: demo.frames(), phi };
                check_step(model, &policy, &mut ws, &mut out, &input);
            }
        }
        // The offline rollout and a controller's loop of steps: the same path, bit for bit.
        let start = demo.positions()[0];
        let reference = rollout(model, &start, demo.frames(), &RolloutOptions::default()).unwrap();
        let (mut path, mut p, mut phi) = (vec![start], start, 0.0);
        while phi < 1.0 && path.len() <= model.max_steps {
            let input = StepInput { position: p, frames: demo.frames(), phi };
            policy.step(&mut ws, &input, &mut out).unwrap();
            p += out.displacement();
            phi = out.phi();
            path.push(p);
        }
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

/// The time base: a rollout at 1 kHz lasts the median demonstration's duration (within 10 %),
/// goes the same way as one at the demonstrations' own rate (discrete Frechet within 2 % of
/// the path's length) and reaches every goal; on the training configurations, so that only
/// the rate differs.
#[test]
fn a_rollout_lasts_as_long_and_goes_the_same_way_at_any_rate() {
    let (model, set) = trained(Task::TwoFrame);
    let duration = model.timing.duration();
    for demo in &set.train[..2] {
        let start = demo.positions()[0];
        let at = |dt: f64| {
            let options = RolloutOptions { period: Some(dt), ..RolloutOptions::default() };
            rollout(model, &start, demo.frames(), &options).unwrap()
        };
        let (own, fast) = (at(model.timing.sample_period), at(0.001));
        let lasted = (fast.positions.len() - 1) as f64 * 0.001;
        assert!(
            (lasted - duration).abs() <= 0.1 * duration,
            "1 kHz rollout lasted {lasted} s, the demonstrations {duration} s"
        );
        let length: f64 = own.positions.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        let apart = frechet(&own.positions, &fast.positions);
        assert!(apart <= 0.02 * length, "Frechet {apart} over a path of {length}");
        let goals = set.world_goals(demo.frames());
        for path in [&own.positions, &fast.positions] {
            assert!(ordered_success(path, &goals, set.tolerance), "a goal was missed");
        }
    }
}
