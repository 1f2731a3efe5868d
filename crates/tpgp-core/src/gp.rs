//! Sparse Gaussian process regression: the local policies (paper section IV-C).
//!
//! One GP per frame maps the frame-local state (position, progress phi) to the frame-local
//! displacement. All output dimensions share one ARD squared-exponential kernel
//! `k(a, b) = s^2 exp(-1/2 sum_k (a_k - b_k)^2 / l_k^2)` and one noise variance, so the model
//! has one scalar variance per input, as eq. 10 of the paper needs.
//!
//! Fitting maximises the collapsed variational bound of Titsias (SGPR) with analytic gradients
//! and L-BFGS ([`crate::optim`]). With a Gaussian likelihood and the whole data set in every
//! step this is the exact optimum of the SVGP evidence lower bound over q(u), so minibatch
//! SVGP buys nothing at the data sizes of a handful of demonstrations.
//!
//! The predictive keeps the variational covariance S the paper's eqs. 4-5 drop:
//! `mu(x) = k(x,Z) Kuu^-1 m` and `var(x) = s^2 - k(x,Z) (Kuu^-1 - Kuu^-1 S Kuu^-1) k(Z,x)`.
//!
//! ```
//! use tpgp_core::gp::{SparseGp, SparseGpConfig};
//! // y = sin(3 x0) on 40 points, phi = x1 in [0, 1].
//! let n = 40;
//! let x: Vec<f64> = (0..n).flat_map(|i| { let t = i as f64 / (n - 1) as f64; [t, t] }).collect();
//! let y: Vec<f64> = (0..n).map(|i| (3.0 * x[2 * i]).sin()).collect();
//! let cfg = SparseGpConfig { inducing: 10, ..Default::default() };
//! let gp = SparseGp::fit(&x, &y, 2, 1, &cfg).unwrap();
//! let mut mean = [0.0];
//! let var = gp.predict(&[0.5, 0.5], &mut mean);
//! assert!((mean[0] - 1.5f64.sin()).abs() < 0.05 && var >= 0.0);
//! ```

use faer::linalg::matmul::matmul;
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::{Accum, Mat, MatRef, Par, Side};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::optim::{LbfgsOptions, OptimError, minimize};

/// Lower bound on the noise variance in normalised output units (outputs have unit RMS, so
/// this is relative to the data). The collapsed bound can otherwise grow without limit by
/// interpolating the data with a vanishing noise, or, for constant outputs, by shrinking
/// signal and noise together.
pub const NOISE_FLOOR: f64 = 1e-6;

/// Factorisation attempts (the first with the given jitter, each further one with 10x more) of
/// [`SparseGp::with_hyperparameters`] and [`SparseGp::refit`], which have no config.
pub const REFIT_JITTER_TRIES: usize = 5;

/// Errors from fitting or evaluating a sparse GP.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GpError {
    /// An input or output dimension is zero.
    #[error("input_dim = {input_dim} and output_dim = {output_dim} must both be at least 1")]
    ZeroDimension {
        /// Input dimension given.
        input_dim: usize,
        /// Output dimension given.
        output_dim: usize,
    },
    /// A flat array does not have the length its shape implies.
    #[error("{name} has length {len}, expected {expected}")]
    BadLength {
        /// Which argument.
        name: &'static str,
        /// Its length.
        len: usize,
        /// Length expected from the other arguments.
        expected: usize,
    },
    /// Too few training points.
    #[error("{n} training points given, at least {min} are needed")]
    TooFewPoints {
        /// Points given.
        n: usize,
        /// Points needed.
        min: usize,
    },
    /// A data value is NaN or infinite.
    #[error("{name}[{index}] = {value} is not finite")]
    NonFinite {
        /// Which argument.
        name: &'static str,
        /// Flat index of the value.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A setting or hyperparameter is out of its range.
    #[error("{name} = {value} is invalid: expected {expected}")]
    InvalidParameter {
        /// Which setting.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        expected: &'static str,
    },
    /// A Cholesky factorisation failed even after raising the jitter.
    #[error(
        "Cholesky factorisation of {matrix} failed with relative jitter up to {jitter:e}; \
         the inducing inputs are (nearly) duplicated or the lengthscales are very long: \
         use fewer inducing points, or raise `jitter` / `max_jitter_tries` in SparseGpConfig"
    )]
    Cholesky {
        /// Which matrix.
        matrix: &'static str,
        /// Largest relative jitter tried.
        jitter: f64,
    },
    /// The optimiser could not start.
    #[error("hyperparameter optimisation failed: {0}")]
    Optim(#[from] OptimError),
}

