//! Phase attractor: each step is pulled a little towards where the demonstrations were at this
//! progress, as the product of every frame's opinion (issue 8, not in the paper).
//!
//! Why: the local GPs predict displacements, and every one of them is trained on every
//! demonstration, so none of them knows *where* in its frame the demonstrations passed at a
//! given phi, only how they moved nearby. Rollouts then cut corners at via-points
//! (docs/defaults.md has the numbers). TP-GMM gets via-points right because its
//! product of frame Gaussians weighs each frame by how consistent the demonstrations are in it:
//! at a via-point every demonstration goes through the via frame's origin, so that frame's
//! covariance is tight and wins. This module adds exactly that information to TPGP.
//!
//! For every frame and each of `knots` equally spaced phi knots, the mean `mu` and covariance
//! `S` of the frame-local training positions near that phi (hat-function weights, the same
//! partition of unity as [`crate::mean`]). At a step with progress phi and frame poses
//! `(R_m, t_m)`, the knots' natural parameters are interpolated (`P = S^-1`, `h = P mu`), moved
//! to the world (`R P R^T`, `R h + R P R^T t`), scaled by the frame's relevance weight alpha
//! (raised to the optional floor [`StepGains::relevance_floor`]) and summed over frames: the product of Gaussians
//! `x* = (sum w P_w)^-1 sum w h_w`, `w = max(alpha, floor)`. The relevance weights matter: an
//! irrelevant frame is placed anywhere, so the demonstrations are spread in it and its Gaussian
//! is wide, but not infinitely; unweighted, it still pulls, and when frames are far apart that
//! costs success (docs/defaults.md).
//! An optional floor on the weights (off by default) gives back a little of the unweighted
//! product. The step's displacement gets `pull (x* - x)`: a fraction of the gap closed per
//! phi-grid step ([`StepGains::pull`]). Frames follow their current poses
//! every tick, so a moving frame moves the target with it.
//!
//! Feedforward: the target's own motion over this step, `m = x*(phi') - x*(phi)` at the same
//! poses and weights (`phi'` the step's new progress), turns the blended local GPs'
//! displacement `d`: a share `f` ([`StepGains::feedforward`]) of `m`'s component across `d` is
//! added, so the step is `d + f (m - (m . u) u) + pull (x* - x)` with `u = d / |d|`. Why: the pull alone only
//! corrects; the GPs copy the demonstration nearest to the robot, bow and all, while the
//! target moves the way the demonstrations do on average (where they bow to random sides, down
//! the middle). Only the across component, because the target keeps the demonstrations' pace:
//! with frames farther apart than in training the GPs move faster than it, and replacing a
//! share of `d` by `m` outright (tried first) made the robot arrive late at via-points and
//! turn short of them. Measured: docs/generalisation.md. The work is O(frames dim^2) and
//! allocation-free.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::geometry::Pose;
use crate::mean::hats;
#[cfg(doc)]
use crate::model::StepGains;

/// Settings of [`Attractor::fit`]; the gains the step applies it with are in
/// [`StepGains`] (`pull`, `feedforward`, `relevance_floor`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AttractorConfig {
    /// Number of phi knots (>= 2).
    pub knots: usize,
    /// Added to every knot's covariance, relative to the frame's overall positional variance
    /// (keeps a knot where the demonstrations coincide invertible and finite).
    pub ridge: f64,
}

impl Default for AttractorConfig {
    /// 25 knots (docs/generalisation.md).
    fn default() -> Self {
        Self { knots: 25, ridge: 1e-4 }
    }
}

/// Why an attractor could not be fitted or is unusable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AttractorError {
    /// Wrong sizes, fewer than 2 knots, or a dimension other than 2 or 3.
    #[error("attractor: {0}")]
    Shape(String),
    /// A NaN or infinite value.
    #[error("attractor: {0} is not finite")]
    NonFinite(&'static str),
    /// A setting out of its range (a negative or non-finite ridge).
    #[error("attractor: {what} is {value}; expected {expected}")]
    BadSetting {
        /// Which setting.
        what: &'static str,
        /// Its value.
        value: f64,
        /// The range it must be in.
        expected: &'static str,
    },
    /// A knot's covariance is not symmetric positive definite.
    #[error("attractor: the covariance of frame {frame} at knot {knot} is not positive definite")]
    NotPositiveDefinite {
        /// Frame index.
        frame: usize,
        /// Knot index.
        knot: usize,
    },
}

const AT_LEAST_ZERO: &str = "a finite value >= 0";

