//! The collapsed (Titsias) bound of the sparse GP, its analytic gradient and its
//! maximisation with L-BFGS.

use faer::linalg::matmul::matmul;
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::{Accum, Mat, MatRef, Par, Side};

use super::{GpError, Hyperparameters, NOISE_FLOOR, check_data, check_finite, check_positive};
use crate::optim::{LbfgsOptions, minimize};

/// Training data with inputs centred (the kernel is stationary, and centring keeps the
/// squared-distance expansions in the lengthscale gradient free of cancellation).
pub(super) struct Problem {
    pub(super) n: usize,
    pub(super) d: usize,
    pub(super) p: usize,
    /// Centred inputs, N x D row-major.
    x: Vec<f64>,
    /// Centred inputs as an N x D matrix for the products with H.
    xm: Mat<f64>,
    /// Squared centred inputs, N x D.
    x2: Mat<f64>,
    /// Outputs, N x P.
    y: Mat<f64>,
    /// ||Y||_F^2.
    pub(super) yy: f64,
    /// Subtracted from the inputs.
    shift: Vec<f64>,
}

impl Problem {
    pub(super) fn new(x: &[f64], y: &[f64], d: usize, p: usize) -> Self {
        let n = x.len() / d;
        let mut shift = vec![0.0; d];
        for row in x.chunks_exact(d) {
            for (s, v) in shift.iter_mut().zip(row) {
                *s += v / n as f64;
            }
        }
        let xc: Vec<f64> = x.iter().enumerate().map(|(i, v)| v - shift[i % d]).collect();
        let xm = Mat::from_fn(n, d, |i, k| xc[i * d + k]);
        let x2 = Mat::from_fn(n, d, |i, k| xc[i * d + k] * xc[i * d + k]);
        let ym = Mat::from_fn(n, p, |i, k| y[i * p + k]);
        let yy = y.iter().map(|v| v * v).sum();
        Self { n, d, p, x: xc, xm, x2, y: ym, yy, shift }
    }

    pub(super) fn centre(&self, z: &[f64]) -> Vec<f64> {
        z.iter().enumerate().map(|(i, v)| v - self.shift[i % self.d]).collect()
    }
}

/// Gradient of the bound with respect to the natural hyperparameters.
struct BoundGrad {
    log_signal_var: f64,
    log_lengthscales: Vec<f64>,
    noise_var: f64,
    /// M x D row-major.
    inducing: Vec<f64>,
}

/// The optimal q(u) for given hyperparameters.
pub(super) struct Predictive {
    pub(super) bound: f64,
    /// M x P.
    pub(super) weights: Mat<f64>,
    /// M x M.
    pub(super) var_matrix: Mat<f64>,
}

/// Cholesky factor with every pivot finite and positive, or None.
fn cholesky(a: MatRef<'_, f64>) -> Option<Mat<f64>> {
    let llt = a.llt(Side::Lower).ok()?;
    let l = llt.L().to_owned();
    (0..l.nrows()).all(|i| l[(i, i)].is_finite() && l[(i, i)] > 0.0).then_some(l)
}

/// L^-T X L^-1 for a lower-triangular L.
fn sandwich_inverse(l: MatRef<'_, f64>, x: Mat<f64>) -> Mat<f64> {
    let mut t = x;
    solve_upper_triangular_in_place(l.transpose(), t.as_mut(), Par::Seq);
    let mut t = t.transpose().to_owned();
    solve_upper_triangular_in_place(l.transpose(), t.as_mut(), Par::Seq);
    t
}

/// Buffers of the size of the data reused across evaluations of one fit.
struct Workspace {
    /// K(Z, X), M x N.
    kuf: Mat<f64>,
    /// dF/dKuf o Kuf, M x N.
    hmat: Mat<f64>,
    /// Scaled inducing inputs z_jk / l_k, dimension-major (D x M).
    zt: Vec<f64>,
}

