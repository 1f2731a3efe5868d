//! A small L-BFGS minimiser over a flat parameter vector.
//!
//! Used to fit the local policies ([`crate::gp`]) and the relevance classifier. Self-contained
//! rather than `argmin` so that the objective can be a plain closure writing its gradient
//! into a slice, and so that non-finite trial values (a kernel matrix that stops being
//! positive definite half-way along a step) are handled as "step too long" instead of errors.
//!
//! ```
//! use tpgp_core::optim::{minimize, LbfgsOptions};
//! // f(x) = (x0 - 3)^2 + 10 (x1 + 1)^2
//! let min = minimize(
//!     |x, g| {
//!         g[0] = 2.0 * (x[0] - 3.0);
//!         g[1] = 20.0 * (x[1] + 1.0);
//!         (x[0] - 3.0).powi(2) + 10.0 * (x[1] + 1.0).powi(2)
//!     },
//!     vec![0.0, 0.0],
//!     &LbfgsOptions::default(),
//! )
//! .unwrap();
//! assert!((min.x[0] - 3.0).abs() < 1e-6 && (min.x[1] + 1.0).abs() < 1e-6);
//! ```

use std::collections::VecDeque;

/// Settings of [`minimize`].
#[derive(Debug, Clone, PartialEq)]
pub struct LbfgsOptions {
    /// Maximum number of iterations (accepted steps).
    pub max_iter: usize,
    /// Number of correction pairs kept for the inverse-Hessian approximation (0 gives
    /// steepest descent).
    pub memory: usize,
    /// Stop when the largest absolute gradient component is at most this.
    pub grad_tol: f64,
    /// Stop when an accepted step changes f by at most `f_tol * max(|f|, 1)`.
    pub f_tol: f64,
}

impl Default for LbfgsOptions {
    fn default() -> Self {
        Self { max_iter: 200, memory: 10, grad_tol: 1e-6, f_tol: 1e-10 }
    }
}

/// Result of [`minimize`]: the best point found. Its value is never above the start value.
#[derive(Debug, Clone, PartialEq)]
pub struct Minimum {
    /// The minimiser found.
    pub x: Vec<f64>,
    /// Objective value at `x`.
    pub f: f64,
    /// Accepted steps taken.
    pub iterations: usize,
    /// True when a gradient or f-change tolerance was met; false when the iteration cap was
    /// hit or no step along the search direction decreased f.
    pub converged: bool,
}

/// Errors of [`minimize`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OptimError {
    /// A starting coordinate is NaN or infinite.
    #[error("starting point x0[{index}] = {value} is not finite")]
    NonFiniteStartPoint {
        /// Offending coordinate.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// The objective is NaN or infinite at the starting point.
    #[error("objective is {value} at the starting point; start from a point where it is finite")]
    NonFiniteStart {
        /// Objective value at x0.
        value: f64,
    },
    /// The gradient is NaN or infinite at the starting point.
    #[error("gradient component {index} is {value} at the starting point; it must be finite")]
    NonFiniteStartGradient {
        /// Offending component.
        index: usize,
        /// Its value.
        value: f64,
    },
}

/// Sufficient-decrease (Armijo) constant.
const C1: f64 = 1e-4;
/// Weak Wolfe curvature constant.
const C2: f64 = 0.9;
/// Trial points per line search before giving up on the direction.
const MAX_TRIALS: usize = 40;

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn max_abs(a: &[f64]) -> f64 {
    a.iter().fold(0.0_f64, |m, v| m.max(v.abs()))
}

