//! Evaluation metrics of the paper's section V: the distance from a reproduction to each goal,
//! the discrete Frechet distance to a demonstration, whether the goals were reached in order,
//! and the Mann-Whitney U test used to call a difference between two models significant.
//!
//! None of these panics. Empty inputs give a documented value (usually `f64::INFINITY` for a
//! distance, `false` for a success), so a failed rollout scores as badly as possible instead
//! of aborting an evaluation run.

use nalgebra::Vector3;

/// Order-free minimum distance from `path` to each goal (the paper's "distance to goal i").
///
/// One entry per goal. An empty path is infinitely far from every goal.
pub fn goal_distances(path: &[Vector3<f64>], goals: &[Vector3<f64>]) -> Vec<f64> {
    goals
        .iter()
        .map(|g| path.iter().map(|p| (p - g).norm()).fold(f64::INFINITY, f64::min))
        .collect()
}

/// Discrete Frechet distance between two polylines (Eiter & Mannila, 1994).
///
/// The smallest leash length with which two walkers, each moving forward along its own
/// sequence of points one vertex at a time (or standing still), can traverse both curves.
/// O(n m) time and O(m) memory (one row of the coupling table). Either input empty: infinity.
pub fn frechet(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> f64 {
    if a.is_empty() || b.is_empty() {
        return f64::INFINITY;
    }
    // row[j] holds the coupling distance c(i, j) for the current i; `diag` keeps c(i-1, j-1).
    let mut row: Vec<f64> = Vec::with_capacity(b.len());
    let mut best = 0.0_f64;
    for q in b {
        best = best.max((a[0] - q).norm());
        row.push(best);
    }
    for p in &a[1..] {
        let mut diag = row[0];
        row[0] = row[0].max((p - b[0]).norm());
        for j in 1..b.len() {
            let up = row[j];
            let reach = diag.min(up).min(row[j - 1]);
            row[j] = reach.max((p - b[j]).norm());
            diag = up;
        }
    }
    row[b.len() - 1]
}

/// True when every goal is reached within `tol`, in the given order.
///
/// Greedy: find the first sample within `tol` of goal 0, then the first sample at or after it
/// within `tol` of goal 1, and so on (one sample may reach two coincident goals). Greedy is
/// exact here: reaching a goal earlier never removes an option for the later ones.
/// Returns `false` for an empty path, an empty goal list (nothing to succeed at) or a
/// NaN / negative tolerance.
pub fn ordered_success(path: &[Vector3<f64>], goals: &[Vector3<f64>], tol: f64) -> bool {
    if path.is_empty() || goals.is_empty() || tol.is_nan() || tol < 0.0 {
        return false;
    }
    let mut start = 0;
    for g in goals {
        match path[start..].iter().position(|p| (p - g).norm() <= tol) {
            Some(k) => start += k,
            None => return false,
        }
    }
    true
}

/// [`goal_distances`] for goals that move: `tracks[j][i]` is where goal `j` is at the instant
/// of `path[i]`, and the distance to goal `j` is `min_i |path[i] - tracks[j][i]|`, how close
/// the reproduction came to the goal where the goal was at that time (not to where it ever
/// was). Samples without a track entry (a track shorter than the path) do not count; an empty
/// path or track is infinitely far.
pub fn moving_goal_distances(path: &[Vector3<f64>], tracks: &[Vec<Vector3<f64>>]) -> Vec<f64> {
    tracks
        .iter()
        .map(|track| {
            path.iter().zip(track).map(|(p, g)| (p - g).norm()).fold(f64::INFINITY, f64::min)
        })
        .collect()
}

/// [`ordered_success`] for goals that move (`tracks` as in [`moving_goal_distances`]): goal `j`
/// is reached at sample `i` when `|path[i] - tracks[j][i]| <= tol`, and the goals must be
/// reached in order (greedy, as [`ordered_success`]: the first sample reaching goal 0, then
/// the first at or after it reaching goal 1, ...). With constant tracks this is
/// [`ordered_success`].
pub fn ordered_success_moving(
    path: &[Vector3<f64>],
    tracks: &[Vec<Vector3<f64>>],
    tol: f64,
) -> bool {
    if path.is_empty() || tracks.is_empty() || tol.is_nan() || tol < 0.0 {
        return false;
    }
    let mut start = 0;
    for track in tracks {
        let reached = path.iter().zip(track).skip(start).position(|(p, g)| (p - g).norm() <= tol);
        match reached {
            Some(k) => start += k,
            None => return false,
        }
    }
    true
}

/// Distance from the last sample of `path` to `goal`; infinity for an empty path.
pub fn final_error(path: &[Vector3<f64>], goal: &Vector3<f64>) -> f64 {
    path.last().map_or(f64::INFINITY, |p| (p - goal).norm())
}

/// Result of a Mann-Whitney U test of sample `a` against sample `b`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MannWhitney {
    /// U statistic of `a`: the number of pairs (x in a, y in b) with x > y, ties counting 1/2
    /// (scipy's `statistic`).
    pub u: f64,
    /// p-value for the alternative "a is stochastically smaller than b" (scipy `less`): use
    /// this to claim that model A's errors are lower.
    pub p_less: f64,
    /// p-value for "a is stochastically larger than b" (scipy `greater`).
    pub p_greater: f64,
    /// Two-sided p-value, `min(1, 2 min(p_less, p_greater))`.
    pub p_two_sided: f64,
    /// True when the p-values come from the exact null distribution of U, false for the
    /// normal approximation (with tie and continuity correction).
    pub exact: bool,
}

