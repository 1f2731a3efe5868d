//! Tests of the TP-GMM baseline against closed forms and independent computations.

use nalgebra::{DMatrix, DVector, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tpgp_core::geometry::Pose;
use tpgp_core::metrics::{goal_distances, ordered_success};
use tpgp_core::{DemoError, Demonstration};
use tpgp_lab::baseline::gaussian::{Gaussian, ScalarGmr, gmr, product};
use tpgp_lab::baseline::lqr::{double_integrator, track};
use tpgp_lab::baseline::{BaselineError, Init, Reproduction, TpGmm, TpGmmConfig};
use tpgp_lab::synth::{Task, generate};

fn random_spd(rng: &mut ChaCha8Rng, d: usize) -> DMatrix<f64> {
    let a = DMatrix::from_fn(d, d, |_, _| rng.random_range(-1.0..1.0));
    &a * a.transpose() + DMatrix::identity(d, d) * 0.3
}

fn random_vec(rng: &mut ChaCha8Rng, d: usize, scale: f64) -> DVector<f64> {
    DVector::from_fn(d, |_, _| rng.random_range(-scale..scale))
}

/// Textbook log-density through the explicit inverse and determinant.
fn log_normal(x: &DVector<f64>, m: &DVector<f64>, s: &DMatrix<f64>) -> f64 {
    let d = x - m;
    let inv = s.clone().try_inverse().unwrap();
    let q = (d.transpose() * inv * &d)[(0, 0)];
    -0.5 * (x.len() as f64 * (2.0 * std::f64::consts::PI).ln() + s.determinant().ln() + q)
}

#[test]
fn product_matches_density_ratio() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for d in [1, 2, 3] {
        let g1 = Gaussian { mean: random_vec(&mut rng, d, 2.0), cov: random_spd(&mut rng, d) };
        let g2 = Gaussian { mean: random_vec(&mut rng, d, 2.0), cov: random_spd(&mut rng, d) };
        let p = product(&[g1.clone(), g2.clone()]).unwrap();
        // N(x; m1, S1) N(x; m2, S2) / N(x; m, S) does not depend on x.
        let ratio = |x: &DVector<f64>| {
            log_normal(x, &g1.mean, &g1.cov) + log_normal(x, &g2.mean, &g2.cov)
                - log_normal(x, &p.mean, &p.cov)
        };
        let r0 = ratio(&DVector::zeros(d));
        for _ in 0..20 {
            let x = random_vec(&mut rng, d, 5.0);
            assert!((ratio(&x) - r0).abs() < 1e-9, "d = {d}: {} vs {r0}", ratio(&x));
        }
        // And the known constant: the ratio is N(m1; m2, S1 + S2).
        let c = log_normal(&g1.mean, &g2.mean, &(&g1.cov + &g2.cov));
        assert!((r0 - c).abs() < 1e-9);
    }
}

#[test]
fn product_of_two_1d_gaussians_closed_form() {
    let a = Gaussian { mean: DVector::from_vec(vec![-2.0]), cov: DMatrix::from_element(1, 1, 0.5) };
    let b = Gaussian { mean: DVector::from_vec(vec![4.0]), cov: DMatrix::from_element(1, 1, 2.0) };
    let p = product(&[a, b]).unwrap();
    // m = (m1 s2 + m2 s1) / (s1 + s2), s = s1 s2 / (s1 + s2).
    assert!((p.mean[0] - (-2.0 * 2.0 + 4.0 * 0.5) / 2.5).abs() < 1e-14);
    assert!((p.cov[(0, 0)] - 1.0 / 2.5).abs() < 1e-14);
}

