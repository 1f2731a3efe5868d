//! An explicit mean function for a local policy: far from the demonstrations a zero-mean GP
//! predicts no motion at all, while the demonstrations in a frame usually move in a simple,
//! position-dependent way (towards the frame's origin during its approach phase). A mean that
//! is linear in the frame-local position, with coefficients varying with phi, captures that
//! and keeps a local policy moving the demonstrated way where the GP has no data; the GP then
//! models the residual.
//!
//! `m(x, phi) = sum_b h_b(phi) W_b [x; 1]` with piecewise-linear "hat" functions `h_b` on
//! `knots` equally spaced phi knots (a partition of unity: at most two are non-zero), so the
//! mean is a linear dynamical system `A(phi) x + c(phi)` that changes smoothly with progress.
//! Fitted by least squares with a ridge term (towards zero) and a smoothness term (neighbouring
//! knots alike), both relative to the data so one setting serves every unit. Evaluation is
//! allocation-free and O(dim^2).

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Why a mean function could not be fitted or is unusable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeanError {
    /// Fewer than 2 knots, a dimension other than 2 or 3, or inputs and outputs that disagree.
    #[error("mean function: {0}")]
    Shape(String),
    /// A NaN or infinite coefficient, input or setting.
    #[error("mean function: {0} is not finite")]
    NonFinite(&'static str),
    /// The regularised normal equations are singular (no data, and no regularisation).
    #[error(
        "mean function: the least-squares system is singular; raise `ridge` in the mean settings"
    )]
    Singular,
}

/// Settings of [`LinearMean::fit`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MeanConfig {
    /// Number of phi knots (>= 2).
    pub knots: usize,
    /// Ridge weight towards zero, relative to the mean diagonal of the normal matrix.
    pub ridge: f64,
    /// Weight of the difference between neighbouring knots, same scale as `ridge`.
    pub smooth: f64,
}

impl Default for MeanConfig {
    fn default() -> Self {
        Self { knots: 11, ridge: 1e-3, smooth: 1e-2 }
    }
}

/// `m(x, phi) = sum_b h_b(phi) W_b [x; 1]`, see the module notes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinearMean {
    /// Spatial dimension (2 or 3).
    pub dim: usize,
    /// Number of phi knots.
    pub knots: usize,
    /// `knots x dim x (dim + 1)` row-major: `weights[(b * dim + o) * (dim + 1) + c]` is the
    /// coefficient of input `c` (the last one is the constant) for output `o` at knot `b`.
    pub weights: Vec<f64>,
}

/// The two non-zero hat functions at `phi` (clamped to [0, 1]): `(b, 1 - t, t)` means
/// `h_b = 1 - t`, `h_{b+1} = t`.
pub(crate) fn hats(knots: usize, phi: f64) -> (usize, f64, f64) {
    let s = phi.clamp(0.0, 1.0) * (knots - 1) as f64;
    let b = (s.floor() as usize).min(knots - 2);
    let t = s - b as f64;
    (b, 1.0 - t, t)
}

