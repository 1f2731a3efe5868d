//! Demonstrations: a trajectory over time plus the pose of every task frame for that recording.

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::geometry::Pose;

/// Fewest samples a demonstration may have: alignment and displacements need several.
pub const MIN_SAMPLES: usize = 5;

/// What is wrong with a demonstration or a set of them.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DemoError {
    /// Dimension other than 2 or 3.
    #[error("dimension must be 2 or 3, got {0}")]
    BadDimension(usize),
    /// Too few samples.
    #[error("demonstration {index} has {got} samples; at least {min} are needed")]
    TooShort {
        /// Index of the demonstration in its set (0 for a single one).
        index: usize,
        /// Samples it has.
        got: usize,
        /// Minimum.
        min: usize,
    },
    /// A channel's length differs from the number of positions.
    #[error(
        "demonstration {index}: {channel} has {got} entries but there are {expected} positions"
    )]
    LengthMismatch {
        /// Index of the demonstration.
        index: usize,
        /// Channel name ("times", "orientations", "gripper").
        channel: &'static str,
        /// Entries it has.
        got: usize,
        /// Entries expected.
        expected: usize,
    },
    /// NaN or infinity.
    #[error("demonstration {index}: {channel}[{sample}] is not finite ({value})")]
    NonFinite {
        /// Index of the demonstration.
        index: usize,
        /// Channel name.
        channel: &'static str,
        /// Sample index.
        sample: usize,
        /// Offending value.
        value: f64,
    },
    /// Timestamps must strictly increase.
    #[error(
        "demonstration {index}: times must strictly increase, but times[{sample}] = {value} follows \
         {previous}; drop repeated samples (same timestamp) and sort by time before building it"
    )]
    TimesNotIncreasing {
        /// Index of the demonstration.
        index: usize,
        /// Sample index.
        sample: usize,
        /// Value there.
        value: f64,
        /// Previous value.
        previous: f64,
    },
    /// A 2D demonstration has a non-zero z or a non-planar frame.
    #[error("demonstration {index} is 2D but {what}")]
    NotPlanar {
        /// Index of the demonstration.
        index: usize,
        /// What is not planar.
        what: String,
    },
    /// A demonstration with no task frame.
    #[error("demonstration {index} has no task frames; at least one is needed")]
    NoFrames {
        /// Index of the demonstration.
        index: usize,
    },
    /// The demonstration never moves: its path is no longer than the rounding noise of its
    /// coordinates (see [`Demonstration::validate`]).
    #[error(
        "demonstration {index} never moves (path length {length:.3e}); a demonstration must \
         show the motion to learn"
    )]
    Stationary {
        /// Index of the demonstration.
        index: usize,
        /// Total path length.
        length: f64,
    },
    /// Empty set.
    #[error("no demonstrations given")]
    Empty,
    /// Too few demonstrations for training.
    #[error(
        "{got} demonstration(s) given; training needs at least {min}: alignment and the \
         relevance classifier learn from how demonstrations differ, so record more (with the \
         task frames in different poses)"
    )]
    TooFew {
        /// Number given.
        got: usize,
        /// Minimum.
        min: usize,
    },
    /// Demonstrations disagree on a property every one must share.
    #[error("demonstration {index} has {what} {got}, but demonstration 0 has {expected}")]
    Inconsistent {
        /// Index of the odd one.
        index: usize,
        /// Which property ("dimension", "frame count", ...).
        what: &'static str,
        /// Its value.
        got: usize,
        /// Value of demonstration 0.
        expected: usize,
    },
}

