//! Expectation-maximisation for a task-parameterised GMM (Calinon 2016, section 3.1).
//!
//! Every datapoint `n` is seen in every frame `j` as `X[j].row(n)`. Component `k` has one
//! Gaussian per frame, and its likelihood for point `n` is the product over frames,
//! `pi_k prod_j N(X[j]_n; mu_kj, S_kj)`; the responsibilities come from it by log-sum-exp.
//!
//! Regularisation is a MAP penalty, so EM stays monotone: the maximised objective is
//! `L = sum_n log sum_k pi_k prod_j N(...) - 1/2 sum_kj tr(Lambda S_kj^-1)` with
//! `Lambda = diag(reg) N / K`, whose M-step is `S_kj = (scatter_kj + Lambda) / N_k`. For a
//! component of average weight (`N_k = N / K`) that is the usual "sample covariance plus
//! `diag(reg)`"; components with little data get more, which stops them collapsing.

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::BaselineError;
use super::gaussian::{Gaussian, LN_2PI, cholesky, log_sum_exp};

/// A fitted task-parameterised mixture, in frame coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameMixture {
    /// Mixing weights `pi_k` (sum to 1).
    pub priors: Vec<f64>,
    /// `components[k][j]`: component `k` seen in frame `j`.
    pub components: Vec<Vec<Gaussian>>,
    /// Penalised log-likelihood `L` after each E-step (index 0: at the initial M-step).
    pub objective: Vec<f64>,
    /// Plain data log-likelihood `sum_n log sum_k ...` at the same points.
    pub log_likelihood: Vec<f64>,
    /// EM iterations run.
    pub iterations: usize,
    /// Whether the per-datapoint change of `L` fell below the tolerance.
    pub converged: bool,
}

/// Responsibilities that put point `n` wholly in component `labels[n]`.
pub fn hard_responsibilities(labels: &[usize], k: usize) -> DMatrix<f64> {
    let mut r = DMatrix::zeros(labels.len(), k);
    for (n, l) in labels.iter().enumerate() {
        r[(n, (*l).min(k.saturating_sub(1)))] = 1.0;
    }
    r
}

/// Time-bin initialisation: component `k` takes the points with progress in
/// `[k / K, (k + 1) / K)` (progress 1 goes to the last bin).
pub fn time_bin_labels(progress: &[f64], k: usize) -> Vec<usize> {
    progress.iter().map(|t| ((t * k as f64).floor().max(0.0) as usize).min(k - 1)).collect()
}

/// k-means++ seeding then Lloyd iterations on the rows of `features` (already scaled).
/// Deterministic in `seed`. An emptied cluster is restarted at the point farthest from its
/// centre.
pub fn kmeans_labels(features: &DMatrix<f64>, k: usize, seed: u64, max_iter: usize) -> Vec<usize> {
    let n = features.nrows();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let row = |i: usize| features.row(i).transpose();
    let dist2 = |a: &DVector<f64>, i: usize| (a - row(i)).norm_squared();
    let mut centres: Vec<DVector<f64>> = vec![row(rng.random_range(0..n))];
    let mut nearest: Vec<f64> = (0..n).map(|i| dist2(&centres[0], i)).collect();
    while centres.len() < k {
        let total: f64 = nearest.iter().sum();
        let pick = if total > 0.0 {
            let mut u = rng.random::<f64>() * total;
            let mut chosen = n - 1;
            for (i, d) in nearest.iter().enumerate() {
                if u < *d {
                    chosen = i;
                    break;
                }
                u -= d;
            }
            chosen
        } else {
            rng.random_range(0..n)
        };
        centres.push(row(pick));
        let c = centres.len() - 1;
        for (i, d) in nearest.iter_mut().enumerate() {
            *d = d.min(dist2(&centres[c], i));
        }
    }
    let mut labels = vec![0usize; n];
    for it in 0..max_iter.max(1) {
        let mut changed = false;
        for (i, l) in labels.iter_mut().enumerate() {
            let best = (0..k)
                .map(|c| (c, dist2(&centres[c], i)))
                .fold((0, f64::INFINITY), |b, x| if x.1 < b.1 { x } else { b })
                .0;
            if best != *l || it == 0 {
                changed |= best != *l;
                *l = best;
            }
        }
        let mut sums = vec![DVector::zeros(features.ncols()); k];
        let mut counts = vec![0usize; k];
        for (i, l) in labels.iter().enumerate() {
            sums[*l] += row(i);
            counts[*l] += 1;
        }
        for c in 0..k {
            if counts[c] > 0 {
                centres[c] = &sums[c] / counts[c] as f64;
            } else {
                let far = (0..n)
                    .map(|i| (i, dist2(&centres[labels[i]], i)))
                    .fold((0, -1.0), |b, x| if x.1 > b.1 { x } else { b })
                    .0;
                centres[c] = row(far);
                labels[far] = c;
                changed = true;
            }
        }
        if !changed && it > 0 {
            break;
        }
    }
    labels
}

/// Settings of [`em`].
#[derive(Debug, Clone, PartialEq)]
pub struct EmSettings {
    /// Diagonal regulariser `reg` (one entry per coordinate), see the module notes.
    pub reg: DVector<f64>,
    /// Most EM iterations.
    pub max_iter: usize,
    /// Stop when the penalised log-likelihood per datapoint rises by less than this.
    pub tol: f64,
}

