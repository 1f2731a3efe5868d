//! The demonstrations on the uniform phi grid, expressed in each task frame: the local
//! policies' data, and what the model keeps of them (timing, frame-relative orientations).

use nalgebra::Vector3;

use crate::align::{self, Alignment};
use crate::demo::Demonstration;
use crate::mean::{LinearMean, MeanConfig, MeanError};
use crate::model::{Timing, median};

/// One demonstration resampled on the uniform phi grid.
pub(super) struct GridDemo {
    pub(super) positions: Vec<Vector3<f64>>,
    pub(super) gripper: Option<Vec<f64>>,
    pub(super) orientations: Option<Vec<[f64; 4]>>,
}

pub(super) fn to_grid(
    demo: &Demonstration,
    alignment: &Alignment,
    index: usize,
    grid: usize,
) -> GridDemo {
    let warp = &alignment.warps[index];
    let times: Vec<f64> = (0..grid).map(|g| warp.time_at(g as f64 / (grid - 1) as f64)).collect();
    let positions =
        times.iter().map(|&t| align::interpolate(demo.times(), demo.positions(), t)).collect();
    let nearest = |t: f64| -> usize {
        let ts = demo.times();
        let i = ts.partition_point(|&x| x < t).min(ts.len() - 1);
        if i > 0 && (t - ts[i - 1]).abs() <= (ts[i] - t).abs() { i - 1 } else { i }
    };
    // Auxiliary channels are commands replayed as recorded: take the nearest sample, not a blend
    // (a half-closed gripper was never demonstrated).
    let gripper = demo.gripper().map(|g| times.iter().map(|&t| g[nearest(t)]).collect());
    let orientations = demo.orientations().map(|o| {
        times
            .iter()
            .map(|&t| {
                let q = o[nearest(t)].into_inner();
                [q.i, q.j, q.k, q.w]
            })
            .collect()
    });
    GridDemo { positions, gripper, orientations }
}

/// Frame-local GP inputs and outputs of a set of grid demonstrations.
pub(super) struct LocalData {
    pub(super) x: Vec<f64>,
    pub(super) y: Vec<f64>,
    /// The mean function the outputs `y` are residuals of, when there is one.
    pub(super) mean: Option<LinearMean>,
}

impl LocalData {
    /// Fit the configured mean function and replace the outputs by the residuals.
    pub(super) fn with_mean(
        mut self,
        dim: usize,
        config: Option<&MeanConfig>,
    ) -> Result<Self, MeanError> {
        if let Some(c) = config {
            let mean = LinearMean::fit(&self.x, &self.y, dim, c)?;
            mean.subtract_from(&self.x, &mut self.y);
            self.mean = Some(mean);
        }
        Ok(self)
    }
}

pub(super) fn local_data(
    dim: usize,
    grid: &[&GridDemo],
    demos: &[&Demonstration],
    frame: usize,
) -> LocalData {
    let mut x = Vec::new();
    let mut y = Vec::new();
    for (g, d) in grid.iter().zip(demos) {
        let pose = &d.frames()[frame];
        let n = g.positions.len();
        for i in 0..n {
            let q = pose.point_to_local(&g.positions[i]);
            // The last grid point's label is zero: at phi = 1 the skill rests.
            let dy = if i + 1 < n { g.positions[i + 1] - g.positions[i] } else { Vector3::zeros() };
            let dl = pose.vector_to_local(&dy);
            x.extend_from_slice(&q.as_slice()[..dim]);
            x.push(i as f64 / (n - 1) as f64);
            y.extend_from_slice(&dl.as_slice()[..dim]);
        }
    }
    LocalData { x, y, mean: None }
}

/// The demonstrations' timing: the median interval between consecutive stamps over all of
/// them, each one's duration, and the top speed over intervals of at least one grid period
/// (the median duration over `phi_grid - 1` steps) so that noise between close samples does
/// not count as speed.
pub(super) fn timing(demos: &[Demonstration], phi_grid: usize) -> Timing {
    let intervals: Vec<f64> =
        demos.iter().flat_map(|d| d.times().windows(2).map(|w| w[1] - w[0])).collect();
    let durations: Vec<f64> =
        demos.iter().map(|d| d.times().last().copied().unwrap_or(0.0) - d.times()[0]).collect();
    let window = median(&durations) / (phi_grid.max(2) - 1) as f64;
    let mut top_speed = 0.0f64;
    for d in demos {
        let (t, p) = (d.times(), d.positions());
        let mut j = 0;
        for i in 0..t.len() {
            while j < t.len() && t[j] - t[i] < window {
                j += 1;
            }
            if j == t.len() {
                break;
            }
            top_speed = top_speed.max((p[j] - p[i]).norm() / (t[j] - t[i]));
        }
    }
    Timing { sample_period: median(&intervals), durations, top_speed }
}

/// The policy set's grid orientations relative to each frame, frame by frame
/// ([`crate::model::Auxiliary::orientations`]): `R_m^-1 q` with demonstration i's pose of frame m.
pub(super) fn frame_orientations(
    frames: usize,
    policy_set: &[usize],
    grid: &[GridDemo],
    demos: &[Demonstration],
) -> Vec<[f64; 4]> {
    let mut out = Vec::new();
    for m in 0..frames {
        for &i in policy_set {
            let inverse = demos[i].frames()[m].rotation.inverse();
            for q in grid[i].orientations.iter().flatten() {
                let world = nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]);
                let local = inverse * nalgebra::UnitQuaternion::new_unchecked(world);
                out.push([local.i, local.j, local.k, local.w]);
            }
        }
    }
    out
}
