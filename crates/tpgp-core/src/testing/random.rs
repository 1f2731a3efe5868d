//! Models with random but valid parameters, for tests, benchmarks and examples: the step's cost
//! depends on the model's sizes, not on whether it was trained.

use nalgebra::{DMatrix, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::attractor::{Attractor, AttractorConfig};
use crate::classifier::Classifier;
use crate::geometry::Pose;
use crate::gp::SparseGp;
use crate::model::{Auxiliary, LocalPolicy, Model, StepGains, Timing};

/// Samples per synthetic demonstration.
const DEMO_LEN: usize = 1000;

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    // Box-Muller; 1 - u keeps the logarithm finite.
    let u: f64 = rng.random();
    let v: f64 = rng.random();
    (-2.0 * (1.0 - u).ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// The frame poses [`random_model`] used for its training data (same `dim`, `frames`, `seed`):
/// states near the training data are positions near the training positions with these frames.
pub fn random_frames(dim: usize, frames: usize, seed: u64) -> Vec<Pose> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_f4a3);
    (0..frames)
        .map(|_| {
            let t = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                if dim == 3 { rng.random_range(-1.0..1.0) } else { 0.0 },
            );
            let rotation = if dim == 3 {
                let axis = Vector3::new(normal(&mut rng), normal(&mut rng), normal(&mut rng));
                UnitQuaternion::from_scaled_axis(axis.normalize() * rng.random_range(-3.0..3.0))
            } else {
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rng.random_range(-3.0..3.0))
            };
            Pose { translation: t, rotation }
        })
        .collect()
}

/// World positions and phi of the synthetic training samples of [`random_model`]: smooth
/// paths of 1000 samples each from a random start to the first frame's origin, with a bump.
pub fn random_training_positions(
    dim: usize,
    train_points: usize,
    seed: u64,
) -> Vec<(Vector3<f64>, f64)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xd3a0);
    let goal = random_frames(dim, 1, seed)[0].translation;
    let mut out = Vec::with_capacity(train_points);
    while out.len() < train_points {
        let len = DEMO_LEN.min(train_points - out.len()).max(2);
        let rand3 = |rng: &mut ChaCha8Rng| {
            Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                if dim == 3 { rng.random_range(-1.0..1.0) } else { 0.0 },
            )
        };
        let start = rand3(&mut rng);
        let bump = 0.3 * rand3(&mut rng);
        for t in 0..len {
            let s = t as f64 / (len - 1) as f64;
            let smooth = s * s * (3.0 - 2.0 * s);
            let p = start + (goal - start) * smooth + bump * (std::f64::consts::PI * s).sin();
            out.push((p, s));
        }
    }
    out.truncate(train_points);
    out
}

