//! Sparse GP: bound gradients, agreement with the exact GP, prediction gradients, fitting.

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tpgp_core::gp::{
    GpError, Hyperparameters, SparseGp, SparseGpConfig, collapsed_bound, pack_params,
};

fn random_problem(n: usize, d: usize, p: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let x: Vec<f64> = (0..n * d).map(|_| rng.random_range(-1.5..1.5)).collect();
    let y: Vec<f64> = (0..n)
        .flat_map(|i| {
            let r = &x[i * d..(i + 1) * d];
            (0..p).map(move |k| (r[0] * (k as f64 + 1.0)).sin() + 0.5 * r[d - 1] * r[1])
        })
        .map(|v| v + 0.05 * rng.random_range(-1.0..1.0))
        .collect();
    (x, y)
}

fn hyper(d: usize) -> Hyperparameters {
    Hyperparameters {
        signal_var: 1.3,
        lengthscales: (0..d).map(|k| 0.7 + 0.3 * k as f64).collect(),
        noise_var: 0.04,
    }
}

fn se(a: &[f64], b: &[f64], h: &Hyperparameters) -> f64 {
    let r2: f64 =
        a.iter().zip(b).zip(&h.lengthscales).map(|((u, v), l)| ((u - v) / l).powi(2)).sum();
    h.signal_var * (-0.5 * r2).exp()
}

fn check_gradient(params: &[f64], f: impl Fn(&[f64]) -> (f64, Vec<f64>)) {
    let (_, g) = f(params);
    assert_eq!(g.len(), params.len());
    for i in 0..params.len() {
        let h = 1e-5 * (1.0 + params[i].abs());
        let mut pp = params.to_vec();
        pp[i] += h;
        let fp = f(&pp).0;
        pp[i] -= 2.0 * h;
        let fm = f(&pp).0;
        let fd = (fp - fm) / (2.0 * h);
        let rel = (g[i] - fd).abs() / g[i].abs().max(fd.abs()).max(1e-2);
        assert!(rel < 1e-5, "param {i}: analytic {} vs finite difference {fd} (rel {rel:e})", g[i]);
    }
}

#[test]
fn bound_gradient_matches_finite_differences() {
    let (n, d, p, m) = (30, 3, 2, 8);
    let (x, y) = random_problem(n, d, p, 1);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let z: Vec<f64> = (0..m * d).map(|_| rng.random_range(-1.5..1.5)).collect();
    let params = pack_params(&hyper(d), Some(&z)).unwrap();
    check_gradient(&params, |th| collapsed_bound(&x, &y, d, p, th, None, 1e-6).unwrap());
    // The same with Z fixed (not a parameter).
    let params = pack_params(&hyper(d), None).unwrap();
    check_gradient(&params, |th| collapsed_bound(&x, &y, d, p, th, Some(&z), 1e-6).unwrap());
}

#[test]
fn bound_gradient_near_the_noise_floor() {
    // Small noise makes B ill-conditioned; the gradient must hold there too.
    let (n, d, p, m) = (25, 3, 2, 6);
    let (x, y) = random_problem(n, d, p, 7);
    let z: Vec<f64> = x[..m * d].iter().map(|v| v + 0.1).collect();
    let mut h = hyper(d);
    h.noise_var = 1e-4;
    let params = pack_params(&h, Some(&z)).unwrap();
    check_gradient(&params, |th| collapsed_bound(&x, &y, d, p, th, None, 1e-6).unwrap());
}

