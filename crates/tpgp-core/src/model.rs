//! The trained model: everything a policy needs, and its versioned file format.
//!
//! A model file is JSON in the envelope of [`crate::file`]:
//! `{"format": "tpgp-model", "version": 3, "model": {...}}`. Every f64 round-trips exactly
//! (serde_json's `float_roundtrip`); matrices are flat row-major arrays whose shapes follow from
//! the sizes stored beside them and are checked on load, so a loaded model can never make the
//! policy index out of bounds. Files are written atomically and safely ([`crate::file`]), so a
//! crash never leaves a half-written model in place.
//!
//! # Example: save a trained model and load it back
//! ```
//! use tpgp_core::mcap::{ReadOptions, read_demonstrations};
//! use tpgp_core::model::Model;
//! use tpgp_core::train::{TrainConfig, train};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/two_frame/train");
//! let files: Vec<_> = (0..3).map(|i| dir.join(format!("demo_{i:03}.mcap"))).collect();
//! let recordings = read_demonstrations(&files, &ReadOptions::default())?;
//! let demos: Vec<_> = recordings.iter().map(|r| r.demo.clone()).collect();
//! // A small, quick model; the defaults are what `tpgp train` uses.
//! let mut config = TrainConfig::default();
//! (config.phi_grid, config.gp.inducing, config.gp.max_iter) = (40, 30, 20);
//! let (model, _) = train(&demos, &recordings[0].frame_names, &config)?;
//!
//! let out = tempfile::tempdir()?;
//! let path = out.path().join("skill.model.json");
//! // The inputs are named so that a model is never written over one of them.
//! model.save(&path, &files.iter().map(|f| f.as_path()).collect::<Vec<_>>())?;
//! let back = Model::load(&path)?;
//! assert_eq!(back, model); // bit for bit
//! assert_eq!(back.frame_names, ["frame1", "frame2"]);
//! # Ok(())
//! # }
//! ```

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::classifier::Classifier;
use crate::file::{self, FileError, Format};
use crate::gp::SparseGp;
pub use crate::validate::InvalidModel;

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