#[test]
fn gmr_with_one_component_is_the_gaussian_conditional() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let g = Gaussian { mean: random_vec(&mut rng, 5, 1.0), cov: random_spd(&mut rng, 5) };
    let t = DVector::from_vec(vec![0.37]);
    let (c, h) = gmr(&[1.0], std::slice::from_ref(&g), &t).unwrap();
    assert_eq!(h, vec![1.0]);
    // Precision form: the conditional precision is Lambda_oo and the mean
    // m_o - Lambda_oo^-1 Lambda_oi (t - m_i).
    let lambda = g.cov.clone().try_inverse().unwrap();
    let l_oo = lambda.view((1, 1), (4, 4)).into_owned();
    let l_oi = lambda.view((1, 0), (4, 1)).into_owned();
    let cov = l_oo.clone().try_inverse().unwrap();
    let mean = g.mean.rows(1, 4) - &cov * l_oi * (t[0] - g.mean[0]);
    assert!((c.mean - mean).amax() < 1e-10);
    assert!((c.cov - cov).amax() < 1e-10);
}

#[test]
fn gmr_mixes_by_input_likelihood() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let gs: Vec<Gaussian> = (0..3)
        .map(|_| Gaussian { mean: random_vec(&mut rng, 3, 1.0), cov: random_spd(&mut rng, 3) })
        .collect();
    let priors = [0.2, 0.5, 0.3];
    let t = 0.4;
    let (mix, h) = gmr(&priors, &gs, &DVector::from_vec(vec![t])).unwrap();
    let w: Vec<f64> = gs
        .iter()
        .zip(priors)
        .map(|(g, p)| {
            let s = g.cov[(0, 0)];
            p * (-(t - g.mean[0]).powi(2) / (2.0 * s)).exp()
                / (2.0 * std::f64::consts::PI * s).sqrt()
        })
        .collect();
    let total: f64 = w.iter().sum();
    let mut mean = DVector::zeros(2);
    for (k, g) in gs.iter().enumerate() {
        assert!((h[k] - w[k] / total).abs() < 1e-12);
        let cond = g.condition(&DVector::from_vec(vec![t])).unwrap();
        mean += cond.mean * (w[k] / total);
    }
    assert!((mix.mean - mean).amax() < 1e-12);
}

/// The prepared scalar-input GMR (the receding-horizon TP-GMM's reference) gives what the general
/// one does at every input, including inputs far outside the components where the weights come
/// from the log-sum-exp, and a zero prior drops its component in both.
#[test]
fn scalar_gmr_equals_gmr_at_every_input() {
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    for d in [2, 3, 4] {
        let gs: Vec<Gaussian> = (0..4)
            .map(|_| Gaussian { mean: random_vec(&mut rng, d, 1.0), cov: random_spd(&mut rng, d) })
            .collect();
        let priors = [0.1, 0.4, 0.0, 0.5];
        let prepared = ScalarGmr::new(&priors, &gs).unwrap();
        for t in [-30.0, -1.0, -0.25, 0.0, 0.3, 0.9, 2.0, 40.0] {
            let (want, _) = gmr(&priors, &gs, &DVector::from_vec(vec![t])).unwrap();
            let got = prepared.at(t).unwrap();
            let scale = 1.0 + want.mean.amax().max(want.cov.amax());
            assert!((&got.mean - &want.mean).amax() < 1e-10 * scale, "d {d} t {t}: mean");
            assert!((&got.cov - &want.cov).amax() < 1e-10 * scale, "d {d} t {t}: covariance");
        }
    }
    // Sizes are checked the same way.
    assert!(ScalarGmr::new(&[1.0], &[]).is_err());
    let one_d = Gaussian { mean: DVector::from_vec(vec![0.0]), cov: DMatrix::identity(1, 1) };
    assert!(ScalarGmr::new(&[1.0], &[one_d]).is_err());
}