#[test]
fn inducing_at_the_data_reproduces_the_exact_gp() {
    let (n, d, p) = (20, 3, 2);
    let (x, y) = random_problem(n, d, p, 3);
    let h = hyper(d);
    let gp = SparseGp::with_hyperparameters(&x, &y, d, p, &h, &x, 0.0).unwrap();
    assert_eq!(gp.jitter, 0.0, "the exact comparison needs K(Z,Z) without jitter");
    let scale = gp.output_scale;

    // Exact GP on normalised outputs (eqs. 2-3), nalgebra.
    let row = |i: usize| &x[i * d..(i + 1) * d];
    let kmat = DMatrix::from_fn(n, n, |i, j| se(row(i), row(j), &h));
    let ky = &kmat + DMatrix::identity(n, n) * h.noise_var;
    let chol = ky.clone().cholesky().unwrap();
    let yn = DMatrix::from_fn(n, p, |i, k| y[i * p + k] / scale);
    let alpha = chol.solve(&yn);

    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for t in 0..10 {
        let xs: Vec<f64> = if t < 3 {
            row(t).to_vec()
        } else {
            (0..d).map(|_| rng.random_range(-2.0..2.0)).collect()
        };
        let ks = DVector::from_fn(n, |i, _| se(&xs, row(i), &h));
        let mean_exact = alpha.transpose() * &ks * scale;
        let var_exact = (h.signal_var - ks.dot(&chol.solve(&ks))) * scale * scale;
        let mut mean = vec![0.0; p];
        let var = gp.predict(&xs, &mut mean);
        for k in 0..p {
            assert!(
                (mean[k] - mean_exact[k]).abs() < 1e-8,
                "mean {k} at {xs:?}: {} vs exact {}",
                mean[k],
                mean_exact[k]
            );
        }
        assert!((var - var_exact).abs() < 1e-8, "variance at {xs:?}: {var} vs exact {var_exact}");
    }

    // Bound = exact log marginal likelihood, summed over output columns.
    let log_det = 2.0 * chol.l().diagonal().iter().map(|v| v.ln()).sum::<f64>();
    let lml: f64 = (0..p)
        .map(|k| {
            let yk = yn.column(k);
            -0.5 * yk.dot(&chol.solve(&yk.into_owned()))
                - 0.5 * log_det
                - 0.5 * n as f64 * (2.0 * std::f64::consts::PI).ln()
        })
        .sum();
    let yn_flat: Vec<f64> = y.iter().map(|v| v / scale).collect();
    let params = pack_params(&h, None).unwrap();
    let (bound, _) = collapsed_bound(&x, &yn_flat, d, p, &params, Some(&x), 0.0).unwrap();
    assert!((bound - lml).abs() < 1e-8 * lml.abs().max(1.0), "bound {bound} vs exact {lml}");
    assert!((gp.bound_per_point - lml / n as f64).abs() < 1e-9 * lml.abs().max(1.0));
}

#[test]
fn sparse_bound_is_below_the_exact_marginal_likelihood() {
    let (n, d, p) = (20, 3, 2);
    let (x, y) = random_problem(n, d, p, 5);
    let h = hyper(d);
    let params = pack_params(&h, None).unwrap();
    let (full, _) = collapsed_bound(&x, &y, d, p, &params, Some(&x), 0.0).unwrap();
    let (sparse, _) = collapsed_bound(&x, &y, d, p, &params, Some(&x[..6 * d]), 0.0).unwrap();
    assert!(sparse < full, "sparse {sparse} must lie below exact {full}");
}

fn fitted() -> (SparseGp, Vec<f64>, Vec<f64>) {
    fitted_with(SparseGpConfig { inducing: 30, ..Default::default() })
}

fn fitted_with(cfg: SparseGpConfig) -> (SparseGp, Vec<f64>, Vec<f64>) {
    let n = 300;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut x = Vec::new();
    let mut y = Vec::new();
    for i in 0..n {
        let phi = i as f64 / (n - 1) as f64;
        let (x0, x1): (f64, f64) = (rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0));
        x.extend([x0, x1, phi]);
        y.extend([
            10.0 * (x0.sin() + phi) + 0.01 * rng.random_range(-1.0..1.0),
            10.0 * x1.cos() + 0.01 * rng.random_range(-1.0..1.0),
        ]);
    }
    (SparseGp::fit(&x, &y, 3, 2, &cfg).unwrap(), x, y)
}

fn check_prediction_gradient(gp: &SparseGp, seed: u64) {
    let d = gp.input_dim;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for _ in 0..20 {
        let x: Vec<f64> = (0..d).map(|_| rng.random_range(-2.0..2.0)).collect();
        let mut mean = [0.0; 2];
        let mut mean2 = [0.0; 2];
        let mut grad = vec![0.0; d];
        let var = gp.predict_with_grad(&x, &mut mean, &mut grad);
        assert_eq!(var, gp.predict(&x, &mut mean2));
        assert_eq!(mean, mean2);
        for k in 0..d {
            let h = 1e-4;
            let mut xp = x.clone();
            xp[k] += h;
            let mut mp = [0.0; 2];
            let vp = gp.predict(&xp, &mut mp);
            xp[k] -= 2.0 * h;
            let mut mm = [0.0; 2];
            let vm = gp.predict(&xp, &mut mm);
            let fd = (vp - vm) / (2.0 * h);
            assert!(
                (grad[k] - fd).abs() < 2e-6 * fd.abs() + 1e-8,
                "d var/dx{k} at {x:?}: {} vs fd {fd}",
                grad[k]
            );
        }
    }
}