/// Largest sample size (each side) for which the exact null distribution is enumerated.
pub const MANN_WHITNEY_EXACT_MAX: usize = 20;

/// How [`mann_whitney_u_with`] computes p-values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MannWhitneyMethod {
    /// Exact when both samples have at most [`MANN_WHITNEY_EXACT_MAX`] values and there are no
    /// ties, the normal approximation otherwise.
    Auto,
    /// The exact null distribution; falls back to the normal approximation where it does not
    /// apply (ties or a sample above [`MANN_WHITNEY_EXACT_MAX`]), which `exact` reports.
    Exact,
    /// Always the normal approximation (scipy `method="asymptotic"`).
    Asymptotic,
}

/// Mann-Whitney U test (two independent samples, no distributional assumption).
///
/// Exact null distribution when both samples have at most [`MANN_WHITNEY_EXACT_MAX`] values
/// and there are no ties; otherwise the normal approximation with tie-corrected variance and a
/// continuity correction of 1/2, as scipy's `mannwhitneyu(method="asymptotic")`.
///
/// Degenerate input gives "no evidence": an empty sample, a NaN value, or all values tied
/// (zero variance) return p-values of 1 (and `u` NaN when a sample is empty or has a NaN).
///
/// ```
/// use tpgp_core::metrics::mann_whitney_u;
/// // Every value of `a` is below every value of `b`: U = 0, P(U <= 0) = 1 / C(6, 3).
/// let r = mann_whitney_u(&[1.0, 2.0, 3.0], &[4.0, 5.0, 6.0]);
/// assert_eq!(r.u, 0.0);
/// assert!((r.p_less - 0.05).abs() < 1e-15 && r.exact);
/// ```
pub fn mann_whitney_u(a: &[f64], b: &[f64]) -> MannWhitney {
    mann_whitney_u_with(a, b, MannWhitneyMethod::Auto)
}

/// [`mann_whitney_u`] with an explicit choice of exact or asymptotic p-values.
pub fn mann_whitney_u_with(a: &[f64], b: &[f64], method: MannWhitneyMethod) -> MannWhitney {
    let no_evidence =
        |u: f64| MannWhitney { u, p_less: 1.0, p_greater: 1.0, p_two_sided: 1.0, exact: false };
    if a.is_empty() || b.is_empty() || a.iter().chain(b).any(|v| v.is_nan()) {
        return no_evidence(f64::NAN);
    }
    let (n1, n2) = (a.len(), b.len());
    let mut u = 0.0;
    for x in a {
        for y in b {
            if x > y {
                u += 1.0;
            } else if x == y {
                u += 0.5;
            }
        }
    }
    let tie_sum = tie_term(a, b);
    let exact_applies =
        n1 <= MANN_WHITNEY_EXACT_MAX && n2 <= MANN_WHITNEY_EXACT_MAX && tie_sum == 0.0;
    let (p_less, p_greater, exact) = if exact_applies && method != MannWhitneyMethod::Asymptotic {
        let counts = u_null_counts(n1, n2);
        let total: f64 = counts.iter().sum();
        // No ties: u is an integer in 0..=n1 n2.
        let k = (u as usize).min(counts.len().saturating_sub(1));
        let le: f64 = counts[..=k].iter().sum();
        let ge: f64 = counts[k..].iter().sum();
        (le / total, ge / total, true)
    } else {
        let (f1, f2) = (n1 as f64, n2 as f64);
        let n = f1 + f2;
        let mu = f1 * f2 / 2.0;
        let var = f1 * f2 / 12.0 * ((n + 1.0) - tie_sum / (n * (n - 1.0)));
        if var <= 0.0 || !var.is_finite() {
            return no_evidence(u);
        }
        let sd = var.sqrt();
        let p_greater = normal_sf((u - mu - 0.5) / sd);
        let p_less = normal_sf((f1 * f2 - u - mu - 0.5) / sd);
        (p_less.min(1.0), p_greater.min(1.0), false)
    };
    let p_two_sided = (2.0 * p_less.min(p_greater)).min(1.0);
    MannWhitney { u, p_less, p_greater, p_two_sided, exact }
}

