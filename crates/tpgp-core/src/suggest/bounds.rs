//! The region frame configurations are drawn from: per frame a box of positions and a range of
//! yaw about the world z axis.
//!
//! A frame's orientation is `R_z(theta) R_ref`: a turn `theta` about world z applied to a
//! reference rotation. The default box takes `R_ref` from the first demonstration and the
//! range of `theta` from every demonstration's rotation relative to it (its yaw), so in 2D the
//! box covers the demonstrated headings and in 3D it keeps the demonstrated tilt and varies
//! only the heading, the way objects on a table turn. A 3D frame demonstrated with different
//! tilts keeps the first demonstration's; that is the simplification.

use std::f64::consts::TAU;

use nalgebra::{UnitQuaternion, Vector3};
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::SuggestError;
use crate::demo::Demonstration;
use crate::geometry::Pose;

/// One frame's part of [`FrameBounds`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrameBox {
    /// Smallest x, y, z of the frame's origin (world).
    pub min: Vector3<f64>,
    /// Largest x, y, z of the frame's origin (world); z is 0 with `min.z` in 2D.
    pub max: Vector3<f64>,
    /// Smallest and largest turn about world z (radians) applied to `reference`; at most one
    /// full turn apart.
    pub yaw: (f64, f64),
    /// The rotation the turn is applied to (identity for a yaw given outright).
    pub reference: UnitQuaternion<f64>,
}

/// Where every frame may be: one [`FrameBox`] per model frame, in the model's order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameBounds {
    /// One box per frame.
    pub frames: Vec<FrameBox>,
}

/// Slack of [`FrameBounds::contains`] for rounding (world units and radians).
pub const CONTAINS_TOLERANCE: f64 = 1e-9;

impl FrameBox {
    /// A box with a yaw range given outright (reference rotation the identity): what a user
    /// types for a planar frame.
    pub fn planar(x: (f64, f64), y: (f64, f64), yaw: (f64, f64)) -> Self {
        Self {
            min: Vector3::new(x.0, y.0, 0.0),
            max: Vector3::new(x.1, y.1, 0.0),
            yaw,
            reference: UnitQuaternion::identity(),
        }
    }

    /// A box from flat ranges, as the CLI's `--box` and Python's `box=` give them:
    /// `xmin, xmax, ymin, ymax[, yawmin, yawmax]` in 2D, `xmin, xmax, ymin, ymax, zmin, zmax[,
    /// yawmin, yawmax]` in 3D. A 2D yaw is the heading itself; a 3D one turns `demonstrated`'s
    /// reference rotation (the identity without one). Without a yaw range, `demonstrated`'s
    /// (a full turn without one). `frame` only names the frame in errors.
    pub fn from_ranges(
        dim: usize,
        frame: usize,
        values: &[f64],
        demonstrated: Option<&FrameBox>,
    ) -> Result<Self, SuggestError> {
        let (axes, layout) = if dim == 2 {
            (4, "xmin,xmax,ymin,ymax[,yawmin,yawmax] for a 2D model")
        } else {
            (6, "xmin,xmax,ymin,ymax,zmin,zmax[,yawmin,yawmax] for a 3D model")
        };
        if values.len() != axes && values.len() != axes + 2 {
            return Err(SuggestError::BoxValues { frame, got: values.len(), expected: layout });
        }
        let (yaw, reference) = match (values.get(axes..axes + 2), demonstrated) {
            (Some(&[lo, hi]), Some(d)) if dim == 3 => ((lo, hi), d.reference),
            (Some(&[lo, hi]), _) => ((lo, hi), UnitQuaternion::identity()),
            (_, Some(d)) => (d.yaw, d.reference),
            (_, None) => {
                ((-std::f64::consts::PI, std::f64::consts::PI), UnitQuaternion::identity())
            }
        };
        let z = if dim == 3 { (values[4], values[5]) } else { (0.0, 0.0) };
        let b = FrameBox {
            min: Vector3::new(values[0], values[2], z.0),
            max: Vector3::new(values[1], values[3], z.1),
            yaw,
            reference,
        };
        b.validate(dim, frame)?;
        Ok(b)
    }