#[test]
fn predict_with_grad_matches_finite_differences() {
    // Moderate hyperparameters keep Q well conditioned, so finite differences are accurate.
    let (x, y) = random_problem(200, 3, 2, 31);
    let h = hyper(3);
    let gp = SparseGp::with_hyperparameters(&x, &y, 3, 2, &h, &x[..15 * 3], 1e-6).unwrap();
    check_prediction_gradient(&gp, 32);
    // More inducing points than one prediction block: exercises the blocked path. Short
    // lengthscales keep K(Z,Z) well conditioned with 150 points in the cube.
    let short = Hyperparameters { lengthscales: vec![0.3, 0.35, 0.4], ..h };
    let gp = SparseGp::with_hyperparameters(&x, &y, 3, 2, &short, &x[..150 * 3], 1e-6).unwrap();
    assert_eq!(gp.num_inducing(), 150);
    check_prediction_gradient(&gp, 33);
}

#[test]
fn blocked_prediction_matches_dense_formula() {
    let (x, y) = random_problem(200, 3, 2, 41);
    let h = hyper(3);
    let gp = SparseGp::with_hyperparameters(&x, &y, 3, 2, &h, &x[..150 * 3], 1e-6).unwrap();
    let m = gp.num_inducing();
    let xs = [0.3, -0.2, 0.9];
    let k: Vec<f64> = gp.inducing.chunks(3).map(|z| se(&xs, z, &h)).collect();
    let mut quad = 0.0;
    for i in 0..m {
        for j in 0..m {
            quad += k[i] * gp.var_matrix[i * m + j] * k[j];
        }
    }
    let s2 = gp.output_scale.powi(2);
    let mut mean = [0.0; 2];
    let var = gp.predict(&xs, &mut mean);
    assert!((var - s2 * (h.signal_var - quad)).abs() < 1e-9 * s2);
    for (p, mp) in mean.iter().enumerate() {
        let mu: f64 = (0..m).map(|j| k[j] * gp.weights[j * 2 + p]).sum::<f64>() * gp.output_scale;
        assert!((mp - mu).abs() < 1e-9 * (1.0 + mu.abs()));
    }
}

#[test]
fn variance_gradient_points_away_from_data() {
    // Variance grows with distance from the data: moving out along the gradient raises it.
    let (gp, _, _) = fitted();
    let x = [3.0, 0.0, 0.5];
    let mut mean = [0.0; 2];
    let mut grad = [0.0; 3];
    let var = gp.predict_with_grad(&x, &mut mean, &mut grad);
    assert!(grad[0] > 0.0, "gradient {grad:?} should point to +x0 (away from the data)");
    let xs = [x[0] + 0.05 * grad[0].signum(), x[1], x[2]];
    assert!(gp.predict(&xs, &mut mean) > var);
}

fn test_rmse(gp: &SparseGp) -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let mut se = 0.0;
    let mut count = 0.0;
    let mut mean = [0.0; 2];
    for _ in 0..200 {
        let (x0, x1, phi): (f64, f64, f64) =
            (rng.random_range(-1.8..1.8), rng.random_range(-1.8..1.8), rng.random());
        let truth = [10.0 * (x0.sin() + phi), 10.0 * x1.cos()];
        let var = gp.predict(&[x0, x1, phi], &mut mean);
        assert!((0.0..1.0).contains(&var), "variance {var} inside the data");
        se += (mean[0] - truth[0]).powi(2) + (mean[1] - truth[1]).powi(2);
        count += 2.0;
    }
    (se / count).sqrt()
}

