//! The trained model: everything a policy needs, and its versioned file format.
//!
//! A model file is JSON: `{"format": "tpgp-model", "version": 1, "model": {...}}`. Every f64
//! round-trips exactly (serde_json's `float_roundtrip`); matrices are flat row-major arrays whose
//! shapes follow from the sizes stored beside them and are checked on load, so a loaded model
//! can never make the policy index out of bounds. Files are written to a temporary file in the
//! same directory and renamed, so a crash never leaves a half-written model in place.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use serde::{Deserialize, Serialize};

use crate::classifier::Classifier;
use crate::gp::SparseGp;

/// One frame's local policy: its sparse GP and the frame-local training inputs it was fitted
/// on (needed for phi_corr and for the auxiliary channels).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LocalPolicy {
    /// The fitted GP: input (frame-local position, phi), output frame-local displacement.
    pub gp: SparseGp,
    /// N x (dim + 1) row-major training inputs (frame-local position, phi). Row n is the same
    /// training sample in every frame.
    pub inputs: Vec<f64>,
    /// Explicit mean function added to the GP's prediction (the GP models the residual).
    /// Absent in files written before it existed, and when training had it switched off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean: Option<crate::mean::LinearMean>,
}

/// Gains of the rollout (eqs. 10, 11, 18).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Gains {
    /// Variance-minimisation gain p_v (eq. 10). 0 disables it.
    pub p_v: f64,
    /// Progress correction gain p_phi (eq. 11).
    pub p_phi: f64,
    /// Number of most correlated training points averaged for phi_corr.
    pub k_corr: usize,
    /// Constant progress increment c_phi (one phi-grid step).
    pub c_phi: f64,
    /// Confidence-weighted blending exponent beta: each frame's relevance weight is
    /// multiplied by its local GP's relative precision (prior variance over predictive
    /// variance) to this power and the weights renormalised, so that a frame whose GP is
    /// certain at the current state counts for more, as a product of Gaussians weighs frames
    /// in TP-GMM. 0 is the paper's blending (eq. 17). Absent in files written before it.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub confidence: f64,
    /// Bound each frame's progress correction (eq. 18) from below: its vote
    /// `p_phi (phi_corr_m - phi)` is raised to at least -1 before the relevance weighting, so
    /// one frame can stop the progress but not reverse it, and phi never decreases. Why: where
    /// a frame's training data are all far from the state (frames farther apart than in any
    /// demonstration), its phi_corr comes from whichever training points are least far, often
    /// the start of the skill, and its unbounded vote held the progress back for good against
    /// the other frames' (the rollout stopped between two goals). A frame that sees the robot
    /// lagging still stops the progress until it catches up. false is the paper's eq. 18;
    /// absent (false) in files written before it.
    #[serde(default, skip_serializing_if = "is_false")]
    pub monotone_phi: bool,
}

/// Serde: a setting whose absence means 0 is left out of files when it is 0.
pub(crate) fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

fn is_false(v: &bool) -> bool {
    !*v
}

/// Auxiliary channels per training sample (row n as in [`LocalPolicy::inputs`]).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Auxiliary {
    /// Orientation quaternion `[qx, qy, qz, qw]` of each training sample.
    pub orientations: Option<Vec<[f64; 4]>>,
    /// Gripper value of each training sample.
    pub gripper: Option<Vec<f64>>,
}

/// A trained TPGP model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Model {
    /// Spatial dimension (2 or 3).
    pub dim: usize,
    /// Names of the task frames, in the order poses are given.
    pub frame_names: Vec<String>,
    /// One local policy per frame.
    pub local_policies: Vec<LocalPolicy>,
    /// Relevance classifier over phi.
    pub classifier: Classifier,
    /// Rollout gains.
    pub gains: Gains,
    /// Default step cap of a rollout.
    pub max_steps: usize,
    /// Auxiliary channels of the training samples.
    pub auxiliary: Auxiliary,
    /// Pull towards where the demonstrations were at each phi ([`crate::attractor`]); absent
    /// in files written before it existed and in paper-faithful models.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub attractor: Option<crate::attractor::Attractor>,
}

impl Model {
    /// Number of task frames.
    pub fn frames(&self) -> usize {
        self.frame_names.len()
    }
    /// Number of training samples N (rows of every [`LocalPolicy::inputs`]).
    pub fn train_points(&self) -> usize {
        self.local_policies.first().map_or(0, |l| l.inputs.len() / (self.dim + 1))
    }
}

