//! Poses of task frames, and moving points and displacements between the world and a frame.
//!
//! Everything is stored in 3D: a planar (2D) pose is a translation with `z = 0` and a rotation
//! about `z`, so one code path serves both. A point goes into frame `m` as `R^T (p - t)`; a
//! displacement only as `R^T d` (displacements do not translate). Eq. 17 of the paper omits the
//! rotation back to the world; every caller here uses [`Pose::vector_to_world`] for it.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Error for a pose that cannot describe a rigid frame.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseError {
    /// A component was NaN or infinite.
    #[error("pose has a non-finite {what}: {value}")]
    NonFinite {
        /// Which component ("x", "qw", ...).
        what: &'static str,
        /// The offending value.
        value: f64,
    },
    /// The quaternion has (near) zero norm, so it describes no rotation.
    #[error("quaternion ({qx}, {qy}, {qz}, {qw}) has norm {norm:.3e}; expected a unit quaternion")]
    ZeroQuaternion {
        /// x component.
        qx: f64,
        /// y component.
        qy: f64,
        /// z component.
        qz: f64,
        /// w component.
        qw: f64,
        /// Its norm.
        norm: f64,
    },
    /// The slice given had the wrong number of values.
    #[error("a pose needs {expected} values ({layout}), got {got}")]
    WrongLength {
        /// Expected number of values.
        expected: usize,
        /// What the values mean.
        layout: &'static str,
        /// Number received.
        got: usize,
    },
}

/// A rigid transform from a task frame to the world frame (SE(2) embedded in SE(3), or SE(3)).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Origin of the frame in world coordinates.
    pub translation: Vector3<f64>,
    /// Orientation of the frame's axes in world coordinates.
    pub rotation: UnitQuaternion<f64>,
}

fn check_finite(what: &'static str, value: f64) -> Result<f64, PoseError> {
    if value.is_finite() { Ok(value) } else { Err(PoseError::NonFinite { what, value }) }
}

impl Pose {
    /// The identity pose (frame coincides with the world).
    pub fn identity() -> Self {
        Self { translation: Vector3::zeros(), rotation: UnitQuaternion::identity() }
    }

    /// A planar pose: origin `(x, y)` and heading `yaw` (radians, about +z).
    pub fn planar(x: f64, y: f64, yaw: f64) -> Result<Self, PoseError> {
        let x = check_finite("x", x)?;
        let y = check_finite("y", y)?;
        let yaw = check_finite("yaw", yaw)?;
        Ok(Self {
            translation: Vector3::new(x, y, 0.0),
            rotation: UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        })
    }

    /// A spatial pose from a translation and a quaternion `(qx, qy, qz, qw)`, which is normalised.
    ///
    /// A quaternion of (near) zero norm is rejected: it names no rotation.
    pub fn spatial(t: [f64; 3], q: [f64; 4]) -> Result<Self, PoseError> {
        let names = ["x", "y", "z"];
        for (v, n) in t.iter().zip(names) {
            check_finite(n, *v)?;
        }
        for (v, n) in q.iter().zip(["qx", "qy", "qz", "qw"]) {
            check_finite(n, *v)?;
        }
        let [qx, qy, qz, qw] = q;
        let norm = (qx * qx + qy * qy + qz * qz + qw * qw).sqrt();
        if norm < 1e-9 {
            return Err(PoseError::ZeroQuaternion { qx, qy, qz, qw, norm });
        }
        let quat = nalgebra::Quaternion::new(qw, qx, qy, qz);
        Ok(Self {
            translation: Vector3::new(t[0], t[1], t[2]),
            rotation: UnitQuaternion::from_quaternion(quat),
        })
    }

    /// Parse the flat layout used by the CLI and Python: `[x, y, yaw]` when `dim == 2`,
    /// `[x, y, z, qx, qy, qz, qw]` when `dim == 3`.
    pub fn from_slice(dim: usize, v: &[f64]) -> Result<Self, PoseError> {
        match (dim, v.len()) {
            (2, 3) => Self::planar(v[0], v[1], v[2]),
            (3, 7) => Self::spatial([v[0], v[1], v[2]], [v[3], v[4], v[5], v[6]]),
            (2, got) => Err(PoseError::WrongLength { expected: 3, layout: "x, y, yaw", got }),
            (_, got) => {
                Err(PoseError::WrongLength { expected: 7, layout: "x, y, z, qx, qy, qz, qw", got })
            }
        }
    }