/// One recorded demonstration.
///
/// Positions are stored as 3-vectors; in 2D the z component is zero. Orientations (of the
/// end effector) and the gripper are auxiliary channels that the policy replays from the most
/// correlated training point (paper, section VI); they do not influence the motion.
///
/// A model keeps the demonstrations it was trained on ([`crate::model::Model::demonstrations`])
/// in this serialised form. Reading one back checks that its quaternions are unit ones and no
/// more: [`crate::model::Model::validate`], which every model file read runs, validates the
/// kept set as [`validate_set`] does, naming the demonstration at fault.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "Stored", deny_unknown_fields)]
pub struct Demonstration {
    dim: usize,
    times: Vec<f64>,
    positions: Vec<Vector3<f64>>,
    frames: Vec<Pose>,
    orientations: Option<Vec<UnitQuaternion<f64>>>,
    gripper: Option<Vec<f64>>,
}

/// A demonstration as read from a file, before validation.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Stored {
    dim: usize,
    times: Vec<f64>,
    positions: Vec<Vector3<f64>>,
    frames: Vec<Pose>,
    orientations: Option<Vec<UnitQuaternion<f64>>>,
    gripper: Option<Vec<f64>>,
}

/// Largest deviation from 1 of a stored unit quaternion's norm (serde does not renormalise).
const UNIT_TOLERANCE: f64 = 1e-6;

impl TryFrom<Stored> for Demonstration {
    type Error = String;
    fn try_from(s: Stored) -> Result<Self, String> {
        let units = s.frames.iter().map(|f| &f.rotation).chain(s.orientations.iter().flatten());
        if let Some(q) = units.map(|q| q.coords.norm()).find(|n| (n - 1.0).abs() > UNIT_TOLERANCE) {
            return Err(format!("a quaternion of norm {q}, expected a unit quaternion"));
        }
        // The rest is checked where the set is known, so errors can say which demonstration:
        // `Model::validate` (run on every model file read) validates the kept set.
        let Stored { dim, times, positions, frames, orientations, gripper } = s;
        Ok(Demonstration { dim, times, positions, frames, orientations, gripper })
    }
}

fn check_finite(
    index: usize,
    channel: &'static str,
    sample: usize,
    value: f64,
) -> Result<(), DemoError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(DemoError::NonFinite { index, channel, sample, value })
    }
}

impl Demonstration {
    /// Build and validate a demonstration.
    ///
    /// `positions` are world-frame points (z ignored and required to be 0 in 2D); `times` are
    /// seconds, strictly increasing; `frames` one pose per task frame, in the set's frame order.
    pub fn new(
        dim: usize,
        times: Vec<f64>,
        positions: Vec<Vector3<f64>>,
        frames: Vec<Pose>,
    ) -> Result<Self, DemoError> {
        let demo = Self { dim, times, positions, frames, orientations: None, gripper: None };
        demo.validate(0)?;
        Ok(demo)
    }

    /// Like [`Demonstration::new`] with uniformly spaced times `0, dt, 2 dt, ...`.
    pub fn uniform(
        dim: usize,
        dt: f64,
        positions: Vec<Vector3<f64>>,
        frames: Vec<Pose>,
    ) -> Result<Self, DemoError> {
        let times = (0..positions.len()).map(|i| i as f64 * dt).collect();
        Self::new(dim, times, positions, frames)
    }

    /// Attach an orientation channel (one unit quaternion per sample).
    pub fn with_orientations(
        mut self,
        orientations: Vec<UnitQuaternion<f64>>,
    ) -> Result<Self, DemoError> {
        self.orientations = Some(orientations);
        self.validate(0)?;
        Ok(self)
    }

    /// Attach a gripper channel (one value per sample, e.g. 0 open .. 1 closed).
    pub fn with_gripper(mut self, gripper: Vec<f64>) -> Result<Self, DemoError> {
        self.gripper = Some(gripper);
        self.validate(0)?;
        Ok(self)
    }