impl Workspace {
    fn new(m: usize, n: usize, d: usize) -> Self {
        Self { kuf: Mat::zeros(m, n), hmat: Mat::zeros(m, n), zt: vec![0.0; m * d] }
    }
}

/// Evaluate the collapsed bound F at centred inducing inputs `z`, and optionally its gradient.
/// Returns None where a Cholesky factorisation fails or the value is not finite.
fn evaluate(
    pb: &Problem,
    ws: &mut Workspace,
    h: &Hyperparameters,
    z: &[f64],
    jitter: f64,
    grad: Option<&mut BoundGrad>,
) -> Option<Predictive> {
    let (n, d, p) = (pb.n, pb.d, pb.p);
    let m = z.len() / d;
    if ws.kuf.nrows() != m || ws.kuf.ncols() != n || ws.zt.len() != m * d {
        *ws = Workspace::new(m, n, d);
    }
    let s2 = h.signal_var;
    let sn2 = h.noise_var;
    let inv_l: Vec<f64> = h.lengthscales.iter().map(|l| 1.0 / l).collect();
    for (k, ztk) in ws.zt.chunks_exact_mut(m).enumerate() {
        for (j, v) in ztk.iter_mut().enumerate() {
            *v = z[j * d + k] * inv_l[k];
        }
    }
    let zt = &ws.zt;

    // K(Z,Z) without the s^2 factor; the jitter scales with s^2 so d/d log s^2 of Kuu is Kuu.
    let kuu0 = Mat::from_fn(m, m, |i, j| {
        let r2: f64 = (0..d).map(|k| (zt[k * m + i] - zt[k * m + j]).powi(2)).sum();
        (-0.5 * r2).exp()
    });
    let kuu = Mat::from_fn(m, m, |i, j| s2 * (kuu0[(i, j)] + if i == j { jitter } else { 0.0 }));
    let l = cholesky(kuu.as_ref())?;

    let kuf = &mut ws.kuf;
    for (col, row) in pb.x.chunks_exact(d).enumerate() {
        let kc = kuf.col_as_slice_mut(col);
        kc.fill(0.0);
        for ((ztk, xv), il) in zt.chunks_exact(m).zip(row).zip(&inv_l) {
            let xs = xv * il;
            for (o, zv) in kc.iter_mut().zip(ztk) {
                let t = zv - xs;
                *o += t * t;
            }
        }
        for o in kc.iter_mut() {
            *o = s2 * crate::kernel::exp_fast(-0.5 * *o);
        }
    }
    let kuf = &ws.kuf;

    let mut kk = Mat::<f64>::zeros(m, m);
    matmul(kk.as_mut(), Accum::Replace, kuf.as_ref(), kuf.transpose(), 1.0, Par::Seq);
    let mut ky = Mat::<f64>::zeros(m, p);
    matmul(ky.as_mut(), Accum::Replace, kuf.as_ref(), pb.y.as_ref(), 1.0, Par::Seq);

    // T2 = L^-1 Kuf Kfu L^-T = sigma^2 A A^T, B = I + A A^T.
    let mut t2 = kk;
    solve_lower_triangular_in_place(l.as_ref(), t2.as_mut(), Par::Seq);
    let mut t2 = t2.transpose().to_owned();
    solve_lower_triangular_in_place(l.as_ref(), t2.as_mut(), Par::Seq);
    let t2 = Mat::from_fn(m, m, |i, j| 0.5 * (t2[(i, j)] + t2[(j, i)]));
    let b = Mat::from_fn(m, m, |i, j| t2[(i, j)] / sn2 + f64::from(u8::from(i == j)));
    let lb = cholesky(b.as_ref())?;
    let log_det_b: f64 = (0..m).map(|i| 2.0 * lb[(i, i)].ln()).sum();
    let tr_t2: f64 = (0..m).map(|i| t2[(i, i)]).sum();

    // c = LB^-1 L^-1 Kuf Y / sigma, so that y^T Sigma^-1 y = (||Y||^2 - ||c||^2) / sigma^2.
    let sn = sn2.sqrt();
    let mut c = ky;
    solve_lower_triangular_in_place(l.as_ref(), c.as_mut(), Par::Seq);
    solve_lower_triangular_in_place(lb.as_ref(), c.as_mut(), Par::Seq);
    c *= faer::Scale(1.0 / sn);
    let cc = c.squared_norm_l2();

    let (nf, pf, mf) = (n as f64, p as f64, m as f64);
    let trace_term = nf * s2 - tr_t2; // tr(Kff - Qff)
    let bound = -0.5 * nf * pf * (2.0 * std::f64::consts::PI).ln()
        - 0.5 * pf * (nf * sn2.ln() + log_det_b)
        - 0.5 * (pb.yy - cc) / sn2
        - 0.5 * pf * trace_term / sn2;
    if !bound.is_finite() {
        return None;
    }

    // weights v = Kuu^-1 m = L^-T LB^-T c / sigma.
    let mut v = c;
    solve_upper_triangular_in_place(lb.transpose(), v.as_mut(), Par::Seq);
    solve_upper_triangular_in_place(l.transpose(), v.as_mut(), Par::Seq);
    v *= faer::Scale(1.0 / sn);

    // B^-1, and R = L^-T (I - B^-1) L^-1 = Kuu^-1 - Kuu^-1 S Kuu^-1.
    let mut binv = Mat::<f64>::identity(m, m);
    solve_lower_triangular_in_place(lb.as_ref(), binv.as_mut(), Par::Seq);
    solve_upper_triangular_in_place(lb.transpose(), binv.as_mut(), Par::Seq);
    let i_minus_binv = Mat::from_fn(m, m, |i, j| {
        f64::from(u8::from(i == j)) - 0.5 * (binv[(i, j)] + binv[(j, i)])
    });
    let r = sandwich_inverse(l.as_ref(), i_minus_binv.clone());
    let r = Mat::from_fn(m, m, |i, j| 0.5 * (r[(i, j)] + r[(j, i)]));
    // A factor with tiny but positive pivots can still overflow in the solves; treat that like
    // a failed factorisation, so the caller raises the jitter instead of storing inf or NaN.
    let finite =
        |a: &Mat<f64>| (0..a.ncols()).all(|j| a.col_as_slice(j).iter().all(|x| x.is_finite()));
    if !finite(&v) || !finite(&r) {
        return None;
    }

    let Some(g) = grad else {
        // The variance matrix a model stores: R is positive semi-definite in exact arithmetic,
        // but through an ill-conditioned K(Z,Z) the difference I - B^-1 sandwiched by L^-1
        // loses it (measured: eigenvalues down to -0.09 of the largest entry on a model of
        // tests/interop/fixtures/json_plain, -6.6 on the near-singular case of tests/gp.rs).
        // Built as G G^T it keeps it.
        let r = psd_var_matrix(l.as_ref(), &t2, sn2).unwrap_or(r);
        return Some(Predictive { bound, weights: v, var_matrix: r });
    };
    // alpha = Sigma^-1 Y = (Y - Kfu v) / sigma^2.
    let mut alpha = pb.y.clone();
    matmul(alpha.as_mut(), Accum::Add, kuf.transpose(), v.as_ref(), -1.0, Par::Seq);
    alpha *= faer::Scale(1.0 / sn2);
    let aa = alpha.squared_norm_l2();
    let tr_binv: f64 = (0..m).map(|i| binv[(i, i)]).sum();
    let tr_w = aa - pf * (nf - mf + tr_binv) / sn2;
    g.noise_var = 0.5 * tr_w + 0.5 * pf * trace_term / (sn2 * sn2);

    // dF/dKuu = -1/2 v v^T + P/2 L^-T (I - B^-1 - T2 / sigma^2) L^-1.
    let inner = Mat::from_fn(m, m, |i, j| i_minus_binv[(i, j)] - t2[(i, j)] / sn2);
    let guu_part = sandwich_inverse(l.as_ref(), inner);
    let guu = Mat::from_fn(m, m, |i, j| {
        let vv: f64 = (0..p).map(|k| v[(i, k)] * v[(j, k)]).sum();
        -0.5 * vv + 0.25 * pf * (guu_part[(i, j)] + guu_part[(j, i)])
    });

    // H = dF/dKuf o Kuf with dF/dKuf = (P / sigma^2) R Kuf + v alpha^T.
    let hmat = &mut ws.hmat;
    matmul(hmat.as_mut(), Accum::Replace, r.as_ref(), kuf.as_ref(), pf / sn2, Par::Seq);
    let mut col_sum = Mat::<f64>::zeros(n, 1);
    let mut row_sum = vec![0.0; m];
    for col in 0..n {
        let hcol = hmat.col_as_slice_mut(col);
        for k in 0..p {
            let a = alpha[(col, k)];
            for (hv, vv) in hcol.iter_mut().zip(v.col_as_slice(k)) {
                *hv += a * vv;
            }
        }
        let mut s = 0.0;
        for ((hv, kv), rs) in hcol.iter_mut().zip(kuf.col_as_slice(col)).zip(&mut row_sum) {
            *hv *= kv;
            s += *hv;
            *rs += *hv;
        }
        col_sum[(col, 0)] = s;
    }
    let mut hx = Mat::<f64>::zeros(m, d);
    matmul(hx.as_mut(), Accum::Replace, hmat.as_ref(), pb.xm.as_ref(), 1.0, Par::Seq);
    let mut x2c = Mat::<f64>::zeros(d, 1);
    matmul(x2c.as_mut(), Accum::Replace, pb.x2.transpose(), col_sum.as_ref(), 1.0, Par::Seq);

    let h_total: f64 = row_sum.iter().sum();
    let mut guu_kuu = 0.0;
    for j in 0..m {
        for i in 0..m {
            guu_kuu += guu[(i, j)] * kuu[(i, j)];
        }
    }
    g.log_signal_var = h_total + guu_kuu - 0.5 * pf * nf * s2 / sn2;

    g.inducing.clear();
    g.inducing.resize(m * d, 0.0);
    g.log_lengthscales.clear();
    g.log_lengthscales.resize(d, 0.0);
    for k in 0..d {
        let il2 = inv_l[k] * inv_l[k];
        let mut kuf_part = x2c[(k, 0)];
        for j in 0..m {
            let zjk = z[j * d + k];
            kuf_part += zjk * zjk * row_sum[j] - 2.0 * zjk * hx[(j, k)];
            g.inducing[j * d + k] = (hx[(j, k)] - zjk * row_sum[j]) * il2;
        }
        let mut kuu_part = 0.0;
        for j in 0..m {
            let zjk = z[j * d + k];
            let mut dz = 0.0;
            for i in 0..m {
                let w = guu[(i, j)] * s2 * kuu0[(i, j)];
                let diff = z[i * d + k] - zjk;
                kuu_part += w * diff * diff;
                dz += w * diff;
            }
            g.inducing[j * d + k] += 2.0 * dz * il2;
        }
        g.log_lengthscales[k] = (kuf_part + kuu_part) * il2;
    }
    Some(Predictive { bound, weights: v, var_matrix: r })
}