/// EM for a task-parameterised GMM.
///
/// `data[j]` is the `N x D` matrix of the points in frame `j` (same row = same point in every
/// frame); `init` the `N x K` initial responsibilities (rows sum to 1), from which the first
/// M-step starts.
pub fn em(
    data: &[DMatrix<f64>],
    init: &DMatrix<f64>,
    settings: &EmSettings,
) -> Result<FrameMixture, BaselineError> {
    let f = data.len();
    let n = init.nrows();
    let k = init.ncols();
    let d = settings.reg.len();
    if f == 0 || k == 0 || n == 0 || data.iter().any(|x| x.nrows() != n || x.ncols() != d) {
        return Err(BaselineError::Internal(format!(
            "EM given {f} frames, {n} points, {k} components and data of mismatched shape"
        )));
    }
    let lambda = DMatrix::from_diagonal(&(&settings.reg * (n as f64 / k as f64)));
    let mut resp = init.clone();
    let mut objective = Vec::new();
    let mut log_likelihood = Vec::new();
    let mut converged = false;
    let mut iterations = 0;
    let mut mixture;
    loop {
        // M-step.
        let (priors, components) = m_step(data, &resp, &lambda, iterations)?;
        // E-step, and the objective of the parameters just estimated.
        let (new_resp, ll, penalty) = e_step(data, &priors, &components, &lambda, iterations)?;
        let obj = ll - penalty;
        mixture = (priors, components);
        let previous = objective.last().copied();
        objective.push(obj);
        log_likelihood.push(ll);
        resp = new_resp;
        if let Some(prev) = previous {
            if (obj - prev) / (n as f64) < settings.tol {
                converged = true;
                break;
            }
        }
        if iterations >= settings.max_iter {
            break;
        }
        iterations += 1;
    }
    let (priors, components) = mixture;
    Ok(FrameMixture { priors, components, objective, log_likelihood, iterations, converged })
}

type Params = (Vec<f64>, Vec<Vec<Gaussian>>);

fn m_step(
    data: &[DMatrix<f64>],
    resp: &DMatrix<f64>,
    lambda: &DMatrix<f64>,
    iteration: usize,
) -> Result<Params, BaselineError> {
    let n = resp.nrows();
    let k = resp.ncols();
    let mut priors = Vec::with_capacity(k);
    let mut components = Vec::with_capacity(k);
    for c in 0..k {
        let w = resp.column(c);
        let nk: f64 = w.sum();
        // Fewer than one point's worth of weight: the mean is noise and the covariance is
        // nothing but the regulariser.
        if nk.is_nan() || nk < 1.0 {
            return Err(BaselineError::EmptyComponent { component: c, weight: nk, iteration });
        }
        priors.push(nk / n as f64);
        let mut per_frame = Vec::with_capacity(data.len());
        for x in data {
            let mean = x.transpose() * w / nk;
            let centred =
                DMatrix::from_fn(n, x.ncols(), |i, j| (x[(i, j)] - mean[j]) * w[i].sqrt());
            let scatter = centred.transpose() * &centred;
            let cov = (scatter + lambda) / nk;
            per_frame.push(Gaussian { mean, cov: (&cov + cov.transpose()) * 0.5 });
        }
        components.push(per_frame);
    }
    Ok((priors, components))
}

fn e_step(
    data: &[DMatrix<f64>],
    priors: &[f64],
    components: &[Vec<Gaussian>],
    lambda: &DMatrix<f64>,
    iteration: usize,
) -> Result<(DMatrix<f64>, f64, f64), BaselineError> {
    let n = data[0].nrows();
    let k = priors.len();
    let mut logp = DMatrix::from_fn(n, k, |_, c| priors[c].ln());
    let mut penalty = 0.0;
    for (c, per_frame) in components.iter().enumerate() {
        for (j, (g, x)) in per_frame.iter().zip(data).enumerate() {
            let chol = cholesky(&g.cov, "").map_err(|_| BaselineError::SingularCovariance {
                component: c,
                frame: j,
                iteration,
            })?;
            penalty += 0.5 * (chol.inverse().component_mul(lambda)).sum();
            // All points at once: z = L^-1 (x - mu) column by column.
            let l = chol.l_dirty();
            let centred = DMatrix::from_fn(x.ncols(), n, |r, i| x[(i, r)] - g.mean[r]);
            let z = l
                .solve_lower_triangular(&centred)
                .ok_or(BaselineError::SingularCovariance { component: c, frame: j, iteration })?;
            let log_det: f64 = (0..l.nrows()).map(|r| l[(r, r)].ln()).sum::<f64>() * 2.0;
            let base = -0.5 * (x.ncols() as f64 * LN_2PI + log_det);
            for i in 0..n {
                logp[(i, c)] += base - 0.5 * z.column(i).norm_squared();
            }
        }
    }
    let mut ll = 0.0;
    let mut resp = DMatrix::zeros(n, k);
    let mut row = vec![0.0; k];
    for i in 0..n {
        for (c, v) in row.iter_mut().enumerate() {
            *v = logp[(i, c)];
        }
        let lse = log_sum_exp(&row);
        if !lse.is_finite() {
            return Err(BaselineError::NonFiniteLikelihood { point: i, iteration });
        }
        ll += lse;
        for c in 0..k {
            resp[(i, c)] = (row[c] - lse).exp();
        }
    }
    Ok((resp, ll, penalty))
}
