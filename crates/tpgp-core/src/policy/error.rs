//! Why a policy could not be built or a step was refused. (A model a policy cannot be built
//! from is an [`crate::model::InvalidModel`]: the model's one validator says why.)

use crate::model::InvalidModel;

/// Why [`super::Policy::with_period`] refused to build a policy.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PolicyError {
    /// The model is invalid.
    #[error("invalid model: {0}")]
    Model(#[from] InvalidModel),
    /// The control period is not a positive number of seconds within the skill's duration.
    #[error(
        "control period is {dt:?} s; expected a number > 0 and at most the skill's duration, \
         {max:?} s (1 kHz is 0.001)"
    )]
    Period {
        /// The offending period.
        dt: f64,
        /// The largest accepted: the median demonstration's duration.
        max: f64,
    },
}

/// Why one step was refused. The workspace stays usable after any of these; the output's
/// contents are then unspecified.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum StepError {
    /// A position coordinate is NaN or infinite.
    #[error("position[{axis}] is {value}; expected a finite number")]
    NonFinitePosition {
        /// Coordinate (0 = x).
        axis: usize,
        /// The offending value.
        value: f64,
    },
    /// phi is NaN or infinite.
    #[error("phi is {value}; expected a finite number")]
    NonFinitePhi {
        /// The offending value.
        value: f64,
    },
    /// Not one pose per model frame.
    #[error("got {got} frame poses; the model has {expected} frames")]
    WrongFrameCount {
        /// Frames of the model.
        expected: usize,
        /// Poses given.
        got: usize,
    },
    /// A frame pose has a NaN or infinite component.
    #[error("pose of frame {frame} has {what} = {value}; expected a finite number")]
    NonFiniteFrame {
        /// Frame index.
        frame: usize,
        /// Component ("x", "qw", ...).
        what: &'static str,
        /// The offending value.
        value: f64,
    },
    /// The workspace or output was made by a policy of different sizes.
    #[error(
        "{what} was made for sizes {got:?} (frames, inducing, k_corr); this policy needs {expected:?}; \
         create it with this policy's workspace()/output()"
    )]
    Mismatch {
        /// "workspace" or "output".
        what: &'static str,
        /// Sizes it has.
        got: (usize, usize, usize),
        /// Sizes this policy needs.
        expected: (usize, usize, usize),
    },
    /// A frame index past the model's frames.
    #[error("frame index {frame} is out of range; the model has {frames} frames")]
    NoSuchFrame {
        /// The index given.
        frame: usize,
        /// Frames of the model.
        frames: usize,
    },
    /// A local GP input of the wrong length.
    #[error("a local input has {got} values; expected {expected} (frame-local position, phi)")]
    InputLength {
        /// dim + 1.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// Finite input produced a non-finite result (input far outside any sensible range).
    #[error("the step produced a non-finite {what} ({value}); is the input in range?")]
    NonFiniteResult {
        /// Which result.
        what: &'static str,
        /// The offending value.
        value: f64,
    },
}