    /// Spatial dimension (2 or 3).
    pub fn dim(&self) -> usize {
        self.dim
    }
    /// Sample times in seconds.
    pub fn times(&self) -> &[f64] {
        &self.times
    }
    /// World-frame positions.
    pub fn positions(&self) -> &[Vector3<f64>] {
        &self.positions
    }
    /// One pose per task frame.
    pub fn frames(&self) -> &[Pose] {
        &self.frames
    }
    /// Optional end-effector orientations.
    pub fn orientations(&self) -> Option<&[UnitQuaternion<f64>]> {
        self.orientations.as_deref()
    }
    /// Optional gripper values.
    pub fn gripper(&self) -> Option<&[f64]> {
        self.gripper.as_deref()
    }
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.positions.len()
    }
    /// True when there are no samples (never for a validated demonstration).
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }
    /// Total path length.
    pub fn path_length(&self) -> f64 {
        self.positions.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
    }

    /// Check this demonstration on its own; `index` names it in errors.
    pub fn validate(&self, index: usize) -> Result<(), DemoError> {
        if self.dim != 2 && self.dim != 3 {
            return Err(DemoError::BadDimension(self.dim));
        }
        let n = self.positions.len();
        if n < MIN_SAMPLES {
            return Err(DemoError::TooShort { index, got: n, min: MIN_SAMPLES });
        }
        if self.times.len() != n {
            return Err(DemoError::LengthMismatch {
                index,
                channel: "times",
                got: self.times.len(),
                expected: n,
            });
        }
        for (i, t) in self.times.iter().enumerate() {
            check_finite(index, "times", i, *t)?;
            if i > 0 && *t <= self.times[i - 1] {
                return Err(DemoError::TimesNotIncreasing {
                    index,
                    sample: i,
                    value: *t,
                    previous: self.times[i - 1],
                });
            }
        }
        for (i, p) in self.positions.iter().enumerate() {
            for v in p.iter() {
                check_finite(index, "positions", i, *v)?;
            }
            if self.dim == 2 && p.z != 0.0 {
                return Err(DemoError::NotPlanar {
                    index,
                    what: format!("positions[{i}] has z = {}", p.z),
                });
            }
        }
        if self.frames.is_empty() {
            return Err(DemoError::NoFrames { index });
        }
        for (k, f) in self.frames.iter().enumerate() {
            for v in f.translation.iter().chain(f.rotation.coords.iter()) {
                check_finite(index, "frames", k, *v)?;
            }
            if self.dim == 2 && !f.is_planar(1e-9) {
                return Err(DemoError::NotPlanar {
                    index,
                    what: format!("frame {k} is not a planar (yaw-only, z = 0) pose"),
                });
            }
        }
        if let Some(o) = &self.orientations {
            if o.len() != n {
                return Err(DemoError::LengthMismatch {
                    index,
                    channel: "orientations",
                    got: o.len(),
                    expected: n,
                });
            }
            for (i, q) in o.iter().enumerate() {
                for v in q.coords.iter() {
                    check_finite(index, "orientations", i, *v)?;
                }
            }
        }
        if let Some(g) = &self.gripper {
            if g.len() != n {
                return Err(DemoError::LengthMismatch {
                    index,
                    channel: "gripper",
                    got: g.len(),
                    expected: n,
                });
            }
            for (i, v) in g.iter().enumerate() {
                check_finite(index, "gripper", i, *v)?;
            }
        }
        let length = self.path_length();
        if length <= stationary_limit(&self.positions) {
            return Err(DemoError::Stationary { index, length });
        }
        Ok(())
    }

    /// This demonstration with every position and frame origin mapped by `p -> (p - centre) /
    /// scale` (rotations, times and auxiliary channels unchanged): the frame-local positions
    /// divide by `scale`. Training works on such normalised copies so that no threshold depends
    /// on the units. In 2D z stays exactly 0. Not re-validated: the map keeps every invariant
    /// but the planarity tolerance, which is absolute and for which z is forced to 0.
    pub(crate) fn normalised(&self, centre: &Vector3<f64>, scale: f64) -> Demonstration {
        let map = |p: &Vector3<f64>| {
            let mut q = (p - centre) / scale;
            if self.dim == 2 {
                q.z = 0.0;
            }
            q
        };
        Demonstration {
            dim: self.dim,
            times: self.times.clone(),
            positions: self.positions.iter().map(map).collect(),
            frames: self
                .frames
                .iter()
                .map(|f| Pose { translation: map(&f.translation), rotation: f.rotation })
                .collect(),
            orientations: self.orientations.clone(),
            gripper: self.gripper.clone(),
        }
    }
}

