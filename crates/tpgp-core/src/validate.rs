//! The one validator of a [`Model`]: every size and value the policy relies on, checked once.
//!
//! A model file may hold anything, so loading runs [`Model::validate`], and
//! [`crate::policy::Policy::new`] relies on it instead of checking again: a model that passes
//! can never make the step index out of bounds or divide by a zero lengthscale.

use crate::attractor::{AttractorError, CompiledAttractor};
use crate::demo::validate_set;
use crate::mean::MeanError;
use crate::model::{MAX_GAIN, MAX_STEPS, Model};

/// Largest accepted top speed, in data extents per grid period.
const MAX_CROSSINGS: f64 = 100.0;

/// Relative asymmetry accepted in a GP's variance matrix (symmetric in exact arithmetic).
pub(crate) const SYMMETRY_TOL: f64 = 1e-6;

/// Negative eigenvalue accepted in a GP's variance matrix, relative to its largest entry.
/// Q = Kuu^-1 - (Kuu + Kuf Kfu / noise)^-1 is positive semi-definite; training builds it as
/// G G^T (`gp::bound::psd_var_matrix`), whose most negative eigenvalue measured -2e-16 of the
/// largest entry (models of tests/interop/fixtures/json_plain, data/two_frame and
/// data/two_frame_irrelevant). Models trained before that computed it as a difference and can
/// hold eigenvalues down to -0.09 of it (measured on tests/interop/fixtures/json_plain): those
/// are refused and must be retrained.
pub(crate) const PSD_TOL: f64 = 1e-6;

/// What is wrong with a [`Model`]. Frame indices count from 0 in the model's frame order.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum InvalidModel {
    /// The spatial dimension is neither 2 nor 3.
    #[error("dim is {dim}; expected 2 or 3")]
    Dim {
        /// The offending dimension.
        dim: usize,
    },
    /// The model has no frames.
    #[error("the model has no task frames; expected at least one")]
    NoFrames,
    /// The kept training demonstrations are not a valid set.
    #[error("demonstrations: {0}")]
    Demonstrations(crate::demo::DemoError),
    /// The kept training demonstrations do not fit the model.
    #[error("demonstrations have {what} {got}, but the model has {expected}")]
    DemonstrationsMismatch {
        /// Which property.
        what: &'static str,
        /// The demonstrations' value.
        got: usize,
        /// The model's.
        expected: usize,
    },
    /// A frame name is empty.
    #[error("frame {frame} has an empty name")]
    EmptyFrameName {
        /// Frame index.
        frame: usize,
    },
    /// Two frames have the same name (frames are given by name on the command line).
    #[error("frame name '{name}' is used by frames {first} and {second}; names must be unique")]
    DuplicateFrameName {
        /// The name.
        name: String,
        /// First frame with it.
        first: usize,
        /// Second frame with it.
        second: usize,
    },
    /// A per-frame collection does not have one entry per frame.
    #[error("{what} has {got} entries for a model of {expected} frames")]
    FrameCount {
        /// Which collection.
        what: &'static str,
        /// Number of frames.
        expected: usize,
        /// Entries found.
        got: usize,
    },
    /// The model has no training points, so phi_corr is undefined.
    #[error("the model has no training points; phi_corr needs at least one")]
    NoTrainingPoints,
    /// An array of a local policy has the wrong length for the model's sizes.
    #[error("{what} of frame {frame} has {got} values; expected {expected}")]
    FrameShape {
        /// Frame index.
        frame: usize,
        /// Which array.
        what: &'static str,
        /// Length found.
        got: usize,
        /// Length expected.
        expected: usize,
    },
    /// A model-wide array has the wrong length.
    #[error("{what} has {got} values; expected {expected}")]
    Shape {
        /// Which array.
        what: &'static str,
        /// Length found.
        got: usize,
        /// Length expected.
        expected: usize,
    },
    /// A value of a local policy is NaN or infinite.
    #[error("{what}[{index}] of frame {frame} is {value}; expected a finite number")]
    FrameNonFinite {
        /// Frame index.
        frame: usize,
        /// Which array.
        what: &'static str,
        /// Position in the array.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A model-wide value is NaN or infinite.
    #[error("{what}[{index}] is {value}; expected a finite number")]
    NonFinite {
        /// Which array or value.
        what: &'static str,
        /// Position in the array (0 for a single value).
        index: usize,
        /// The value.
        value: f64,
    },
    /// A value of a local policy that must be positive (a lengthscale, a variance) is not.
    #[error("{what}[{index}] of frame {frame} is {value}; expected a positive number")]
    FrameNotPositive {
        /// Frame index.
        frame: usize,
        /// Which array or value.
        what: &'static str,
        /// Position in the array (0 for a single value).
        index: usize,
        /// The value.
        value: f64,
    },
    /// A local GP has no inducing points.
    #[error("the local GP of frame {frame} has no inducing points")]
    NoInducing {
        /// Frame index.
        frame: usize,
    },
    /// A GP's variance matrix has an eigenvalue clearly below zero.
    #[error(
        "gp.var_matrix of frame {frame} is not positive semi-definite (an eigenvalue below \
         -{tolerance:e} of its largest entry): it would predict variances above the prior; \
         retrain the model with this version of tpgp"
    )]
    IndefiniteVarMatrix {
        /// Frame index.
        frame: usize,
        /// The accepted share of the largest entry (1e-6).
        tolerance: f64,
    },
    /// A GP's variance matrix is not symmetric.
    #[error(
        "gp.var_matrix of frame {frame} is not symmetric: entry ({row}, {col}) is {a} but \
         ({col}, {row}) is {b}"
    )]
    AsymmetricVarMatrix {
        /// Frame index.
        frame: usize,
        /// Row of the entry.
        row: usize,
        /// Column of the entry.
        col: usize,
        /// Q[row, col].
        a: f64,
        /// Q[col, row].
        b: f64,
    },
    /// A setting (a gain, the classifier's kernel, the timing) outside its range.
    #[error("{what} is {value}; expected {expected}")]
    Setting {
        /// Which setting.
        what: &'static str,
        /// Its value.
        value: f64,
        /// The range it must be in.
        expected: &'static str,
    },
    /// `gains.k_corr` is zero.
    #[error("gains.k_corr is 0; expected at least 1 training point for phi_corr")]
    ZeroKCorr,
    /// The phi grid has fewer than 2 points (c_phi would be undefined).
    #[error("phi_grid is {got}; expected at least 2")]
    PhiGrid {
        /// The value.
        got: usize,
    },
    /// The default step cap is beyond what a rollout may hold.
    #[error("max_steps is {got}, at most {max} is accepted")]
    MaxSteps {
        /// The value.
        got: usize,
        /// The largest accepted.
        max: usize,
    },
    /// A local policy's mean function is of the wrong dimension.
    #[error("the mean function of frame {frame} is {got}D, the model {expected}D")]
    MeanDim {
        /// Frame index.
        frame: usize,
        /// Its dimension.
        got: usize,
        /// The model's.
        expected: usize,
    },
    /// A local policy's mean function is malformed.
    #[error("frame {frame}: {source}")]
    Mean {
        /// Frame index.
        frame: usize,
        /// What is wrong with it.
        source: MeanError,
    },
    /// The attractor is malformed.
    #[error(transparent)]
    Attractor(#[from] AttractorError),
}

