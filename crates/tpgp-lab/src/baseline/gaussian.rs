//! Multivariate Gaussians: log-density, affine maps, the product of Gaussians and Gaussian
//! mixture regression (conditioning on the leading coordinates).

use nalgebra::{DMatrix, DVector};

use super::BaselineError;

/// A multivariate normal distribution `N(mean, cov)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Gaussian {
    /// Mean.
    pub mean: DVector<f64>,
    /// Covariance (symmetric positive definite).
    pub cov: DMatrix<f64>,
}

pub(crate) const LN_2PI: f64 = 1.837_877_066_409_345_3;

/// Cholesky factor of a covariance, symmetrised first so rounding cannot make it fail.
pub(crate) fn cholesky(
    cov: &DMatrix<f64>,
    what: &str,
) -> Result<nalgebra::Cholesky<f64, nalgebra::Dyn>, BaselineError> {
    let sym = (cov + cov.transpose()) * 0.5;
    nalgebra::Cholesky::new(sym)
        .ok_or_else(|| BaselineError::NotPositiveDefinite { what: what.to_string() })
}

/// Inverse of a symmetric positive definite matrix; `what` names it in the error.
pub fn spd_inverse(cov: &DMatrix<f64>, what: &str) -> Result<DMatrix<f64>, BaselineError> {
    let inv = cholesky(cov, what)?.inverse();
    Ok((&inv + inv.transpose()) * 0.5)
}

impl Gaussian {
    /// Dimension of the space.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// `log N(x; mean, cov)`.
    pub fn log_density(&self, x: &DVector<f64>) -> Result<f64, BaselineError> {
        let chol = cholesky(&self.cov, "covariance of a Gaussian")?;
        Ok(log_density_chol(&chol, &self.mean, x))
    }

    /// The image under `y = A x + b`: `N(A mean + b, A cov A^T)`.
    pub fn transform(&self, a: &DMatrix<f64>, b: &DVector<f64>) -> Gaussian {
        let cov = a * &self.cov * a.transpose();
        Gaussian { mean: a * &self.mean + b, cov: (&cov + cov.transpose()) * 0.5 }
    }

    /// Conditional distribution of the trailing coordinates given the leading `input.len()`
    /// ones equal `input`: `mean_o + S_oi S_ii^-1 (input - mean_i)`,
    /// `S_oo - S_oi S_ii^-1 S_io`.
    pub fn condition(&self, input: &DVector<f64>) -> Result<Gaussian, BaselineError> {
        let (mean, cov, _) = self.condition_with_marginal(input)?;
        Ok(Gaussian { mean, cov })
    }

    /// Like [`Gaussian::condition`], also returning `log N(input; mean_i, S_ii)` (the input
    /// marginal's log-density, the GMR activation of this component).
    fn condition_with_marginal(
        &self,
        input: &DVector<f64>,
    ) -> Result<(DVector<f64>, DMatrix<f64>, f64), BaselineError> {
        let ni = input.len();
        let d = self.dim();
        if ni == 0 || ni >= d {
            return Err(BaselineError::Internal(format!(
                "conditioning a {d}-dimensional Gaussian on {ni} coordinates; expected 1..{d}"
            )));
        }
        let no = d - ni;
        let s_ii = self.cov.view((0, 0), (ni, ni)).into_owned();
        let s_oi = self.cov.view((ni, 0), (no, ni)).into_owned();
        let s_oo = self.cov.view((ni, ni), (no, no)).into_owned();
        let mean_i = self.mean.rows(0, ni).into_owned();
        let mean_o = self.mean.rows(ni, no).into_owned();
        let chol = cholesky(&s_ii, "input block of a component's covariance")?;
        let log_marginal = log_density_chol(&chol, &mean_i, input);
        // gain = S_oi S_ii^-1, computed as (S_ii^-1 S_io)^T.
        let gain = chol.solve(&s_oi.transpose()).transpose();
        let mean = mean_o + &gain * (input - mean_i);
        let cov = s_oo - &gain * s_oi.transpose();
        Ok((mean, (&cov + cov.transpose()) * 0.5, log_marginal))
    }
}

pub(crate) fn log_density_chol(
    chol: &nalgebra::Cholesky<f64, nalgebra::Dyn>,
    mean: &DVector<f64>,
    x: &DVector<f64>,
) -> f64 {
    let l = chol.l_dirty();
    let diff = x - mean;
    let z = l.solve_lower_triangular(&diff).unwrap_or(diff);
    let log_det: f64 = (0..l.nrows()).map(|i| l[(i, i)].ln()).sum::<f64>() * 2.0;
    -0.5 * (x.len() as f64 * LN_2PI + log_det + z.norm_squared())
}

