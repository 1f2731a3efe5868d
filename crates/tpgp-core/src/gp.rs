//! Sparse Gaussian process regression: the local policies (paper section IV-C).
//!
//! INTERFACE DRAFT: the fitting and prediction code is being written; the struct layout and
//! signatures below are the contract the rest of the crate builds on.

use serde::{Deserialize, Serialize};

/// Errors from fitting or evaluating a sparse GP.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GpError {
    /// Not yet available.
    #[error("sparse GP fitting is not available yet")]
    Unavailable,
}

/// Settings for fitting one sparse GP.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SparseGpConfig {
    /// Number of inducing points M.
    pub inducing: usize,
    /// Maximum optimiser iterations.
    pub max_iter: usize,
    /// Whether inducing locations are optimised (else they stay at their initialisation).
    pub learn_inducing: bool,
    /// Seed for the initialisation of the inducing points.
    pub seed: u64,
}

impl Default for SparseGpConfig {
    fn default() -> Self {
        Self { inducing: 60, max_iter: 150, learn_inducing: true, seed: 0 }
    }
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
    /// Final collapsed bound per training point (fit quality).
    pub bound_per_point: f64,
}

impl SparseGp {
    /// Fit on `x` (N x input_dim row-major) and `y` (N x output_dim row-major) by maximising the
    /// collapsed (Titsias) bound over hyperparameters and inducing locations.
    pub fn fit(
        _x: &[f64],
        _y: &[f64],
        _input_dim: usize,
        _output_dim: usize,
        _config: &SparseGpConfig,
    ) -> Result<Self, GpError> {
        Err(GpError::Unavailable)
    }

    /// Keep kernel, noise and inducing inputs; recompute the optimal q(u) for new data
    /// (used by cross-fitting).
    pub fn refit(&self, _x: &[f64], _y: &[f64]) -> Result<Self, GpError> {
        Err(GpError::Unavailable)
    }

    /// Number of inducing points M.
    pub fn num_inducing(&self) -> usize {
        self.inducing.len() / self.input_dim.max(1)
    }

    /// Predictive mean into `mean` (output_dim) and latent variance (returned), physical units.
    pub fn predict(&self, _x: &[f64], _mean: &mut [f64]) -> f64 {
        f64::NAN
    }

    /// As [`SparseGp::predict`], plus the gradient of the variance with respect to the input
    /// into `grad` (input_dim).
    pub fn predict_with_grad(&self, _x: &[f64], _mean: &mut [f64], _grad: &mut [f64]) -> f64 {
        f64::NAN
    }
}
