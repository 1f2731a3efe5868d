//! Fitting a sparse GP: from data, from given hyperparameters, and refits on other data.

use faer::Mat;

use super::bound::{Problem, num_hyper, optimise, pack_params, predictive_with_jitter, unpack};
use super::init::{kmeans_pp, kmeans_pp_from, output_scale, random_subset, spread};
use super::{
    GpError, Hyperparameters, REFIT_JITTER_TRIES, SparseGp, SparseGpConfig, check_data,
    check_finite, check_positive,
};

/// Row-major copy of a faer matrix.
fn row_major(m: &Mat<f64>) -> Vec<f64> {
    (0..m.nrows()).flat_map(|i| (0..m.ncols()).map(move |j| m[(i, j)])).collect()
}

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
        Self::fit_from(x, y, input_dim, output_dim, config, None, None)
    }

    /// Fit on other data (honest cross-fitting, issue 17): as [`SparseGp::fit`] with
    /// `config` — inducing inputs chosen afresh by k-means++ on `x`, so none sits where only
    /// left-out data lie, and the bound optimised over hyperparameters and inducing inputs
    /// on `x` alone — but the hyperparameters start from this model's, so `config.max_iter`
    /// can be a fraction of a cold fit's.
    pub fn refit_warm(
        &self,
        x: &[f64],
        y: &[f64],
        config: &SparseGpConfig,
    ) -> Result<Self, GpError> {
        let h = self.hyperparameters();
        Self::check_model_parts(self.input_dim, &h, &self.inducing, self.jitter)?;
        Self::fit_from(x, y, self.input_dim, self.output_dim, config, Some(h), None)
    }

    /// Fit on data that extend this model's (incremental training, issue 21): the
    /// hyperparameters start from this model's and so do the inducing inputs, except the last
    /// `replace` of them, which k-means++ continued from the others re-places on `x` (so they
    /// go where the kept ones leave the data uncovered: the new data, mostly); up to
    /// `config.inducing` in all. Then `config.max_iter` iterations of the bound on `x`, as
    /// [`SparseGp::fit`] runs them.
    pub fn fit_warm(
        &self,
        x: &[f64],
        y: &[f64],
        config: &SparseGpConfig,
        replace: usize,
    ) -> Result<Self, GpError> {
        let (d, h) = (self.input_dim, self.hyperparameters());
        Self::check_model_parts(d, &h, &self.inducing, self.jitter)?;
        let n = check_data(x, y, d, self.output_dim, 2)?;
        let m = config.inducing.min(n);
        let rows = self.inducing.len() / d;
        let kept = rows.saturating_sub(replace).min(m);
        let z0 = kmeans_pp_from(x, d, &self.inducing[..kept * d], m, config.seed);
        Self::fit_from(x, y, d, self.output_dim, config, Some(h), Some(z0))
    }

    fn fit_from(
        x: &[f64],
        y: &[f64],
        input_dim: usize,
        output_dim: usize,
        config: &SparseGpConfig,
        warm: Option<Hyperparameters>,
        inducing: Option<Vec<f64>>,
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

        let z0 = inducing.unwrap_or_else(|| kmeans_pp(x, d, config.inducing.min(n), config.seed));
        let h0 = warm.unwrap_or_else(|| Hyperparameters {
            signal_var: 1.0,
            lengthscales: spread(x, d),
            noise_var: 0.05,
        });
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
}