/// Name written in every model file.
pub const FORMAT_NAME: &str = "tpgp-model";
/// Version of the model file format this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;
/// Largest [`Model::max_steps`] a model file may hold (training writes a few hundred).
pub const MAX_STEPS: usize = 1_000_000;

/// Errors reading or writing a model file.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The file could not be read or written.
    #[error("{path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// Not JSON, truncated or with missing fields.
    #[error("{path}: not a valid tpgp model file ({message})")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        message: String,
    },
    /// Another kind of file.
    #[error("{path}: format is '{found}', expected '{FORMAT_NAME}'")]
    WrongFormat {
        /// The file.
        path: PathBuf,
        /// Format name found.
        found: String,
    },
    /// A format version this build cannot read.
    #[error("{path}: model file format version {found}, this tpgp reads version {FORMAT_VERSION}")]
    UnsupportedVersion {
        /// The file.
        path: PathBuf,
        /// Version found.
        found: u64,
    },
    /// Parsed, but the contents are inconsistent.
    #[error("{path}: invalid model: {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

#[derive(Serialize)]
struct FileOut<'a> {
    format: &'static str,
    version: u32,
    model: &'a Model,
}

#[derive(Deserialize)]
struct Header {
    format: Option<String>,
    version: Option<u64>,
}

#[derive(Deserialize)]
struct FileIn {
    model: Model,
}

fn expect_len(what: &str, got: usize, expected: usize) -> Result<(), String> {
    if got == expected {
        Ok(())
    } else {
        Err(format!("{what} has {got} values, expected {expected}"))
    }
}

fn expect_finite(what: &str, v: &[f64]) -> Result<(), String> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(format!("{what}[{i}] is not finite")),
        None => Ok(()),
    }
}