type Check = Result<(), InvalidModel>;

fn frame_len(frame: usize, what: &'static str, got: usize, expected: usize) -> Check {
    if got == expected {
        Ok(())
    } else {
        Err(InvalidModel::FrameShape { frame, what, got, expected })
    }
}

fn frame_finite(frame: usize, what: &'static str, values: &[f64]) -> Check {
    match values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        Some((index, &value)) => Err(InvalidModel::FrameNonFinite { frame, what, index, value }),
        None => Ok(()),
    }
}

fn frame_positive(frame: usize, what: &'static str, values: &[f64]) -> Check {
    frame_finite(frame, what, values)?;
    match values.iter().enumerate().find(|(_, v)| **v <= 0.0) {
        Some((index, &value)) => Err(InvalidModel::FrameNotPositive { frame, what, index, value }),
        None => Ok(()),
    }
}

fn len(what: &'static str, got: usize, expected: usize) -> Check {
    if got == expected { Ok(()) } else { Err(InvalidModel::Shape { what, got, expected }) }
}

fn finite(what: &'static str, values: &[f64]) -> Check {
    match values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        Some((index, &value)) => Err(InvalidModel::NonFinite { what, index, value }),
        None => Ok(()),
    }
}

/// `value` finite and within `lo..=hi`, else a [`InvalidModel::Setting`] naming `expected`.
fn setting(what: &'static str, value: f64, lo: f64, hi: f64, expected: &'static str) -> Check {
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(InvalidModel::Setting { what, value, expected })
    }
}

