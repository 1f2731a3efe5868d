//! The frame-relevance classifier (paper section IV-D): relevance weights alpha(phi) as the
//! softmax of one latent GP function of progress per frame.
//!
//! Training is self-supervised (eqs. 12-15): for every training sample we know, per frame, the
//! cosine similarity `C_s` between that frame's local prediction (rotated to the world) and the
//! demonstrated displacement, and the sign `g` of the change of that local policy's variance along
//! the demonstration. The loss `J = J_s + lambda_g J_g` is linear in alpha, so on its own its
//! optimum runs off to one-hot infinity; the whitened GP prior `1/2 |u|^2` keeps the latent
//! functions finite and smooth. Samples during dwells (near-zero displacement) carry no direction
//! and are down-weighted by the caller.
//!
//! One addition to the paper's loss, for frames whose local policy knows nothing where the robot
//! is (a frame no demonstration visits, the next goal's frame at a hand-over): a cost
//! `lambda_v u` per frame, `u` the local GP's predictive variance over its prior variance at the
//! sample. The paper's costs give such a frame about 0 (its prediction points nowhere in
//! particular), which beats the relevant frames wherever their costs are poor (at a hand-over,
//! where the demonstrations' timing disagrees, the just-reached frame's variance rises along
//! phi and J_g counts against it); with `lambda_v` a frame must also be certain to win.
//!
//! Where no frame explains the motion (leaving a start that is fixed in the world, which no
//! frame's local policy predicts) the costs are noise, and the loss hands the weight to
//! whichever frame the noise favours, at times one no demonstration visits (0.76-0.995 on 10
//! of 40 two_frame_irrelevant sets). What the costs do not say there the alignment does: the
//! demonstrations share no point in that frame's coordinates, so it holds no goal. Its latent
//! function's prior mean lies `unvisited_offset` below the others' (the caller's
//! [`RelevanceData::prior_offset`]). That is a prior, not a clip: noise over a short stretch
//! does not lift the frame, but where its local policy clearly explains the motion for a
//! stretch it still wins (unit test); frames with goals are left alone.
//!
//! An option, off by default, for the same stretches: a constant per frame in its latent
//! function, with prior variance `bias_var` (a constant kernel component). A frame the
//! demonstrations follow nowhere gets a low constant; but it also moves the weights of the
//! frames that are followed (at a start where the costs are noise, towards the frame followed
//! longest), and cost letter success on some sets (docs/generalisation.md).

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::optim::{LbfgsOptions, minimize};

/// Along which step the sign g of eq. 14 reads a local policy's variance change.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VarianceChange {
    /// The paper's: from one training input of the demonstration to the next, progress
    /// included. Between two inputs phi advances too, so the sign also says whether the other
    /// demonstrations were still there at the later phi: at a dwell whose length varies they
    /// are not, and the relevant frame's variance rises.
    Demonstration,
    /// Along the local policy's own predicted displacement at fixed progress (the directional
    /// derivative of its variance): "does following this frame's prediction lead to
    /// certainty", the question the paper asks of g. No change worth the name reads as
    /// -(1 - u), u the frame's relative variance there: a frame that is already certain stays
    /// so, which counts as much as getting there.
    #[default]
    Prediction,
}