impl Model {
    /// Check every size and value a policy relies on.
    pub fn validate(&self) -> Result<(), String> {
        let d = self.dim;
        if d != 2 && d != 3 {
            return Err(format!("dim must be 2 or 3, got {d}"));
        }
        let m = self.frame_names.len();
        if m == 0 {
            return Err("the model has no frames".into());
        }
        expect_len("local_policies", self.local_policies.len(), m)?;
        let n = self.train_points();
        if n == 0 {
            return Err("the model has no training points".into());
        }
        for (f, lp) in self.local_policies.iter().enumerate() {
            let gp = &lp.gp;
            let name = &self.frame_names[f];
            if gp.input_dim != d + 1 || gp.output_dim != d {
                return Err(format!(
                    "local policy '{name}' maps {} -> {} values, expected {} -> {d}",
                    gp.input_dim,
                    gp.output_dim,
                    d + 1
                ));
            }
            let mi = gp.num_inducing();
            if mi == 0 {
                return Err(format!("local policy '{name}' has no inducing points"));
            }
            expect_len(&format!("{name}.inputs"), lp.inputs.len(), n * (d + 1))?;
            expect_len(&format!("{name}.lengthscales"), gp.lengthscales.len(), d + 1)?;
            expect_len(&format!("{name}.inducing"), gp.inducing.len(), mi * (d + 1))?;
            expect_len(&format!("{name}.weights"), gp.weights.len(), mi * d)?;
            expect_len(&format!("{name}.var_matrix"), gp.var_matrix.len(), mi * mi)?;
            for (what, v) in [
                ("inputs", &lp.inputs),
                ("lengthscales", &gp.lengthscales),
                ("inducing", &gp.inducing),
                ("weights", &gp.weights),
                ("var_matrix", &gp.var_matrix),
            ] {
                expect_finite(&format!("{name}.{what}"), v)?;
            }
            if let Some(mean) = &lp.mean {
                if mean.dim != d {
                    return Err(format!("{name}.mean is {}D, the model {d}D", mean.dim));
                }
                mean.validate().map_err(|e| format!("{name}.mean: {e}"))?;
            }
            if gp.lengthscales.iter().any(|l| *l <= 0.0) {
                return Err(format!("{name}.lengthscales must be positive"));
            }
            for (what, v) in [("signal_var", gp.signal_var), ("output_scale", gp.output_scale)] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(format!("{name}.{what} must be positive, got {v}"));
                }
            }
        }
        let c = &self.classifier;
        expect_len("classifier.frames", c.frames, m)?;
        if c.inducing.is_empty() {
            return Err("classifier has no inducing points".into());
        }
        expect_len("classifier.coefficients", c.coefficients.len(), m * c.inducing.len())?;
        expect_finite("classifier.coefficients", &c.coefficients)?;
        expect_finite("classifier.inducing", &c.inducing)?;
        if !(c.lengthscale.is_finite() && c.lengthscale > 0.0 && c.signal_var.is_finite()) {
            return Err("classifier lengthscale must be positive and signal_var finite".into());
        }
        let g = &self.gains;
        if !(g.p_v.is_finite() && g.p_phi.is_finite() && g.c_phi.is_finite() && g.c_phi > 0.0) {
            return Err("gains must be finite with c_phi > 0".into());
        }
        if !(g.confidence.is_finite() && g.confidence >= 0.0) {
            return Err(format!("gains.confidence must be finite and >= 0, got {}", g.confidence));
        }
        if g.k_corr == 0 {
            return Err("gains.k_corr must be at least 1".into());
        }
        // A rollout keeps one row per step: a hostile step cap must not exhaust memory.
        if self.max_steps > MAX_STEPS {
            return Err(format!(
                "max_steps is {}, at most {MAX_STEPS} is accepted",
                self.max_steps
            ));
        }
        if let Some(o) = &self.auxiliary.orientations {
            expect_len("auxiliary.orientations", o.len(), n)?;
            expect_finite("auxiliary.orientations", o.as_flattened())?;
        }
        if let Some(gr) = &self.auxiliary.gripper {
            expect_len("auxiliary.gripper", gr.len(), n)?;
            expect_finite("auxiliary.gripper", gr)?;
        }
        if let Some(a) = &self.attractor {
            crate::attractor::CompiledAttractor::new(a, self.frames(), d)
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    }

    /// The model file contents as a JSON string.
    pub fn to_json(&self) -> String {
        let file = FileOut { format: FORMAT_NAME, version: FORMAT_VERSION, model: self };
        // Serialising plain structs of numbers and strings to a String cannot fail.
        serde_json::to_string(&file).unwrap_or_default()
    }

    /// Parse model file contents; `path` only names the source in errors.
    pub fn from_json(text: &str, path: &Path) -> Result<Model, ModelError> {
        let parse = |e: serde_json::Error| ModelError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let header: Header = serde_json::from_str(text).map_err(parse)?;
        match header.format.as_deref() {
            Some(FORMAT_NAME) => {}
            Some(other) => {
                return Err(ModelError::WrongFormat {
                    path: path.to_path_buf(),
                    found: other.to_string(),
                });
            }
            None => {
                return Err(ModelError::WrongFormat {
                    path: path.to_path_buf(),
                    found: "(no format field)".into(),
                });
            }
        }
        match header.version {
            Some(v) if v == u64::from(FORMAT_VERSION) => {}
            Some(v) => {
                return Err(ModelError::UnsupportedVersion { path: path.to_path_buf(), found: v });
            }
            None => {
                return Err(ModelError::Parse {
                    path: path.to_path_buf(),
                    message: "missing field `version`".into(),
                });
            }
        }
        let file: FileIn = serde_json::from_str(text).map_err(parse)?;
        file.model
            .validate()
            .map_err(|message| ModelError::Invalid { path: path.to_path_buf(), message })?;
        Ok(file.model)
    }

    /// Write the model atomically: a temporary file beside `path`, synced, then renamed.
    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        write_atomic(path, self.to_json().as_bytes())
            .map_err(|source| ModelError::Io { path: path.to_path_buf(), source })
    }

    /// Read and validate a model file.
    pub fn load(path: &Path) -> Result<Model, ModelError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| ModelError::Io { path: path.to_path_buf(), source })?;
        Self::from_json(&text, path)
    }
}

/// Write `bytes` to `path` via a temporary file in the same directory and a rename, so readers
/// see either the old file or the complete new one. The temporary file is removed on failure.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    // Unique per process and call, and never opened if it exists: two threads saving the same
    // path must not write into one temporary file.
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let tmp = dir.join(format!(".{name}.tmp-{}-{n}", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::options().write(true).create_new(true).open(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)?;
        // Persist the rename itself; a directory that cannot be opened is not an error.
        if let Ok(d) = std::fs::File::open(&dir) {
            let _ = d.sync_all();
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}