#[test]
fn fit_recovers_a_smooth_function() {
    let (gp, x, y) = fitted();
    let rmse = test_rmse(&gp);
    assert!(rmse < 0.1, "test RMSE {rmse} on outputs of size ~10");
    assert!(gp.noise_var < 1e-3, "noise {} (normalised) for nearly noise-free data", gp.noise_var);

    // Refit on the same data reproduces the fitted model.
    let re = gp.refit(&x, &y).unwrap();
    for (a, b) in re.weights.iter().zip(&gp.weights) {
        assert!((a - b).abs() < 1e-9 * (1.0 + b.abs()), "{a} vs {b}");
    }
    let q = [0.3, -0.4, 0.6];
    let (mut m1, mut m2) = ([0.0; 2], [0.0; 2]);
    let (v1, v2) = (gp.predict(&q, &mut m1), re.predict(&q, &mut m2));
    assert!((v1 - v2).abs() < 1e-10 && (m1[0] - m2[0]).abs() < 1e-9);

    // Refit on half the data changes the predictive but keeps the kernel.
    let half = re.refit(&x[..450], &y[..300]).unwrap();
    assert_eq!(half.lengthscales, gp.lengthscales);
    assert_ne!(half.weights, gp.weights);

    // Deterministic for a seed.
    let (again, _, _) = fitted();
    assert_eq!(again, gp);
}

#[test]
fn subset_stage_fits_as_well() {
    // 300 points > 2 x 100: most iterations run on 100 points, the rest on all 300.
    let cfg = SparseGpConfig { inducing: 30, optimise_subset: 100, ..Default::default() };
    let (gp, _, _) = fitted_with(cfg.clone());
    let rmse = test_rmse(&gp);
    assert!(rmse < 0.1, "test RMSE {rmse} on outputs of size ~10");
    let (full, _, _) = fitted();
    assert_ne!(gp, full, "the subset stage should have run");
    assert_eq!(fitted_with(cfg).0, gp, "deterministic for a seed");
}

#[test]
fn fixed_inducing_stays_put_and_different_seeds_differ() {
    let (x, y) = random_problem(80, 3, 2, 21);
    let cfg =
        SparseGpConfig { inducing: 10, learn_inducing: false, max_iter: 30, ..Default::default() };
    let a = SparseGp::fit(&x, &y, 3, 2, &cfg).unwrap();
    // Every inducing input is a training input when Z is not learned.
    for z in a.inducing.chunks(3) {
        assert!(x.chunks(3).any(|r| r == z), "{z:?} is not a training input");
    }
    let b = SparseGp::fit(&x, &y, 3, 2, &SparseGpConfig { seed: 1, ..cfg }).unwrap();
    assert_ne!(a.inducing, b.inducing);
}

#[test]
fn bad_input_is_an_error() {
    let cfg = SparseGpConfig::default();
    let x = [0.0, 0.1, 0.5, 0.2, 1.0, 0.3];
    let y = [1.0, 2.0, 3.0];
    assert!(SparseGp::fit(&x, &y, 2, 1, &cfg).is_ok());
    assert!(matches!(SparseGp::fit(&[], &[], 2, 1, &cfg), Err(GpError::TooFewPoints { n: 0, .. })));
    assert!(matches!(
        SparseGp::fit(&x[..5], &y, 2, 1, &cfg),
        Err(GpError::BadLength { name: "x", .. })
    ));
    assert!(matches!(
        SparseGp::fit(&x, &y[..2], 2, 1, &cfg),
        Err(GpError::BadLength { name: "y", .. })
    ));
    let mut xn = x;
    xn[3] = f64::NAN;
    assert!(matches!(
        SparseGp::fit(&xn, &y, 2, 1, &cfg),
        Err(GpError::NonFinite { name: "x", index: 3, .. })
    ));
    let yn = [1.0, f64::INFINITY, 3.0];
    assert!(matches!(
        SparseGp::fit(&x, &yn, 2, 1, &cfg),
        Err(GpError::NonFinite { name: "y", index: 1, .. })
    ));
    assert!(matches!(SparseGp::fit(&x, &y, 0, 1, &cfg), Err(GpError::ZeroDimension { .. })));
    let zero = SparseGpConfig { inducing: 0, ..Default::default() };
    assert!(matches!(
        SparseGp::fit(&x, &y, 2, 1, &zero),
        Err(GpError::InvalidParameter { name: "inducing", .. })
    ));

    let gp = SparseGp::fit(&x, &y, 2, 1, &cfg).unwrap();
    assert!(matches!(gp.refit(&x, &y[..1]), Err(GpError::BadLength { .. })));
    let mut mean = [0.0];
    assert!(gp.predict(&[0.0], &mut mean).is_nan());
    let mut grad = [0.0; 3];
    assert!(gp.predict_with_grad(&[0.0, 0.0], &mut mean, &mut grad).is_nan());
    assert!(gp.predict(&[0.0, 0.5], &mut mean).is_finite());
}

