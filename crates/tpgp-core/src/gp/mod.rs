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

mod bound;
mod fit;
mod init;
mod predict;

use serde::{Deserialize, Serialize};

pub use bound::{collapsed_bound, pack_params};

use crate::optim::OptimError;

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