/// Settings for fitting one sparse GP.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SparseGpConfig {
    /// Number of inducing points M (capped at the number of distinct training inputs).
    pub inducing: usize,
    /// Maximum optimiser iterations.
    pub max_iter: usize,
    /// Whether inducing locations are optimised (else they stay at their initialisation).
    pub learn_inducing: bool,
    /// Seed for the initialisation of the inducing points.
    pub seed: u64,
    /// Jitter added to the diagonal of K(Z,Z), relative to the signal variance.
    pub jitter: f64,
    /// Factorisation attempts: the first with `jitter`, each further one with 10x more (from
    /// 1e-10 when `jitter` is 0); then [`GpError::Cholesky`]. 0 counts as 1.
    pub max_jitter_tries: usize,
    /// When N exceeds twice this, the first `max_iter` iterations run on a random subset of
    /// this many points and `max_iter / 3` more on all points (0: always all points).
    pub optimise_subset: usize,
}

impl Default for SparseGpConfig {
    fn default() -> Self {
        Self {
            inducing: 60,
            max_iter: 150,
            learn_inducing: true,
            seed: 0,
            jitter: 1e-6,
            max_jitter_tries: 5,
            optimise_subset: 512,
        }
    }
}

fn default_jitter() -> f64 {
    SparseGpConfig::default().jitter
}

/// Kernel and noise hyperparameters in normalised output units.
#[derive(Debug, Clone, PartialEq)]
pub struct Hyperparameters {
    /// Signal variance s^2.
    pub signal_var: f64,
    /// ARD lengthscales, one per input dimension.
    pub lengthscales: Vec<f64>,
    /// Noise variance sigma^2.
    pub noise_var: f64,
}

/// A fitted sparse GP with an ARD squared-exponential kernel, one kernel and one noise shared
/// by all output dimensions (so one scalar variance per input).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SparseGp {
    /// Input dimension D (spatial dimension + 1 for phi).
    pub input_dim: usize,
    /// Output dimension (the spatial dimension).
    pub output_dim: usize,
    /// Kernel signal variance s^2 (normalised output units).
    pub signal_var: f64,
    /// ARD lengthscales, one per input dimension.
    pub lengthscales: Vec<f64>,
    /// Gaussian noise variance (normalised output units).
    pub noise_var: f64,
    /// Inducing inputs Z, M x D row-major.
    pub inducing: Vec<f64>,
    /// Outputs were divided by this before fitting; predictions are multiplied back.
    pub output_scale: f64,
    /// M x output_dim row-major: mean(x) = output_scale * k(x, Z) weights.
    pub weights: Vec<f64>,
    /// M x M row-major Q: latent variance(x) = output_scale^2 (s^2 - k(x,Z) Q k(Z,x)).
    pub var_matrix: Vec<f64>,
    /// Final collapsed bound per training point (fit quality), in normalised output units.
    pub bound_per_point: f64,
    /// Jitter on the diagonal of K(Z,Z) relative to s^2 that `weights` and `var_matrix` were
    /// computed with; [`SparseGp::refit`] reuses it.
    #[serde(default = "default_jitter")]
    pub jitter: f64,
}