/// Product of Gaussians: `prod_j N(x; m_j, S_j)` is proportional to `N(x; m, S)` with
/// `S = (sum_j S_j^-1)^-1` and `m = S sum_j S_j^-1 m_j` (Calinon 2016, eq. 5).
pub fn product(factors: &[Gaussian]) -> Result<Gaussian, BaselineError> {
    let first = factors
        .first()
        .ok_or_else(|| BaselineError::Internal("product of no Gaussians".to_string()))?;
    let d = first.dim();
    let mut precision = DMatrix::zeros(d, d);
    let mut info = DVector::zeros(d);
    for (j, g) in factors.iter().enumerate() {
        if g.dim() != d {
            return Err(BaselineError::Internal(format!(
                "product of Gaussians of dimensions {d} and {} (factor {j})",
                g.dim()
            )));
        }
        let p = spd_inverse(&g.cov, &format!("covariance of factor {j} of a product"))?;
        info += &p * &g.mean;
        precision += p;
    }
    let cov = spd_inverse(&precision, "summed precision of a Gaussian product")?;
    let mean = &cov * info;
    Ok(Gaussian { mean, cov })
}

/// Gaussian mixture regression: condition the mixture `sum_k priors[k] N(components[k])` on
/// its leading coordinates being `input`.
///
/// Returns the conditional mixture's mean and covariance (law of total covariance:
/// `sum_k h_k (S_k + m_k m_k^T) - m m^T`) and the activations `h_k`, computed with
/// log-sum-exp so that inputs far from every component still give finite weights.
pub fn gmr(
    priors: &[f64],
    components: &[Gaussian],
    input: &DVector<f64>,
) -> Result<(Gaussian, Vec<f64>), BaselineError> {
    if priors.len() != components.len() || components.is_empty() {
        return Err(BaselineError::Internal(format!(
            "GMR with {} priors and {} components",
            priors.len(),
            components.len()
        )));
    }
    let mut conditionals = Vec::with_capacity(components.len());
    let mut logw = Vec::with_capacity(components.len());
    for (p, c) in priors.iter().zip(components) {
        let (m, s, lm) = c.condition_with_marginal(input)?;
        logw.push(if *p > 0.0 { p.ln() + lm } else { f64::NEG_INFINITY });
        conditionals.push((m, s));
    }
    let h = normalise_log_weights(&logw)
        .ok_or_else(|| BaselineError::Internal("GMR activations are all zero".to_string()))?;
    let no = conditionals[0].0.len();
    let mut mean = DVector::zeros(no);
    let mut second = DMatrix::zeros(no, no);
    for (hk, (m, s)) in h.iter().zip(&conditionals) {
        mean += m * *hk;
        second += (s + m * m.transpose()) * *hk;
    }
    let cov = second - &mean * mean.transpose();
    Ok((Gaussian { mean, cov: (&cov + cov.transpose()) * 0.5 }, h))
}

/// [`gmr`] on one scalar input coordinate, prepared once for many input values (a progress
/// grid). For a scalar input each component's regression gain `S_oi / S_ii`, conditional
/// covariance `S_oo - S_oi S_io / S_ii` and input marginal do not depend on the input value,
/// so they are computed here once instead of at every value; [`ScalarGmr::at`] then only
/// weighs them. Same result as [`gmr`] up to rounding.
#[derive(Debug, Clone)]
pub struct ScalarGmr {
    components: Vec<ScalarComponent>,
}

#[derive(Debug, Clone)]
struct ScalarComponent {
    /// `ln prior` (`-inf` for a zero prior).
    log_prior: f64,
    mean_in: f64,
    var_in: f64,
    /// `ln var_in + ln 2 pi`.
    log_norm: f64,
    mean_out: DVector<f64>,
    gain: DVector<f64>,
    cov: DMatrix<f64>,
}

impl ScalarGmr {
    /// Prepare the mixture `sum_k priors[k] N(components[k])` for conditioning on its first
    /// coordinate.
    pub fn new(priors: &[f64], components: &[Gaussian]) -> Result<Self, BaselineError> {
        if priors.len() != components.len() || components.is_empty() {
            return Err(BaselineError::Internal(format!(
                "GMR with {} priors and {} components",
                priors.len(),
                components.len()
            )));
        }
        let d = components[0].dim();
        if d < 2 {
            return Err(BaselineError::Internal(format!(
                "conditioning a {d}-dimensional Gaussian on 1 coordinate; expected 1..{d}"
            )));
        }
        let mut out = Vec::with_capacity(components.len());
        for (p, c) in priors.iter().zip(components) {
            if c.dim() != d {
                return Err(BaselineError::Internal(format!(
                    "GMR components of dimensions {d} and {}",
                    c.dim()
                )));
            }
            let var_in = c.cov[(0, 0)];
            if !(var_in.is_finite() && var_in > 0.0) {
                return Err(BaselineError::NotPositiveDefinite {
                    what: "input block of a component's covariance".to_string(),
                });
            }
            let s_oi = c.cov.view((1, 0), (d - 1, 1)).column(0).into_owned();
            let gain = &s_oi / var_in;
            let cov = c.cov.view((1, 1), (d - 1, d - 1)) - &gain * s_oi.transpose();
            out.push(ScalarComponent {
                log_prior: if *p > 0.0 { p.ln() } else { f64::NEG_INFINITY },
                mean_in: c.mean[0],
                var_in,
                log_norm: var_in.ln() + LN_2PI,
                mean_out: c.mean.rows(1, d - 1).into_owned(),
                gain,
                cov: (&cov + cov.transpose()) * 0.5,
            });
        }
        Ok(Self { components: out })
    }

