//! Training's units: the data's origin and length scale, and turning a local policy fitted
//! in them back into the demonstrations' units.

use nalgebra::Vector3;

use crate::demo::Demonstration;
use crate::model::LocalPolicy;

/// The origin and length unit training works in: the first demonstrated position, and the RMS
/// distance of all demonstrated positions from their centroid. Both are computed from the
/// differences to that first position, so a translation or a power-of-two scaling of the data
/// that is exact in floating point gives bit-identical normalised data (and so a bit-identical
/// model up to the exact transform). The RMS is taken after dividing by the largest distance,
/// so it neither overflows nor underflows; a (degenerate) zero spread gives 1.
pub(crate) fn data_frame(demos: &[Demonstration]) -> (Vector3<f64>, f64) {
    let origin = demos.first().and_then(|d| d.positions().first()).copied().unwrap_or_default();
    let count = demos.iter().map(|d| d.len()).sum::<usize>().max(1) as f64;
    let offsets = || demos.iter().flat_map(|d| d.positions()).map(|p| p - origin);
    let centre = offsets().fold(Vector3::zeros(), |acc, q| acc + q / count);
    let largest = offsets().fold(0.0_f64, |m, q| m.max((q - centre).amax()));
    if !(largest > 0.0 && largest.is_finite()) {
        return (origin, 1.0);
    }
    let ms = offsets().map(|q| ((q - centre) / largest).norm_squared()).sum::<f64>() / count;
    let scale = largest * ms.sqrt();
    (origin, if scale > 0.0 && scale.is_finite() { scale } else { 1.0 })
}

/// Turn a local policy trained on positions divided by `scale` into one for the original
/// units: every spatial length (training inputs, inducing inputs, spatial lengthscales, the
/// output scale of the displacements) is multiplied by `scale`. Variances in normalised units
/// (signal, noise), the weights and the variance matrix are unit-free and stay; the predicted
/// variance then scales by `scale^2` through the output scale, as it must.
pub(super) fn denormalise(lp: &mut LocalPolicy, dim: usize, scale: f64) {
    let d = dim + 1;
    for row in lp.inputs.chunks_exact_mut(d) {
        row[..dim].iter_mut().for_each(|v| *v *= scale);
    }
    let gp = &mut lp.gp;
    for row in gp.inducing.chunks_exact_mut(d) {
        row[..dim].iter_mut().for_each(|v| *v *= scale);
    }
    gp.lengthscales[..dim].iter_mut().for_each(|l| *l *= scale);
    gp.output_scale *= scale;
    // m(x) = A x + c in normalised units is A x + scale c in the original ones.
    if let Some(mean) = &mut lp.mean {
        for row in mean.weights.chunks_exact_mut(d) {
            row[dim] *= scale;
        }
    }
}