/// The gains of the step: everything [`crate::policy::Policy::step`] reads besides the fitted
/// parts, in one place. Training copies them from [`crate::train::TrainConfig::gains`] (the
/// fit-time settings stay there); c_phi is not a gain but follows from the phi grid
/// ([`Model::c_phi`]).
///
/// One idiom for what is optional: a term scaled by a gain is off at 0 (the paper's rollout
/// has `confidence`, `pull`, `feedforward` and `relevance_floor` at 0); a fitted part is an
/// `Option` ([`Model::attractor`], [`LocalPolicy::mean`]), absent when not fitted; the
/// attractor's three gains act only when the model has one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StepGains {
    /// Variance-minimisation gain p_v (eq. 10).
    pub p_v: f64,
    /// The variance correction (eq. 10) acts on the latent variance above this share (0..=1)
    /// of the local GP's prior variance: its length is `p_v sqrt(max(var - floor prior, 0))`.
    /// Why: eq. 10 gives the correction a length p_v sqrt(var) in the gradient's direction
    /// whatever the gradient, and at the data the latent variance is small, not zero: there it
    /// steps across the variance's valley and back every tick, and at the last goal the
    /// rollout ends somewhere in that back and forth instead of where the demonstrations end
    /// (three_frame's final error 0.10 against TP-GMM's 0.07; 0.072 with 0.003). Off (0, the
    /// paper's eq. 10) by default: the same back and forth is what pulls the robot through the
    /// via-points and keeps it among wandering demonstrations, and 0.003 passed the via-points
    /// twice as far off and doubled approach_reach's Fréchet distance
    /// (docs/generalisation.md, "The variance floor"); `variance_fade` mends the end alone.
    /// A model or configuration file that leaves it out reads 0.
    #[serde(default)]
    pub variance_floor: f64,
    /// The variance correction (eq. 10) fades out over this last share (0..=1) of the phase:
    /// p_v is scaled by `min((1 - phi) / variance_fade, 1)`, whole until phi reaches
    /// `1 - variance_fade` and 0 at phi = 1. Why: the demonstrations end at rest, and there
    /// eq. 10's correction (its length p_v sqrt(var) whatever the gradient) steps across the
    /// variance's valley and back every tick, so the rollout ended somewhere in that back and
    /// forth, not at the attractor's target (three_frame's final error 0.10 against
    /// TP-GMM-LQR's 0.07); faded out, the pull brings the robot to the target (0.070), and the
    /// via-points and the path before the last share are untouched, which `variance_floor`
    /// does not leave them (docs/generalisation.md, "The end of the skill"). The default
    /// training's is 0.1; 0 is the paper's eq. 10, and a model or configuration file that
    /// leaves it out reads 0, so models written before it roll out as they did.
    #[serde(default)]
    pub variance_fade: f64,
    /// At phi = 1 the skill is over: the local GPs' step (mean and variance correction) is 0,
    /// so only the attractor's pull acts and holds the robot at its end target (without an
    /// attractor the robot stands). Why: a controller that keeps stepping once phi has reached 1
    /// (the moving set's rollouts run to the skill's nominal duration, a settle phase, a robot
    /// waiting for its next command) got the local GPs' mean at phi = 1, which the phase
    /// lengthscale mixes with the last arrival's motion, and drifted off the end (three_frame's
    /// moving set on check seeds 8-13: 0.015 from the target when phi reached 1, 0.032 four
    /// ticks later; docs/generalisation.md, "The end of the skill"). A rollout that stops when
    /// phi reaches 1 is unchanged. On in the default training, off in the paper's rollout; a
    /// model or configuration file that leaves it out reads false, so models written before it
    /// roll out as they did.
    #[serde(default)]
    pub hold_at_end: bool,
    /// Progress correction gain p_phi (eqs. 11, 18).
    pub p_phi: f64,
    /// Number of most correlated training points averaged for phi_corr.
    pub k_corr: usize,
    /// Confidence-weighted blending exponent beta: each frame's relevance weight is
    /// multiplied by its local GP's relative precision (prior variance over predictive
    /// variance) to this power and the weights renormalised, so that a frame whose GP is
    /// certain at the current state counts for more, as a product of Gaussians weighs frames
    /// in TP-GMM. 0 is the paper's blending (eq. 17).
    pub confidence: f64,
    /// Largest relative precision (prior over predictive variance) the confidence blending
    /// credits a frame with, so that it lifts a frame's weight at most `cap^beta` times its
    /// relevance. For: a frame no demonstration follows has its data spread over the whole
    /// workspace, so its GP is certain almost everywhere, and between goals, where the
    /// followed frames' GPs are not, the unbounded blending gave it much of the weight
    /// (docs/generalisation.md). The default training's is 5; 0: no bound. A model or
    /// configuration file that leaves it out reads 0, so models written before it roll out
    /// as they did.
    #[serde(default)]
    pub confidence_cap: f64,
    /// Bound each frame's progress correction (eq. 18) from below: its vote
    /// `p_phi (phi_corr_m - phi)` is raised to at least `min_progress - 1` before the relevance
    /// weighting, so one frame can slow the progress down (stop it, with `min_progress` 0) but
    /// not reverse it, and phi never decreases. Why: where a frame's training data are all far
    /// from the state (frames farther apart than in any demonstration), its phi_corr comes from
    /// whichever training points are least far, often the start of the skill, and its
    /// unbounded vote held the progress back for good against the other frames' (the rollout
    /// stopped between two goals). A frame that sees the robot lagging still slows the
    /// progress down until it catches up. false is the paper's eq. 18.
    pub monotone_phi: bool,
    /// With `monotone_phi`, the least rate at which phi advances, as a share (0..=1) of the
    /// nominal rate: the votes slow the progress down but never stop it, so a skill takes at
    /// most `1 / min_progress` times its nominal duration (plus the phase gate's holds,
    /// `gate`). Why: a stopped phi fixes the
    /// attractor's target and the classifier's weights; where these hold the robot still away
    /// from the data, the waiting votes never change and the rollout stands until its step cap
    /// (docs/defaults.md). The default training's is 0.1; 0 lets a vote stop the progress, and
    /// a model or configuration file that leaves it out reads 0, so models written before it
    /// roll out as they did.
    #[serde(default)]
    pub min_progress: f64,
    /// The phase gate: how near the robot must be to a frame's goal, in RMS radii of the
    /// demonstrations there, before phi runs past it ([`crate::policy`], step 6). Each frame's
    /// goal is where its demonstrations agree most, gated where the classifier gives that
    /// frame more than half the weight. Short of it, phi is held at the goal's phase and the
    /// local GPs' step kept from leading away from the goal, only while the step closes in on
    /// it at least `min_progress` times as fast as the pull alone would (the way out). Why:
    /// with frames farther apart than in training, a frame's progress vote can drive phi past
    /// a goal the robot is still travelling to, and the goal is skipped
    /// (docs/generalisation.md). Acts only with `min_progress` and `pull` above 0 and an
    /// attractor (its knots place the goals). The default training's is 4; 0 is off, and a
    /// model or configuration file that leaves it out reads 0, so models written before it
    /// roll out as they did.
    #[serde(default)]
    pub gate: f64,
    /// The attractor's pull: the fraction of the distance to its target closed per phi-grid
    /// step ([`crate::attractor`]).
    pub pull: f64,
    /// Share (0..=1) of the attractor target's motion across the local GPs' step that is
    /// added to that step ([`crate::attractor`]).
    pub feedforward: f64,
    /// Least weight (0..=1) a frame has in the attractor's product whatever its relevance.
    /// Meant for the transit between two goals, where the classifier gives the next goal's
    /// frame all the weight but its demonstrations arrive from every direction (its Gaussian
    /// alone is wide and centred on no path) and the frame just left still knows which way the
    /// robot departs. 0 by default because that frame's Gaussian is tight just after the
    /// via-point: with frames farther apart than in training it outweighs the next goal's and
    /// holds the robot back (docs/generalisation.md).
    pub relevance_floor: f64,
    /// The speed limit as a multiple of the demonstrations' top speed
    /// ([`Timing::top_speed`]): no step moves farther than `speed_margin * top_speed * dt`
    /// ([`Model::speed_limit`]), whatever the state. Why: the attractor's pull grows with the
    /// distance and far from the data the variance term alone asks for p_v prior standard
    /// deviations per grid step, so an unbounded step could jump metres in one tick.
    pub speed_margin: f64,
}