    /// The conditional mean and covariance of the other coordinates given the first is `t`.
    pub fn at(&self, t: f64) -> Result<Gaussian, BaselineError> {
        let logw: Vec<f64> = self
            .components
            .iter()
            .map(|c| {
                let z = t - c.mean_in;
                c.log_prior - 0.5 * (c.log_norm + z * z / c.var_in)
            })
            .collect();
        let h = normalise_log_weights(&logw)
            .ok_or_else(|| BaselineError::Internal("GMR activations are all zero".to_string()))?;
        let no = self.components[0].mean_out.len();
        let mut mean = DVector::zeros(no);
        let mut second = DMatrix::zeros(no, no);
        let mut m = DVector::zeros(no);
        for (hk, c) in h.iter().zip(&self.components) {
            m.copy_from(&c.mean_out);
            m.axpy(t - c.mean_in, &c.gain, 1.0);
            mean.axpy(*hk, &m, 1.0);
            second += &c.cov * *hk;
            second.ger(*hk, &m, &m, 1.0);
        }
        let cov = second - &mean * mean.transpose();
        Ok(Gaussian { mean, cov: (&cov + cov.transpose()) * 0.5 })
    }
}

/// `exp(l_k - logsumexp(l))`; `None` when every entry is `-inf` or any is NaN.
pub(crate) fn normalise_log_weights(logw: &[f64]) -> Option<Vec<f64>> {
    let max = logw.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() || logw.iter().any(|v| v.is_nan()) {
        return None;
    }
    let w: Vec<f64> = logw.iter().map(|l| (l - max).exp()).collect();
    let total: f64 = w.iter().sum();
    Some(w.into_iter().map(|v| v / total).collect())
}

/// `logsumexp(l)`; `-inf` for an empty slice or all `-inf`.
pub(crate) fn log_sum_exp(logw: &[f64]) -> f64 {
    let max = logw.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() {
        return max;
    }
    max + logw.iter().map(|l| (l - max).exp()).sum::<f64>().ln()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_dimensional_product_closed_form() {
        let a =
            Gaussian { mean: DVector::from_vec(vec![1.0]), cov: DMatrix::from_element(1, 1, 4.0) };
        let b =
            Gaussian { mean: DVector::from_vec(vec![3.0]), cov: DMatrix::from_element(1, 1, 1.0) };
        let p = product(&[a, b]).unwrap();
        // 1/s = 1/4 + 1/1, m = s (1/4 + 3/1).
        let s = 1.0 / (0.25 + 1.0);
        assert!((p.cov[(0, 0)] - s).abs() < 1e-14);
        assert!((p.mean[0] - s * (0.25 + 3.0)).abs() < 1e-14);
    }

    #[test]
    fn log_density_closed_form() {
        let g = Gaussian {
            mean: DVector::from_vec(vec![1.0, -1.0]),
            cov: DMatrix::from_row_slice(2, 2, &[2.0, 0.0, 0.0, 0.5]),
        };
        let x = DVector::from_vec(vec![2.0, 0.0]);
        let expect = -(2.0 * std::f64::consts::PI).ln()
            - 0.5 * (1.0f64).ln()
            - 0.5 * (1.0 / 2.0 + 1.0 / 0.5);
        assert!((g.log_density(&x).unwrap() - expect).abs() < 1e-12);
    }

    #[test]
    fn log_sum_exp_is_stable() {
        assert!((log_sum_exp(&[-1000.0, -1000.0]) - (-1000.0 + 2f64.ln())).abs() < 1e-12);
        let w = normalise_log_weights(&[-1e4, -1e4 - 1.0]).unwrap();
        assert!((w[0] - 1.0 / (1.0 + (-1f64).exp())).abs() < 1e-12);
        assert!(normalise_log_weights(&[f64::NEG_INFINITY]).is_none());
    }
}