    fn validate(&self, dim: usize, frame: usize) -> Result<(), SuggestError> {
        let b = self;
        for (k, axis) in ["x", "y", "z"].into_iter().enumerate() {
            let (min, max) = (b.min[k], b.max[k]);
            if !(min.is_finite() && max.is_finite() && min <= max) {
                return Err(SuggestError::BadBox { frame, axis, min, max });
            }
        }
        let (min, max) = b.yaw;
        if !(min.is_finite() && max.is_finite() && min <= max && max - min <= TAU) {
            return Err(SuggestError::BadBox { frame, axis: "yaw", min, max });
        }
        if dim == 2 && (b.min.z != 0.0 || b.max.z != 0.0) {
            return Err(SuggestError::BadBox { frame, axis: "z", min: b.min.z, max: b.max.z });
        }
        let q = b.reference.quaternion();
        if ![q.i, q.j, q.k, q.w].iter().all(|v| v.is_finite()) {
            return Err(SuggestError::BadBox {
                frame,
                axis: "reference rotation",
                min: q.w,
                max: q.w,
            });
        }
        Ok(())
    }

    /// The turn about world z that takes `reference` to `rotation`, in (-pi, pi].
    pub fn yaw_of(&self, rotation: &UnitQuaternion<f64>) -> f64 {
        (rotation * self.reference.inverse()).euler_angles().2
    }

    fn pose(&self, dim: usize, position: Vector3<f64>, yaw: f64) -> Pose {
        let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * self.reference;
        if dim == 2 {
            // Exactly planar, as a 2D rollout checks.
            let heading = rotation.euler_angles().2;
            return Pose {
                translation: Vector3::new(position.x, position.y, 0.0),
                rotation: UnitQuaternion::from_axis_angle(&Vector3::z_axis(), heading),
            };
        }
        Pose { translation: position, rotation }
    }

    fn contains(&self, pose: &Pose) -> bool {
        let t = pose.translation;
        let inside = (0..3).all(|k| {
            t[k] >= self.min[k] - CONTAINS_TOLERANCE && t[k] <= self.max[k] + CONTAINS_TOLERANCE
        });
        let width = self.yaw.1 - self.yaw.0;
        let past = (self.yaw_of(&pose.rotation) - self.yaw.0).rem_euclid(TAU);
        inside && (past <= width + CONTAINS_TOLERANCE || past >= TAU - CONTAINS_TOLERANCE)
    }
}

impl FrameBounds {
    /// [`FrameBounds::demonstrated`] of the demonstrations `model` keeps; `None` when it keeps
    /// none.
    pub fn of_model(model: &crate::model::Model) -> Result<Option<Self>, SuggestError> {
        let demos = model.demonstrations.as_deref().filter(|d| !d.is_empty());
        demos.map(|d| Self::demonstrated(d, model.frames())).transpose()
    }

    /// Bounds from a box per frame where `given` has one, else `demonstrated`'s; `Err(m)`
    /// names the first frame that has neither.
    pub fn filled(
        given: Vec<Option<FrameBox>>,
        demonstrated: Option<&FrameBounds>,
    ) -> Result<Self, usize> {
        let frames = given
            .into_iter()
            .enumerate()
            .map(|(m, g)| {
                g.or_else(|| demonstrated.and_then(|d| d.frames.get(m).copied())).ok_or(m)
            })
            .collect::<Result<_, _>>()?;
        Ok(FrameBounds { frames })
    }

    /// The range of the demonstrated frame poses, unpadded: every frame's origin within the
    /// smallest box holding it in every demonstration, its yaw (relative to the first
    /// demonstration's rotation of it) within the demonstrated range. Errors when there are no
    /// demonstrations or one has another number of frames.
    pub fn demonstrated(demos: &[Demonstration], frames: usize) -> Result<Self, SuggestError> {
        let first = demos.first().ok_or(SuggestError::NoDemonstrations { needed: "the box" })?;
        let mut boxes: Vec<FrameBox> = first
            .frames()
            .iter()
            .map(|p| FrameBox {
                min: p.translation,
                max: p.translation,
                yaw: (0.0, 0.0),
                reference: p.rotation,
            })
            .collect();
        for demo in demos {
            if demo.frames().len() != frames {
                let got = demo.frames().len();
                return Err(SuggestError::FrameCount {
                    what: "a demonstration",
                    expected: frames,
                    got,
                });
            }
            for (b, p) in boxes.iter_mut().zip(demo.frames()) {
                b.min = b.min.inf(&p.translation);
                b.max = b.max.sup(&p.translation);
                let yaw = b.yaw_of(&p.rotation);
                b.yaw = (b.yaw.0.min(yaw), b.yaw.1.max(yaw));
            }
        }
        Ok(Self { frames: boxes })
    }