/// R = L^-T (I - B^-1) L^-1 as G G^T: with T2 / sigma^2 = V diag(t) V^T (t clamped at 0, as it
/// is a Gram matrix), I - B^-1 = V diag(t / (1 + t)) V^T, so G = L^-T V diag(sqrt(t / (1 + t))).
/// None if the eigendecomposition fails or overflows.
fn psd_var_matrix(l: MatRef<'_, f64>, t2: &Mat<f64>, sn2: f64) -> Option<Mat<f64>> {
    let m = t2.nrows();
    let scaled = Mat::from_fn(m, m, |i, j| t2[(i, j)] / sn2);
    let eig = scaled.self_adjoint_eigen(faer::Side::Lower).ok()?;
    let (u, t) = (eig.U(), eig.S().column_vector());
    let mut g = Mat::from_fn(m, m, |i, k| {
        let tk = t[k].max(0.0);
        u[(i, k)] * (tk / (1.0 + tk)).sqrt()
    });
    solve_upper_triangular_in_place(l.transpose(), g.as_mut(), Par::Seq);
    let mut r = Mat::<f64>::zeros(m, m);
    matmul(r.as_mut(), Accum::Replace, g.as_ref(), g.transpose(), 1.0, Par::Seq);
    let r = Mat::from_fn(m, m, |i, j| 0.5 * (r[(i, j)] + r[(j, i)]));
    (0..m).all(|j| r.col_as_slice(j).iter().all(|x| x.is_finite())).then_some(r)
}