/// Training data with inputs centred (the kernel is stationary, and centring keeps the
/// squared-distance expansions in the lengthscale gradient free of cancellation).
struct Problem {
    n: usize,
    d: usize,
    p: usize,
    /// Centred inputs, N x D row-major.
    x: Vec<f64>,
    /// Centred inputs as an N x D matrix for the products with H.
    xm: Mat<f64>,
    /// Squared centred inputs, N x D.
    x2: Mat<f64>,
    /// Outputs, N x P.
    y: Mat<f64>,
    /// ||Y||_F^2.
    yy: f64,
    /// Subtracted from the inputs.
    shift: Vec<f64>,
}

impl Problem {
    fn new(x: &[f64], y: &[f64], d: usize, p: usize) -> Self {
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

    fn centre(&self, z: &[f64]) -> Vec<f64> {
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
struct Predictive {
    bound: f64,
    /// M x P.
    weights: Mat<f64>,
    /// M x M.
    var_matrix: Mat<f64>,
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

    if let Some(g) = grad {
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
    }
    Some(Predictive { bound, weights: v, var_matrix: r })
}

/// Number of natural hyperparameters before the inducing inputs in a parameter vector.
fn num_hyper(d: usize) -> usize {
    d + 2
}

/// Map a flat parameter vector to hyperparameters (see [`pack_params`] for the layout).
fn unpack(params: &[f64], d: usize) -> Hyperparameters {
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

fn check_positive(name: &'static str, v: f64) -> Result<(), GpError> {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(GpError::InvalidParameter { name, value: v, expected: "finite and positive" })
    }
}

fn check_finite(name: &'static str, a: &[f64]) -> Result<(), GpError> {
    match a.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        Some((index, &value)) => Err(GpError::NonFinite { name, index, value }),
        None => Ok(()),
    }
}

/// Validate the shapes and values of training data; returns N.
fn check_data(x: &[f64], y: &[f64], d: usize, p: usize, min: usize) -> Result<usize, GpError> {
    if d == 0 || p == 0 {
        return Err(GpError::ZeroDimension { input_dim: d, output_dim: p });
    }
    if x.len() % d != 0 {
        return Err(GpError::BadLength {
            name: "x",
            len: x.len(),
            expected: (x.len() / d + 1) * d,
        });
    }
    let n = x.len() / d;
    if y.len() != n * p {
        return Err(GpError::BadLength { name: "y", len: y.len(), expected: n * p });
    }
    if n < min {
        return Err(GpError::TooFewPoints { n, min });
    }
    check_finite("x", x)?;
    check_finite("y", y)?;
    Ok(n)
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

/// k-means++ seeding on inputs standardised per dimension: spreads the inducing points over
/// the data, deterministically for a seed. Stops early when every input coincides with a
/// chosen one, so no inducing point is duplicated.
fn kmeans_pp(x: &[f64], d: usize, m: usize, seed: u64) -> Vec<f64> {
    let n = x.len() / d;
    let spread = spread(x, d);
    let dist2 = |a: usize, b: usize| -> f64 {
        (0..d).map(|k| ((x[a * d + k] - x[b * d + k]) / spread[k]).powi(2)).sum()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let first = rng.random_range(0..n);
    let mut chosen = vec![first];
    let mut best: Vec<f64> = (0..n).map(|i| dist2(i, first)).collect();
    while chosen.len() < m {
        let total: f64 = best.iter().sum();
        if total.is_nan() || total <= 0.0 {
            break;
        }
        let mut u = rng.random::<f64>() * total;
        let mut pick = n - 1;
        for (i, b) in best.iter().enumerate() {
            if u < *b {
                pick = i;
                break;
            }
            u -= b;
        }
        if best[pick] <= 0.0 {
            // Rounding at the end of the scan landed on an already covered input.
            match best.iter().rposition(|b| *b > 0.0) {
                Some(i) => pick = i,
                None => break,
            }
        }
        chosen.push(pick);
        for (i, b) in best.iter_mut().enumerate() {
            *b = b.min(dist2(i, pick));
        }
    }
    chosen.iter().flat_map(|&i| x[i * d..(i + 1) * d].iter().copied()).collect()
}

/// Per-dimension standard deviation, 1 where a dimension is constant.
fn spread(x: &[f64], d: usize) -> Vec<f64> {
    let n = (x.len() / d) as f64;
    (0..d)
        .map(|k| {
            let mean = x.iter().skip(k).step_by(d).sum::<f64>() / n;
            let var = x.iter().skip(k).step_by(d).map(|v| (v - mean).powi(2)).sum::<f64>() / n;
            let sd = var.sqrt();
            if sd > 1e-12 * (1.0 + mean.abs()) { sd } else { 1.0 }
        })
        .collect()
}

/// RMS of the outputs, or 1 when they are all zero.
fn output_scale(y: &[f64]) -> f64 {
    let max = y.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    if max.is_nan() || max <= 0.0 {
        return 1.0;
    }
    let ms = y.iter().map(|v| (v / max).powi(2)).sum::<f64>() / y.len() as f64;
    max * ms.sqrt()
}

/// Optimal q(u) with jitter raised by 10x up to `tries` times from `jitter`.
fn predictive_with_jitter(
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
fn optimise(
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

/// `size` distinct training points drawn without replacement, deterministically for a seed.
fn random_subset(
    x: &[f64],
    y: &[f64],
    d: usize,
    p: usize,
    size: usize,
    seed: u64,
) -> (Vec<f64>, Vec<f64>) {
    let n = x.len() / d;
    let mut idx: Vec<usize> = (0..n).collect();
    // Partial Fisher-Yates shuffle; the stream is offset from the k-means++ seeding.
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5EED_5B5E_7000_0001);
    for i in 0..size.min(n) {
        let j = rng.random_range(i..n);
        idx.swap(i, j);
    }
    idx.truncate(size.min(n));
    idx.sort_unstable();
    let xs = idx.iter().flat_map(|&i| x[i * d..(i + 1) * d].iter().copied()).collect();
    let ys = idx.iter().flat_map(|&i| y[i * p..(i + 1) * p].iter().copied()).collect();
    (xs, ys)
}

/// Row-major copy of a faer matrix.
fn row_major(m: &Mat<f64>) -> Vec<f64> {
    (0..m.nrows()).flat_map(|i| (0..m.ncols()).map(move |j| m[(i, j)])).collect()
}

/// Inducing points handled per block in prediction: stack scratch of this size keeps
/// prediction allocation-free for any M (M above it recomputes kernel blocks).
const BLOCK: usize = 64;

impl SparseGp {
    /// Fit on `x` (N x input_dim row-major) and `y` (N x output_dim row-major) by maximising the
    /// collapsed (Titsias) bound over hyperparameters and inducing locations.
    ///
    /// Inducing inputs start at a k-means++ selection of the inputs, lengthscales at the
    /// per-dimension spread, s^2 = 1 and sigma^2 = 0.05 (outputs normalised to unit RMS).
    /// If every output is zero the hyperparameters stay at that initialisation. Deterministic
    /// for a seed on a given machine (the dense algebra picks SIMD kernels at run time).
    pub fn fit(
        x: &[f64],
        y: &[f64],
        input_dim: usize,
        output_dim: usize,
        config: &SparseGpConfig,
    ) -> Result<Self, GpError> {
        let d = input_dim;
        check_data(x, y, d, output_dim, 2)?;
        if config.inducing == 0 {
            return Err(GpError::InvalidParameter {
                name: "inducing",
                value: 0.0,
                expected: "at least 1",
            });
        }
        if !(config.jitter >= 0.0 && config.jitter.is_finite()) {
            return Err(GpError::InvalidParameter {
                name: "jitter",
                value: config.jitter,
                expected: "finite and non-negative",
            });
        }
        let scale = output_scale(y);
        let yn: Vec<f64> = y.iter().map(|v| v / scale).collect();
        let pb = Problem::new(x, &yn, d, output_dim);
        let n = pb.n;

        let z0 = kmeans_pp(x, d, config.inducing.min(n), config.seed);
        let h0 = Hyperparameters { signal_var: 1.0, lengthscales: spread(x, d), noise_var: 0.05 };
        // The jitter is fixed during optimisation so that the objective stays smooth.
        let (_, jitter) = predictive_with_jitter(
            &pb,
            &h0,
            &pb.centre(&z0),
            config.jitter,
            config.max_jitter_tries,
        )?;
        let fixed = !config.learn_inducing;
        let mut theta = pack_params(&h0, (!fixed).then_some(&z0[..]))?;
        // Most iterations on a random subset: the hyperparameters and inducing inputs it
        // finds are close to the full-data optimum, which a few full iterations then polish.
        let subset = config.optimise_subset;
        // All-zero outputs carry no information about the kernel, and the bound then runs
        // off to s^2 -> 0; keep the initial hyperparameters instead.
        let informative = pb.yy > 0.0;
        let mut full_iter = if informative { config.max_iter } else { 0 };
        if informative && subset > 0 && n > 2 * subset {
            let (xs, ys) = random_subset(x, &yn, d, output_dim, subset, config.seed);
            let sub = Problem::new(&xs, &ys, d, output_dim);
            theta = optimise(&sub, theta, &z0, fixed, jitter, config.max_iter)?;
            full_iter = config.max_iter.div_ceil(3);
        }
        theta = optimise(&pb, theta, &z0, fixed, jitter, full_iter)?;
        let h = unpack(&theta, d);
        let z = if fixed { z0 } else { theta[num_hyper(d)..].to_vec() };
        Self::from_optimum(&pb, h, z, scale, jitter, config.max_jitter_tries)
    }

    /// Compute the optimal q(u) for fixed hyperparameters (normalised output units) and
    /// inducing inputs `inducing` (M x input_dim row-major) on data `x`, `y`; outputs are
    /// normalised by their RMS as in [`SparseGp::fit`]. `jitter` is relative to s^2 and
    /// raised 10x up to [`REFIT_JITTER_TRIES`] - 1 times (from 1e-10 when it is 0) if K(Z,Z) is
    /// not positive definite; then [`GpError::Cholesky`].
    pub fn with_hyperparameters(
        x: &[f64],
        y: &[f64],
        input_dim: usize,
        output_dim: usize,
        hyper: &Hyperparameters,
        inducing: &[f64],
        jitter: f64,
    ) -> Result<Self, GpError> {
        check_data(x, y, input_dim, output_dim, 1)?;
        Self::check_model_parts(input_dim, hyper, inducing, jitter)?;
        let scale = output_scale(y);
        let yn: Vec<f64> = y.iter().map(|v| v / scale).collect();
        let pb = Problem::new(x, &yn, input_dim, output_dim);
        Self::from_optimum(&pb, hyper.clone(), inducing.to_vec(), scale, jitter, REFIT_JITTER_TRIES)
    }

    fn check_model_parts(
        d: usize,
        h: &Hyperparameters,
        inducing: &[f64],
        jitter: f64,
    ) -> Result<(), GpError> {
        if h.lengthscales.len() != d {
            return Err(GpError::BadLength {
                name: "lengthscales",
                len: h.lengthscales.len(),
                expected: d,
            });
        }
        if inducing.is_empty() || inducing.len() % d != 0 {
            return Err(GpError::BadLength {
                name: "inducing",
                len: inducing.len(),
                expected: d * (inducing.len() / d).max(1),
            });
        }
        check_finite("inducing", inducing)?;
        pack_params(h, None)?;
        if !(jitter >= 0.0 && jitter.is_finite()) {
            return Err(GpError::InvalidParameter {
                name: "jitter",
                value: jitter,
                expected: "finite and non-negative",
            });
        }
        Ok(())
    }

    fn from_optimum(
        pb: &Problem,
        h: Hyperparameters,
        z: Vec<f64>,
        scale: f64,
        jitter: f64,
        tries: usize,
    ) -> Result<Self, GpError> {
        let (pred, jitter) = predictive_with_jitter(pb, &h, &pb.centre(&z), jitter, tries)?;
        Ok(Self {
            input_dim: pb.d,
            output_dim: pb.p,
            signal_var: h.signal_var,
            lengthscales: h.lengthscales,
            noise_var: h.noise_var,
            inducing: z,
            output_scale: scale,
            weights: row_major(&pred.weights),
            var_matrix: row_major(&pred.var_matrix),
            bound_per_point: pred.bound / pb.n as f64,
            jitter,
        })
    }

    /// The kernel and noise hyperparameters (normalised output units).
    pub fn hyperparameters(&self) -> Hyperparameters {
        Hyperparameters {
            signal_var: self.signal_var,
            lengthscales: self.lengthscales.clone(),
            noise_var: self.noise_var,
        }
    }

    /// Keep kernel, noise and inducing inputs; recompute the optimal q(u) for new data
    /// (used by cross-fitting). Starts from the stored jitter and raises it as
    /// [`SparseGp::with_hyperparameters`] does.
    pub fn refit(&self, x: &[f64], y: &[f64]) -> Result<Self, GpError> {
        let d = self.input_dim;
        check_data(x, y, d, self.output_dim, 1)?;
        let h = self.hyperparameters();
        Self::check_model_parts(d, &h, &self.inducing, self.jitter)?;
        check_positive("output_scale", self.output_scale)?;
        let yn: Vec<f64> = y.iter().map(|v| v / self.output_scale).collect();
        let pb = Problem::new(x, &yn, d, self.output_dim);
        Self::from_optimum(
            &pb,
            h,
            self.inducing.clone(),
            self.output_scale,
            self.jitter,
            REFIT_JITTER_TRIES,
        )
    }

    /// Number of inducing points M.
    pub fn num_inducing(&self) -> usize {
        self.inducing.len() / self.input_dim.max(1)
    }

    /// Predictive mean into `mean` (output_dim) and latent variance (returned), physical units.
    ///
    /// Allocation-free. If `x` or `mean` has the wrong length, or the model's arrays do not
    /// match its dimensions, returns NaN and fills `mean` with NaN.
    pub fn predict(&self, x: &[f64], mean: &mut [f64]) -> f64 {
        self.predict_impl(x, mean, None)
    }

    /// As [`SparseGp::predict`], plus the gradient of the variance with respect to the input
    /// into `grad` (input_dim). This is the true gradient `-2 k^T Q dk/dx` (eq. 8 of the paper
    /// has its sign flipped); descend along `-grad` to reduce uncertainty.
    pub fn predict_with_grad(&self, x: &[f64], mean: &mut [f64], grad: &mut [f64]) -> f64 {
        if grad.len() != self.input_dim {
            mean.iter_mut().for_each(|v| *v = f64::NAN);
            grad.iter_mut().for_each(|v| *v = f64::NAN);
            return f64::NAN;
        }
        let var = self.predict_impl(x, mean, Some(&mut *grad));
        if var.is_nan() {
            grad.iter_mut().for_each(|v| *v = f64::NAN);
        }
        var
    }

    fn shapes_ok(&self, x: &[f64], mean: &[f64]) -> bool {
        let (d, p) = (self.input_dim, self.output_dim);
        let m = self.num_inducing();
        d > 0
            && x.len() == d
            && mean.len() == p
            && self.lengthscales.len() == d
            && self.inducing.len() == m * d
            && self.weights.len() == m * p
            && self.var_matrix.len() == m * m
    }

    /// k(x, z_j) for j in `start..start + out.len()`.
    fn kernel_block(&self, x: &[f64], start: usize, out: &mut [f64]) {
        let d = self.input_dim;
        for (j, o) in out.iter_mut().enumerate() {
            let zj = &self.inducing[(start + j) * d..(start + j + 1) * d];
            let r2: f64 = x
                .iter()
                .zip(zj)
                .zip(&self.lengthscales)
                .map(|((a, b), l)| ((a - b) / l).powi(2))
                .sum();
            *o = self.signal_var * (-0.5 * r2).exp();
        }
    }

    fn predict_impl(&self, x: &[f64], mean: &mut [f64], mut grad: Option<&mut [f64]>) -> f64 {
        if !self.shapes_ok(x, mean) {
            mean.iter_mut().for_each(|v| *v = f64::NAN);
            return f64::NAN;
        }
        let (d, p, m) = (self.input_dim, self.output_dim, self.num_inducing());
        mean.iter_mut().for_each(|v| *v = 0.0);
        if let Some(g) = grad.as_deref_mut() {
            g.iter_mut().for_each(|v| *v = 0.0);
        }
        let mut ka = [0.0; BLOCK];
        let mut kb = [0.0; BLOCK];
        let mut qk = [0.0; BLOCK];
        let mut quad = 0.0;
        for a0 in (0..m).step_by(BLOCK) {
            let na = BLOCK.min(m - a0);
            self.kernel_block(x, a0, &mut ka[..na]);
            for (i, k) in ka[..na].iter().enumerate() {
                let w = &self.weights[(a0 + i) * p..(a0 + i + 1) * p];
                for (mu, wv) in mean.iter_mut().zip(w) {
                    *mu += k * wv;
                }
            }
            // qk = (Q k)_a, over all column blocks b.
            qk[..na].iter_mut().for_each(|v| *v = 0.0);
            for b0 in (0..m).step_by(BLOCK) {
                let nb = BLOCK.min(m - b0);
                let kbv: &[f64] = if b0 == a0 {
                    &ka[..na]
                } else {
                    self.kernel_block(x, b0, &mut kb[..nb]);
                    &kb[..nb]
                };
                // Q is symmetric: accumulate rows of Q (axpy, which vectorises) rather than
                // dot products (a serial floating-point reduction).
                for (j, kj) in kbv.iter().enumerate() {
                    let row = &self.var_matrix[(b0 + j) * m + a0..(b0 + j) * m + a0 + na];
                    for (q, r) in qk[..na].iter_mut().zip(row) {
                        *q += kj * r;
                    }
                }
            }
            quad += ka[..na].iter().zip(&qk[..na]).map(|(k, q)| k * q).sum::<f64>();
            if let Some(g) = grad.as_deref_mut() {
                // d var / dx_k = 2 sum_i (Qk)_i k_i (x_k - z_ik) / l_k^2 (before scale^2).
                for i in 0..na {
                    let zi = &self.inducing[(a0 + i) * d..(a0 + i + 1) * d];
                    let c = 2.0 * qk[i] * ka[i];
                    for ((gk, (xk, zk)), l) in
                        g.iter_mut().zip(x.iter().zip(zi)).zip(&self.lengthscales)
                    {
                        *gk += c * (xk - zk) / (l * l);
                    }
                }
            }
        }
        let s2 = self.output_scale * self.output_scale;
        for mu in mean.iter_mut() {
            *mu *= self.output_scale;
        }
        let var = self.signal_var - quad;
        if let Some(g) = grad {
            for gk in g.iter_mut() {
                *gk *= if var > 0.0 { s2 } else { 0.0 };
            }
        }
        s2 * var.max(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kmeans_pp_never_duplicates() {
        let x = [0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 1.0, 2.0, 2.0];
        let z = kmeans_pp(&x, 2, 5, 3);
        assert_eq!(z.len(), 6, "only three distinct inputs: {z:?}");
        let mut pts: Vec<(i64, i64)> = z.chunks(2).map(|c| (c[0] as i64, c[1] as i64)).collect();
        pts.sort();
        assert_eq!(pts, vec![(0, 0), (1, 1), (2, 2)]);
    }

    #[test]
    fn output_scale_is_rms() {
        assert_eq!(output_scale(&[0.0, 0.0]), 1.0);
        assert!((output_scale(&[3.0, -4.0]) - (12.5f64).sqrt()).abs() < 1e-12);
    }
}