/// Minimise `f` from `x0` with L-BFGS and a bracketing weak-Wolfe line search.
///
/// `f(x, grad)` returns the objective at `x` and writes its gradient into `grad` (same length
/// as `x`). A trial point where the value or the gradient is not finite is treated as a step
/// that went too far. The start must be finite.
pub fn minimize<F: FnMut(&[f64], &mut [f64]) -> f64>(
    mut f: F,
    x0: Vec<f64>,
    opts: &LbfgsOptions,
) -> Result<Minimum, OptimError> {
    if let Some((index, &value)) = x0.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(OptimError::NonFiniteStartPoint { index, value });
    }
    let n = x0.len();
    let mut x = x0;
    let mut g = vec![0.0; n];
    let mut fx = f(&x, &mut g);
    if !fx.is_finite() {
        return Err(OptimError::NonFiniteStart { value: fx });
    }
    if let Some((index, &value)) = g.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(OptimError::NonFiniteStartGradient { index, value });
    }

    let mut pairs: VecDeque<(Vec<f64>, Vec<f64>, f64)> = VecDeque::with_capacity(opts.memory);
    let mut d = vec![0.0; n];
    let mut alpha = vec![0.0; opts.memory];
    let mut x_trial = vec![0.0; n];
    let mut g_trial = vec![0.0; n];
    let mut iterations = 0;
    let mut converged = false;

    while iterations < opts.max_iter {
        if n == 0 || max_abs(&g) <= opts.grad_tol {
            converged = true;
            break;
        }
        two_loop(&g, &pairs, &mut alpha, &mut d);
        let mut slope = dot(&g, &d);
        if slope >= 0.0 || !slope.is_finite() {
            // The curvature pairs have gone bad; restart from steepest descent.
            pairs.clear();
            two_loop(&g, &pairs, &mut alpha, &mut d);
            slope = dot(&g, &d);
        }
        // Without curvature information the direction is -g: take a step of unit length.
        let t0 = if pairs.is_empty() { 1.0 / max_abs(&g).max(1e-300) } else { 1.0 };
        let found = line_search(&mut f, &x, fx, &d, slope, t0, &mut x_trial, &mut g_trial);
        let Some(f_new) = found else {
            if pairs.is_empty() {
                break; // Not even steepest descent decreases f: at the precision limit.
            }
            pairs.clear();
            continue;
        };
        iterations += 1;
        let s: Vec<f64> = x_trial.iter().zip(&x).map(|(a, b)| a - b).collect();
        let y: Vec<f64> = g_trial.iter().zip(&g).map(|(a, b)| a - b).collect();
        let sy = dot(&s, &y);
        // Keep the pair only with clearly positive curvature so the approximation stays SPD.
        if opts.memory > 0 && sy > 1e-12 * dot(&s, &s).sqrt() * dot(&y, &y).sqrt() {
            if pairs.len() == opts.memory {
                pairs.pop_front();
            }
            pairs.push_back((s, y, 1.0 / sy));
        }
        let f_old = fx;
        std::mem::swap(&mut x, &mut x_trial);
        std::mem::swap(&mut g, &mut g_trial);
        fx = f_new;
        if (f_old - fx).abs() <= opts.f_tol * fx.abs().max(f_old.abs()).max(1.0) {
            converged = true;
            break;
        }
    }
    if !converged && n > 0 && max_abs(&g) <= opts.grad_tol {
        converged = true;
    }
    Ok(Minimum { x, f: fx, iterations, converged })
}

/// d = -H g by the L-BFGS two-loop recursion.
fn two_loop(
    g: &[f64],
    pairs: &VecDeque<(Vec<f64>, Vec<f64>, f64)>,
    alpha: &mut [f64],
    d: &mut [f64],
) {
    for (di, gi) in d.iter_mut().zip(g) {
        *di = -gi;
    }
    for (i, (s, y, rho)) in pairs.iter().enumerate().rev() {
        let a = rho * dot(s, d);
        alpha[i] = a;
        for (di, yi) in d.iter_mut().zip(y) {
            *di -= a * yi;
        }
    }
    if let Some((s, y, _)) = pairs.back() {
        let gamma = dot(s, y) / dot(y, y);
        for di in d.iter_mut() {
            *di *= gamma;
        }
    }
    for (i, (s, y, rho)) in pairs.iter().enumerate() {
        let b = rho * dot(y, d);
        let a = alpha[i];
        for (di, si) in d.iter_mut().zip(s) {
            *di += (a - b) * si;
        }
    }
}