/// Knots with less hat weight than this (fewer than about two samples) say nothing.
const MIN_KNOT_WEIGHT: f64 = 2.0;

/// Per frame, per phi knot, the Gaussian of the demonstrations' local positions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Attractor {
    /// Spatial dimension (2 or 3).
    pub dim: usize,
    /// Number of phi knots.
    pub knots: usize,
    /// One entry per frame.
    pub frames: Vec<KnotGaussians>,
}

/// One frame's Gaussians, knot by knot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KnotGaussians {
    /// `knots x dim` means (frame-local).
    pub mean: Vec<f64>,
    /// `knots x dim x dim` covariances, row-major.
    pub cov: Vec<f64>,
    /// Whether a knot had data (one per knot); a knot without says nothing.
    pub informative: Vec<bool>,
}

impl Attractor {
    /// Fit from each frame's `N x (dim + 1)` row-major training inputs (frame-local position,
    /// then phi), as [`crate::model::LocalPolicy::inputs`] holds them.
    pub fn fit(
        inputs: &[&[f64]],
        dim: usize,
        config: &AttractorConfig,
    ) -> Result<Attractor, AttractorError> {
        check_settings(dim, config.knots)?;
        if !(config.ridge.is_finite() && config.ridge >= 0.0) {
            return Err(AttractorError::BadSetting {
                what: "ridge",
                value: config.ridge,
                expected: AT_LEAST_ZERO,
            });
        }
        let (d, knots) = (dim + 1, config.knots);
        let frames = inputs
            .iter()
            .map(|x| {
                if x.is_empty() || x.len() % d != 0 {
                    return Err(AttractorError::Shape(format!(
                        "{} training input values is not a positive multiple of {d}",
                        x.len()
                    )));
                }
                if x.iter().any(|v| !v.is_finite()) {
                    return Err(AttractorError::NonFinite("a training input"));
                }
                Ok(fit_frame(x, dim, knots, config.ridge))
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Attractor { dim, knots, frames })
    }

    /// The product-of-Gaussians target at `phi` for these frame poses and relevance weights
    /// (`None` where no frame has data): what the step pulls towards. Each weight is raised to
    /// at least `relevance_floor` ([`StepGains::relevance_floor`]). Validates and inverts on
    /// every call, so it is for offline use (plots, tests); the real-time step keeps the
    /// inverted form.
    pub fn target(
        &self,
        frames: &[Pose],
        phi: f64,
        relevance: &[f64],
        relevance_floor: f64,
    ) -> Result<Option<Vector3<f64>>, AttractorError> {
        let n = self.frames.len();
        if frames.len() != n || relevance.len() != n {
            return Err(AttractorError::Shape(format!(
                "{} frame poses and {} relevance weights for an attractor of {n} frames",
                frames.len(),
                relevance.len()
            )));
        }
        if !phi.is_finite() || relevance.iter().any(|a| !a.is_finite()) {
            return Err(AttractorError::NonFinite("phi or a relevance weight"));
        }
        Ok(CompiledAttractor::new(self, n, self.dim)?.target(
            frames,
            phi,
            relevance,
            relevance_floor,
        ))
    }

    /// Check sizes and values (a model file may hold anything).
    pub fn validate(&self, frames: usize) -> Result<(), AttractorError> {
        check_settings(self.dim, self.knots)?;
        if self.frames.len() != frames {
            return Err(AttractorError::Shape(format!(
                "{} frames of Gaussians for a model with {frames} frames",
                self.frames.len()
            )));
        }
        let (dim, k) = (self.dim, self.knots);
        for f in &self.frames {
            if f.mean.len() != k * dim || f.cov.len() != k * dim * dim || f.informative.len() != k {
                return Err(AttractorError::Shape(format!(
                    "expected {} means, {} covariance entries and {k} flags per frame, got {}, \
                     {} and {}",
                    k * dim,
                    k * dim * dim,
                    f.mean.len(),
                    f.cov.len(),
                    f.informative.len()
                )));
            }
            if f.mean.iter().chain(&f.cov).any(|v| !v.is_finite()) {
                return Err(AttractorError::NonFinite("a mean or covariance"));
            }
        }
        Ok(())
    }
}

fn check_settings(dim: usize, knots: usize) -> Result<(), AttractorError> {
    if dim != 2 && dim != 3 {
        return Err(AttractorError::Shape(format!("dimension {dim}; expected 2 or 3")));
    }
    if !(2..=10_000).contains(&knots) {
        return Err(AttractorError::Shape(format!("{knots} knots; expected 2 to 10000")));
    }
    Ok(())
}

/// Hat-weighted mean and covariance at every knot, plus `ridge` times the frame's mean
/// per-axis variance (or an absolute 1e-12 when every sample is the same point).
fn fit_frame(x: &[f64], dim: usize, knots: usize, ridge: f64) -> KnotGaussians {
    let d = dim + 1;
    let point = |r: &[f64]| {
        let mut p = Vector3::zeros();
        p.as_mut_slice()[..dim].copy_from_slice(&r[..dim]);
        p
    };
    let n = (x.len() / d) as f64;
    let overall = x.chunks_exact(d).fold(Vector3::zeros(), |a, r| a + point(r) / n);
    let spread = x.chunks_exact(d).map(|r| (point(r) - overall).norm_squared()).sum::<f64>()
        / (n * dim as f64);
    let floor = (ridge * spread).max(1e-12);

    let mut weight = vec![0.0; knots];
    let mut sum = vec![Vector3::zeros(); knots];
    for r in x.chunks_exact(d) {
        let (b, w0, w1) = hats(knots, r[dim]);
        let p = point(r);
        weight[b] += w0;
        weight[b + 1] += w1;
        sum[b] += w0 * p;
        sum[b + 1] += w1 * p;
    }
    let mean: Vec<Vector3<f64>> =
        sum.iter().zip(&weight).map(|(s, w)| if *w > 0.0 { s / *w } else { *s }).collect();
    let mut scatter = vec![Matrix3::zeros(); knots];
    for r in x.chunks_exact(d) {
        let (b, w0, w1) = hats(knots, r[dim]);
        let p = point(r);
        for (k, w) in [(b, w0), (b + 1, w1)] {
            let e = p - mean[k];
            scatter[k] += w * e * e.transpose();
        }
    }
    let mut out = KnotGaussians {
        mean: Vec::with_capacity(knots * dim),
        cov: Vec::with_capacity(knots * dim * dim),
        informative: Vec::with_capacity(knots),
    };
    for k in 0..knots {
        let useful = weight[k] >= MIN_KNOT_WEIGHT;
        let cov = if useful { scatter[k] / weight[k] } else { Matrix3::zeros() };
        out.mean.extend_from_slice(&mean[k].as_slice()[..dim]);
        for i in 0..dim {
            for j in 0..dim {
                // Symmetrised so that rounding cannot make it fail the Cholesky test.
                let v = 0.5 * (cov[(i, j)] + cov[(j, i)]);
                out.cov.push(if i == j { v + floor } else { v });
            }
        }
        out.informative.push(useful);
    }
    out
}

/// An [`Attractor`] in the form a step reads: the natural parameters of every knot, padded to
/// 3 x 3 (planar models have zeros in the z row and column).
#[derive(Debug, Clone)]
pub(crate) struct CompiledAttractor {
    dim: usize,
    knots: usize,
    /// `frames x knots` precisions `S^-1` (zero for knots without data).
    precision: Vec<Matrix3<f64>>,
    /// `frames x knots` information vectors `S^-1 mu`.
    info: Vec<Vector3<f64>>,
}

impl CompiledAttractor {
    /// Validate against a model of `frames` frames in `dim` dimensions and invert every knot's
    /// covariance. The one check both the model file (`Model::validate`) and `Policy::new` run.
    pub(crate) fn new(a: &Attractor, frames: usize, dim: usize) -> Result<Self, AttractorError> {
        if a.dim != dim {
            return Err(AttractorError::Shape(format!(
                "attractor is {}D, the model {dim}D",
                a.dim
            )));
        }
        a.validate(frames)?;
        let (dim, knots) = (a.dim, a.knots);
        let mut precision = Vec::with_capacity(frames * knots);
        let mut info = Vec::with_capacity(frames * knots);
        for (frame, g) in a.frames.iter().enumerate() {
            for knot in 0..knots {
                if !g.informative[knot] {
                    precision.push(Matrix3::zeros());
                    info.push(Vector3::zeros());
                    continue;
                }
                let mut cov = Matrix3::identity();
                let mut mean = Vector3::zeros();
                for i in 0..dim {
                    mean[i] = g.mean[knot * dim + i];
                    for j in 0..dim {
                        cov[(i, j)] = g.cov[(knot * dim + i) * dim + j];
                    }
                }
                let asymmetric = (0..dim).any(|i| {
                    (0..dim).any(|j| (cov[(i, j)] - cov[(j, i)]).abs() > 1e-9 * cov.amax())
                });
                let chol = cov.cholesky().filter(|_| !asymmetric);
                let Some(chol) = chol else {
                    return Err(AttractorError::NotPositiveDefinite { frame, knot });
                };
                let mut p = chol.inverse();
                if dim == 2 {
                    // The identity stood in for the unused z axis; it carries no information.
                    p[(2, 2)] = 0.0;
                }
                if p.iter().any(|v| !v.is_finite()) {
                    return Err(AttractorError::NotPositiveDefinite { frame, knot });
                }
                info.push(p * mean);
                precision.push(p);
            }
        }
        Ok(CompiledAttractor { dim, knots, precision, info })
    }