/// Number of natural hyperparameters before the inducing inputs in a parameter vector.
pub(super) fn num_hyper(d: usize) -> usize {
    d + 2
}

/// Map a flat parameter vector to hyperparameters (see [`pack_params`] for the layout).
pub(super) fn unpack(params: &[f64], d: usize) -> Hyperparameters {
    let signal_var = params[0].exp();
    Hyperparameters {
        signal_var,
        lengthscales: params[1..=d].iter().map(|v| v.exp()).collect(),
        noise_var: params[d + 1].exp() + NOISE_FLOOR,
    }
}

/// Flat parameter vector `[ln s^2, ln l_1 .. ln l_D, ln(sigma^2 - NOISE_FLOOR), Z]` used by
/// [`collapsed_bound`]; Z (M x D row-major) is appended when given.
pub fn pack_params(h: &Hyperparameters, inducing: Option<&[f64]>) -> Result<Vec<f64>, GpError> {
    check_positive("signal_var", h.signal_var)?;
    for &l in &h.lengthscales {
        check_positive("lengthscales", l)?;
    }
    let excess = h.noise_var - NOISE_FLOOR;
    if !(excess > 0.0 && excess.is_finite()) {
        return Err(GpError::InvalidParameter {
            name: "noise_var",
            value: h.noise_var,
            expected: "finite and above NOISE_FLOOR",
        });
    }
    let mut out = vec![h.signal_var.ln()];
    out.extend(h.lengthscales.iter().map(|l| l.ln()));
    out.push(excess.ln());
    if let Some(z) = inducing {
        check_finite("inducing", z)?;
        out.extend_from_slice(z);
    }
    Ok(out)
}