#[test]
fn duplicated_inputs_fit() {
    // Many copies of few points: Z is capped at the distinct inputs, Kuu stays factorable.
    let x: Vec<f64> = (0..60).flat_map(|i| [(i % 3) as f64, 0.5]).collect();
    let y: Vec<f64> = (0..60).map(|i| (i % 3) as f64).collect();
    let gp = SparseGp::fit(&x, &y, 2, 1, &SparseGpConfig::default()).unwrap();
    assert_eq!(gp.num_inducing(), 3);
    let mut mean = [0.0];
    gp.predict(&[2.0, 0.5], &mut mean);
    assert!((mean[0] - 2.0).abs() < 0.05, "{mean:?}");
}

#[test]
fn zero_outputs_keep_the_initial_kernel() {
    let x: Vec<f64> =
        (0..100).flat_map(|i| [i as f64 / 10.0, (i % 7) as f64, i as f64 / 99.0]).collect();
    let gp = SparseGp::fit(&x, &[0.0; 200], 3, 2, &SparseGpConfig::default()).unwrap();
    assert_eq!(gp.signal_var, 1.0);
    assert!(gp.weights.iter().all(|w| *w == 0.0));
    let mut mean = [1.0; 2];
    let var = gp.predict(&[5.0, 3.0, 0.5], &mut mean);
    assert_eq!(mean, [0.0, 0.0]);
    assert!(var > 0.0 && var < 1.0, "{var}");
}

/// Honest cross-fitting's refit (issue 17): inducing inputs chosen on the refit data only, and
/// the hyperparameters re-optimised there from the full fit's, where the plain refit keeps both.
#[test]
fn warm_refit_leaves_the_other_data_out_of_inducing_inputs_and_hyperparameters() {
    // 1D: a slow function on [0, 1] and a fast one on [4, 5]; the fold left out is [4, 5].
    let xs: Vec<f64> = (0..120).map(|i| i as f64 / 119.0).collect();
    let mut x: Vec<f64> = xs.clone();
    x.extend(xs.iter().map(|v| v + 4.0));
    let y: Vec<f64> = x.iter().map(|&v| if v < 2.0 { v.sin() } else { (12.0 * v).sin() }).collect();
    let cfg = SparseGpConfig { inducing: 16, ..Default::default() };
    let full = SparseGp::fit(&x, &y, 1, 1, &cfg).unwrap();
    assert!(full.inducing.iter().any(|&z| z > 3.0), "the full fit covers both parts");
    let (xa, ya) = (&x[..120], &y[..120]);
    let plain = full.refit(xa, ya).unwrap();
    assert_eq!(plain.inducing, full.inducing);
    assert_eq!(plain.lengthscales, full.lengthscales);
    let warm = full.refit_warm(xa, ya, &SparseGpConfig { max_iter: 40, ..cfg.clone() }).unwrap();
    // No inducing input where only the left-out data lie (the optimiser moves them freely,
    // a little past [0, 1], but none towards [4, 5], where the full fit's are).
    assert!(warm.inducing.iter().all(|&z| z < 3.0), "{:?}", warm.inducing);
    // The slow part alone has a longer lengthscale; the warm refit finds about the one a cold
    // fit on that part finds.
    let cold = SparseGp::fit(xa, ya, 1, 1, &cfg).unwrap();
    let (lw, lc, lf) = (warm.lengthscales[0], cold.lengthscales[0], full.lengthscales[0]);
    assert!(lf < 0.5 * lc, "full {lf} vs part {lc}");
    assert!((lw / lc).ln().abs() < (lf / lc).ln().abs() / 2.0, "warm {lw} cold {lc} full {lf}");
    assert!(
        warm.bound_per_point >= cold.bound_per_point - 0.05,
        "{} vs {}",
        warm.bound_per_point,
        cold.bound_per_point
    );
}

