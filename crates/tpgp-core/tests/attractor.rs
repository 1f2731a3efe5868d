//! The attractor (crate::attractor): its fit against directly computed moments, its target
//! against the baseline's independent product of Gaussians, rigid-motion equivariance, bad
//! model files, and that it brings rollouts closer to via-points on held-out configurations.

use nalgebra::{DMatrix, DVector, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tpgp_core::Pose;
use tpgp_core::attractor::{Attractor, AttractorConfig, AttractorError, KnotGaussians};
use tpgp_core::model::Model;
use tpgp_core::policy::{Policy, StepInput};
use tpgp_core::rollout::{RolloutOptions, rollout};
use tpgp_core::testing::{random_frames, random_model};
use tpgp_core::train::{TrainConfig, train};
use tpgp_lab::baseline::gaussian::{Gaussian, product};
use tpgp_lab::evaluation::score;
use tpgp_lab::synth::{Task, generate};

/// A random attractor with SPD covariances at every knot but the last of frame 0.
fn random_attractor(dim: usize, frames: usize, knots: usize, seed: u64) -> Attractor {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let frames = (0..frames)
        .map(|f| {
            let mut g = KnotGaussians { mean: vec![], cov: vec![], informative: vec![] };
            for k in 0..knots {
                let a = DMatrix::from_fn(dim, dim, |_, _| rng.random_range(-1.0..1.0));
                let cov = &a * a.transpose() + DMatrix::identity(dim, dim) * 0.1;
                g.mean.extend((0..dim).map(|_| rng.random_range(-3.0..3.0)));
                g.cov.extend(cov.transpose().iter().copied());
                g.informative.push(!(f == 0 && k == knots - 1));
            }
            g
        })
        .collect();
    Attractor { dim, knots, frames }
}

/// The frame's Gaussian in the world at `phi` computed independently: interpolated natural
/// parameters inverted by LU, moved by the pose.
fn world_gaussian(a: &Attractor, f: usize, pose: &Pose, phi: f64, rel: f64) -> Option<Gaussian> {
    let d = a.dim;
    let s = phi * (a.knots - 1) as f64;
    let b = (s.floor() as usize).min(a.knots - 2);
    let t = s - b as f64;
    let g = &a.frames[f];
    let mut p = DMatrix::zeros(d, d);
    let mut h = DVector::zeros(d);
    for (k, w) in [(b, 1.0 - t), (b + 1, t)] {
        if g.informative[k] {
            let cov = DMatrix::from_row_slice(d, d, &g.cov[k * d * d..(k + 1) * d * d]);
            let inv = cov.try_inverse().unwrap();
            h += w * &inv * DVector::from_row_slice(&g.mean[k * d..(k + 1) * d]);
            p += w * inv;
        }
    }
    let cov_local = p.clone().try_inverse()?;
    let mean_local = &cov_local * h;
    let r = pose.rotation.to_rotation_matrix().into_inner().view((0, 0), (d, d)).clone_owned();
    let t = DVector::from_row_slice(&pose.translation.as_slice()[..d]);
    // A relevance weight scales the precision.
    Some(Gaussian { mean: &r * mean_local + t, cov: &r * cov_local * r.transpose() / rel })
}

#[test]
fn target_is_the_relevance_weighted_product_of_the_frames_world_gaussians() {
    // With a floor, a frame weighs max(alpha, floor): with floor 0.3 the first frame's weight
    // 0 is raised to it, the others (0.7, 1.2) stay.
    for (dim, frames, floor) in
        [(2, 2, 0.0), (2, 3, 0.0), (3, 2, 0.0), (3, 3, 0.0), (2, 3, 0.3), (3, 3, 0.3)]
    {
        let a = random_attractor(dim, frames, 5, 40 + dim as u64);
        let poses = random_frames(dim, frames, 3);
        let rel: Vec<f64> = (0..frames).map(|f| 0.2 + 0.5 * f as f64).collect();
        let rel: Vec<f64> =
            if floor > 0.0 { [0.0].iter().chain(&rel[1..]).copied().collect() } else { rel };
        for phi in [0.0, 0.1, 0.25, 0.6, 0.97, 1.0] {
            let got = a.target(&poses, phi, &rel, floor).unwrap().expect("target");
            let factors: Vec<Gaussian> = (0..frames)
                .filter_map(|f| world_gaussian(&a, f, &poses[f], phi, rel[f].max(floor)))
                .collect();
            let want = product(&factors).unwrap().mean;
            for i in 0..dim {
                assert!(
                    (got[i] - want[i]).abs() < 1e-9 * (1.0 + want[i].abs()),
                    "dim {dim} frames {frames} phi {phi}: {got} vs {want}"
                );
            }
            if dim == 2 {
                assert_eq!(got.z, 0.0);
            }
        }
    }
}

#[test]
fn fit_gives_each_knots_sample_moments() {
    // Samples exactly on knots: hat weight 1 there, so each knot's Gaussian is the sample mean
    // and (population) covariance of its samples, plus the ridge floor on the diagonal.
    let (dim, knots) = (3, 4);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut x = Vec::new();
    for k in 0..knots {
        for _ in 0..7 {
            for c in 0..dim {
                x.push(rng.random_range(-1.0..1.0) * (c + 1) as f64 + k as f64);
            }
            x.push(k as f64 / (knots - 1) as f64);
        }
    }
    let ridge = 1e-3;
    let a = Attractor::fit(&[&x], dim, &AttractorConfig { knots, ridge }).unwrap();
    let rows: Vec<&[f64]> = x.chunks_exact(dim + 1).collect();
    let all = DMatrix::from_fn(rows.len(), dim, |r, c| rows[r][c]);
    let centred = &all - DMatrix::from_fn(rows.len(), dim, |_, c| all.column(c).mean());
    let spread = centred.norm_squared() / (rows.len() * dim) as f64;
    for k in 0..knots {
        let mine: Vec<&[f64]> = rows.iter().copied().filter(|r| r[dim] == k as f64 / 3.0).collect();
        let n = mine.len() as f64;
        for i in 0..dim {
            let mi = mine.iter().map(|r| r[i]).sum::<f64>() / n;
            assert!((a.frames[0].mean[k * dim + i] - mi).abs() < 1e-12);
            for j in 0..dim {
                let mj = mine.iter().map(|r| r[j]).sum::<f64>() / n;
                let mut c = mine.iter().map(|r| (r[i] - mi) * (r[j] - mj)).sum::<f64>() / n;
                if i == j {
                    c += ridge * spread;
                }
                let got = a.frames[0].cov[(k * dim + i) * dim + j];
                assert!(
                    (got - c).abs() < 1e-12 * (1.0 + c.abs()),
                    "knot {k} ({i},{j}): {got} vs {c}"
                );
            }
        }
        assert!(a.frames[0].informative[k]);
    }
}

#[test]
fn target_moves_with_the_frames() {
    // Moving every frame by one rigid motion moves the target by it: a moving object carries
    // the target along.
    let a = random_attractor(3, 3, 6, 5);
    let poses = random_frames(3, 3, 8);
    let motion = Pose {
        translation: Vector3::new(0.4, -1.2, 2.0),
        rotation: UnitQuaternion::from_euler_angles(0.3, -0.7, 1.9),
    };
    let moved: Vec<Pose> = poses
        .iter()
        .map(|p| Pose {
            translation: motion.point_to_world(&p.translation),
            rotation: motion.rotation * p.rotation,
        })
        .collect();
    let rel = [0.5, 0.3, 0.2];
    for phi in [0.0, 0.33, 0.8] {
        let before = a.target(&poses, phi, &rel, 0.0).unwrap().unwrap();
        let after = a.target(&moved, phi, &rel, 0.0).unwrap().unwrap();
        assert!((motion.point_to_world(&before) - after).norm() < 1e-9, "phi {phi}");
    }
}

#[test]
fn malformed_attractors_are_refused_with_the_reason() {
    let model = random_model(2, 2, 20, 400, 3);
    assert!(model.attractor.is_some(), "random models carry an attractor");
    let with = |f: &dyn Fn(&mut Attractor)| {
        let mut m = model.clone();
        f(m.attractor.as_mut().unwrap());
        m
    };
    let nan = with(&|a| a.frames[1].mean[3] = f64::NAN);
    assert!(nan.validate().unwrap_err().to_string().contains("not finite"));
    assert!(Policy::new(&nan).unwrap_err().to_string().contains("attractor"));
    let singular = with(&|a| {
        let k = a.frames[0].informative.iter().position(|i| *i).unwrap();
        a.frames[0].cov[k * 4..k * 4 + 4].copy_from_slice(&[1.0, 2.0, 2.0, 1.0]);
    });
    assert!(singular.validate().unwrap_err().to_string().contains("positive definite"));
    let short = with(&|a| {
        a.frames[0].cov.pop();
    });
    assert!(short.validate().unwrap_err().to_string().contains("covariance entries"));
    // The attractor's gains are step gains now: the model's one validator checks them.
    for (what, bad) in [("gains.pull", -1.0), ("gains.relevance_floor", 1.5)] {
        let mut m = model.clone();
        match what {
            "gains.pull" => m.gains.pull = bad,
            _ => m.gains.relevance_floor = bad,
        }
        let e = Policy::new(&m).unwrap_err().to_string();
        assert!(e.contains(what), "{e}");
    }
    for bad in [-0.1, 1.5, f64::NAN] {
        let mut m = model.clone();
        m.gains.feedforward = bad;
        let e = Policy::new(&m).unwrap_err().to_string();
        assert!(e.contains("gains.feedforward") && e.contains("0..=1"), "{e}");
        let mut config = TrainConfig::default();
        config.gains.feedforward = bad;
        let set = generate(Task::TwoFrame, 2, 0, 1).unwrap();
        let e = train(&set.train, &set.frame_names, &config).unwrap_err().to_string();
        assert!(e.contains("gains.feedforward"), "{e}");
    }
    let frames = with(&|a| {
        a.frames.pop();
    });
    assert!(frames.validate().unwrap_err().to_string().contains("1 frames"));
    // A 3D attractor in a 2D model: refused by the file check and the policy alike.
    let dim3 = random_model(3, 2, 20, 400, 3).attractor.unwrap();
    let mut mixed = model.clone();
    mixed.attractor = Some(dim3);
    assert!(mixed.validate().unwrap_err().to_string().contains("attractor is 3D, the model 2D"));
    assert!(Policy::new(&mixed).unwrap_err().to_string().contains("attractor is 3D"));
    let a = model.attractor.as_ref().unwrap();
    let poses = random_frames(2, 2, 3);
    assert!(a.target(&poses, 0.5, &[1.0], 0.0).unwrap_err().to_string().contains("relevance"));
    assert!(a.target(&poses, f64::NAN, &[0.5, 0.5], 0.0).is_err());
    // Without a floor a frame with no relevance says nothing: the target is the other frame's
    // knot mean (the floor is checked on random Gaussians in the first test).
    let alone = a.target(&poses, 0.0, &[0.0, 1.0], 0.0).unwrap().unwrap();
    let k = &a.frames[1];
    let local = Vector3::new(k.mean[0], k.mean[1], 0.0);
    assert!((alone - poses[1].point_to_world(&local)).norm() < 1e-9);
    let bad_fit = Attractor::fit(&[&[0.0, 1.0, f64::INFINITY]], 2, &AttractorConfig::default());
    assert_eq!(bad_fit.unwrap_err(), AttractorError::NonFinite("a training input"));
    // It survives a model file.
    let back = Model::from_json(&model.to_json(), std::path::Path::new("m.json")).unwrap();
    assert_eq!(back, model);
}

#[test]
fn the_step_is_the_gps_step_turned_by_the_targets_motion_plus_the_pull() {
    // d + f (m - (m.d / d.d) d) + gain (x*(phi) - x), m = x*(phi') - x*(phi): the target's
    // motion across the GPs' step d (it neither speeds d up nor slows it down), with d and
    // phi' from the same model without an attractor (the attractor changes neither the
    // blended local GPs' displacement, the relevance weights nor the progress) and x* from
    // `Attractor::target` (itself checked against an independent product of Gaussians above).
    for (dim, seed) in [(2, 31), (3, 32)] {
        let model = random_model(dim, 3, 30, 600, seed);
        let a = model.attractor.clone().unwrap();
        let g = model.gains;
        assert!(g.feedforward > 0.0 && g.pull > 0.0, "the default attractor has both");
        let mut off = model.clone();
        off.attractor = None;
        let (with, without) = (Policy::new(&model).unwrap(), Policy::new(&off).unwrap());
        let (mut ws, mut out, mut out_off) = (with.workspace(), with.output(), without.output());
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let frames = random_frames(dim, 3, seed);
        let mut checked = 0;
        for _ in 0..40 {
            let mut position = Vector3::from_fn(|_, _| rng.random_range(-2.0..2.0));
            if dim == 2 {
                position.z = 0.0;
            }
            let input = StepInput { position, frames: &frames, phi: rng.random_range(0.0..1.0) };
            with.step(&mut ws, &input, &mut out).unwrap();
            without.step(&mut ws, &input, &mut out_off).unwrap();
            assert_eq!((out.phi(), out.alpha()), (out_off.phi(), out_off.alpha()));
            let alpha = out.alpha().to_vec();
            let now = a.target(&frames, input.phi, &alpha, g.relevance_floor).unwrap();
            let next = a.target(&frames, out.phi(), &alpha, g.relevance_floor).unwrap();
            let (Some(now), Some(next)) = (now, next) else { continue };
            let (d, m) = (out_off.displacement(), next - now);
            let turn = g.feedforward * (m - (m.dot(&d) / d.dot(&d)) * d);
            assert!(turn.dot(&d).abs() < 1e-9 * (1.0 + turn.norm() * d.norm()));
            let expected = d + turn + g.pull * (now - position);
            let scale = 1.0 + expected.norm();
            for i in 0..dim {
                let (got, want) = (out.displacement()[i], expected[i]);
                assert!((got - want).abs() < 1e-9 * scale, "axis {i}: {got} vs {want}");
            }
            checked += 1;
        }
        assert!(checked >= 30, "only {checked} steps had a target");
    }
}

#[test]
fn an_attractor_without_gain_or_feedforward_changes_nothing() {
    let model = random_model(3, 2, 30, 600, 12);
    let mut off = model.clone();
    off.attractor = None;
    let with = |pull: f64, feedforward: f64| {
        let mut m = model.clone();
        (m.gains.pull, m.gains.feedforward) = (pull, feedforward);
        m
    };
    let frames = random_frames(3, 2, 12);
    let start = Vector3::new(0.1, 0.2, 0.3);
    let path = |m: &Model| rollout(m, &start, &frames, &RolloutOptions::default()).unwrap();
    let a = path(&off);
    assert_eq!(a.positions, path(&with(0.0, 0.0)).positions);
    assert_ne!(a.positions, path(&with(0.07, 0.0)).positions, "a non-zero gain pulls");
    assert_ne!(a.positions, path(&with(0.0, 0.2)).positions, "a feedforward steers");
}

#[test]
fn the_attractor_brings_rollouts_to_the_via_points() {
    // Three-frame task (seed 7, the tests' seed): the first two goals are via-points that the
    // blended local policies tend to pass at a distance. Mean distance to them over the
    // held-out configurations, with and without the attractor.
    let set = generate(Task::ThreeFrame, 10, 20, 7).unwrap();
    let via = |config: &TrainConfig| {
        let (model, _) = train(&set.train, &set.frame_names, config).unwrap();
        let mut total = 0.0;
        for d in &set.test {
            let path = rollout(&model, &d.positions()[0], d.frames(), &RolloutOptions::default())
                .unwrap()
                .positions;
            let o = score(&set, d, &path);
            total += o.goal_distances[0] + o.goal_distances[1];
        }
        total / set.test.len() as f64
    };
    let with = via(&TrainConfig::default());
    let without = via(&TrainConfig { attractor: None, ..TrainConfig::default() });
    eprintln!("via-point distance with {with:.3}, without {without:.3}");
    assert!(with < 0.7 * without, "via-point distance with {with:.3}, without {without:.3}");
}

#[test]
fn the_feedforward_brings_held_out_rollouts_closer_to_the_demonstrated_shape() {
    // Two-frame task (seed 7, the tests' seed): mean Frechet distance of the held-out
    // rollouts to their demonstrations, default attractor against the pull alone (measured
    // with confidence blending on, the default: 3.97 vs 4.08; 4.50 vs 4.60 without it). Every
    // goal must still be reached.
    let set = generate(Task::TwoFrame, 10, 20, 7).unwrap();
    let shape = |feedforward: f64| {
        let mut config = TrainConfig::default();
        config.gains.feedforward = feedforward;
        let (model, _) = train(&set.train, &set.frame_names, &config).unwrap();
        let (mut frechet, mut reached) = (0.0, 0);
        for d in &set.test {
            let path = rollout(&model, &d.positions()[0], d.frames(), &RolloutOptions::default())
                .unwrap()
                .positions;
            let o = score(&set, d, &path);
            frechet += o.frechet;
            reached += usize::from(o.success);
        }
        (frechet / set.test.len() as f64, reached)
    };
    let default = TrainConfig::default().gains.feedforward;
    let ((with, reached_with), (without, reached_without)) = (shape(default), shape(0.0));
    eprintln!(
        "Frechet with {with:.3} ({reached_with} reached), without {without:.3} ({reached_without})"
    );
    assert_eq!(reached_with, set.test.len());
    assert!(with < without, "Frechet with {with:.3}, without {without:.3}");
}
