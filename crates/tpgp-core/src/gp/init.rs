//! Where a fit starts: inducing inputs by k-means++, lengthscales from the data's spread,
//! the output scale, and the random subset most optimiser iterations run on.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// k-means++ seeding on inputs standardised per dimension: spreads the inducing points over
/// the data, deterministically for a seed. Stops early when every input coincides with a
/// chosen one, so no inducing point is duplicated.
pub(super) fn kmeans_pp(x: &[f64], d: usize, m: usize, seed: u64) -> Vec<f64> {
    kmeans_pp_from(x, d, &[], m, seed)
}

/// [`kmeans_pp`] continued from the centres `kept` (rows of d, need not be inputs): they are
/// the first rows of the result and the other `m - kept` are inputs drawn with probability
/// proportional to their squared distance from the nearest centre so far, so the new ones go
/// where the kept ones leave the data uncovered. Without kept centres the first is drawn
/// uniformly.
pub(super) fn kmeans_pp_from(x: &[f64], d: usize, kept: &[f64], m: usize, seed: u64) -> Vec<f64> {
    let n = x.len() / d;
    let spread = spread(x, d);
    let dist2 =
        |a: &[f64], b: &[f64]| -> f64 { (0..d).map(|k| ((a[k] - b[k]) / spread[k]).powi(2)).sum() };
    let row = |i: usize| &x[i * d..(i + 1) * d];
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut centres: Vec<f64> = kept.to_vec();
    let mut best: Vec<f64> = vec![f64::INFINITY; n];
    let cover = |best: &mut [f64], c: &[f64]| {
        for (i, b) in best.iter_mut().enumerate() {
            *b = b.min(dist2(row(i), c));
        }
    };
    for c in kept.chunks_exact(d) {
        cover(&mut best, c);
    }
    if kept.is_empty() && n > 0 && m > 0 {
        let first = rng.random_range(0..n);
        centres.extend_from_slice(row(first));
        cover(&mut best, row(first));
    }
    while centres.len() / d < m {
        let total: f64 = best.iter().sum();
        if total.is_nan() || total <= 0.0 || total.is_infinite() {
            break;
        }
        let mut u = rng.random::<f64>() * total;
        let mut pick = n - 1;
        for (i, b) in best.iter().enumerate() {
            if u < *b {
                pick = i;
                break;
            }
            u -= b;
        }
        if best[pick] <= 0.0 {
            // Rounding at the end of the scan landed on an already covered input.
            match best.iter().rposition(|b| *b > 0.0) {
                Some(i) => pick = i,
                None => break,
            }
        }
        centres.extend_from_slice(row(pick));
        cover(&mut best, row(pick));
    }
    centres
}

/// Per-dimension standard deviation, 1 where a dimension is constant.
pub(super) fn spread(x: &[f64], d: usize) -> Vec<f64> {
    let n = (x.len() / d) as f64;
    (0..d)
        .map(|k| {
            let mean = x.iter().skip(k).step_by(d).sum::<f64>() / n;
            let var = x.iter().skip(k).step_by(d).map(|v| (v - mean).powi(2)).sum::<f64>() / n;
            let sd = var.sqrt();
            if sd > 1e-12 * (1.0 + mean.abs()) { sd } else { 1.0 }
        })
        .collect()
}

/// RMS of the outputs, or 1 when they are all zero.
pub(super) fn output_scale(y: &[f64]) -> f64 {
    let max = y.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    if max.is_nan() || max <= 0.0 {
        return 1.0;
    }
    let ms = y.iter().map(|v| (v / max).powi(2)).sum::<f64>() / y.len() as f64;
    max * ms.sqrt()
}
/// `size` distinct training points drawn without replacement, deterministically for a seed.
pub(super) fn random_subset(
    x: &[f64],
    y: &[f64],
    d: usize,
    p: usize,
    size: usize,
    seed: u64,
) -> (Vec<f64>, Vec<f64>) {
    let n = x.len() / d;
    let mut idx: Vec<usize> = (0..n).collect();
    // Partial Fisher-Yates shuffle; the stream is offset from the k-means++ seeding.
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5EED_5B5E_7000_0001);
    for i in 0..size.min(n) {
        let j = rng.random_range(i..n);
        idx.swap(i, j);
    }
    idx.truncate(size.min(n));
    idx.sort_unstable();
    let xs = idx.iter().flat_map(|&i| x[i * d..(i + 1) * d].iter().copied()).collect();
    let ys = idx.iter().flat_map(|&i| y[i * p..(i + 1) * p].iter().copied()).collect();
    (xs, ys)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kmeans_pp_never_duplicates() {
        let x = [0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 1.0, 2.0, 2.0];
        let z = kmeans_pp(&x, 2, 5, 3);
        assert_eq!(z.len(), 6, "only three distinct inputs: {z:?}");
        let mut pts: Vec<(i64, i64)> = z.chunks(2).map(|c| (c[0] as i64, c[1] as i64)).collect();
        pts.sort();
        assert_eq!(pts, vec![(0, 0), (1, 1), (2, 2)]);
    }

    #[test]
    fn output_scale_is_rms() {
        assert_eq!(output_scale(&[0.0, 0.0]), 1.0);
        assert!((output_scale(&[3.0, -4.0]) - (12.5f64).sqrt()).abs() < 1e-12);
    }
}