/// A [`Model`] of the given sizes with random but valid parameters: positive lengthscales,
/// inducing points near the training inputs, random weights, and a symmetric positive
/// definite variance matrix `beta (K_ZZ + lambda I)^-1` (0 < beta < 1) so the latent variance
/// stays in `[(1 - beta) s^2, s^2]` like a trained one's. Training inputs are the samples of
/// [`random_training_positions`] seen from the poses of [`random_frames`]. Deterministic per seed.
pub fn random_model(
    dim: usize,
    frames: usize,
    inducing: usize,
    train_points: usize,
    seed: u64,
) -> Model {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let d = dim + 1;
    let poses = random_frames(dim, frames, seed);
    let samples = random_training_positions(dim, train_points, seed);
    let mut local_policies = Vec::with_capacity(frames);
    for pose in &poses {
        let mut inputs = Vec::with_capacity(train_points * d);
        for (p, phi) in &samples {
            let q = pose.point_to_local(p);
            inputs.extend_from_slice(&q.as_slice()[..dim]);
            inputs.push(*phi);
        }
        let mut lengthscales: Vec<f64> = (0..dim).map(|_| rng.random_range(0.3..0.8)).collect();
        lengthscales.push(rng.random_range(0.1..0.3));
        let signal_var = rng.random_range(0.5..2.0);
        let mut z = Vec::with_capacity(inducing * d);
        for _ in 0..inducing {
            let row = rng.random_range(0..train_points.max(1));
            for c in 0..d {
                z.push(inputs.get(row * d + c).copied().unwrap_or(0.0) + 0.02 * normal(&mut rng));
            }
        }
        let kzz = DMatrix::from_fn(inducing, inducing, |a, b| {
            let mut r2 = 0.0;
            for c in 0..d {
                let diff = (z[a * d + c] - z[b * d + c]) / lengthscales[c];
                r2 += diff * diff;
            }
            signal_var * (-0.5 * r2).exp()
        });
        let lambda = 0.1 * signal_var;
        let beta = rng.random_range(0.5..0.9);
        let shifted = kzz + DMatrix::identity(inducing, inducing) * lambda;
        // K_ZZ + lambda I is positive definite by construction; identity is a harmless fallback.
        let inv = shifted
            .cholesky()
            .map(|c| c.inverse())
            .unwrap_or_else(|| DMatrix::identity(inducing, inducing) / lambda);
        let mut var_matrix = vec![0.0; inducing * inducing];
        for a in 0..inducing {
            for b in 0..inducing {
                var_matrix[a * inducing + b] = beta * 0.5 * (inv[(a, b)] + inv[(b, a)]);
            }
        }
        let weights = (0..inducing * dim).map(|_| 0.3 * normal(&mut rng)).collect();
        let gp = SparseGp {
            input_dim: d,
            output_dim: dim,
            signal_var,
            lengthscales,
            noise_var: 0.01,
            inducing: z,
            output_scale: 0.002 * rng.random_range(0.5..1.5),
            weights,
            var_matrix,
            bound_per_point: 0.0,
            jitter: 1e-6,
        };
        local_policies.push(LocalPolicy { gp, inputs, mean: None });
    }
    let mc = 11;
    let classifier = Classifier {
        frames,
        inducing: (0..mc).map(|j| j as f64 / (mc - 1) as f64).collect(),
        lengthscale: 0.15,
        signal_var: 1.0,
        coefficients: (0..frames * mc).map(|_| 2.0 * normal(&mut rng)).collect(),
        bias: Vec::new(),
    };
    let orientations = (0..frames)
        .flat_map(|_| samples.iter())
        .map(|_| {
            let q = [normal(&mut rng), normal(&mut rng), normal(&mut rng), normal(&mut rng)];
            let n = q.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-12);
            [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
        })
        .collect();
    let gripper = samples.iter().map(|(_, phi)| if *phi < 0.5 { 0.0 } else { 1.0 }).collect();
    // The default training adds an attractor, so the benchmarked step carries one too. The fit
    // fails only for a dimension other than 2 or 3, a model no policy accepts
    // anyway; that 2D and 3D models carry one is tested (tests/attractor.rs), so none is
    // benchmarked without.
    let inputs: Vec<&[f64]> = local_policies.iter().map(|lp| lp.inputs.as_slice()).collect();
    let attractor = Attractor::fit(&inputs, dim, &AttractorConfig::default()).ok();
    let phi_grid = DEMO_LEN.min(train_points.max(2));
    let extent = local_policies
        .iter()
        .flat_map(|lp| lp.inputs.chunks_exact(d).flat_map(|r| &r[..dim]))
        .fold(0.0f64, |a, v| a.max(v.abs()))
        .max(1e-3);
    Model {
        dim,
        frame_names: (0..frames).map(|m| format!("frame{m}")).collect(),
        local_policies,
        classifier,
        gains: StepGains {
            p_v: 0.002,
            p_phi: 0.5,
            k_corr: 10,
            confidence: 0.0,
            monotone_phi: true,
            // The default training's attractor gains, and the (optional) relevance and
            // variance floors and a wider variance fade on, so that the step's tests against
            // the naive one cover them.
            relevance_floor: 0.05,
            variance_floor: 0.01,
            variance_fade: 0.3,
            ..StepGains::default()
        },
        phi_grid,
        // A limit that binds only far from the data: the data's extent per grid period.
        timing: Timing {
            sample_period: 0.01,
            durations: vec![0.01 * (phi_grid - 1) as f64],
            top_speed: extent / 0.01,
        },
        max_steps: 2 * DEMO_LEN,
        auxiliary: Auxiliary { orientations: Some(orientations), gripper: Some(gripper) },
        attractor,
        provenance: None,
        demonstrations: None,
    }
}