/// Minimise the tracking cost directly: stack the states as a linear function of the controls
/// and solve the normal equations.
#[test]
fn lqr_matches_batch_least_squares() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for dim in [1, 2] {
        let n = 7;
        let (a, b) = double_integrator(dim, 0.2);
        let ns = 2 * dim;
        let q: Vec<DMatrix<f64>> = (0..n).map(|_| random_spd(&mut rng, ns)).collect();
        let r_ref: Vec<DVector<f64>> = (0..n).map(|_| random_vec(&mut rng, ns, 3.0)).collect();
        let r = random_spd(&mut rng, dim) * 0.1;
        let x0 = random_vec(&mut rng, ns, 1.0);
        let sol = track(&a, &b, &q, &r_ref, &r, &x0).unwrap();

        let nu = dim * (n - 1);
        let mut sx = DMatrix::zeros(ns * n, ns);
        let mut su = DMatrix::zeros(ns * n, nu);
        let mut ak = DMatrix::identity(ns, ns);
        for i in 0..n {
            sx.view_mut((i * ns, 0), (ns, ns)).copy_from(&ak);
            ak = &a * &ak;
            for j in 0..i {
                let mut m = b.clone();
                for _ in 0..(i - 1 - j) {
                    m = &a * m;
                }
                su.view_mut((i * ns, j * dim), (ns, dim)).copy_from(&m);
            }
        }
        let mut qb = DMatrix::zeros(ns * n, ns * n);
        let mut rb = DMatrix::zeros(nu, nu);
        let mut target = DVector::zeros(ns * n);
        for i in 0..n {
            qb.view_mut((i * ns, i * ns), (ns, ns)).copy_from(&q[i]);
            target.rows_mut(i * ns, ns).copy_from(&r_ref[i]);
        }
        for i in 0..n - 1 {
            rb.view_mut((i * dim, i * dim), (dim, dim)).copy_from(&r);
        }
        let h = su.transpose() * &qb * &su + rb;
        let g = su.transpose() * &qb * (target - &sx * &x0);
        let u = h.lu().solve(&g).unwrap();
        let x = &sx * &x0 + &su * &u;
        for i in 0..n - 1 {
            let diff = (&sol.controls[i] - u.rows(i * dim, dim)).amax();
            assert!(diff < 1e-8, "dim {dim} control {i}: {diff}");
        }
        for i in 0..n {
            let diff = (&sol.states[i] - x.rows(i * ns, ns)).amax();
            assert!(diff < 1e-8, "dim {dim} state {i}: {diff}");
        }
    }
}

/// Demonstrations with the identity as their only frame.
fn identity_demos() -> Vec<Demonstration> {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    (0..3)
        .map(|k| {
            let n = 20 + 5 * k;
            let dt = 0.05 + 0.01 * k as f64;
            let positions = (0..n)
                .map(|i| {
                    let s = i as f64 / (n - 1) as f64;
                    Vector3::new(
                        3.0 * s + rng.random_range(-0.1..0.1),
                        (2.0 * s).sin() + rng.random_range(-0.1..0.1),
                        0.0,
                    )
                })
                .collect();
            Demonstration::uniform(2, dt, positions, vec![Pose::identity()]).unwrap()
        })
        .collect()
}

#[test]
fn one_component_one_frame_is_the_regularised_sample_moments() {
    let demos = identity_demos();
    let config =
        TpGmmConfig { components: 1, reg: 1e-3, start_frame: false, ..TpGmmConfig::default() };
    let model = TpGmm::fit(&demos, &config).unwrap();
    // Independent: datapoints [t, x, v] with v by central differences per unit progress.
    let mut rows: Vec<[f64; 5]> = Vec::new();
    for d in &demos {
        let (t0, t1) = (d.times()[0], *d.times().last().unwrap());
        let t: Vec<f64> = d.times().iter().map(|s| (s - t0) / (t1 - t0)).collect();
        let p = d.positions();
        let last = p.len() - 1;
        for i in 0..=last {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(last));
            let v = (p[b] - p[a]) / (t[b] - t[a]);
            rows.push([t[i], p[i].x, p[i].y, v.x, v.y]);
        }
    }
    let n = rows.len() as f64;
    let mean: Vec<f64> = (0..5).map(|c| rows.iter().map(|r| r[c]).sum::<f64>() / n).collect();
    let cov = DMatrix::from_fn(5, 5, |i, j| {
        rows.iter().map(|r| (r[i] - mean[i]) * (r[j] - mean[j])).sum::<f64>() / n
    });
    // The regulariser: reg times the pooled variance of each coordinate kind.
    let pooled =
        [cov[(0, 0)], (cov[(1, 1)] + cov[(2, 2)]) / 2.0, (cov[(3, 3)] + cov[(4, 4)]) / 2.0];
    let kind = [0, 1, 1, 2, 2];
    let g = model.frame_gaussian(0, 0).unwrap();
    for i in 0..5 {
        assert!((g.mean[i] - mean[i]).abs() < 1e-10, "mean {i}");
        for j in 0..5 {
            let expect = cov[(i, j)] + if i == j { 1e-3 * pooled[kind[i]] } else { 0.0 };
            assert!((g.cov[(i, j)] - expect).abs() < 1e-9 * (1.0 + expect.abs()), "cov {i},{j}");
        }
    }
    assert_eq!(model.priors(), &[1.0]);
}