    /// The product-of-Gaussians target at `phi` for the current frame poses, each frame's
    /// precision scaled by its relevance weight `max(alpha, floor)` (without a floor a frame the
    /// classifier calls irrelevant pulls nowhere), or `None` when no frame has data there.
    /// Allocation-free.
    pub(crate) fn target(
        &self,
        frames: &[Pose],
        phi: f64,
        alpha: &[f64],
        relevance_floor: f64,
    ) -> Option<Vector3<f64>> {
        let (b, w0, w1) = hats(self.knots, phi);
        let mut lam = Matrix3::zeros();
        let mut eta = Vector3::zeros();
        for (f, pose) in frames.iter().enumerate() {
            let i = f * self.knots + b;
            let (Some(p0), Some(p1)) = (self.precision.get(i), self.precision.get(i + 1)) else {
                break;
            };
            let (Some(h0), Some(h1)) = (self.info.get(i), self.info.get(i + 1)) else {
                break;
            };
            let a = alpha.get(f).copied().unwrap_or(0.0).max(relevance_floor);
            let p = a * (w0 * p0 + w1 * p1);
            let h = a * (w0 * h0 + w1 * h1);
            let r = pose.rotation.to_rotation_matrix().into_inner();
            let pw = r * p * r.transpose();
            lam += pw;
            eta += r * h + pw * pose.translation;
        }
        if self.dim == 2 {
            // Planar: nothing constrains z; pin it at 0.
            for i in 0..3 {
                lam[(2, i)] = 0.0;
                lam[(i, 2)] = 0.0;
            }
            lam[(2, 2)] = 1.0;
            eta.z = 0.0;
        }
        let x = lam.cholesky()?.solve(&eta);
        x.iter().all(|v| v.is_finite()).then_some(x)
    }