    /// The flat layout of [`Pose::from_slice`].
    pub fn to_vec(&self, dim: usize) -> Vec<f64> {
        let t = self.translation;
        if dim == 2 {
            vec![t.x, t.y, self.yaw()]
        } else {
            let q = self.rotation.quaternion();
            vec![t.x, t.y, t.z, q.i, q.j, q.k, q.w]
        }
    }

    /// Heading about +z (meaningful for planar poses).
    pub fn yaw(&self) -> f64 {
        self.rotation.euler_angles().2
    }

    /// True when the rotation only turns about z (so the pose is planar up to `tol`).
    pub fn is_planar(&self, tol: f64) -> bool {
        let z = self.rotation * Vector3::z();
        self.translation.z.abs() <= tol && (z - Vector3::z()).norm() <= tol
    }

    /// Rotation matrix `R` (frame axes in world coordinates).
    pub fn rotation_matrix(&self) -> Matrix3<f64> {
        self.rotation.to_rotation_matrix().into_inner()
    }

    /// World point -> frame coordinates: `R^T (p - t)`.
    pub fn point_to_local(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.inverse_transform_vector(&(p - self.translation))
    }

    /// Frame point -> world coordinates: `R p + t`.
    pub fn point_to_world(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.transform_vector(p) + self.translation
    }

    /// World displacement -> frame coordinates: `R^T d` (no translation).
    pub fn vector_to_local(&self, d: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.inverse_transform_vector(d)
    }

    /// Frame displacement -> world coordinates: `R d` (no translation).
    pub fn vector_to_world(&self, d: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.transform_vector(d)
    }

    /// `self * other`: the pose of `other`'s frame in `self`'s parent frame.
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose {
            translation: self.point_to_world(&other.translation),
            rotation: self.rotation * other.rotation,
        }
    }

    /// The inverse transform (world -> frame as a pose).
    pub fn inverse(&self) -> Pose {
        let rotation = self.rotation.inverse();
        Pose { translation: -(rotation * self.translation), rotation }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn planar_round_trip() {
        let pose = Pose::planar(1.5, -2.0, 0.7).unwrap();
        let p = Vector3::new(3.0, 4.0, 0.0);
        let local = pose.point_to_local(&p);
        assert!((pose.point_to_world(&local) - p).norm() < 1e-12);
        assert!(local.z.abs() < 1e-15);
        // Closed form: R(-yaw) (p - t).
        let (s, c) = 0.7f64.sin_cos();
        let d = p - pose.translation;
        let expect = Vector3::new(c * d.x + s * d.y, -s * d.x + c * d.y, 0.0);
        assert!((local - expect).norm() < 1e-12);
        assert!((pose.yaw() - 0.7).abs() < 1e-12);
    }

    #[test]
    fn displacements_rotate_only() {
        let pose = Pose::planar(100.0, -50.0, 1.2).unwrap();
        let d = Vector3::new(1.0, 0.0, 0.0);
        let local = pose.vector_to_local(&d);
        assert!((local.norm() - 1.0).abs() < 1e-12);
        assert!((pose.vector_to_world(&local) - d).norm() < 1e-12);
        // A displacement is the difference of two points, in either frame.
        let a = Vector3::new(2.0, 3.0, 0.0);
        let b = a + d;
        let diff = pose.point_to_local(&b) - pose.point_to_local(&a);
        assert!((diff - local).norm() < 1e-12);
    }

    #[test]
    fn spatial_round_trip_and_compose() {
        let pose = Pose::spatial([0.3, -0.2, 0.5], [0.1, 0.2, 0.3, 0.9]).unwrap();
        let p = Vector3::new(0.7, 0.1, -0.4);
        assert!((pose.point_to_world(&pose.point_to_local(&p)) - p).norm() < 1e-12);
        let inv = pose.inverse();
        assert!((inv.point_to_world(&p) - pose.point_to_local(&p)).norm() < 1e-12);
        let id = pose.compose(&inv);
        assert!(id.translation.norm() < 1e-12);
        assert!(id.rotation.angle() < 1e-9);
        let flat = pose.to_vec(3);
        let back = Pose::from_slice(3, &flat).unwrap();
        assert!((back.point_to_world(&p) - pose.point_to_world(&p)).norm() < 1e-12);
    }

    #[test]
    fn rejects_bad_poses() {
        assert!(matches!(Pose::spatial([0.0; 3], [0.0; 4]), Err(PoseError::ZeroQuaternion { .. })));
        assert!(matches!(Pose::planar(f64::NAN, 0.0, 0.0), Err(PoseError::NonFinite { .. })));
        assert!(matches!(Pose::from_slice(2, &[1.0, 2.0]), Err(PoseError::WrongLength { .. })));
    }
}