/// The collapsed bound F and its gradient with respect to `params` on data `y` as given (no
/// output normalisation). `params` is laid out as by [`pack_params`]: hyperparameters, then
/// the inducing inputs Z unless `fixed_inducing` supplies them (then Z is not a parameter).
/// `jitter` is relative to s^2. Exposed so that tests can check the gradient.
pub fn collapsed_bound(
    x: &[f64],
    y: &[f64],
    input_dim: usize,
    output_dim: usize,
    params: &[f64],
    fixed_inducing: Option<&[f64]>,
    jitter: f64,
) -> Result<(f64, Vec<f64>), GpError> {
    let d = input_dim;
    check_data(x, y, d, output_dim, 1)?;
    check_finite("params", params)?;
    let nh = num_hyper(d);
    let z = match fixed_inducing {
        Some(z) => z,
        None => params.get(nh..).unwrap_or(&[]),
    };
    let expected = if fixed_inducing.is_some() { nh } else { nh + z.len() };
    if params.len() != expected || z.is_empty() || z.len() % d != 0 {
        return Err(GpError::BadLength { name: "params", len: params.len(), expected });
    }
    check_finite("fixed_inducing", z)?;
    let pb = Problem::new(x, y, d, output_dim);
    let mut g = BoundGrad {
        log_signal_var: 0.0,
        log_lengthscales: vec![],
        noise_var: 0.0,
        inducing: vec![],
    };
    let mut ws = Workspace::new(z.len() / d, pb.n, d);
    let fixed = fixed_inducing.is_some();
    let bound = objective(&pb, &mut ws, params, &pb.centre(z), fixed, jitter, &mut g)
        .ok_or(GpError::Cholesky { matrix: "K(Z,Z) or B", jitter })?;
    Ok((bound.0, bound.1))
}

