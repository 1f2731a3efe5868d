//! The frame-relevance classifier (paper section IV-D): relevance weights alpha(phi) as the
//! softmax of one latent GP function of progress per frame.
//!
//! INTERFACE DRAFT: training is being written; evaluation ([`Classifier::weights`]) is final.

use serde::{Deserialize, Serialize};

/// A trained relevance classifier.
///
/// Latent function of frame m: `f_m(phi) = sum_j k(phi, z_j) coefficients[m * M + j]` with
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
}

impl Classifier {
    /// Relevance weights at progress `phi` into `out` (length `frames`); allocation-free.
    ///
    /// `out` shorter than `frames` is filled as far as it goes (callers size it from
    /// [`Classifier::frames`]).
    pub fn weights(&self, phi: f64, out: &mut [f64]) {
        let m = self.inducing.len();
        let inv = 1.0 / (2.0 * self.lengthscale * self.lengthscale);
        let mut max = f64::NEG_INFINITY;
        for (f, o) in out.iter_mut().enumerate().take(self.frames) {
            let c = &self.coefficients[f * m..(f + 1) * m];
            let mut s = 0.0;
            for (z, b) in self.inducing.iter().zip(c) {
                let d = phi - z;
                s += self.signal_var * (-d * d * inv).exp() * b;
            }
            *o = s;
            max = max.max(s);
        }
        let mut total = 0.0;
        for o in out.iter_mut().take(self.frames) {
            *o = (*o - max).exp();
            total += *o;
        }
        for o in out.iter_mut().take(self.frames) {
            *o /= total;
        }
    }
}