/// Settings of the relevance classifier.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClassifierConfig {
    /// Inducing points, on a uniform grid over [0, 1].
    pub inducing: usize,
    /// Kernel lengthscale over phi (smoothness of the relevance switch).
    pub lengthscale: f64,
    /// Kernel signal variance.
    pub signal_var: f64,
    /// Prior variance of each frame's constant latent offset (module docs); 0: none (the
    /// default and the paper's). 4 kept the unvisited frame out on every set measured; much
    /// larger (16 against `signal_var` 1) and the constant of the frame followed longest held
    /// a frame followed briefly down where it should win.
    pub bias_var: f64,
    /// How far below the others the prior mean of the latent function lies for a frame the
    /// alignment finds no goal in (module docs); 0: no offset (the paper's). Large enough that
    /// noise over a short stretch does not lift such a frame, small enough that the optimiser
    /// still lifts it where it explains the motion (why 7: docs/defaults.md).
    pub unvisited_offset: f64,
    /// Weight lambda_g of the variance term J_g (eq. 15); 0 gives the paper's ablation.
    pub lambda_g: f64,
    /// Weight lambda_v of the uncertainty cost (module docs); 0 gives the paper's loss.
    pub lambda_v: f64,
    /// How the caller reads the sign g ([`RelevanceData::variance_sign`]); kept here so that
    /// one configuration says what the classifier was trained on.
    pub variance_change: VarianceChange,
    /// Weight of the GP prior term relative to the summed per-sample loss.
    pub prior_weight: f64,
    /// Optimiser iterations.
    pub max_iter: usize,
}

impl Default for ClassifierConfig {
    fn default() -> Self {
        Self {
            inducing: 20,
            lengthscale: 0.08,
            signal_var: 1.0,
            bias_var: 0.0,
            unvisited_offset: 7.0,
            lambda_g: 1.0,
            lambda_v: 0.5,
            variance_change: VarianceChange::Prediction,
            prior_weight: 0.1,
            max_iter: 300,
        }
    }
}

impl ClassifierConfig {
    /// Check every setting's range, as [`Classifier::fit`] needs them (training checks them
    /// before its first stage).
    pub fn check(&self) -> Result<(), ClassifierError> {
        if self.inducing < 2 {
            return Err(ClassifierError::Config(format!(
                "inducing must be at least 2, got {}",
                self.inducing
            )));
        }
        for (name, v) in [
            ("lengthscale", self.lengthscale),
            ("signal_var", self.signal_var),
            ("prior_weight", self.prior_weight),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ClassifierError::Config(format!("{name} must be positive, got {v}")));
            }
        }
        for (name, v) in [
            ("lambda_g", self.lambda_g),
            ("lambda_v", self.lambda_v),
            ("bias_var", self.bias_var),
            ("unvisited_offset", self.unvisited_offset),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ClassifierError::Config(format!("{name} must be >= 0, got {v}")));
            }
        }
        Ok(())
    }
}

/// Errors from training the classifier.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ClassifierError {
    /// Inputs of inconsistent length.
    #[error("classifier data: {what} has {got} entries, expected {expected}")]
    Shape {
        /// Which array.
        what: &'static str,
        /// Entries given.
        got: usize,
        /// Entries expected.
        expected: usize,
    },
    /// A non-finite value in the data.
    #[error("classifier data: {what}[{index}] is not finite")]
    NonFinite {
        /// Which array.
        what: &'static str,
        /// Where.
        index: usize,
    },
    /// Bad configuration.
    #[error("classifier config: {0}")]
    Config(String),
    /// The kernel matrix could not be factorised even with the largest jitter tried.
    #[error(
        "classifier kernel matrix is not positive definite even with relative jitter {jitter:e}; \
         lower `lengthscale` or `inducing` in ClassifierConfig (inducing points closer than a \
         lengthscale make it singular)"
    )]
    NotPositiveDefinite {
        /// Largest jitter tried, relative to `signal_var`.
        jitter: f64,
    },
    /// The optimiser failed.
    #[error("classifier optimisation failed: {0}")]
    Optimiser(String),
}

/// Self-supervised training data: `n` samples, `frames` frames.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RelevanceData {
    /// Progress of each sample.
    pub phi: Vec<f64>,
    /// `n x frames` row-major cosine similarities `C_s(T_m^-1 ds^(m), y^(0))` (eq. 12).
    pub similarity: Vec<f64>,
    /// `n x frames` row-major `g^(m)` in [-1, 1]: the sign of the local variance change (how
    /// the caller reads it: [`VarianceChange`]).
    pub variance_sign: Vec<f64>,
    /// Per-sample weight (0 drops a sample, e.g. during a dwell).
    pub weight: Vec<f64>,
    /// `n x frames` row-major: each frame's local predictive variance at the sample over its
    /// prior variance, in [0, 1]. Empty: no uncertainty cost (as with `lambda_v` 0).
    pub uncertainty: Vec<f64>,
    /// Per frame, a fixed offset of its latent function: the mean of its prior (empty: 0 for
    /// every frame). Training puts [`ClassifierConfig::unvisited_offset`] below zero here for
    /// a frame the alignment finds no goal in.
    pub prior_offset: Vec<f64>,
}