/// F and dF/dparams for the flat layout of [`pack_params`]; `z` are the centred inducing
/// inputs (used only when `fixed` is true; otherwise read from `params` and centred here).
fn objective(
    pb: &Problem,
    ws: &mut Workspace,
    params: &[f64],
    z_fixed: &[f64],
    fixed: bool,
    jitter: f64,
    g: &mut BoundGrad,
) -> Option<(f64, Vec<f64>)> {
    let d = pb.d;
    let nh = num_hyper(d);
    let h = unpack(params, d);
    let zc;
    let z = if fixed {
        z_fixed
    } else {
        zc = pb.centre(&params[nh..]);
        &zc
    };
    let pred = evaluate(pb, ws, &h, z, jitter, Some(g))?;
    let mut out = Vec::with_capacity(params.len());
    out.push(g.log_signal_var);
    out.extend_from_slice(&g.log_lengthscales);
    out.push(g.noise_var * (h.noise_var - NOISE_FLOOR));
    if !fixed {
        out.extend_from_slice(&g.inducing);
    }
    out.iter().all(|v| v.is_finite()).then_some((pred.bound, out))
}
/// Optimal q(u) with jitter raised by 10x up to `tries` times from `jitter`.
pub(super) fn predictive_with_jitter(
    pb: &Problem,
    h: &Hyperparameters,
    z: &[f64],
    jitter: f64,
    tries: usize,
) -> Result<(Predictive, f64), GpError> {
    let mut ws = Workspace::new(z.len() / pb.d, pb.n, pb.d);
    let mut j = jitter;
    for t in 0..tries.max(1) {
        if t > 0 {
            j = if j > 0.0 { j * 10.0 } else { 1e-10 };
        }
        if let Some(pred) = evaluate(pb, &mut ws, h, z, j, None) {
            return Ok((pred, j));
        }
    }
    Err(GpError::Cholesky { matrix: "K(Z,Z) + jitter s^2 I", jitter: j })
}

/// Maximise the bound on `pb` from `theta` with L-BFGS; returns the best parameters.
/// `z_fixed` (raw, uncentred) are the inducing inputs when `fixed`.
pub(super) fn optimise(
    pb: &Problem,
    theta: Vec<f64>,
    z_fixed: &[f64],
    fixed: bool,
    jitter: f64,
    max_iter: usize,
) -> Result<Vec<f64>, GpError> {
    let d = pb.d;
    let zc = pb.centre(z_fixed);
    let mut g = BoundGrad {
        log_signal_var: 0.0,
        log_lengthscales: vec![],
        noise_var: 0.0,
        inducing: vec![],
    };
    let nf = pb.n as f64;
    let opts = LbfgsOptions { max_iter, memory: 10, grad_tol: 1e-6, f_tol: 1e-9 };
    let mut ws = Workspace::new(z_fixed.len() / d, pb.n, d);
    // Scaled per point so that the tolerances do not depend on N.
    let min = minimize(
        |th, grad| match objective(pb, &mut ws, th, &zc, fixed, jitter, &mut g) {
            Some((f, gr)) => {
                for (o, v) in grad.iter_mut().zip(&gr) {
                    *o = -v / nf;
                }
                -f / nf
            }
            None => f64::NAN,
        },
        theta,
        &opts,
    )?;
    Ok(min.x)
}