impl Default for StepGains {
    /// The default training's gains; the choices are measured in docs/generalisation.md.
    fn default() -> Self {
        Self {
            p_v: 2.0,
            variance_floor: 0.0,
            variance_fade: 0.1,
            hold_at_end: true,
            p_phi: 10.0,
            k_corr: 10,
            confidence: 1.0,
            confidence_cap: 5.0,
            monotone_phi: true,
            min_progress: 0.1,
            gate: 4.0,
            pull: 0.07,
            feedforward: 0.4,
            relevance_floor: 0.0,
            speed_margin: 1.5,
        }
    }
}

impl StepGains {
    /// The paper's rollout (section IV-E): eq. 10's correction whole to the end and the local
    /// GPs' step at phi = 1, eq. 17's blending, eq. 18's votes unbounded, no attractor terms.
    pub fn paper() -> Self {
        Self {
            variance_fade: 0.0,
            hold_at_end: false,
            confidence: 0.0,
            confidence_cap: 0.0,
            monotone_phi: false,
            min_progress: 0.0,
            gate: 0.0,
            pull: 0.0,
            feedforward: 0.0,
            relevance_floor: 0.0,
            ..Self::default()
        }
    }
}

/// When the demonstrations happened, in seconds: what turns the phi grid into time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Timing {
    /// Median interval between consecutive samples of the recordings (s): the
    /// demonstrations' rate, the default control period of `tpgp rollout`.
    pub sample_period: f64,
    /// Each training demonstration's duration, last stamp minus first (s).
    pub durations: Vec<f64>,
    /// The demonstrations' top speed (world units per second), measured over intervals of at
    /// least one phi-grid period so that sensor noise does not count as speed: with
    /// [`StepGains::speed_margin`] it gives the step's speed limit ([`Model::speed_limit`]).
    pub top_speed: f64,
}

impl Timing {
    /// Seconds per phi-grid step a file of format version 1 is taken to have (tpgp's old
    /// `rollout --dt` default): such files store no timing.
    pub const LEGACY_GRID_PERIOD: f64 = 0.01;

    /// The median demonstration duration (s): how long the skill lasts.
    pub fn duration(&self) -> f64 {
        median(&self.durations)
    }
}