impl LinearMean {
    /// Least-squares fit to `n` samples: `x` is `n x (dim + 1)` row-major (frame-local
    /// position, then phi), `y` is `n x dim` (the local displacement).
    pub fn fit(x: &[f64], y: &[f64], dim: usize, config: &MeanConfig) -> Result<Self, MeanError> {
        let knots = config.knots;
        if !(2..=1000).contains(&knots) {
            return Err(MeanError::Shape(format!("knots = {knots}; expected 2 to 1000")));
        }
        if !(2..=3).contains(&dim) {
            return Err(MeanError::Shape(format!("dim = {dim}; expected 2 or 3")));
        }
        let d = dim + 1;
        if x.len() % d != 0 || y.len() != x.len() / d * dim {
            return Err(MeanError::Shape(format!(
                "{} input values and {} outputs do not make rows of {d} inputs and {dim} outputs",
                x.len(),
                y.len()
            )));
        }
        for (what, v) in [("ridge", config.ridge), ("smooth", config.smooth)] {
            if !v.is_finite() || v < 0.0 {
                return Err(MeanError::NonFinite(what));
            }
        }
        if x.iter().chain(y).any(|v| !v.is_finite()) {
            return Err(MeanError::NonFinite("a training value"));
        }
        // Features of one sample: h_b(phi) [x; 1] in the block of knot b (two blocks non-zero).
        let f = knots * d;
        let mut ata = DMatrix::<f64>::zeros(f, f);
        let mut aty = DMatrix::<f64>::zeros(f, dim);
        let mut feat = [0.0; 4];
        for (row, out) in x.chunks_exact(d).zip(y.chunks_exact(dim)) {
            let (b, h0, h1) = hats(knots, row[dim]);
            feat[..dim].copy_from_slice(&row[..dim]);
            feat[dim] = 1.0;
            for (bi, hi) in [(b, h0), (b + 1, h1)] {
                for (bj, hj) in [(b, h0), (b + 1, h1)] {
                    for i in 0..d {
                        for j in 0..d {
                            ata[(bi * d + i, bj * d + j)] += hi * hj * feat[i] * feat[j];
                        }
                    }
                }
                for i in 0..d {
                    for o in 0..dim {
                        aty[(bi * d + i, o)] += hi * feat[i] * out[o];
                    }
                }
            }
        }
        let scale = (0..f).map(|i| ata[(i, i)]).sum::<f64>() / f as f64;
        let scale = if scale > 0.0 { scale } else { 1.0 };
        for i in 0..f {
            ata[(i, i)] += config.ridge * scale;
        }
        for b in 0..knots - 1 {
            for i in 0..d {
                let (p, q) = (b * d + i, (b + 1) * d + i);
                let w = config.smooth * scale;
                ata[(p, p)] += w;
                ata[(q, q)] += w;
                ata[(p, q)] -= w;
                ata[(q, p)] -= w;
            }
        }
        let chol = ata.cholesky().ok_or(MeanError::Singular)?;
        let sol = chol.solve(&aty);
        let mut weights = vec![0.0; knots * dim * d];
        for b in 0..knots {
            for o in 0..dim {
                for c in 0..d {
                    weights[(b * dim + o) * d + c] = sol[(b * d + c, o)];
                }
            }
        }
        let mean = Self { dim, knots, weights };
        mean.validate()?;
        Ok(mean)
    }

    /// Check the shape and that every coefficient is finite (a loaded file may be corrupt).
    pub fn validate(&self) -> Result<(), MeanError> {
        if !(2..=3).contains(&self.dim) || !(2..=1000).contains(&self.knots) {
            return Err(MeanError::Shape(format!(
                "dim = {}, knots = {}; expected dim 2 or 3 and 2 to 1000 knots",
                self.dim, self.knots
            )));
        }
        if self.weights.len() != self.knots * self.dim * (self.dim + 1) {
            return Err(MeanError::Shape(format!(
                "{} coefficients; expected knots x dim x (dim + 1) = {}",
                self.weights.len(),
                self.knots * self.dim * (self.dim + 1)
            )));
        }
        if self.weights.iter().any(|v| !v.is_finite()) {
            return Err(MeanError::NonFinite("a coefficient"));
        }
        Ok(())
    }

    /// Add `m(x, phi)` to `out[..dim]`; `x` holds at least `dim` local coordinates. No
    /// allocation; phi outside [0, 1] uses the end knots.
    #[inline]
    pub fn add_to(&self, x: &[f64], phi: f64, out: &mut [f64]) {
        let dim = self.dim;
        let d = dim + 1;
        let (b, h0, h1) = hats(self.knots, phi);
        for o in 0..dim.min(out.len()) {
            let w0 = &self.weights[(b * dim + o) * d..][..d];
            let w1 = &self.weights[((b + 1) * dim + o) * d..][..d];
            let mut s = h0 * w0[dim] + h1 * w1[dim];
            for c in 0..dim {
                s += (h0 * w0[c] + h1 * w1[c]) * x[c];
            }
            out[o] += s;
        }
    }

    /// `m(x, phi)` as a vector (for tests and offline use).
    pub fn eval(&self, x: &[f64], phi: f64) -> DVector<f64> {
        let mut out = vec![0.0; self.dim];
        self.add_to(x, phi, &mut out);
        DVector::from_vec(out)
    }