#[test]
fn em_objective_never_decreases_and_fit_is_deterministic() {
    let set = generate(Task::TwoFrame, 10, 0, 1).unwrap();
    for init in [Init::TimeBins, Init::KMeans] {
        let config = TpGmmConfig {
            components: 6,
            init,
            seed: 4,
            tol: 0.0,
            max_iter: 40,
            ..TpGmmConfig::default()
        };
        let a = TpGmm::fit(&set.train, &config).unwrap();
        let obj = &a.fit_info().objective;
        assert!(obj.len() > 10);
        for w in obj.windows(2) {
            assert!(w[1] >= w[0] - 1e-9 * w[0].abs(), "{init:?}: {} then {}", w[0], w[1]);
        }
        let b = TpGmm::fit(&set.train, &config).unwrap();
        assert_eq!(a, b);
    }
}

#[test]
fn model_round_trips_through_json_and_validates() {
    let set = generate(Task::TwoFrame, 4, 0, 2).unwrap();
    let model =
        TpGmm::fit(&set.train, &TpGmmConfig { components: 4, ..TpGmmConfig::default() }).unwrap();
    let json = serde_json::to_string(&model).unwrap();
    let back: TpGmm = serde_json::from_str(&json).unwrap();
    assert_eq!(back, model);
    back.validate().unwrap();
    // A covariance with the wrong number of entries is caught.
    let broken = json.replacen("\"cov\":[", "\"cov\":[1.0,", 1);
    let bad: TpGmm = serde_json::from_str(&broken).unwrap();
    assert!(matches!(bad.validate(), Err(BaselineError::InvalidModel(_))));
    // Config defaults fill missing fields.
    let c: TpGmmConfig = serde_json::from_str("{\"components\": 5}").unwrap();
    assert_eq!(c, TpGmmConfig { components: 5, ..TpGmmConfig::default() });
}

#[test]
fn reproduction_moves_with_the_frames() {
    let set = generate(Task::TwoFrame, 10, 1, 3).unwrap();
    let start = Vector3::zeros();
    let frames = set.test[0].frames().to_vec();
    // Translating frames and start translates the reproduction (with or without a start frame).
    let shift = Vector3::new(1.5, -2.0, 0.0);
    let moved: Vec<Pose> = frames
        .iter()
        .map(|f| Pose { translation: f.translation + shift, rotation: f.rotation })
        .collect();
    for start_frame in [true, false] {
        let config = TpGmmConfig { components: 6, start_frame, ..TpGmmConfig::default() };
        let model = TpGmm::fit(&set.train, &config).unwrap();
        for method in [Reproduction::Gmr, Reproduction::Lqr] {
            let a = model.reproduce(&start, &frames, method).unwrap();
            let b = model.reproduce(&(start + shift), &moved, method).unwrap();
            assert_eq!(a.len(), model.steps());
            for (p, q) in a.iter().zip(&b) {
                assert!((p + shift - q).norm() < 1e-6, "{method:?} start_frame={start_frame}");
            }
        }
        // Without a start frame (whose axes are the world's) rotations carry over too.
        if !start_frame {
            let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.8);
            let turned: Vec<Pose> = frames
                .iter()
                .map(|f| Pose { translation: rot * f.translation, rotation: rot * f.rotation })
                .collect();
            let s = Vector3::new(0.5, 0.2, 0.0);
            let a = model.reproduce(&s, &frames, Reproduction::Lqr).unwrap();
            let b = model.reproduce(&(rot * s), &turned, Reproduction::Lqr).unwrap();
            for (p, q) in a.iter().zip(&b) {
                assert!((rot * p - q).norm() < 1e-6);
            }
        }
    }
}