/// Median of a non-empty list (mean of the middle two for an even count); 0 when empty.
pub(crate) fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => 0.0,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// Auxiliary channels per training sample (row n as in [`LocalPolicy::inputs`]).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Auxiliary {
    /// Orientation quaternion `[qx, qy, qz, qw]` of each training sample relative to each
    /// frame, frame by frame: entry `m N + n` is sample n's orientation in frame m,
    /// `R_m^-1 q_n` (so rotating a frame rotates what the step commands there).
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
    /// The step's gains.
    pub gains: StepGains,
    /// Samples per demonstration on the uniform phi grid the local policies were trained on:
    /// each training displacement is one grid step, and c_phi = 1 / (phi_grid - 1).
    pub phi_grid: usize,
    /// The demonstrations' timing.
    pub timing: Timing,
    /// Default step cap of a rollout, in phi-grid steps.
    pub max_steps: usize,
    /// Auxiliary channels of the training samples.
    pub auxiliary: Auxiliary,
    /// Pull towards where the demonstrations were at each phi ([`crate::attractor`]); absent
    /// in files written before it existed and in paper-faithful models.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub attractor: Option<crate::attractor::Attractor>,
    /// What the model was trained from and with; absent in files written before it existed
    /// (optional, so the format version stays).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub provenance: Option<Box<crate::provenance::Provenance>>,
    /// The demonstrations the model was trained on, as given to training (original units,
    /// every sample): what [`crate::train::add_demonstrations`] re-aligns and refits with new
    /// ones. Absent in files written before it existed; a model without them cannot be
    /// extended, only retrained.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub demonstrations: Option<Vec<crate::demo::Demonstration>>,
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
    /// The constant progress increment c_phi of one phi-grid step, 1 / (phi_grid - 1).
    pub fn c_phi(&self) -> f64 {
        1.0 / (self.phi_grid.max(2) - 1) as f64
    }
    /// Seconds per phi-grid step: the median demonstration's duration over the grid.
    pub fn grid_period(&self) -> f64 {
        self.timing.duration() * self.c_phi()
    }
    /// The step's speed limit (world units per second): the demonstrations' top speed times
    /// [`StepGains::speed_margin`].
    pub fn speed_limit(&self) -> f64 {
        self.timing.top_speed * self.gains.speed_margin
    }
}

/// The TPGP model file format.
/// Version 2 gathered the step's gains in one place ([`StepGains`]) and added the phi grid and
/// the demonstrations' timing; version 3 added the top speed ([`Timing::top_speed`]) and keeps
/// orientations relative to each frame ([`Auxiliary::orientations`]). Older files are upgraded
/// on load.
pub const FORMAT: Format = Format {
    name: "tpgp-model",
    version: 3,
    oldest: 1,
    upgrade: Some(upgrade),
    describe: "tpgp model",
};
/// Name written in every model file.
pub const FORMAT_NAME: &str = FORMAT.name;
/// Version of the model file format this build writes; it reads this one and every older one.
pub const FORMAT_VERSION: u32 = FORMAT.version;
/// Largest [`Model::max_steps`] a model file may hold (training writes a few hundred).
pub const MAX_STEPS: usize = 1_000_000;

/// The largest [`StepGains::confidence_cap`] a model file may hold (and training accepts).
pub const MAX_CONFIDENCE_CAP: f64 = 1e12;

/// The largest p_v, p_phi, confidence exponent, gate and speed margin a model file may hold (and
/// training accepts): far beyond any useful value (the defaults are 2, 10, 1 and 1.5), so a
/// larger one is a corrupted file or a typo, not a tuning choice.
pub const MAX_GAIN: f64 = 1000.0;

/// Errors reading or writing a model file: the file layer's one error.
pub type ModelError = FileError;

impl Model {
    /// The model file contents as a JSON string.
    pub fn to_json(&self) -> String {
        FORMAT.to_json(self)
    }

    /// Parse and validate model file contents; `path` only names the source in errors.
    pub fn from_json(text: &str, path: &Path) -> Result<Model, FileError> {
        let model: Model = FORMAT.from_json(text, path)?;
        model.validate().map_err(|e| FORMAT.invalid(path, e.to_string()))?;
        Ok(model)
    }

    /// Write the model atomically and safely ([`file::write_atomic`]); `inputs` are the files
    /// it was made from, which the output must not replace.
    pub fn save(&self, path: &Path, inputs: &[&Path]) -> Result<(), FileError> {
        file::write_atomic(path, self.to_json().as_bytes(), inputs)
    }

    /// Read and validate a model file.
    pub fn load(path: &Path) -> Result<Model, FileError> {
        Self::from_json(&file::read_to_string(path)?, path)
    }
}

/// Bring the `model` object of a file of version `from` to [`FORMAT_VERSION`], in place.
fn upgrade(from: u64, model: &mut serde_json::Value) -> Result<(), String> {
    match from {
        1 => upgrade_v1(model).and_then(|()| upgrade_v2(model)),
        2 => upgrade_v2(model),
        v => Err(format!("no upgrade from model file version {v}")),
    }
}

