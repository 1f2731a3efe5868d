//! The squared-exponential kernel's one fast exponential, shared by the GP fit and the
//! real-time step.
//!
//! Both evaluate `s2 exp(-r2 / 2)` for thousands of squared distances per call, where the libm
//! `exp` (a call the compiler cannot vectorise) dominated the cost. [`exp_fast`] is branch-free
//! so those loops vectorise; [`kernel_from_dist2`] adds the step's exact treatment of the far
//! tail.

/// Below this argument [`exp_fast`] returns 0: its scaling by `2^n` would leave the normal
/// range.
pub(crate) const EXP_FAST_MIN: f64 = -708.0;

/// `exp(x)` for `x <= 709` within 2 ulp of `f64::exp` (tests below), 0 below
/// [`EXP_FAST_MIN`]. x = n ln2 + r with |r| <= ln2 / 2 (n by the round-to-integer trick of
/// adding 1.5 2^52, ln2 split as in fdlibm so that n ln2_hi is exact), exp(r) by its Taylor
/// series to degree 13 (truncation below 1e-17), times 2^n built from its bits. Plain
/// multiply-adds (not fused) so the result is the same whether or not the loop around it is
/// compiled for FMA.
#[inline(always)]
pub(crate) fn exp_fast(x: f64) -> f64 {
    // ln 2 split as in fdlibm: the high part has trailing zero bits, so n * LN2_HI is exact.
    const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
    // 1.5 * 2^52: adding it rounds to an integer held in the low mantissa bits.
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    let xc = x.clamp(EXP_FAST_MIN, 709.0);
    let t = xc * std::f64::consts::LOG2_E + SHIFT;
    let nf = t - SHIFT;
    let r = xc - nf * LN2_HI - nf * LN2_LO;
    // Taylor series to degree 13 on |r| <= ln2 / 2: truncation below 1e-17.
    let mut q = 1.0 / 6_227_020_800.0;
    for c in [
        1.0 / 479_001_600.0,
        1.0 / 39_916_800.0,
        1.0 / 3_628_800.0,
        1.0 / 362_880.0,
        1.0 / 40_320.0,
        1.0 / 5_040.0,
        1.0 / 720.0,
        1.0 / 120.0,
        1.0 / 24.0,
        1.0 / 6.0,
        0.5,
        1.0,
        1.0,
    ] {
        q = q * r + c;
    }
    let n = (t.to_bits() as i64).wrapping_sub(SHIFT.to_bits() as i64);
    let scale = f64::from_bits(((n + 1023) as u64) << 52);
    if x < EXP_FAST_MIN { 0.0 } else { q * scale }
}

/// `k_j = s2 exp(-r2_j / 2)`: a plain loop over [`exp_fast`], which the compiler vectorises,
/// then a pass that recomputes the rare values below [`EXP_FAST_MIN`] (37 lengthscales from
/// the inducing point: subnormal or 0) with `f64::exp`, so that the step agrees with a
/// straightforward evaluation far from the data too.
#[inline(always)]
pub(crate) fn kernel_from_dist2(s2: f64, r2: &[f64], k: &mut [f64]) {
    for (kj, r) in k.iter_mut().zip(r2) {
        *kj = s2 * exp_fast(-0.5 * r);
    }
    for (kj, r) in k.iter_mut().zip(r2) {
        let x = -0.5 * r;
        if x < EXP_FAST_MIN {
            *kj = s2 * x.exp();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Distance in units in the last place of `b`.
    fn ulps(a: f64, b: f64) -> f64 {
        let ulp = f64::from_bits(b.to_bits() + 1) - b;
        (a - b).abs() / ulp
    }

    #[test]
    fn fast_exp_is_within_two_ulp_of_std() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut xs: Vec<f64> = (0..200_000).map(|_| rng.random_range(EXP_FAST_MIN..=0.0)).collect();
        // Dense near 0 (where the kernel lives), the positive range, and the edges of the
        // reduction.
        xs.extend((0..100_000).map(|_| -rng.random_range(0.0..1.0f64).powi(4) * 20.0));
        xs.extend((0..10_000).map(|_| rng.random_range(0.0..709.0)));
        let half_ln2 = 0.5 * std::f64::consts::LN_2;
        for n in 0..1022 {
            for dx in [-1e-12, 0.0, 1e-12] {
                xs.push((-(n as f64) * std::f64::consts::LN_2 - half_ln2 + dx).max(EXP_FAST_MIN));
            }
        }
        xs.extend([0.0, -0.0, -1e-300, -5e-324, EXP_FAST_MIN, -1.0, -0.5]);
        let mut worst = 0.0f64;
        for &x in &xs {
            let (got, want) = (exp_fast(x), x.exp());
            worst = worst.max(ulps(got, want));
            assert!(ulps(got, want) <= 2.0, "exp({x:e}) = {got:e}, std {want:e}");
        }
        assert!(worst > 0.0, "suspiciously exact: is the fast path used?");
        assert_eq!(exp_fast(0.0), 1.0);
        assert_eq!(exp_fast(-800.0), 0.0);
        assert_eq!(exp_fast(f64::NEG_INFINITY), 0.0);
        assert!(exp_fast(f64::NAN).is_nan());
    }

    #[test]
    fn kernel_values_far_away_come_from_std_exp() {
        // Squared distances past 2 * 708: subnormal and zero kernel values.
        let r2 = [0.0, 3.0, 1415.9, 1416.1, 1450.0, 1489.0, 1500.0, 1e6, f64::MAX];
        let mut k = [0.0; 9];
        kernel_from_dist2(1.7, &r2, &mut k);
        for (kj, r) in k.iter().zip(&r2) {
            let want = 1.7 * (-0.5 * r).exp();
            assert!(ulps(*kj, want) <= 2.0, "r2 {r}: {kj:e} vs {want:e}");
            if *r > 1416.0 {
                assert_eq!(*kj, want);
            }
        }
        assert!(k[5] > 0.0 && k[5] < f64::MIN_POSITIVE && k[7] == 0.0);
    }
}