/// The stored variance matrix stays positive semi-definite where K(Z,Z) is nearly singular
/// (inducing inputs 1e-6 apart): computed as L^-T (I - B^-1) L^-1, the lowest eigenvalue of this
/// one was -6.6 times its largest entry (measured), letting predicted variances exceed the
/// prior; built as G G^T it is -4e-16 of it.
#[test]
fn variance_matrix_is_positive_semi_definite_with_nearly_coincident_inducing_inputs() {
    let (n, d, p) = (60, 2, 1);
    let (x, y) = random_problem(n, d, p, 7);
    let h = Hyperparameters { lengthscales: vec![3.0; d], ..hyper(d) };
    // 20 pairs of inducing inputs 1e-6 apart, at data points.
    let z: Vec<f64> = (0..40)
        .flat_map(|i| {
            let base = [x[(i / 2) * d], x[(i / 2) * d + 1]];
            [base[0] + 1e-6 * (i % 2) as f64, base[1]]
        })
        .collect();
    let gp = SparseGp::with_hyperparameters(&x, &y, d, p, &h, &z, 1e-10).unwrap();
    let m = gp.num_inducing();
    let q = DMatrix::from_row_slice(m, m, &gp.var_matrix);
    let largest = gp.var_matrix.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let lowest = q.symmetric_eigenvalues().min();
    assert!(lowest >= -1e-12 * largest, "eigenvalue {lowest:e}, largest entry {largest:e}");
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let prior = h.signal_var * gp.output_scale * gp.output_scale;
    for _ in 0..50 {
        let xs: Vec<f64> = (0..d).map(|_| rng.random_range(-2.0..2.0)).collect();
        let var = gp.predict(&xs, &mut [0.0]);
        assert!(var <= prior * (1.0 + 1e-9), "variance {var} above the prior {prior}");
    }
}

/// With no iterations and every inducing input kept, a warm fit is the optimal q(u) for the
/// old hyperparameters and inducing inputs on the new data: `with_hyperparameters`.
#[test]
fn warm_fit_without_iterations_is_the_posterior_at_the_old_parameters() {
    let (old, _, _) = fitted();
    let (x, y) = random_problem(70, 3, 2, 9);
    let cfg = SparseGpConfig { max_iter: 0, inducing: 30, ..SparseGpConfig::default() };
    let warm = old.fit_warm(&x, &y, &cfg, 0).unwrap();
    let direct = SparseGp::with_hyperparameters(
        &x,
        &y,
        3,
        2,
        &old.hyperparameters(),
        &old.inducing,
        old.jitter,
    )
    .unwrap();
    assert_eq!(warm.inducing, old.inducing);
    assert_eq!(warm.hyperparameters(), old.hyperparameters());
    for (a, b) in warm.weights.iter().zip(&direct.weights) {
        assert!((a - b).abs() <= 1e-9 * (1.0 + b.abs()), "{a} vs {b}");
    }
}

/// The re-placed inducing inputs go where the kept ones leave the data uncovered.
#[test]
fn warm_fit_places_new_inducing_inputs_on_the_new_data() {
    let (x, y) = random_problem(80, 2, 1, 3);
    let cfg = SparseGpConfig { inducing: 12, max_iter: 30, ..SparseGpConfig::default() };
    let old = SparseGp::fit(&x, &y, 2, 1, &cfg).unwrap();
    // The same function on data far away in the first input (x0 in 8.5..11.5).
    let (mut far, far_y) = random_problem(80, 2, 1, 4);
    far.iter_mut().step_by(2).for_each(|v| *v += 10.0);
    let (all_x, all_y) = ([x.clone(), far].concat(), [y.clone(), far_y].concat());
    let fixed = SparseGpConfig { learn_inducing: false, max_iter: 0, ..cfg };
    let warm = old.fit_warm(&all_x, &all_y, &fixed, 6).unwrap();
    assert_eq!(warm.inducing.len(), 24);
    assert_eq!(warm.inducing[..12], old.inducing[..12], "the first six are kept");
    let new_far = warm.inducing[12..].chunks(2).filter(|z| z[0] > 5.0).count();
    assert!(new_far >= 5, "{new_far} of the 6 re-placed inducing inputs on the new data");
}