    /// Subtract the mean from training outputs `y` (`n x dim`) at inputs `x` (`n x (dim+1)`).
    pub fn subtract_from(&self, x: &[f64], y: &mut [f64]) {
        let d = self.dim + 1;
        for (row, out) in x.chunks_exact(d).zip(y.chunks_exact_mut(self.dim)) {
            let mut m = [0.0; 3];
            self.add_to(&row[..self.dim], row[self.dim], &mut m);
            for (v, mi) in out.iter_mut().zip(&m) {
                *v -= mi;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Data from an exact mean in the model class is recovered (up to the tiny ridge).
    #[test]
    fn recovers_a_phi_varying_linear_field() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let dim = 2;
        // A(phi) = -(1 + phi) I + phi * rot, c(phi) = (phi, -1): linear in phi, so the hat
        // basis (piecewise linear in phi) represents it exactly.
        let truth = |x: &[f64], phi: f64| {
            [-(1.0 + phi) * x[0] + phi * x[1] + phi, -(1.0 + phi) * x[1] - phi * x[0] - 1.0]
        };
        let n = 2000;
        let mut xs = Vec::new();
        let mut ys = Vec::new();
        for _ in 0..n {
            let p = [rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0)];
            let phi: f64 = rng.random_range(0.0..1.0);
            xs.extend_from_slice(&[p[0], p[1], phi]);
            ys.extend_from_slice(&truth(&p, phi));
        }
        let cfg = MeanConfig { knots: 6, ridge: 1e-12, smooth: 0.0 };
        let m = LinearMean::fit(&xs, &ys, dim, &cfg).unwrap();
        for _ in 0..50 {
            let p = [rng.random_range(-20.0..20.0), rng.random_range(-20.0..20.0)];
            let phi = rng.random_range(0.0..1.0);
            let got = m.eval(&p, phi);
            let want = truth(&p, phi);
            for o in 0..dim {
                assert!((got[o] - want[o]).abs() < 1e-6, "{got:?} vs {want:?}");
            }
        }
        // Subtracting the mean leaves (almost) nothing.
        let mut res = ys.clone();
        m.subtract_from(&xs, &mut res);
        assert!(res.iter().all(|r| r.abs() < 1e-6));
    }

    /// The fit is the least-squares solution: compare with a dense solve of the same
    /// features (built independently, one row per sample) on a small problem.
    #[test]
    fn matches_a_dense_least_squares_solve() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let (dim, knots, n) = (3, 4, 60);
        let d = dim + 1;
        let xs: Vec<f64> = (0..n * d)
            .map(|i| {
                if i % d == dim { rng.random_range(0.0..1.0) } else { rng.random_range(-1.0..1.0) }
            })
            .collect();
        let ys: Vec<f64> = (0..n * dim).map(|_| rng.random_range(-1.0..1.0)).collect();
        let cfg = MeanConfig { knots, ridge: 1e-3, smooth: 0.1 };
        let m = LinearMean::fit(&xs, &ys, dim, &cfg).unwrap();
        let f = knots * d;
        let mut a = DMatrix::<f64>::zeros(n, f);
        for r in 0..n {
            let phi = xs[r * d + dim];
            for b in 0..knots {
                let h = (1.0 - (phi * (knots - 1) as f64 - b as f64).abs()).max(0.0);
                for c in 0..d {
                    let v = if c == dim { 1.0 } else { xs[r * d + c] };
                    a[(r, b * d + c)] = h * v;
                }
            }
        }
        let ata = a.transpose() * &a;
        let scale = ata.trace() / f as f64;
        let mut reg = DMatrix::<f64>::identity(f, f) * (cfg.ridge * scale);
        for b in 0..knots - 1 {
            for c in 0..d {
                let mut diff = DVector::<f64>::zeros(f);
                diff[b * d + c] = 1.0;
                diff[(b + 1) * d + c] = -1.0;
                reg += &diff * diff.transpose() * (cfg.smooth * scale);
            }
        }
        let y = DMatrix::from_row_slice(n, dim, &ys);
        let sol = (ata + reg).lu().solve(&(a.transpose() * y)).unwrap();
        for b in 0..knots {
            for o in 0..dim {
                for c in 0..d {
                    let got = m.weights[(b * dim + o) * d + c];
                    assert!((got - sol[(b * d + c, o)]).abs() < 1e-10);
                }
            }
        }
    }

    #[test]
    fn bad_input_is_an_error() {
        let cfg = MeanConfig::default();
        assert!(matches!(LinearMean::fit(&[0.0; 5], &[0.0; 2], 2, &cfg), Err(MeanError::Shape(_))));
        assert!(matches!(
            LinearMean::fit(&[f64::NAN, 0.0, 0.5], &[0.0, 0.0], 2, &cfg),
            Err(MeanError::NonFinite(_))
        ));
        let bad = MeanConfig { knots: 1, ..cfg };
        assert!(LinearMean::fit(&[0.0, 0.0, 0.5], &[0.0, 0.0], 2, &bad).is_err());
        // No data at all: the ridge alone keeps the system solvable and the mean is zero.
        let m = LinearMean::fit(&[], &[], 2, &cfg).unwrap();
        assert!(m.weights.iter().all(|w| *w == 0.0));
        let mut broken = m.clone();
        broken.weights[0] = f64::INFINITY;
        assert!(broken.validate().is_err());
        broken.weights.pop();
        assert!(broken.validate().is_err());
    }
}