/// Bracketing line search for the weak Wolfe conditions. On success `x_trial`, `g_trial`
/// hold the accepted point and its gradient and the value is returned. Falls back to the
/// best Armijo point seen if the curvature condition cannot be met within the trial budget.
#[allow(clippy::too_many_arguments)]
fn line_search<F: FnMut(&[f64], &mut [f64]) -> f64>(
    f: &mut F,
    x: &[f64],
    fx: f64,
    d: &[f64],
    slope: f64,
    t0: f64,
    x_trial: &mut [f64],
    g_trial: &mut [f64],
) -> Option<f64> {
    let mut lo = 0.0;
    let mut hi = f64::INFINITY;
    let mut t = t0;
    // Best Armijo-satisfying step seen (step, value); re-evaluated at the end if it is not last.
    let mut best: Option<(f64, f64)> = None;
    for _ in 0..MAX_TRIALS {
        for ((xt, xi), di) in x_trial.iter_mut().zip(x).zip(d) {
            *xt = xi + t * di;
        }
        let ft = f(x_trial, g_trial);
        let finite = ft.is_finite() && g_trial.iter().all(|v| v.is_finite());
        if !finite || ft > fx + C1 * t * slope {
            hi = t;
            t = if finite && lo == 0.0 {
                // Minimiser of the quadratic through f(0), f'(0), f(t), kept inside the bracket.
                let q = -slope * t * t / (2.0 * (ft - fx - slope * t));
                q.clamp(0.1 * t, 0.5 * t)
            } else if finite {
                0.5 * (lo + hi)
            } else {
                lo + 0.2 * (hi - lo)
            };
        } else {
            if best.is_none_or(|(_, fb)| ft < fb) {
                best = Some((t, ft));
            }
            if dot(g_trial, d) >= C2 * slope {
                return Some(ft);
            }
            lo = t;
            t = if hi.is_finite() { 0.5 * (lo + hi) } else { 2.0 * t };
        }
        if hi - lo <= 1e-16 * hi.max(1.0) || t == 0.0 {
            break;
        }
    }
    let (tb, fb) = best?;
    for ((xt, xi), di) in x_trial.iter_mut().zip(x).zip(d) {
        *xt = xi + tb * di;
    }
    let fe = f(x_trial, g_trial);
    // Same point, so the same value unless the objective is not deterministic.
    (fe.is_finite() && fe <= fx && g_trial.iter().all(|v| v.is_finite())).then_some(fe.min(fb))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rosenbrock(x: &[f64], g: &mut [f64]) -> f64 {
        let n = x.len();
        g.iter_mut().for_each(|v| *v = 0.0);
        let mut f = 0.0;
        for i in 0..n - 1 {
            let a = x[i + 1] - x[i] * x[i];
            let b = 1.0 - x[i];
            f += 100.0 * a * a + b * b;
            g[i] += -400.0 * a * x[i] - 2.0 * b;
            g[i + 1] += 200.0 * a;
        }
        f
    }

    fn opts() -> LbfgsOptions {
        LbfgsOptions { max_iter: 2000, grad_tol: 1e-9, f_tol: 0.0, ..Default::default() }
    }

    #[test]
    fn rosenbrock_2d_reaches_ones() {
        let m = minimize(rosenbrock, vec![-1.2, 1.0], &opts()).unwrap();
        assert!(m.converged, "{m:?}");
        for v in &m.x {
            assert!((v - 1.0).abs() < 1e-6, "{m:?}");
        }
    }

    #[test]
    fn rosenbrock_10d_reaches_ones() {
        let x0: Vec<f64> = (0..10).map(|i| if i % 2 == 0 { -1.2 } else { 1.0 }).collect();
        let m = minimize(rosenbrock, x0, &opts()).unwrap();
        assert!(m.converged, "{m:?}");
        for v in &m.x {
            assert!((v - 1.0).abs() < 1e-6, "{m:?}");
        }
    }

    #[test]
    fn rosenbrock_with_default_options_gets_close() {
        let m = minimize(rosenbrock, vec![-1.2, 1.0], &LbfgsOptions::default()).unwrap();
        assert!(m.f < 1e-10, "{m:?}");
    }

    #[test]
    fn quadratic_matches_closed_form() {
        // f = 1/2 x^T A x - b^T x, A SPD and ill-conditioned; minimiser A^-1 b.
        let a = nalgebra::DMatrix::from_fn(5, 5, |i, j| {
            let base = if i == j { 10f64.powi(i as i32 - 1) } else { 0.0 };
            base + 0.1 / (1.0 + (i as f64 - j as f64).abs())
        });
        let b = nalgebra::DVector::from_fn(5, |i, _| (i as f64 + 1.0).sin());
        let exact = a.clone().cholesky().unwrap().solve(&b);
        let f = |x: &[f64], g: &mut [f64]| {
            let xv = nalgebra::DVector::from_column_slice(x);
            let ax = &a * &xv;
            g.copy_from_slice((&ax - &b).as_slice());
            0.5 * xv.dot(&ax) - b.dot(&xv)
        };
        let m = minimize(f, vec![0.0; 5], &opts()).unwrap();
        assert!(m.converged);
        for (u, v) in m.x.iter().zip(exact.iter()) {
            assert!((u - v).abs() < 1e-8 * (1.0 + v.abs()), "{u} vs {v}");
        }
    }

    #[test]
    fn nan_away_from_minimum_is_backtracked() {
        // Defined only within 0.5 of the minimiser c (max norm). The first steepest-descent
        // step has unit length and so overshoots from a start 0.1 away into the NaN region.
        let c = [1.5, -0.5];
        let mut nan_trials = 0;
        let f = |x: &[f64], g: &mut [f64]| {
            if x.iter().zip(&c).any(|(v, ci)| (v - ci).abs() > 0.5) {
                nan_trials += 1;
                g.iter_mut().for_each(|v| *v = f64::NAN);
                return f64::NAN;
            }
            let mut s = 0.0;
            for i in 0..2 {
                let w = 1.0 + 20.0 * i as f64;
                let r = x[i] - c[i];
                s += w * r * r;
                g[i] = 2.0 * w * r;
            }
            s
        };
        let m = minimize(f, vec![1.6, -0.45], &opts()).unwrap();
        assert!(m.converged, "{m:?}");
        assert!((m.x[0] - 1.5).abs() < 1e-7 && (m.x[1] + 0.5).abs() < 1e-7, "{m:?}");
        assert!(nan_trials > 0, "the test should exercise a NaN trial");
    }

    #[test]
    fn never_worse_than_start_and_rejects_bad_start() {
        // Stuck at the start: objective increases in every direction the gradient suggests
        // (wrong-sign gradient), so no step is accepted.
        let m = minimize(
            |x: &[f64], g: &mut [f64]| {
                g[0] = -2.0 * x[0];
                x[0] * x[0]
            },
            vec![1.0],
            &opts(),
        )
        .unwrap();
        assert!(m.f <= 1.0 && !m.converged, "{m:?}");
        let e = minimize(|_: &[f64], _: &mut [f64]| f64::NAN, vec![0.0], &opts());
        assert!(matches!(e, Err(OptimError::NonFiniteStart { .. })));
        let e = minimize(|_: &[f64], _: &mut [f64]| 0.0, vec![f64::INFINITY], &opts());
        assert!(matches!(e, Err(OptimError::NonFiniteStartPoint { index: 0, .. })));
    }
}
