//! The SIMD kernels of the step: one frame's GP prediction (k(x, Z), Q k, the mean, the
//! latent variance and its gradient) and the k-NN query, compiled for the CPU's vector width
//! under one dispatch.

use faer::traits::pulp::{Simd, WithSimd};

use super::build::{FramePolicy, padded};
use super::kdtree::Neighbour;
use crate::kernel::kernel_from_dist2;

/// What a frame's GP says at one input.
pub(super) struct LocalPrediction {
    pub(super) mean: [f64; 3],
    pub(super) variance: f64,
    pub(super) grad: [f64; 3],
}

/// One frame's share of a step, run under one SIMD dispatch so that every loop in it is
/// compiled for the CPU's vector width: the local GP prediction and the k-NN query.
pub(super) struct FrameStep<'a> {
    pub(super) fp: &'a FramePolicy,
    pub(super) dim: usize,
    /// Scaled local input, length dim + 1.
    pub(super) xs: &'a [f64],
    pub(super) kernel: &'a mut [f64],
    pub(super) qk: &'a mut [f64],
    pub(super) heap: &'a mut [Neighbour],
}

impl WithSimd for FrameStep<'_> {
    type Output = (LocalPrediction, usize);

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) -> Self::Output {
        let FrameStep { fp, dim, xs, kernel, qk, heap } = self;
        let pred = fp.predict(simd, dim, xs, kernel, qk);
        let found = fp.tree.nearest(xs, heap);
        (pred, found)
    }
}

impl FramePolicy {
    /// Mean, latent variance and its gradient over the spatial inputs at the scaled input
    /// `xs`. Sums over inducing points are SIMD partial sums (see [`SymMatVec`] for the
    /// rounding this implies).
    #[inline(always)]
    fn predict<S: Simd>(
        &self,
        simd: S,
        dim: usize,
        xs: &[f64],
        kernel: &mut [f64],
        qk: &mut [f64],
    ) -> LocalPrediction {
        let mp = padded(self.inducing).min(kernel.len()).min(qk.len());
        let m = self.inducing.min(mp);
        let (kernel, qk) = (&mut kernel[..mp], &mut qk[..mp]);
        // Squared scaled distances, kept in qk until the matvec overwrites it.
        let r2 = &mut qk[..m];
        r2.fill(0.0);
        for (col, x) in self.inducing_cols.chunks_exact(m).zip(xs) {
            for (r, z) in r2.iter_mut().zip(col) {
                let t = x - z;
                *r += t * t;
            }
        }
        kernel_from_dist2(self.signal_var, r2, &mut kernel[..m]);
        // The padding rows of Q are zero; a zero k there keeps them out of every sum.
        kernel[m..].fill(0.0);
        // qk = Q k (= Q^T k: Q is symmetric).
        SymMatVec { panels: &self.var_panels, k: kernel, out: qk }.with_simd(simd);
        let (kernel, qk) = (&kernel[..m], &qk[..m]);
        let mut mean = [0.0; 3];
        for (mo, w) in mean.iter_mut().zip(self.weight_cols.chunks_exact(m)) {
            *mo = self.output_scale * dot(simd, kernel, w);
        }
        let kqk = dot(simd, kernel, qk);
        let os2 = self.output_scale * self.output_scale;
        let variance = (os2 * (self.signal_var - kqk)).max(0.0);
        // d var / d x_i = -2 os^2 sum_l qk_l dk_l/dx_i with dk_l/dx_i = -k_l (x_i - z_li) / l_i^2,
        // and (x_i - z_li) / l_i^2 = (xs_i - zs_li) / l_i.
        let mut grad = [0.0; 3];
        for (((gi, x), col), l) in grad
            .iter_mut()
            .zip(xs)
            .zip(self.inducing_cols.chunks_exact(m))
            .zip(&self.lengthscales)
            .take(dim)
        {
            *gi = 2.0 * os2 * weighted_offset_sum(simd, kernel, qk, *x, col) / l;
        }
        LocalPrediction { mean, variance, grad }
    }
}

/// `sum_i a_i b_i` in SIMD partial sums (two accumulators to hide the add latency).
#[inline(always)]
fn dot<S: Simd>(simd: S, a: &[f64], b: &[f64]) -> f64 {
    let (ah, at) = S::as_simd_f64s(a);
    let (bh, bt) = S::as_simd_f64s(b);
    let mut acc = [simd.splat_f64s(0.0); 2];
    let (ah2, ah1) = (ah.chunks_exact(2), ah.chunks_exact(2).remainder());
    let bh1 = bh.chunks_exact(2).remainder();
    for (x, y) in ah2.zip(bh.chunks_exact(2)) {
        acc[0] = simd.mul_add_e_f64s(x[0], y[0], acc[0]);
        acc[1] = simd.mul_add_e_f64s(x[1], y[1], acc[1]);
    }
    for (x, y) in ah1.iter().zip(bh1) {
        acc[0] = simd.mul_add_e_f64s(*x, *y, acc[0]);
    }
    let mut s = simd.reduce_sum_f64s(simd.add_f64s(acc[0], acc[1]));
    for (x, y) in at.iter().zip(bt) {
        s += x * y;
    }
    s
}

