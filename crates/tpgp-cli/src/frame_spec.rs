//! Parsing of `--frame NAME=x,y[,yaw]` / `NAME=x,y,z,qx,qy,qz,qw` and `--start x,y[,z]`.
//!
//! Plain functions with their own error type so they can be tested and fuzzed on their own.

use std::fmt;

use nalgebra::Vector3;
use tpgp_core::Pose;

/// A task frame given on the command line.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameSpec {
    /// Frame name (as in the model).
    pub name: String,
    /// Its pose in the world.
    pub pose: Pose,
    /// True when given as `x,y[,yaw]` (planar).
    pub planar: bool,
}

/// Why a `--frame` or `--start` value was rejected.
#[derive(Debug, Clone, PartialEq)]
pub struct SpecError(String);

impl fmt::Display for SpecError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for SpecError {}

fn numbers(text: &str, what: &str) -> Result<Vec<f64>, SpecError> {
    text.split(',')
        .enumerate()
        .map(|(i, part)| {
            let part = part.trim();
            let v: f64 = part.parse().map_err(|_| {
                SpecError(format!("{what}: value {} is '{part}', expected a number", i + 1))
            })?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(SpecError(format!("{what}: value {} is {v}, expected a finite number", i + 1)))
            }
        })
        .collect()
}

/// Parse `NAME=x,y[,yaw]` or `NAME=x,y,z,qx,qy,qz,qw` (yaw in radians, quaternion normalised).
pub fn parse_frame(text: &str) -> Result<FrameSpec, SpecError> {
    let (name, values) = text.split_once('=').ok_or_else(|| {
        SpecError(format!(
            "'{text}': expected NAME=x,y[,yaw] or NAME=x,y,z,qx,qy,qz,qw (no '=' found)"
        ))
    })?;
    let name = name.trim();
    if name.is_empty() {
        return Err(SpecError(format!("'{text}': the frame name before '=' is empty")));
    }
    let what = format!("frame '{name}'");
    let v = numbers(values, &what)?;
    let (pose, planar) = match v.as_slice() {
        [x, y] => (Pose::planar(*x, *y, 0.0), true),
        [x, y, yaw] => (Pose::planar(*x, *y, *yaw), true),
        [x, y, z, qx, qy, qz, qw] => (Pose::spatial([*x, *y, *z], [*qx, *qy, *qz, *qw]), false),
        _ => {
            return Err(SpecError(format!(
                "{what}: {} values given; expected 2 or 3 (x,y[,yaw]) or 7 (x,y,z,qx,qy,qz,qw)",
                v.len()
            )));
        }
    };
    let pose = pose.map_err(|e| SpecError(format!("{what}: {e}")))?;
    Ok(FrameSpec { name: name.to_string(), pose, planar })
}

/// A start position given on the command line, with how many values it had (a 2D model
/// takes x,y and a 3D one x,y,z; that check needs the model, after parsing).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StartSpec {
    /// The position (z = 0 when two values were given).
    pub position: Vector3<f64>,
    /// 2 or 3.
    pub values: usize,
}

impl StartSpec {
    /// The position, when its number of values is the model's dimension.
    pub fn for_dim(&self, dim: usize) -> Result<Vector3<f64>, SpecError> {
        if self.values == dim {
            Ok(self.position)
        } else {
            let want = if dim == 2 { "x,y" } else { "x,y,z" };
            Err(SpecError(format!(
                "--start has {} values but the model is {dim}D; give {want}",
                self.values
            )))
        }
    }
}

/// Parse a start position `x,y` or `x,y,z`.
pub fn parse_start(text: &str) -> Result<StartSpec, SpecError> {
    let v = numbers(text, "start")?;
    let position = match v.as_slice() {
        [x, y] => Vector3::new(*x, *y, 0.0),
        [x, y, z] => Vector3::new(*x, *y, *z),
        _ => {
            return Err(SpecError(format!(
                "start: {} values given; expected x,y or x,y,z",
                v.len()
            )));
        }
    };
    Ok(StartSpec { position, values: v.len() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_rejects() {
        let f = parse_frame("cup=1, 2.5,0.5").unwrap();
        assert_eq!(f.name, "cup");
        assert!(f.planar);
        assert!((f.pose.yaw() - 0.5).abs() < 1e-12);
        assert_eq!(f.pose.translation, Vector3::new(1.0, 2.5, 0.0));
        let s = parse_frame("bin=0,0,1,0,0,0,2").unwrap();
        assert!(!s.planar);
        assert!((s.pose.rotation.quaternion().w - 1.0).abs() < 1e-12);
        for bad in [
            "cup",
            "=1,2",
            "cup=1",
            "cup=1,2,3,4",
            "cup=a,2",
            "cup=1,nan",
            "cup=1,2,3,0,0,0,0",
            "cup=",
            "cup=1,,2",
        ] {
            let e = parse_frame(bad).unwrap_err();
            assert!(!e.to_string().is_empty(), "{bad}");
        }
        assert!(parse_frame("cup=1,inf").unwrap_err().to_string().contains("finite"));
        assert!(parse_frame("cup=0,0,0,0,0,0,0").unwrap_err().to_string().contains("quaternion"));
        let planar = parse_start("1,2").unwrap();
        assert_eq!(planar.for_dim(2).unwrap(), Vector3::new(1.0, 2.0, 0.0));
        assert!(planar.for_dim(3).unwrap_err().to_string().contains("--start has 2 values"));
        let spatial = parse_start("1,2,3").unwrap();
        assert_eq!(spatial.for_dim(3).unwrap(), Vector3::new(1.0, 2.0, 3.0));
        // z = 0 does not make three values a planar start.
        let e = parse_start("0,0,0").unwrap().for_dim(2).unwrap_err().to_string();
        assert!(e.contains("--start has 3 values but the model is 2D"), "{e}");
        assert!(parse_start("1").is_err());
        assert!(parse_start("1,x").is_err());
    }
}
