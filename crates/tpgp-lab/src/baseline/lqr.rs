//! Finite-horizon discrete LQR tracking (the "LQR" of TPGMM-LQR).
//!
//! Minimises `J = sum_{i=0}^{N-1} (x_i - r_i)^T Q_i (x_i - r_i) + sum_{i=0}^{N-2} u_i^T R u_i`
//! subject to `x_{i+1} = A x_i + B u_i` and a given `x_0`, by the backward Riccati recursion
//! with the affine (tracking) term: with the cost-to-go `V_i(x) = x^T P_i x - 2 x^T q_i + c`,
//! `P_{N-1} = Q_{N-1}`, `q_{N-1} = Q_{N-1} r_{N-1}`, and for `i < N - 1`
//!
//! ```text
//! G   = R + B^T P_{i+1} B
//! K_i = G^-1 B^T P_{i+1} A          k_i = G^-1 B^T q_{i+1}        u_i = k_i - K_i x_i
//! P_i = Q_i + A^T P_{i+1} (A - B K_i)
//! q_i = Q_i r_i + (A - B K_i)^T q_{i+1}
//! ```

use nalgebra::{DMatrix, DVector};

use super::BaselineError;
use super::gaussian::cholesky;

/// The optimal trajectory: `states[0] = x_0`, `states.len() == N`, `controls.len() == N - 1`.
#[derive(Debug, Clone, PartialEq)]
pub struct LqrSolution {
    /// States `x_0 .. x_{N-1}`.
    pub states: Vec<DVector<f64>>,
    /// Controls `u_0 .. u_{N-2}`.
    pub controls: Vec<DVector<f64>>,
}

/// A double integrator sampled every `dt`: state `[x, v]` (each `dim` long), control the
/// acceleration held over the step: `x' = x + dt v + dt^2/2 u`, `v' = v + dt u`.
pub fn double_integrator(dim: usize, dt: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let mut a = DMatrix::identity(2 * dim, 2 * dim);
    let mut b = DMatrix::zeros(2 * dim, dim);
    for i in 0..dim {
        a[(i, dim + i)] = dt;
        b[(i, i)] = 0.5 * dt * dt;
        b[(dim + i, i)] = dt;
    }
    (a, b)
}

/// The feedback law of a solved tracking problem: `u_i = k_i - K_i x_i` for `i < N - 1`.
#[derive(Debug, Clone, PartialEq)]
pub struct LqrPlan {
    /// `(K_i, k_i)` per step.
    gains: Vec<(DMatrix<f64>, DVector<f64>)>,
}

impl LqrPlan {
    /// Number of controls (`N - 1`).
    pub fn len(&self) -> usize {
        self.gains.len()
    }

    /// True for a plan without controls (never returned by [`plan`]).
    pub fn is_empty(&self) -> bool {
        self.gains.is_empty()
    }

    /// The control at step `i` for state `x`; `None` past the horizon or for a state of the
    /// wrong size.
    pub fn control(&self, i: usize, x: &DVector<f64>) -> Option<DVector<f64>> {
        let (k, kff) = self.gains.get(i)?;
        (k.ncols() == x.len()).then(|| kff - k * x)
    }
}

/// The backward pass of [`track`]: the optimal feedback law for references `reference[i]` with
/// state weights `q[i]` (both `N` long, `N >= 2`) and control weight `r`, for any start.
pub fn plan(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &[DMatrix<f64>],
    reference: &[DVector<f64>],
    r: &DMatrix<f64>,
) -> Result<LqrPlan, BaselineError> {
    let n = reference.len();
    let ns = a.nrows();
    let nu = b.ncols();
    let shapes_ok = a.ncols() == ns
        && b.nrows() == ns
        && r.nrows() == nu
        && r.ncols() == nu
        && q.len() == n
        && q.iter().all(|m| m.nrows() == ns && m.ncols() == ns)
        && reference.iter().all(|v| v.len() == ns);
    if n < 2 || !shapes_ok {
        return Err(BaselineError::Internal(format!(
            "LQR given {n} reference steps (need >= 2) or mismatched shapes"
        )));
    }
    let mut gains: Vec<(DMatrix<f64>, DVector<f64>)> = Vec::with_capacity(n - 1);
    let mut p = q[n - 1].clone();
    let mut qv = &q[n - 1] * &reference[n - 1];
    for i in (0..n - 1).rev() {
        let bt_p = b.transpose() * &p;
        let g = r + &bt_p * b;
        let chol = cholesky(&g, "R + B^T P B of the LQR (raise the control cost)")?;
        let k = chol.solve(&(&bt_p * a));
        let kff = chol.solve(&(b.transpose() * &qv));
        let closed = a - b * &k;
        let p_next = &q[i] + a.transpose() * &p * &closed;
        qv = &q[i] * &reference[i] + closed.transpose() * &qv;
        p = (&p_next + p_next.transpose()) * 0.5;
        gains.push((k, kff));
    }
    gains.reverse();
    Ok(LqrPlan { gains })
}

/// Solve the tracking problem of the module notes for references `reference[i]` with
/// state weights `q[i]` (both `N` long, `N >= 2`), control weight `r` and start `x0`.
pub fn track(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &[DMatrix<f64>],
    reference: &[DVector<f64>],
    r: &DMatrix<f64>,
    x0: &DVector<f64>,
) -> Result<LqrSolution, BaselineError> {
    if x0.len() != a.nrows() {
        return Err(BaselineError::Internal(format!(
            "LQR start of {} values for a state of {}",
            x0.len(),
            a.nrows()
        )));
    }
    let law = plan(a, b, q, reference, r)?;
    let n = reference.len();
    let mut states = Vec::with_capacity(n);
    let mut controls = Vec::with_capacity(n - 1);
    let mut x = x0.clone();
    for (k, kff) in &law.gains {
        let u = kff - k * &x;
        let next = a * &x + b * &u;
        states.push(x);
        controls.push(u);
        x = next;
    }
    states.push(x);
    Ok(LqrSolution { states, controls })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn double_integrator_matches_constant_acceleration() {
        let (a, b) = double_integrator(1, 0.1);
        let x = DVector::from_vec(vec![1.0, 2.0]);
        let u = DVector::from_vec(vec![3.0]);
        let next = &a * &x + &b * &u;
        assert!((next[0] - (1.0 + 0.1 * 2.0 + 0.5 * 3.0 * 0.01)).abs() < 1e-15);
        assert!((next[1] - (2.0 + 0.3)).abs() < 1e-15);
    }
}