/// Per-sample, per-frame cost `c_im` so that `J = sum_i w_i sum_m alpha_m c_im`
/// (eqs. 13-15: `-C_s + lambda_g g`, the g term only where `C_s > 0`; plus `lambda_v u`).
fn costs(data: &RelevanceData, lambda_g: f64, lambda_v: f64) -> Vec<f64> {
    data.similarity
        .iter()
        .zip(&data.variance_sign)
        .enumerate()
        .map(|(k, (&cs, &g))| {
            let u = data.uncertainty.get(k).copied().unwrap_or(0.0);
            -cs + if cs > 0.0 { lambda_g * g } else { 0.0 } + lambda_v * u
        })
        .collect()
}

/// A trained relevance classifier.
///
/// Latent function of frame m: `f_m(phi) = bias[m] + sum_j k(phi, z_j) coefficients[m * M + j]` with
/// `k(a, b) = signal_var * exp(-(a - b)^2 / (2 lengthscale^2))`; `alpha = softmax(f)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Classifier {
    /// Number of frames m.
    pub frames: usize,
    /// Inducing locations on [0, 1] (M of them).
    pub inducing: Vec<f64>,
    /// Kernel lengthscale over phi.
    pub lengthscale: f64,
    /// Kernel signal variance.
    pub signal_var: f64,
    /// frames x M row-major coefficients of the latent functions.
    pub coefficients: Vec<f64>,
    /// Each frame's constant latent offset (empty: none): the fitted constant of `bias_var` plus
    /// the prior offset of a frame without a goal.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub bias: Vec<f64>,
}

/// Jitter on the diagonal of the classifier's K(Z,Z), relative to the signal variance.
const JITTER: f64 = 1e-6;
/// How often the jitter is multiplied by 10 when the factorisation fails.
const JITTER_TRIES: usize = 5;

/// Cholesky factor of `k + jitter sv I`, raising the jitter 10x up to [`JITTER_TRIES`] times.
fn cholesky_with_jitter(
    k: &DMatrix<f64>,
    sv: f64,
) -> Result<nalgebra::Cholesky<f64, nalgebra::Dyn>, ClassifierError> {
    let mut jitter = JITTER;
    for t in 0..JITTER_TRIES {
        if t > 0 {
            jitter *= 10.0;
        }
        let shifted = k + DMatrix::identity(k.nrows(), k.ncols()) * (jitter * sv);
        if let Some(c) = shifted.cholesky() {
            let l = c.l_dirty();
            if (0..l.nrows()).all(|i| l[(i, i)].is_finite() && l[(i, i)] > 0.0) {
                return Ok(c);
            }
        }
    }
    Err(ClassifierError::NotPositiveDefinite { jitter })
}

impl Classifier {
    /// Relevance weights at progress `phi` into `out` (length `frames`).
    ///
    /// Always in [0, 1] and summing to 1 (up to rounding), for any `phi` and any parameters:
    /// a latent value that overflows saturates at +-`f64::MAX` and a NaN one (NaN `phi`,
    /// a zero lengthscale) counts as -`f64::MAX`, so the weight goes to the frames with the
    /// largest latent value and is uniform when every latent value is NaN.
    /// `out` shorter than `frames` is filled as far as it goes (callers size it from
    /// [`Classifier::frames`]); a model whose coefficient array is too short reads the
    /// missing coefficients as 0.
    pub fn weights(&self, phi: f64, out: &mut [f64]) {
        let mut kernel = vec![0.0; self.inducing.len()];
        self.weights_into(phi, &mut kernel, out);
    }

