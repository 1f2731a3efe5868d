//! The sparse GP's predictive mean, variance and variance gradient, allocation-free.

use super::SparseGp;

/// Inducing points handled per block in prediction: stack scratch of this size keeps
/// prediction allocation-free for any M (M above it recomputes kernel blocks).
const BLOCK: usize = 64;

impl SparseGp {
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