    /// This step's displacement from the blended local GPs' `displacement`:
    /// `d + f across(x*(next_phi) - x*(phi), d) + pull (x* - position)` (module docs); `d`
    /// unchanged where no frame has data at `phi`, the feedforward left out where none has
    /// at `next_phi`. z stays as it was for planar models (the target's z is pinned at 0).
    pub(crate) fn apply(
        &self,
        gains: &AttractorGains,
        frames: &[Pose],
        (phi, next_phi): (f64, f64),
        alpha: &[f64],
        position: &Vector3<f64>,
        displacement: &Vector3<f64>,
    ) -> Vector3<f64> {
        if gains.pull == 0.0 && gains.feedforward == 0.0 {
            return *displacement;
        }
        let floor = gains.relevance_floor;
        let Some(target) = self.target(frames, phi, alpha, floor) else { return *displacement };
        let mut d = *displacement;
        if gains.feedforward > 0.0 {
            if let Some(next) = self.target(frames, next_phi, alpha, floor) {
                d += gains.feedforward * across(next - target, &d);
            }
        }
        let mut pull = gains.pull * (target - position);
        if self.dim == 2 {
            pull.z = 0.0;
            d.z = displacement.z;
        }
        d + pull
    }
}

/// The attractor's share of the step gains, as one step applies them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct AttractorGains {
    /// Fraction of the distance to the target closed this step.
    pub(crate) pull: f64,
    /// Share of the target's motion across the step added to it.
    pub(crate) feedforward: f64,
    /// Least relevance weight of a frame in the product.
    pub(crate) relevance_floor: f64,
}

/// `m` less its component along `d`: the part of the target's motion that turns the local GPs'
/// step without speeding it up or slowing it down. Zero where `d` is (no direction to turn).
fn across(m: Vector3<f64>, d: &Vector3<f64>) -> Vector3<f64> {
    match d.try_normalize(f64::MIN_POSITIVE) {
        Some(u) => m - m.dot(&u) * u,
        None => Vector3::zeros(),
    }
}