/// The first entry of the `m x m` row-major `q` whose transpose differs by more than
/// [`SYMMETRY_TOL`] of the largest entry.
fn check_symmetric(frame: usize, m: usize, q: &[f64]) -> Check {
    let scale = q.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    for row in 0..m {
        for col in row + 1..m {
            let (a, b) = (q[row * m + col], q[col * m + row]);
            if (a - b).abs() > SYMMETRY_TOL * scale {
                return Err(InvalidModel::AsymmetricVarMatrix { frame, row, col, a, b });
            }
        }
    }
    Ok(())
}

/// `q` (symmetric, `m x m` row-major) positive semi-definite up to [`PSD_TOL`] of its largest
/// entry: a Cholesky factor of `q + PSD_TOL max|q| I` exists.
fn check_psd(frame: usize, m: usize, q: &[f64]) -> Check {
    let scale = q.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    if scale == 0.0 {
        return Ok(());
    }
    let shift = PSD_TOL * scale;
    let a = faer::Mat::from_fn(m, m, |i, j| q[i * m + j] + if i == j { shift } else { 0.0 });
    match a.llt(faer::Side::Lower) {
        Ok(_) => Ok(()),
        Err(_) => Err(InvalidModel::IndefiniteVarMatrix { frame, tolerance: PSD_TOL }),
    }
}

