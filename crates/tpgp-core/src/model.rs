//! The trained model: everything a policy needs, and its versioned file format.
//!
//! INTERFACE DRAFT: the layout is the contract; the file format is being written.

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