/// Sum of t^3 - t over the groups of tied values in the pooled sample.
fn tie_term(a: &[f64], b: &[f64]) -> f64 {
    let mut pooled: Vec<f64> = a.iter().chain(b).copied().collect();
    pooled.sort_by(f64::total_cmp);
    let mut sum = 0.0;
    let mut i = 0;
    while i < pooled.len() {
        let mut j = i + 1;
        while j < pooled.len() && pooled[j] == pooled[i] {
            j += 1;
        }
        let t = (j - i) as f64;
        sum += t * t * t - t;
        i = j;
    }
    sum
}

/// Number of orderings of n1 + n2 distinct values that give each U in 0..=n1 n2.
///
/// Recursion on the largest value: it belongs to `a` (and beats all n2 values of `b`) or to
/// `b` (and beats nothing), so c(i, j, k) = c(i-1, j, k-j) + c(i, j-1, k). Counts reach
/// C(40, 20) ~ 1.4e11 at the size limit, exact in f64.
fn u_null_counts(n1: usize, n2: usize) -> Vec<f64> {
    // table[i][j] = counts for sizes (i, j); only row i-1 and row i are needed.
    let mut prev: Vec<Vec<f64>> = (0..=n2).map(|_| vec![1.0]).collect();
    for i in 1..=n1 {
        let mut cur: Vec<Vec<f64>> = Vec::with_capacity(n2 + 1);
        cur.push(vec![1.0]);
        for j in 1..=n2 {
            let mut c = vec![0.0; i * j + 1];
            for (k, v) in prev[j].iter().enumerate() {
                c[k + j] += v;
            }
            for (k, v) in cur[j - 1].iter().enumerate() {
                c[k] += v;
            }
            cur.push(c);
        }
        prev = cur;
    }
    prev.pop().unwrap_or_else(|| vec![1.0])
}

/// Upper tail of the standard normal, P(Z > z).
pub fn normal_sf(z: f64) -> f64 {
    0.5 * erfc(z / std::f64::consts::SQRT_2)
}

/// Complementary error function, accurate to about 1e-15 relative.
///
/// erfc(x) = Q(1/2, x^2) for x >= 0 (regularised upper incomplete gamma): a power series for
/// small x, a Lentz continued fraction for large x (Numerical Recipes, sec. 6.2).
pub fn erfc(x: f64) -> f64 {
    if x.is_nan() {
        return f64::NAN;
    }
    if x < 0.0 {
        return 2.0 - erfc(-x);
    }
    let t = x * x;
    // ln Gamma(1/2) = ln sqrt(pi).
    let ln_gamma_half = 0.5 * std::f64::consts::PI.ln();
    let prefactor = (-t + 0.5 * t.ln() - ln_gamma_half).exp();
    if t < 1.5 {
        if t == 0.0 {
            return 1.0;
        }
        // Lower incomplete gamma series: P = prefactor * sum_n t^n / (a (a+1) ... (a+n)).
        let mut ap = 0.5;
        let mut del = 1.0 / 0.5;
        let mut sum = del;
        for _ in 0..200 {
            ap += 1.0;
            del *= t / ap;
            sum += del;
            if del.abs() < sum.abs() * 1e-17 {
                break;
            }
        }
        1.0 - sum * prefactor
    } else {
        // Continued fraction for Q(a, t), modified Lentz.
        let tiny = 1e-300;
        let a = 0.5;
        let mut b = t + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..300 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-16 {
                break;
            }
        }
        prefactor * h
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn erfc_known_values() {
        // Reference values from Abramowitz & Stegun / mpmath.
        let cases = [
            (0.0, 1.0),
            (0.5, 0.4795001221869535),
            (1.0, 0.15729920705028513),
            (1.2, 0.08968602177036462),
            (2.0, 0.004677734981047266),
            (3.0, 2.209049699858544e-05),
            (-1.0, 1.8427007929497148),
        ];
        for (x, want) in cases {
            let got = erfc(x);
            assert!(((got - want) / want).abs() < 1e-13, "erfc({x}) = {got}, want {want}");
        }
        // Phi(-1.959963984540054) = 0.025.
        assert!((normal_sf(1.959963984540054) - 0.025).abs() < 1e-14);
    }

    #[test]
    fn null_counts_small() {
        // n1 = n2 = 2: the 6 orderings give U = 0,1,2,2,3,4.
        assert_eq!(u_null_counts(2, 2), vec![1.0, 1.0, 2.0, 1.0, 1.0]);
        let c = u_null_counts(20, 20);
        let total: f64 = c.iter().sum();
        assert_eq!(total, 137_846_528_820.0); // C(40, 20)
    }
}