/// Turn the `model` object of a version 2 file into a version 3 one, in place: the top speed,
/// which version 2 did not store, is the fastest motion of the training samples on the phi
/// grid (rows of `phi_grid` consecutive samples per demonstration) at one grid period per grid
/// step. Version 2 orientations were world quaternions: such a file is refused, to be retrained.
fn upgrade_v2(model: &mut serde_json::Value) -> Result<(), String> {
    #[derive(Deserialize)]
    struct Grid {
        dim: usize,
        phi_grid: usize,
        local_policies: Vec<Rows>,
        timing: Durations,
    }
    #[derive(Deserialize)]
    struct Rows {
        inputs: Vec<f64>,
    }
    #[derive(Deserialize)]
    struct Durations {
        durations: Vec<f64>,
    }
    if model.get("auxiliary").and_then(|a| a.get("orientations")).is_some_and(|o| !o.is_null()) {
        return Err("a file with world orientations (format version 1 or 2): this tpgp keeps \
                    them relative to the frames; retrain the model (tpgp train)"
            .into());
    }
    let grid: Grid = serde_json::from_value(model.clone()).map_err(|e| e.to_string())?;
    let (d, rows) = (grid.dim + 1, grid.phi_grid.max(2));
    let inputs = grid.local_policies.first().map_or(&[][..], |l| &l.inputs[..]);
    let period = median(&grid.timing.durations) / (rows - 1) as f64;
    let mut top = 0.0f64;
    for demo in inputs.chunks(rows * d) {
        for pair in demo.chunks_exact(d).collect::<Vec<_>>().windows(2) {
            let step: f64 = (0..grid.dim).map(|i| (pair[1][i] - pair[0][i]).powi(2)).sum();
            top = top.max(step.sqrt() / period);
        }
    }
    if !(top.is_finite() && top > 0.0) || inputs.len() % (rows * d) != 0 {
        return Err("cannot derive the top speed of an older file whose training inputs are not \
                    whole demonstrations on the phi grid; retrain the model (tpgp train)"
            .into());
    }
    if let Some(serde_json::Value::Object(t)) = model.get_mut("timing") {
        t.insert("top_speed".into(), serde_json::json!(top));
    }
    Ok(())
}

/// Turn the `model` object of a version 1 file into a version 2 one, in place: c_phi (one
/// phi-grid step) gives the grid size, the attractor's gain, relevance floor and feedforward
/// move to the step gains (0 where absent, as version 1 read them), and the timing, which
/// version 1 did not store, is taken as [`Timing::LEGACY_GRID_PERIOD`] per grid step (tpgp's
/// old `rollout --dt` default). [`upgrade_v2`] then takes it to version 3.
fn upgrade_v1(model: &mut serde_json::Value) -> Result<(), String> {
    use serde_json::{Value, json};
    let Some(m) = model.as_object_mut() else { return Err("`model` is not an object".into()) };
    let Some(Value::Object(gains)) = m.get_mut("gains") else {
        return Err("missing field `gains`".into());
    };
    let c_phi = gains.remove("c_phi").and_then(|v| v.as_f64()).unwrap_or(f64::NAN);
    let steps = 1.0 / c_phi;
    if !((1.0..1e9).contains(&steps) && (steps - steps.round()).abs() < 1e-6) {
        return Err(format!(
            "gains.c_phi is {c_phi}; a version 1 file must hold one step of a phi grid, \
             1 / (grid points - 1)"
        ));
    }
    let phi_grid = steps.round() as u64 + 1;
    let zero = || Value::from(0.0);
    let (pull, floor, feedforward) = match m.get_mut("attractor") {
        Some(Value::Object(a)) => (
            a.remove("gain").unwrap_or_else(zero),
            a.remove("relevance_floor").unwrap_or_else(zero),
            a.remove("feedforward").unwrap_or_else(zero),
        ),
        _ => (zero(), zero(), zero()),
    };
    if let Some(Value::Object(gains)) = m.get_mut("gains") {
        gains.entry("confidence").or_insert_with(zero);
        gains.entry("monotone_phi").or_insert(Value::Bool(false));
        gains.insert("pull".into(), pull);
        gains.insert("relevance_floor".into(), floor);
        gains.insert("feedforward".into(), feedforward);
    }
    let grid_steps = (phi_grid - 1) as f64;
    m.insert("phi_grid".into(), json!(phi_grid));
    m.insert(
        "timing".into(),
        json!({
            "sample_period": Timing::LEGACY_GRID_PERIOD,
            "durations": [Timing::LEGACY_GRID_PERIOD * grid_steps],
        }),
    );
    Ok(())
}