    /// Check the bounds fit a model of `dim` dimensions and `frames` frames: finite, min at
    /// most max, yaw ranges at most one turn, z = 0 in 2D.
    pub fn validate(&self, dim: usize, frames: usize) -> Result<(), SuggestError> {
        if self.frames.len() != frames {
            let got = self.frames.len();
            return Err(SuggestError::FrameCount { what: "the box", expected: frames, got });
        }
        for (frame, b) in self.frames.iter().enumerate() {
            b.validate(dim, frame)?;
        }
        Ok(())
    }

    /// True when every pose lies in its frame's box (and there is one pose per box).
    pub fn contains(&self, poses: &[Pose]) -> bool {
        poses.len() == self.frames.len()
            && self.frames.iter().zip(poses).all(|(b, p)| b.contains(p))
    }

    /// One configuration drawn uniformly from the boxes.
    pub fn sample(&self, dim: usize, rng: &mut impl Rng) -> Vec<Pose> {
        let mut lerp = |lo: f64, hi: f64| lo + (hi - lo) * rng.random::<f64>();
        self.frames
            .iter()
            .map(|b| {
                let p = Vector3::new(
                    lerp(b.min.x, b.max.x),
                    lerp(b.min.y, b.max.y),
                    lerp(b.min.z, b.max.z),
                );
                let yaw = lerp(b.yaw.0, b.yaw.1);
                b.pose(dim, p, yaw)
            })
            .collect()
    }

    /// The part of these bounds within `radius` times each box's extent (per axis, and of the
    /// yaw range) of `centre`. Where the centre lies beyond a box on an axis, that axis keeps
    /// the box's nearest edge, so the region never leaves the bounds.
    pub fn around(&self, centre: &[Pose], radius: f64) -> FrameBounds {
        let frames = self
            .frames
            .iter()
            .zip(centre)
            .map(|(b, c)| {
                let clip = |lo: f64, hi: f64, at: f64| {
                    let r = radius * (hi - lo);
                    let (a, z) = ((at - r).max(lo), (at + r).min(hi));
                    if a <= z { (a, z) } else { (at.clamp(lo, hi), at.clamp(lo, hi)) }
                };
                let mut out = *b;
                for k in 0..3 {
                    (out.min[k], out.max[k]) = clip(b.min[k], b.max[k], c.translation[k]);
                }
                // The centre's yaw taken into the box's turn, nearest its middle.
                let mid = 0.5 * (b.yaw.0 + b.yaw.1);
                let yaw = b.yaw_of(&c.rotation);
                let yaw =
                    mid + (yaw - mid + std::f64::consts::PI).rem_euclid(TAU) - std::f64::consts::PI;
                out.yaw = clip(b.yaw.0, b.yaw.1, yaw);
                out
            })
            .collect();
        FrameBounds { frames }
    }

    /// How far apart two configurations are: the largest difference over frames and axes
    /// (yaw included, the shorter way round), each as a share of this region's extent on that
    /// axis; axes of no extent do not count.
    pub fn separation(&self, a: &[Pose], b: &[Pose]) -> f64 {
        let mut most = 0.0f64;
        for ((bx, p), q) in self.frames.iter().zip(a).zip(b) {
            for k in 0..3 {
                let w = bx.max[k] - bx.min[k];
                if w > 0.0 {
                    most = most.max((p.translation[k] - q.translation[k]).abs() / w);
                }
            }
            let w = bx.yaw.1 - bx.yaw.0;
            if w > 0.0 {
                let d = (bx.yaw_of(&p.rotation) - bx.yaw_of(&q.rotation)).rem_euclid(TAU);
                most = most.max(d.min(TAU - d) / w);
            }
        }
        most
    }
}