/// `sum_l k_l q_l (x - z_l)` in SIMD partial sums: the variance gradient along one axis.
#[inline(always)]
fn weighted_offset_sum<S: Simd>(simd: S, k: &[f64], q: &[f64], x: f64, z: &[f64]) -> f64 {
    let (kh, kt) = S::as_simd_f64s(k);
    let (qh, qt) = S::as_simd_f64s(q);
    let (zh, zt) = S::as_simd_f64s(z);
    let xv = simd.splat_f64s(x);
    let mut acc = simd.splat_f64s(0.0);
    for ((kv, qv), zv) in kh.iter().zip(qh).zip(zh) {
        acc = simd.mul_add_e_f64s(simd.mul_f64s(*kv, *qv), simd.sub_f64s(xv, *zv), acc);
    }
    let mut s = simd.reduce_sum_f64s(acc);
    for ((kv, qv), zv) in kt.iter().zip(qt).zip(zt) {
        s += kv * qv * (x - zv);
    }
    s
}

/// `out = Q k` for a symmetric Q stored as the upper row-block panels of [`block_panels`],
/// reading each stored entry once. Panel j holds rows j..j+B: their full B x B diagonal
/// block, then their entries right of it. One pass over those B rows adds `k_r Q[r, c]` to
/// every later `out[c]` and collects `out[r]`'s own `Q[r, c..] . k[c..]`, so each load and
/// store of `out` carries B rows. About half the memory traffic and arithmetic of the full
/// matrix, and those are what bound this step.
///
/// `k` and `out` have the padded length (a multiple of B); k is zero in the padding. Runs
/// inside the step's SIMD dispatch (AVX2 and FMA where present). Multiply-adds are fused
/// where the CPU has FMA and the dot products are summed in SIMD partial sums, so the last
/// bits can differ between CPUs of different SIMD width (relative 1e-16, far inside the
/// 1e-12 the reference tests ask for).
struct SymMatVec<'a> {
    panels: &'a [f64],
    k: &'a [f64],
    out: &'a mut [f64],
}

/// Rows handled together by [`SymMatVec`].
pub(super) const ROW_BLOCK: usize = 4;

impl WithSimd for SymMatVec<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) {
        const B: usize = ROW_BLOCK;
        let SymMatVec { panels, k, out } = self;
        let mp = k.len().min(out.len()) / B * B;
        let (k, out) = (&k[..mp], &mut out[..mp]);
        out.fill(0.0);
        let mut rest = panels;
        for j in (0..mp).step_by(B) {
            let cols = mp - j - B;
            let Some((diag, tail)) = rest.split_at_checked(B * B) else { return };
            let Some((right, tail)) = tail.split_at_checked(B * cols) else { return };
            rest = tail;
            let (k_head, k_right) = k[j..].split_at(B);
            let (o_head, o_right) = out[j..].split_at_mut(B);
            let kb: [f64; B] = core::array::from_fn(|b| k_head[b]);
            let mut dots = [0.0; B];
            for (d, row) in dots.iter_mut().zip(diag.chunks_exact(B)) {
                for (q, kc) in row.iter().zip(&kb) {
                    *d += q * kc;
                }
            }
            if cols > 0 {
                let rows: [&[f64]; B] = core::array::from_fn(|b| &right[b * cols..(b + 1) * cols]);
                let q_simd: [(&[S::f64s], &[f64]); B] =
                    core::array::from_fn(|b| S::as_simd_f64s(rows[b]));
                let kv: [S::f64s; B] = core::array::from_fn(|b| simd.splat_f64s(kb[b]));
                let (k_vec, k_tail) = S::as_simd_f64s(k_right);
                let (o_vec, o_tail) = S::as_mut_simd_f64s(o_right);
                let mut acc = [simd.splat_f64s(0.0); B];
                for (c, (o, kk)) in o_vec.iter_mut().zip(k_vec).enumerate() {
                    let mut v = *o;
                    for b in 0..B {
                        let q = q_simd[b].0[c];
                        v = simd.mul_add_e_f64s(kv[b], q, v);
                        acc[b] = simd.mul_add_e_f64s(q, *kk, acc[b]);
                    }
                    *o = v;
                }
                for (c, (o, kk)) in o_tail.iter_mut().zip(k_tail).enumerate() {
                    for b in 0..B {
                        let q = q_simd[b].1[c];
                        *o += kb[b] * q;
                        dots[b] += q * kk;
                    }
                }
                for (d, a) in dots.iter_mut().zip(acc) {
                    *d += simd.reduce_sum_f64s(a);
                }
            }
            for (o, d) in o_head.iter_mut().zip(dots) {
                *o += d;
            }
        }
    }
}