    /// [`Classifier::weights`] without allocating: `kernel` (one entry per inducing point) is
    /// scratch. The kernel over phi is evaluated once for all frames.
    pub(crate) fn weights_into(&self, phi: f64, kernel: &mut [f64], out: &mut [f64]) {
        let m = self.inducing.len();
        let inv = 1.0 / (2.0 * self.lengthscale * self.lengthscale);
        for (e, z) in kernel.iter_mut().zip(&self.inducing) {
            let d = phi - z;
            *e = (-d * d * inv).exp();
        }
        let frames = self.frames.min(out.len());
        let out = &mut out[..frames];
        for (f, o) in out.iter_mut().enumerate() {
            let c = self.coefficients.get(f * m..(f + 1) * m).unwrap_or(&[]);
            let mut s = self.bias.get(f).copied().unwrap_or(0.0);
            for (e, b) in kernel.iter().zip(c) {
                s += self.signal_var * e * b;
            }
            *o = if s.is_nan() { -f64::MAX } else { s.clamp(-f64::MAX, f64::MAX) };
        }
        normalise_log_weights(out);
    }
}

/// Softmax in place: log weights (the classifier's latent values, or the step's confidence
/// log weights) into weights summing to 1, shifted by the largest so nothing overflows.
pub(crate) fn normalise_log_weights(w: &mut [f64]) {
    let max = w.iter().fold(f64::NEG_INFINITY, |m, v| m.max(*v));
    let mut total = 0.0;
    for v in w.iter_mut() {
        *v = (*v - max).exp();
        total += *v;
    }
    for v in w.iter_mut() {
        *v /= total;
    }
}

/// Squared-exponential kernel over phi.
fn kernel(a: f64, b: f64, lengthscale: f64, signal_var: f64) -> f64 {
    let d = a - b;
    signal_var * (-d * d / (2.0 * lengthscale * lengthscale)).exp()
}

/// The loss of [`Classifier::fit`]: everything it needs but the whitened parameters `u`.
struct Loss<'a> {
    /// `n x P` whitened features (the constant's column last, when there is one).
    features: &'a DMatrix<f64>,
    /// `n x frames` row-major per-sample costs.
    cost: &'a [f64],
    /// Per-sample weights.
    weight: &'a [f64],
    frames: usize,
    /// Per frame, the mean of its latent function's prior (empty: 0).
    offset: &'a [f64],
    /// Weight of the prior term `1/2 |u|^2`.
    prior_weight: f64,
}

impl Loss<'_> {
    /// The objective at `u` (frames x P) and its gradient into `grad`.
    fn value(&self, u: &[f64], grad: &mut [f64]) -> f64 {
        let Loss { features, cost, weight, frames, offset, prior_weight } = *self;
        let n = features.nrows();
        let mc = features.ncols();
        let mut value = 0.0;
        grad.iter_mut().for_each(|g| *g = 0.0);
        let mut f = vec![0.0; frames];
        let mut alpha = vec![0.0; frames];
        for i in 0..n {
            if weight[i] == 0.0 {
                continue;
            }
            for (m, fm) in f.iter_mut().enumerate() {
                *fm = offset.get(m).copied().unwrap_or(0.0)
                    + (0..mc).map(|j| features[(i, j)] * u[m * mc + j]).sum::<f64>();
            }
            let max = f.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let mut total = 0.0;
            for (a, fm) in alpha.iter_mut().zip(&f) {
                *a = (fm - max).exp();
                total += *a;
            }
            alpha.iter_mut().for_each(|a| *a /= total);
            let c = &cost[i * frames..(i + 1) * frames];
            let mean: f64 = alpha.iter().zip(c).map(|(a, c)| a * c).sum();
            value += weight[i] * mean;
            for m in 0..frames {
                // d/df_m of sum_k alpha_k c_k = alpha_m (c_m - mean) (softmax Jacobian).
                let r = weight[i] * alpha[m] * (c[m] - mean);
                for j in 0..mc {
                    grad[m * mc + j] += r * features[(i, j)];
                }
            }
        }
        for (g, x) in grad.iter_mut().zip(u) {
            *g += prior_weight * x;
        }
        value + 0.5 * prior_weight * u.iter().map(|x| x * x).sum::<f64>()
    }
}