#[test]
fn errors_say_what_is_wrong() {
    let set = generate(Task::TwoFrame, 3, 0, 2).unwrap();
    let config = TpGmmConfig { components: 3, ..TpGmmConfig::default() };
    assert!(matches!(
        TpGmm::fit(&set.train[..1], &config),
        Err(BaselineError::Demo(DemoError::TooFew { got: 1, min: 2 }))
    ));
    let zero = TpGmmConfig { components: 0, ..TpGmmConfig::default() };
    assert!(matches!(
        TpGmm::fit(&set.train, &zero),
        Err(BaselineError::Config { field: "components", .. })
    ));
    let nan = TpGmmConfig { reg: f64::NAN, ..TpGmmConfig::default() };
    assert!(matches!(
        TpGmm::fit(&set.train, &nan),
        Err(BaselineError::Config { field: "reg", .. })
    ));
    let model = TpGmm::fit(&set.train, &config).unwrap();
    assert_eq!((model.dim(), model.frames()), (2, 2));
    let frames = set.train[0].frames();
    let start = Vector3::zeros();
    let e = model.reproduce(&start, &frames[..1], Reproduction::Lqr).unwrap_err();
    assert!(matches!(e, BaselineError::FrameCount { expected: 2, got: 1 }));
    assert!(e.to_string().contains("2 task frames"));
    let e = model.reproduce(&Vector3::new(f64::NAN, 0.0, 0.0), frames, Reproduction::Gmr);
    assert!(matches!(e, Err(BaselineError::NonFinite { .. })));
    let e = model.reproduce(&Vector3::new(0.0, 0.0, 1.0), frames, Reproduction::Gmr);
    assert!(matches!(e, Err(BaselineError::NotPlanar(_))));
    let tilted = vec![frames[0], Pose::spatial([0.0; 3], [0.3, 0.0, 0.0, 1.0]).unwrap()];
    assert!(matches!(
        model.reproduce(&start, &tilted, Reproduction::Gmr),
        Err(BaselineError::NotPlanar(_))
    ));
    // More components than points per progress bin: a component has no data.
    let many = TpGmmConfig { components: 2000, ..TpGmmConfig::default() };
    let e = TpGmm::fit(&set.train, &many).unwrap_err();
    assert!(
        matches!(e, BaselineError::EmptyComponent { .. } | BaselineError::Config { .. }),
        "{e}"
    );
    assert!(e.to_string().contains("components"));
}

/// Measured on seed 0 with the defaults (`examples/eval_tpgmm.rs two_frame 0`): success 1.00 on
/// training and held-out configurations, mean goal distance about 0.02 for GMR and LQR. The
/// bounds are loose so that a change of tuning does not trip them, a broken model does.
#[test]
fn reproduces_training_and_held_out_configurations_of_two_frame() {
    let set = generate(Task::TwoFrame, 10, 20, 0).unwrap();
    let model = TpGmm::fit(&set.train, &TpGmmConfig::default()).unwrap();
    for method in [Reproduction::Gmr, Reproduction::Lqr] {
        for (name, demos) in [("train", &set.train), ("test", &set.test)] {
            let mut ok = 0;
            let mut dist = 0.0;
            for d in demos.iter() {
                let path = model.reproduce(&d.positions()[0], d.frames(), method).unwrap();
                let goals = set.world_goals(d.frames());
                ok += ordered_success(&path, &goals, set.tolerance) as usize;
                let gd = goal_distances(&path, &goals);
                dist += gd.iter().sum::<f64>() / (gd.len() * demos.len()) as f64;
            }
            let rate = ok as f64 / demos.len() as f64;
            assert!(rate >= 0.9, "{method:?} {name}: success {rate}");
            assert!(dist < 0.1, "{method:?} {name}: mean goal distance {dist}");
        }
    }
}