/// Path length at or below which a demonstration counts as standing still: the rounding noise
/// of its coordinates (a few ulps of the largest coordinate per sample), so the test means the
/// same in any units and at any offset from the world origin.
fn stationary_limit(positions: &[Vector3<f64>]) -> f64 {
    let largest = positions.iter().fold(0.0_f64, |m, p| m.max(p.amax()));
    64.0 * f64::EPSILON * positions.len() as f64 * largest
}

/// Check a training set: non-empty, at least `min` demos, each valid, all sharing dimension,
/// frame count and the presence of auxiliary channels.
pub fn validate_set(demos: &[Demonstration], min: usize) -> Result<(), DemoError> {
    let first = demos.first().ok_or(DemoError::Empty)?;
    if demos.len() < min {
        return Err(DemoError::TooFew { got: demos.len(), min });
    }
    for (i, d) in demos.iter().enumerate() {
        d.validate(i)?;
        let checks: [(&'static str, usize, usize); 4] = [
            ("dimension", d.dim, first.dim),
            ("frame count", d.frames.len(), first.frames.len()),
            (
                "an orientation channel (1 = yes)",
                d.orientations.is_some() as usize,
                first.orientations.is_some() as usize,
            ),
            (
                "a gripper channel (1 = yes)",
                d.gripper.is_some() as usize,
                first.gripper.is_some() as usize,
            ),
        ];
        for (what, got, expected) in checks {
            if got != expected {
                return Err(DemoError::Inconsistent { index: i, what, got, expected });
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(n: usize) -> Vec<Vector3<f64>> {
        (0..n).map(|i| Vector3::new(i as f64, 0.0, 0.0)).collect()
    }

    #[test]
    fn validates() {
        let f = vec![Pose::planar(1.0, 2.0, 0.3).unwrap()];
        assert!(Demonstration::uniform(2, 0.1, line(10), f.clone()).is_ok());
        assert!(matches!(
            Demonstration::uniform(2, 0.1, line(3), f.clone()),
            Err(DemoError::TooShort { got: 3, .. })
        ));
        let mut p = line(10);
        p[4].y = f64::NAN;
        assert!(matches!(
            Demonstration::uniform(2, 0.1, p, f.clone()),
            Err(DemoError::NonFinite { sample: 4, .. })
        ));
        let mut p = line(10);
        p[2].z = 1.0;
        assert!(matches!(
            Demonstration::uniform(2, 0.1, p, f.clone()),
            Err(DemoError::NotPlanar { .. })
        ));
        let still = vec![Vector3::new(1.0, 1.0, 0.0); 10];
        assert!(matches!(
            Demonstration::uniform(2, 0.1, still, f.clone()),
            Err(DemoError::Stationary { .. })
        ));
        let d = Demonstration::uniform(2, 0.1, line(10), f.clone()).unwrap();
        assert!(matches!(d.with_gripper(vec![0.0; 3]), Err(DemoError::LengthMismatch { .. })));
    }

    #[test]
    fn set_checks() {
        let f1 = vec![Pose::planar(1.0, 2.0, 0.3).unwrap()];
        let f2 = vec![f1[0], f1[0]];
        let a = Demonstration::uniform(2, 0.1, line(10), f1).unwrap();
        let b = Demonstration::uniform(2, 0.1, line(10), f2).unwrap();
        assert_eq!(validate_set(&[], 1), Err(DemoError::Empty));
        assert!(matches!(validate_set(std::slice::from_ref(&a), 2), Err(DemoError::TooFew { .. })));
        assert!(matches!(
            validate_set(&[a.clone(), b], 2),
            Err(DemoError::Inconsistent { index: 1, what: "frame count", .. })
        ));
        assert!(validate_set(&[a.clone(), a], 2).is_ok());
    }
}