impl Classifier {
    /// Train on self-supervised relevance data for `frames` frames.
    pub fn fit(
        data: &RelevanceData,
        frames: usize,
        config: &ClassifierConfig,
    ) -> Result<Classifier, ClassifierError> {
        let n = data.phi.len();
        let uncertainty = (!data.uncertainty.is_empty() || config.lambda_v != 0.0).then_some((
            "uncertainty",
            data.uncertainty.len(),
            n * frames,
        ));
        for (what, len, expected) in [
            ("similarity", data.similarity.len(), n * frames),
            ("variance_sign", data.variance_sign.len(), n * frames),
            ("weight", data.weight.len(), n),
        ]
        .into_iter()
        .chain(uncertainty)
        {
            if len != expected {
                return Err(ClassifierError::Shape { what, got: len, expected });
            }
        }
        if !data.prior_offset.is_empty() && data.prior_offset.len() != frames {
            let got = data.prior_offset.len();
            return Err(ClassifierError::Shape { what: "prior_offset", got, expected: frames });
        }
        for (what, v) in [
            ("prior_offset", &data.prior_offset),
            ("phi", &data.phi),
            ("similarity", &data.similarity),
            ("variance_sign", &data.variance_sign),
            ("weight", &data.weight),
            ("uncertainty", &data.uncertainty),
        ] {
            if let Some(index) = v.iter().position(|x| !x.is_finite()) {
                return Err(ClassifierError::NonFinite { what, index });
            }
        }
        if frames == 0 {
            return Err(ClassifierError::Config("at least one frame is needed".into()));
        }
        config.check()?;
        let mc = config.inducing;
        let (ls, sv) = (config.lengthscale, config.signal_var);
        let inducing: Vec<f64> = (0..mc).map(|j| j as f64 / (mc - 1) as f64).collect();
        let kzz = DMatrix::from_fn(mc, mc, |a, b| kernel(inducing[a], inducing[b], ls, sv));
        let chol = cholesky_with_jitter(&kzz, sv)?;
        let not_pd = || ClassifierError::NotPositiveDefinite { jitter: JITTER };
        // Whitened features: f(phi) = k(phi, Z) L^-T u, so features = K_xZ L^-T.
        let kxz = DMatrix::from_fn(n, mc, |i, j| kernel(data.phi[i], inducing[j], ls, sv));
        let l = chol.l();
        let whitened =
            l.solve_lower_triangular(&kxz.transpose()).map(|f| f.transpose()).ok_or_else(not_pd)?;
        // The constant component, whitened: one more feature, sqrt(bias_var) everywhere.
        let with_bias = config.bias_var > 0.0;
        let features =
            if with_bias { whitened.insert_column(mc, config.bias_var.sqrt()) } else { whitened };
        let np = features.ncols();
        let cost = costs(data, config.lambda_g, config.lambda_v);
        let offset = &data.prior_offset;
        let loss = Loss {
            features: &features,
            cost: &cost,
            weight: &data.weight,
            frames,
            offset,
            prior_weight: config.prior_weight,
        };
        let opts = LbfgsOptions { max_iter: config.max_iter, ..LbfgsOptions::default() };
        let result = minimize(|u, g| loss.value(u, g), vec![0.0; frames * np], &opts)
            .map_err(|e| ClassifierError::Optimiser(e.to_string()))?;
        // Coefficients beta_m = L^-T u_m so that f_m(phi) = k(phi, Z) beta_m.
        let mut coefficients = vec![0.0; frames * mc];
        let with_offset = offset.iter().any(|&o| o != 0.0);
        let mut bias = Vec::new();
        for m in 0..frames {
            let um = DVector::from_column_slice(&result.x[m * np..m * np + mc]);
            let beta = l.transpose().solve_upper_triangular(&um).ok_or_else(not_pd)?;
            coefficients[m * mc..(m + 1) * mc].copy_from_slice(beta.as_slice());
            if with_bias || with_offset {
                let fitted =
                    if with_bias { config.bias_var.sqrt() * result.x[m * np + mc] } else { 0.0 };
                bias.push(fitted + offset.get(m).copied().unwrap_or(0.0));
            }
        }
        if let Some(index) = coefficients.iter().position(|c| !c.is_finite()) {
            return Err(ClassifierError::NonFinite { what: "fitted coefficients", index });
        }
        if let Some(index) = bias.iter().position(|c| !c.is_finite()) {
            return Err(ClassifierError::NonFinite { what: "fitted bias", index });
        }
        Ok(Classifier { frames, inducing, lengthscale: ls, signal_var: sv, coefficients, bias })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn switching_data(n: usize) -> RelevanceData {
        // Frame 0 explains the first half, frame 1 the second; frame 2 never.
        let mut d = RelevanceData::default();
        for i in 0..n {
            let phi = i as f64 / (n - 1) as f64;
            d.phi.push(phi);
            let first = phi < 0.5;
            d.similarity.extend([
                if first { 0.9 } else { 0.1 },
                if first { 0.2 } else { 0.95 },
                -0.3,
            ]);
            d.variance_sign.extend([if first { -1.0 } else { 1.0 }, -1.0, 1.0]);
            d.uncertainty.extend([
                if first { 0.1 } else { 0.5 },
                if first { 0.6 } else { 0.2 },
                0.3,
            ]);
            d.weight.push(1.0);
        }
        d
    }

    #[test]
    fn gradient_matches_finite_differences() {
        let d = switching_data(40);
        let cfg = ClassifierConfig { inducing: 6, ..Default::default() };
        let mc = cfg.inducing;
        let inducing: Vec<f64> = (0..mc).map(|j| j as f64 / (mc - 1) as f64).collect();
        // With the per-frame constant's feature (sqrt(bias_var) = 2) as the last column.
        let feats = DMatrix::from_fn(40, mc, |i, j| kernel(d.phi[i], inducing[j], 0.2, 1.0) * 0.7)
            .insert_column(mc, 2.0);
        let cost = costs(&d, 0.5, 0.3);
        // A fixed offset per frame (the unvisited frame's prior mean) shifts the latents.
        let offset = [0.5, 0.0, -2.0];
        let loss = Loss {
            features: &feats,
            cost: &cost,
            weight: &d.weight,
            frames: 3,
            offset: &offset,
            prior_weight: 0.7,
        };
        let u: Vec<f64> = (0..3 * (mc + 1)).map(|i| ((i * 37 % 11) as f64 - 5.0) * 0.3).collect();
        let mut g = vec![0.0; u.len()];
        loss.value(&u, &mut g);
        let mut scratch = vec![0.0; u.len()];
        for k in 0..u.len() {
            let h = 1e-6;
            let mut up = u.clone();
            up[k] += h;
            let fp = loss.value(&up, &mut scratch);
            up[k] -= 2.0 * h;
            let fm = loss.value(&up, &mut scratch);
            let fd = (fp - fm) / (2.0 * h);
            assert!((fd - g[k]).abs() < 1e-6 * (1.0 + fd.abs()), "param {k}: fd {fd} vs {}", g[k]);
        }
    }

    #[test]
    fn learns_a_switch_and_weights_sum_to_one() {
        let d = switching_data(200);
        let c = Classifier::fit(&d, 3, &ClassifierConfig::default()).unwrap();
        let mut a = [0.0; 3];
        c.weights(0.15, &mut a);
        assert!(a[0] > 0.9, "{a:?}");
        c.weights(0.85, &mut a);
        assert!(a[1] > 0.9, "{a:?}");
        for k in 0..=100 {
            c.weights(k as f64 / 100.0, &mut a);
            assert!((a.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            assert!(a[2] < 0.05, "irrelevant frame weight {} at phi {}", a[2], k);
        }
    }

    /// The stored coefficients must be the optimum of the objective the classifier states:
    /// rebuild the whitened parameters `u = L^T beta`, build the features with an explicit
    /// inverse of `L`, and check the gradient there vanishes.
    #[test]
    fn stored_coefficients_are_the_optimum() {
        let d = switching_data(60);
        let cfg =
            ClassifierConfig { inducing: 8, max_iter: 2000, bias_var: 2.0, ..Default::default() };
        let c = Classifier::fit(&d, 3, &cfg).unwrap();
        let mc = cfg.inducing;
        let kzz = DMatrix::from_fn(mc, mc, |a, b| {
            kernel(c.inducing[a], c.inducing[b], c.lengthscale, c.signal_var)
                + if a == b { 1e-6 * c.signal_var } else { 0.0 }
        });
        let l = kzz.cholesky().unwrap().l();
        let l_inv = l.clone().try_inverse().unwrap();
        let kxz = DMatrix::from_fn(60, mc, |i, j| {
            kernel(d.phi[i], c.inducing[j], c.lengthscale, c.signal_var)
        });
        // The constant component: one more feature, sqrt(bias_var), whose parameter is the
        // bias over sqrt(bias_var).
        let sb = cfg.bias_var.sqrt();
        let features = (&kxz * l_inv.transpose()).insert_column(mc, sb);
        let np = mc + 1;
        let mut u = vec![0.0; 3 * np];
        for m in 0..3 {
            let beta = DVector::from_column_slice(&c.coefficients[m * mc..(m + 1) * mc]);
            u[m * np..m * np + mc].copy_from_slice((l.transpose() * beta).as_slice());
            u[m * np + mc] = c.bias[m] / sb;
        }
        let mut g = vec![0.0; u.len()];
        // The costs written out from their definition.
        let cost: Vec<f64> = (0..d.similarity.len())
            .map(|k| {
                let cs = d.similarity[k];
                let g = if cs > 0.0 { cfg.lambda_g * d.variance_sign[k] } else { 0.0 };
                -cs + g + cfg.lambda_v * d.uncertainty[k]
            })
            .collect();
        let (weight, prior_weight) = (&d.weight, cfg.prior_weight);
        let loss =
            Loss { features: &features, cost: &cost, weight, frames: 3, offset: &[], prior_weight };
        loss.value(&u, &mut g);
        let worst = g.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        assert!(worst < 1e-4, "gradient at the stored coefficients: {worst}");
    }

    /// `n` samples over phi: below 0.08 noise that favours frame 2 (as when leaving a start
    /// fixed in the world), then frame 0 explains the motion up to 0.5 and frame 1 after it,
    /// except over `frame2` (empty: nowhere), where frame 2 does.
    fn noisy_start(n: usize, frame2: std::ops::Range<f64>) -> RelevanceData {
        let mut d = RelevanceData::default();
        for i in 0..n {
            let phi = i as f64 / (n - 1) as f64;
            d.phi.push(phi);
            d.similarity.extend(if phi < 0.08 {
                [-0.17, -0.21, 0.39]
            } else if frame2.contains(&phi) {
                [-0.2, -0.2, 0.9]
            } else if phi < 0.5 {
                [0.9, -0.2, -0.3]
            } else {
                [-0.2, 0.9, -0.3]
            });
            d.variance_sign.extend([0.0, 0.0, 0.0]);
            d.uncertainty.extend([0.3, 0.3, 0.45]);
            d.weight.push(1.0);
        }
        d
    }

    /// Where no frame explains the motion (here phi < 0.08, as when leaving a start fixed in
    /// the world) the costs are noise that happens to favour frame 2, which explains nothing
    /// anywhere else. With the per-frame constant frame 2 stays out there too; without it
    /// (the paper's loss) it takes the weight.
    #[test]
    fn constant_keeps_a_frame_followed_nowhere_out_where_costs_are_noise() {
        let d = noisy_start(200, 0.0..0.0);
        let worst_at_start = |cfg: &ClassifierConfig| {
            let c = Classifier::fit(&d, 3, cfg).unwrap();
            let mut a = [0.0; 3];
            (0..=16).fold(0.0f64, |w, k| {
                c.weights(k as f64 / 200.0, &mut a);
                w.max(a[2])
            })
        };
        let with = worst_at_start(&ClassifierConfig { bias_var: 4.0, ..Default::default() });
        assert!(with < 0.05, "frame 2's weight at the start with the constant: {with}");
        let without = worst_at_start(&ClassifierConfig::default());
        assert!(without > 0.5, "frame 2's weight at the start without the constant: {without}");
    }

    /// Frame 2 holds no goal (training puts the default offset below its prior mean). Noise
    /// that favours it where nothing explains the motion (phi < 0.08, leaving a fixed start)
    /// does not lift it, but where its local policy clearly explains the motion (phi 0.5-0.8)
    /// it still wins. Without the offset the noise gives it the start.
    #[test]
    fn offset_keeps_a_frame_without_goal_out_of_noise_not_out_of_evidence() {
        let mut d = noisy_start(1000, 0.5..0.8);
        let largest = |d: &RelevanceData, from: f64, to: f64| {
            let c = Classifier::fit(d, 3, &ClassifierConfig::default()).unwrap();
            let mut a = [0.0; 3];
            let (mut low, mut high) = (1.0f64, 0.0f64);
            for k in 0..=100 {
                let phi = from + (to - from) * k as f64 / 100.0;
                c.weights(phi, &mut a);
                (low, high) = (low.min(a[2]), high.max(a[2]));
            }
            (low, high)
        };
        let without = largest(&d, 0.0, 0.04).1;
        assert!(without > 0.5, "frame 2's weight at the start without the offset: {without}");
        d.prior_offset = vec![0.0, 0.0, -ClassifierConfig::default().unvisited_offset];
        let start = largest(&d, 0.0, 0.04).1;
        assert!(start < 0.05, "frame 2's weight at the start with the offset: {start}");
        let explained = largest(&d, 0.55, 0.75).0;
        assert!(explained > 0.9, "frame 2's weight where it explains the motion: {explained}");
        d.prior_offset.pop();
        assert!(matches!(
            Classifier::fit(&d, 3, &ClassifierConfig::default()),
            Err(ClassifierError::Shape { what: "prior_offset", got: 2, expected: 3 })
        ));
    }

    /// With the uncertainty cost, a frame whose other costs tie with the relevant one's but
    /// whose local policy is uncertain loses; without it the two tie.
    #[test]
    fn uncertainty_cost_breaks_ties_towards_the_certain_frame() {
        let mut d = RelevanceData::default();
        for i in 0..100 {
            d.phi.push(i as f64 / 99.0);
            d.similarity.extend([0.0, 0.0]);
            d.variance_sign.extend([0.0, 0.0]);
            d.uncertainty.extend([0.05, 0.9]);
            d.weight.push(1.0);
        }
        let mut a = [0.0; 2];
        Classifier::fit(&d, 2, &ClassifierConfig::default()).unwrap().weights(0.5, &mut a);
        assert!(a[0] > 0.9, "{a:?}");
        let without = ClassifierConfig { lambda_v: 0.0, ..Default::default() };
        Classifier::fit(&d, 2, &without).unwrap().weights(0.5, &mut a);
        assert!((a[0] - 0.5).abs() < 1e-6, "{a:?}");
    }

    #[test]
    fn rejects_bad_data() {
        let mut d = switching_data(10);
        d.weight.pop();
        assert!(matches!(
            Classifier::fit(&d, 3, &ClassifierConfig::default()),
            Err(ClassifierError::Shape { what: "weight", .. })
        ));
        let mut d = switching_data(10);
        d.phi[3] = f64::NAN;
        assert!(matches!(
            Classifier::fit(&d, 3, &ClassifierConfig::default()),
            Err(ClassifierError::NonFinite { what: "phi", index: 3 })
        ));
    }
}
