//! Fitting a TP-GMM: the demonstrations in every frame, k-means initialisation and EM
//! ([`gmm`](super::gmm)).

use super::*;

/// The datapoints of every demonstration in every frame, and the progress of each.
pub(super) struct Prepared {
    data: Vec<DMatrix<f64>>,
    progress: Vec<f64>,
}

pub(super) fn prepare(demos: &[Demonstration], dim: usize, start_frame: bool) -> Prepared {
    let n: usize = demos.iter().map(Demonstration::len).sum();
    let frames = demos[0].frames().len() + start_frame as usize;
    let d = 1 + 2 * dim;
    let mut data = vec![DMatrix::zeros(n, d); frames];
    let mut progress = Vec::with_capacity(n);
    let mut row = 0;
    for demo in demos {
        let times = demo.times();
        let x = demo.positions();
        let (t0, duration) = (times[0], times[times.len() - 1] - times[0]);
        let t: Vec<f64> = times.iter().map(|s| (s - t0) / duration).collect();
        let last = t.len() - 1;
        let mut poses = demo.frames().to_vec();
        if start_frame {
            poses.push(start_pose(&x[0]));
        }
        for i in 0..=last {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(last));
            let v = (x[b] - x[a]) / (t[b] - t[a]);
            for (j, pose) in poses.iter().enumerate() {
                let xl = pose.point_to_local(&x[i]);
                let vl = pose.vector_to_local(&v);
                data[j][(row, 0)] = t[i];
                for c in 0..dim {
                    data[j][(row, 1 + c)] = xl[c];
                    data[j][(row, 1 + dim + c)] = vl[c];
                }
            }
            progress.push(t[i]);
            row += 1;
        }
    }
    Prepared { data, progress }
}

/// Population variance of column `c` of `x`.
pub(super) fn column_variance(x: &DMatrix<f64>, c: usize) -> f64 {
    let col = x.column(c);
    let mean = col.mean();
    col.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / col.len() as f64
}

/// Pooled variances: progress, position (mean over frames and axes), velocity.
pub(super) fn pooled_scales(data: &[DMatrix<f64>], dim: usize) -> [f64; 3] {
    let t = column_variance(&data[0], 0);
    let mean_over = |offset: usize| {
        let total: f64 =
            data.iter().flat_map(|x| (0..dim).map(move |c| column_variance(x, offset + c))).sum();
        total / (data.len() * dim) as f64
    };
    [t, mean_over(1), mean_over(1 + dim)]
}

impl TpGmm {
    /// Fit a TP-GMM to demonstrations that share dimension and frame count.
    pub fn fit(demos: &[Demonstration], config: &TpGmmConfig) -> Result<TpGmm, BaselineError> {
        config.validate()?;
        validate_set(demos, MIN_DEMOS)?;
        let dim = demos[0].dim();
        let task_frames = demos[0].frames().len();
        let prepared = prepare(demos, dim, config.start_frame);
        let [st, sx, sv] = pooled_scales(&prepared.data, dim);
        for (what, v) in [("progress", st), ("position", sx), ("velocity", sv)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(BaselineError::InvalidModel(format!(
                    "the pooled {what} variance of the demonstrations is {v}; they must vary"
                )));
            }
        }
        let d = 1 + 2 * dim;
        let reg = DVector::from_fn(d, |i, _| {
            config.reg
                * match i {
                    0 => st,
                    i if i <= dim => sx,
                    _ => sv,
                }
        });
        let k = config.components;
        let n = prepared.progress.len();
        if k > n {
            return Err(BaselineError::Config {
                field: "components",
                value: k.to_string(),
                expected: "no more than the total number of samples",
            });
        }
        let labels = match config.init {
            Init::TimeBins => gmm::time_bin_labels(&prepared.progress, k),
            Init::KMeans => {
                gmm::kmeans_labels(&kmeans_features(&prepared.data, dim), k, config.seed, 100)
            }
        };
        let init = gmm::hard_responsibilities(&labels, k);
        let settings = gmm::EmSettings { reg, max_iter: config.max_iter, tol: config.tol };
        let mix = gmm::em(&prepared.data, &init, &settings)?;
        let steps = config.steps.unwrap_or_else(|| {
            let mean = demos.iter().map(|d| d.len()).sum::<usize>() as f64 / demos.len() as f64;
            (mean.round() as usize).max(2)
        });
        let components = mix
            .components
            .iter()
            .map(|per_frame| {
                per_frame
                    .iter()
                    .map(|g| FrameGaussian {
                        mean: g.mean.iter().copied().collect(),
                        cov: g.cov.transpose().iter().copied().collect(),
                    })
                    .collect()
            })
            .collect();
        let model = TpGmm {
            dim,
            frames: task_frames,
            start_frame: config.start_frame,
            steps,
            control_cost: config.control_cost,
            track_velocity: config.track_velocity,
            position_scale: sx,
            priors: mix.priors,
            components,
            fit: FitInfo {
                iterations: mix.iterations,
                converged: mix.converged,
                log_likelihood: mix.log_likelihood,
                objective: mix.objective,
            },
        };
        model.validate()?;
        Ok(model)
    }
}

/// Features for k-means: progress once, then position and velocity in every frame, each
/// column divided by its standard deviation (progress then up-weighted).
pub(super) fn kmeans_features(data: &[DMatrix<f64>], dim: usize) -> DMatrix<f64> {
    let n = data[0].nrows();
    let cols = 1 + data.len() * 2 * dim;
    let mut f = DMatrix::zeros(n, cols);
    f.column_mut(0).copy_from(&data[0].column(0));
    for (j, x) in data.iter().enumerate() {
        for c in 0..2 * dim {
            f.column_mut(1 + j * 2 * dim + c).copy_from(&x.column(1 + c));
        }
    }
    for c in 0..cols {
        let s = column_variance(&f, c).sqrt();
        // Progress weighs as much as all the spatial columns together: the retrieval is
        // driven by progress, so clusters must stay local in it.
        let w = if c == 0 { ((cols - 1) as f64).sqrt() } else { 1.0 };
        if s > 0.0 {
            f.column_mut(c).scale_mut(w / s);
        }
    }
    f
}