impl Model {
    /// Check every size and value the policy relies on.
    pub fn validate(&self) -> Result<(), InvalidModel> {
        let d = self.dim;
        if d != 2 && d != 3 {
            return Err(InvalidModel::Dim { dim: d });
        }
        let frames = self.frame_names.len();
        if frames == 0 {
            return Err(InvalidModel::NoFrames);
        }
        for (frame, name) in self.frame_names.iter().enumerate() {
            if name.is_empty() {
                return Err(InvalidModel::EmptyFrameName { frame });
            }
            if let Some(first) = self.frame_names[..frame].iter().position(|n| n == name) {
                let name = name.clone();
                return Err(InvalidModel::DuplicateFrameName { name, first, second: frame });
            }
        }
        let count = |what, got| {
            if got == frames {
                Ok(())
            } else {
                Err(InvalidModel::FrameCount { what, expected: frames, got })
            }
        };
        count("local_policies", self.local_policies.len())?;
        count("classifier.frames", self.classifier.frames)?;
        let n = self.train_points();
        if n == 0 {
            return Err(InvalidModel::NoTrainingPoints);
        }
        for (frame, lp) in self.local_policies.iter().enumerate() {
            let gp = &lp.gp;
            frame_len(frame, "gp.input_dim", gp.input_dim, d + 1)?;
            frame_len(frame, "gp.output_dim", gp.output_dim, d)?;
            frame_len(frame, "inputs", lp.inputs.len(), n * (d + 1))?;
            frame_len(frame, "gp.lengthscales", gp.lengthscales.len(), d + 1)?;
            let m = gp.inducing.len() / (d + 1);
            if m == 0 {
                return Err(InvalidModel::NoInducing { frame });
            }
            frame_len(frame, "gp.inducing", gp.inducing.len(), m * (d + 1))?;
            frame_len(frame, "gp.weights", gp.weights.len(), m * d)?;
            frame_len(frame, "gp.var_matrix", gp.var_matrix.len(), m * m)?;
            frame_finite(frame, "inputs", &lp.inputs)?;
            frame_finite(frame, "gp.inducing", &gp.inducing)?;
            frame_finite(frame, "gp.weights", &gp.weights)?;
            frame_finite(frame, "gp.var_matrix", &gp.var_matrix)?;
            frame_positive(frame, "gp.lengthscales", &gp.lengthscales)?;
            frame_positive(frame, "gp.signal_var", &[gp.signal_var])?;
            frame_positive(frame, "gp.output_scale", &[gp.output_scale])?;
            check_symmetric(frame, m, &gp.var_matrix)?;
            check_psd(frame, m, &gp.var_matrix)?;
            if let Some(mean) = &lp.mean {
                if mean.dim != d {
                    return Err(InvalidModel::MeanDim { frame, got: mean.dim, expected: d });
                }
                mean.validate().map_err(|source| InvalidModel::Mean { frame, source })?;
            }
        }
        let c = &self.classifier;
        if c.inducing.is_empty() {
            return Err(InvalidModel::Shape { what: "classifier.inducing", got: 0, expected: 1 });
        }
        len("classifier.coefficients", c.coefficients.len(), frames * c.inducing.len())?;
        finite("classifier.inducing", &c.inducing)?;
        finite("classifier.coefficients", &c.coefficients)?;
        if !c.bias.is_empty() {
            len("classifier.bias", c.bias.len(), frames)?;
            finite("classifier.bias", &c.bias)?;
        }
        const POSITIVE: &str = "a finite value > 0";
        const SHARE: &str = "a value in 0..=1";
        setting("classifier.lengthscale", c.lengthscale, f64::MIN_POSITIVE, f64::MAX, POSITIVE)?;
        finite("classifier.signal_var", &[c.signal_var])?;
        // Gains far beyond any useful value are a corrupted file, not a tuning choice: the
        // defaults are p_v 2, p_phi 10, confidence 1, pull 0.07 and speed_margin 1.5.
        let g = &self.gains;
        setting("gains.p_v", g.p_v, 0.0, MAX_GAIN, "a value in 0..=1000")?;
        setting("gains.variance_floor", g.variance_floor, 0.0, 1.0, SHARE)?;
        setting("gains.variance_fade", g.variance_fade, 0.0, 1.0, SHARE)?;
        setting("gains.p_phi", g.p_phi, 0.0, MAX_GAIN, "a value in 0..=1000")?;
        setting("gains.confidence", g.confidence, 0.0, MAX_GAIN, "a value in 0..=1000")?;
        let cap = crate::model::MAX_CONFIDENCE_CAP;
        setting("gains.confidence_cap", g.confidence_cap, 0.0, cap, "a value in 0..=1e12")?;
        setting("gains.min_progress", g.min_progress, 0.0, 1.0, SHARE)?;
        setting("gains.gate", g.gate, 0.0, MAX_GAIN, "a value in 0..=1000")?;
        setting("gains.pull", g.pull, 0.0, 1.0, SHARE)?;
        setting("gains.feedforward", g.feedforward, 0.0, 1.0, SHARE)?;
        setting("gains.relevance_floor", g.relevance_floor, 0.0, 1.0, SHARE)?;
        setting("gains.speed_margin", g.speed_margin, 1e-3, MAX_GAIN, "a value in 0.001..=1000")?;
        if g.k_corr == 0 {
            return Err(InvalidModel::ZeroKCorr);
        }
        if self.phi_grid < 2 {
            return Err(InvalidModel::PhiGrid { got: self.phi_grid });
        }
        let t = &self.timing;
        setting("timing.sample_period", t.sample_period, f64::MIN_POSITIVE, f64::MAX, POSITIVE)?;
        if t.durations.is_empty() {
            return Err(InvalidModel::Shape { what: "timing.durations", got: 0, expected: 1 });
        }
        for &value in &t.durations {
            setting("timing.durations", value, f64::MIN_POSITIVE, f64::MAX, POSITIVE)?;
        }
        // A skill that crosses its own data many times over in one grid period is no skill:
        // bound the top speed by the data's extent (the largest frame-local coordinate).
        let extent = self
            .local_policies
            .iter()
            .flat_map(|lp| lp.inputs.chunks_exact(d + 1).flat_map(|r| &r[..d]))
            .fold(0.0f64, |a, v| a.max(v.abs()));
        let fastest = MAX_CROSSINGS * extent.max(f64::MIN_POSITIVE) / self.grid_period();
        if !(t.top_speed.is_finite() && t.top_speed > 0.0 && t.top_speed <= fastest) {
            return Err(InvalidModel::Setting {
                what: "timing.top_speed",
                value: t.top_speed,
                expected: "a value > 0 and at most 100 times the data's extent per grid period",
            });
        }
        // A rollout keeps one row per step: a hostile step cap must not exhaust memory.
        if self.max_steps > MAX_STEPS {
            return Err(InvalidModel::MaxSteps { got: self.max_steps, max: MAX_STEPS });
        }
        if let Some(o) = &self.auxiliary.orientations {
            len("auxiliary.orientations", o.len(), frames * n)?;
            finite("auxiliary.orientations", o.as_flattened())?;
        }
        if let Some(gr) = &self.auxiliary.gripper {
            len("auxiliary.gripper", gr.len(), n)?;
            finite("auxiliary.gripper", gr)?;
        }
        if let Some(a) = &self.attractor {
            CompiledAttractor::new(a, frames, d)?;
        }
        // The kept demonstrations (reading checked only their quaternions): each valid, one
        // consistent set, and of the model's dimension and frames.
        if let Some(demos) = &self.demonstrations {
            validate_set(demos, 1).map_err(InvalidModel::Demonstrations)?;
            let first = &demos[0];
            if first.dim() != d {
                let (what, got, expected) = ("dimension", first.dim(), d);
                return Err(InvalidModel::DemonstrationsMismatch { what, got, expected });
            }
            count("demonstrations' frames", first.frames().len())?;
        }
        Ok(())
    }
}
