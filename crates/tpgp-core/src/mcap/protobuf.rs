//! A minimal protobuf decoder for the foxglove messages tpgp reads.
//!
//! Field numbers follow the foxglove SDK schemas: `Timestamp {1 seconds, 2 nanos}`,
//! `Vector3 {1 x, 2 y, 3 z}`, `Quaternion {1 x, 2 y, 3 z, 4 w}`, `Pose {1 position,
//! 2 orientation}`, `PoseInFrame {1 timestamp, 2 frame_id, 3 pose}`, `FrameTransform
//! {1 timestamp, 2 parent_frame_id, 3 child_frame_id, 4 translation, 5 rotation}`,
//! `FrameTransforms {1 transforms}`. Unknown fields are skipped, as protobuf requires.

use super::{DecodeError, Decoded, RawPose, RawTransform};

enum Value<'a> {
    Varint(u64),
    Fixed64([u8; 8]),
    Bytes(&'a [u8]),
    Fixed32,
}

struct Fields<'a> {
    buf: &'a [u8],
    pos: usize,
}

fn varint(buf: &[u8], pos: &mut usize) -> Result<u64, DecodeError> {
    let mut out = 0u64;
    for shift in (0..64).step_by(7) {
        let byte = *buf.get(*pos).ok_or_else(|| {
            DecodeError::new("varint", "more bytes; the message ends inside a varint")
        })?;
        *pos += 1;
        out |= u64::from(byte & 0x7f) << shift;
        if byte & 0x80 == 0 {
            return Ok(out);
        }
    }
    Err(DecodeError::new("varint", "at most 10 bytes"))
}

impl<'a> Iterator for Fields<'a> {
    type Item = Result<(u64, Value<'a>), DecodeError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.pos >= self.buf.len() {
            return None;
        }
        Some(self.field())
    }
}

impl<'a> Fields<'a> {
    fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0 }
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        let end = self.pos.checked_add(n).filter(|e| *e <= self.buf.len()).ok_or_else(|| {
            DecodeError::new(
                "field",
                format!(
                    "{n} bytes at offset {}, but the message ends at {}",
                    self.pos,
                    self.buf.len()
                ),
            )
        })?;
        let out = &self.buf[self.pos..end];
        self.pos = end;
        Ok(out)
    }

    fn field(&mut self) -> Result<(u64, Value<'a>), DecodeError> {
        let key = varint(self.buf, &mut self.pos)?;
        let number = key >> 3;
        let value = match key & 7 {
            0 => Value::Varint(varint(self.buf, &mut self.pos)?),
            1 => {
                let mut a = [0u8; 8];
                a.copy_from_slice(self.take(8)?);
                Value::Fixed64(a)
            }
            2 => {
                let len = usize::try_from(varint(self.buf, &mut self.pos)?).unwrap_or(usize::MAX);
                Value::Bytes(self.take(len)?)
            }
            5 => {
                self.take(4)?;
                Value::Fixed32
            }
            w => {
                return Err(DecodeError::new(
                    "wire type",
                    format!("0, 1, 2 or 5 (proto3 without groups), got {w} for field {number}"),
                ));
            }
        };
        Ok((number, value))
    }
}

fn double(v: &Value<'_>, field: &'static str) -> Result<f64, DecodeError> {
    match v {
        Value::Fixed64(a) => Ok(f64::from_le_bytes(*a)),
        _ => Err(DecodeError::new(field, "a double (wire type 1)")),
    }
}

fn bytes<'a>(v: &Value<'a>, field: &'static str) -> Result<&'a [u8], DecodeError> {
    match v {
        Value::Bytes(b) => Ok(b),
        _ => Err(DecodeError::new(field, "a length-delimited field (wire type 2)")),
    }
}

fn string(v: &Value<'_>, field: &'static str) -> Result<String, DecodeError> {
    String::from_utf8(bytes(v, field)?.to_vec()).map_err(|_| DecodeError::new(field, "UTF-8 text"))
}

fn timestamp(buf: &[u8]) -> Result<i64, DecodeError> {
    let (mut sec, mut nanos) = (0i64, 0i64);
    for f in Fields::new(buf) {
        match f? {
            (1, Value::Varint(v)) => sec = v as i64,
            (2, Value::Varint(v)) => nanos = i64::from(v as i32),
            (1 | 2, _) => return Err(DecodeError::new("timestamp", "varint seconds and nanos")),
            _ => {}
        }
    }
    Ok(sec.saturating_mul(1_000_000_000).saturating_add(nanos))
}

fn vector3(buf: &[u8], names: [&'static str; 3]) -> Result<[f64; 3], DecodeError> {
    let mut out = [0.0; 3];
    for f in Fields::new(buf) {
        let (n, v) = f?;
        if (1..=3).contains(&n) {
            out[n as usize - 1] = double(&v, names[n as usize - 1])?;
        }
    }
    Ok(out)
}

fn quaternion(buf: &[u8], names: [&'static str; 4]) -> Result<[f64; 4], DecodeError> {
    let mut out = [0.0; 4];
    for f in Fields::new(buf) {
        let (n, v) = f?;
        if (1..=4).contains(&n) {
            out[n as usize - 1] = double(&v, names[n as usize - 1])?;
        }
    }
    Ok(out)
}

/// Decode `foxglove.PoseInFrame`.
pub(crate) fn pose_in_frame(data: &[u8]) -> Result<Decoded<RawPose>, DecodeError> {
    let mut stamp = None;
    let mut frame_id = String::new();
    let mut position = [0.0; 3];
    // An absent orientation message means "no rotation"; a present one is taken as written.
    let mut orientation = [0.0, 0.0, 0.0, 1.0];
    for f in Fields::new(data) {
        match f? {
            (1, v) => stamp = Some(timestamp(bytes(&v, "timestamp")?)?),
            (2, v) => frame_id = string(&v, "frame_id")?,
            (3, v) => {
                for g in Fields::new(bytes(&v, "pose")?) {
                    match g? {
                        (1, w) => {
                            position = vector3(
                                bytes(&w, "pose.position")?,
                                ["pose.position.x", "pose.position.y", "pose.position.z"],
                            )?
                        }
                        (2, w) => {
                            orientation = quaternion(
                                bytes(&w, "pose.orientation")?,
                                [
                                    "pose.orientation.x",
                                    "pose.orientation.y",
                                    "pose.orientation.z",
                                    "pose.orientation.w",
                                ],
                            )?
                        }
                        _ => {}
                    }
                }
            }
            _ => {}
        }
    }
    Ok(Decoded { stamp_ns: stamp, value: RawPose { frame_id, position, orientation } })
}

/// Decode `foxglove.FrameTransform`.
pub(crate) fn frame_transform(data: &[u8]) -> Result<RawTransform, DecodeError> {
    let mut t = RawTransform {
        stamp_ns: None,
        parent: String::new(),
        child: String::new(),
        translation: [0.0; 3],
        rotation: None,
    };
    for f in Fields::new(data) {
        match f? {
            (1, v) => t.stamp_ns = Some(timestamp(bytes(&v, "timestamp")?)?),
            (2, v) => t.parent = string(&v, "parent_frame_id")?,
            (3, v) => t.child = string(&v, "child_frame_id")?,
            (4, v) => {
                t.translation = vector3(
                    bytes(&v, "translation")?,
                    ["translation.x", "translation.y", "translation.z"],
                )?
            }
            (5, v) => {
                t.rotation = Some(quaternion(
                    bytes(&v, "rotation")?,
                    ["rotation.x", "rotation.y", "rotation.z", "rotation.w"],
                )?)
            }
            _ => {}
        }
    }
    Ok(t)
}

/// Decode `foxglove.FrameTransforms`.
pub(crate) fn frame_transforms(data: &[u8], max: usize) -> Result<Vec<RawTransform>, DecodeError> {
    let mut out = Vec::new();
    for f in Fields::new(data) {
        if let (1, v) = f? {
            // An empty transform takes two bytes: a small payload can hold millions.
            if out.len() >= max {
                return Err(DecodeError::Limit { limit: max });
            }
            out.push(frame_transform(bytes(&v, "transforms")?)?);
        }
    }
    Ok(out)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A tiny protobuf encoder for tests only.
    pub(crate) fn key(n: u64, wire: u64, out: &mut Vec<u8>) {
        put_varint((n << 3) | wire, out);
    }
    pub(crate) fn put_varint(mut v: u64, out: &mut Vec<u8>) {
        while v >= 0x80 {
            out.push((v as u8) | 0x80);
            v >>= 7;
        }
        out.push(v as u8);
    }
    pub(crate) fn msg(n: u64, body: &[u8], out: &mut Vec<u8>) {
        key(n, 2, out);
        put_varint(body.len() as u64, out);
        out.extend_from_slice(body);
    }
    pub(crate) fn dbl(n: u64, v: f64, out: &mut Vec<u8>) {
        key(n, 1, out);
        out.extend_from_slice(&v.to_le_bytes());
    }
    pub(crate) fn stamp(ns: i64) -> Vec<u8> {
        let mut t = Vec::new();
        key(1, 0, &mut t);
        put_varint((ns / 1_000_000_000) as u64, &mut t);
        key(2, 0, &mut t);
        put_varint((ns % 1_000_000_000) as u64, &mut t);
        t
    }
    pub(crate) fn vec3(v: [f64; 3]) -> Vec<u8> {
        let mut b = Vec::new();
        for (i, x) in v.iter().enumerate() {
            if *x != 0.0 {
                dbl(i as u64 + 1, *x, &mut b);
            }
        }
        b
    }
    pub(crate) fn quat(v: [f64; 4]) -> Vec<u8> {
        let mut b = Vec::new();
        for (i, x) in v.iter().enumerate() {
            if *x != 0.0 {
                dbl(i as u64 + 1, *x, &mut b);
            }
        }
        b
    }
    pub(crate) fn encode_pose_in_frame(ns: i64, frame: &str, p: [f64; 3], q: [f64; 4]) -> Vec<u8> {
        let mut pose = Vec::new();
        msg(1, &vec3(p), &mut pose);
        msg(2, &quat(q), &mut pose);
        let mut out = Vec::new();
        msg(1, &stamp(ns), &mut out);
        msg(2, frame.as_bytes(), &mut out);
        // An unknown field must be skipped.
        key(9, 0, &mut out);
        put_varint(12345, &mut out);
        msg(3, &pose, &mut out);
        out
    }
    pub(crate) fn encode_frame_transform(
        parent: &str,
        child: &str,
        t: [f64; 3],
        q: [f64; 4],
    ) -> Vec<u8> {
        let mut out = Vec::new();
        msg(1, &stamp(0), &mut out);
        msg(2, parent.as_bytes(), &mut out);
        msg(3, child.as_bytes(), &mut out);
        msg(4, &vec3(t), &mut out);
        msg(5, &quat(q), &mut out);
        out
    }

    #[test]
    fn decodes_pose_in_frame() {
        let b = encode_pose_in_frame(3_000_000_007, "map", [1.0, 0.0, -2.5], [0.0, 0.0, 0.6, 0.8]);
        let d = pose_in_frame(&b).unwrap();
        assert_eq!(d.stamp_ns, Some(3_000_000_007));
        assert_eq!(d.value.frame_id, "map");
        assert_eq!(d.value.position, [1.0, 0.0, -2.5]);
        assert_eq!(d.value.orientation, [0.0, 0.0, 0.6, 0.8]);
        for cut in 0..b.len() - 1 {
            // Every strict prefix either decodes to something or errors; never panics.
            let _ = pose_in_frame(&b[..cut]);
        }
        assert!(pose_in_frame(&[0x0b]).is_err()); // wire type 3 (group)
        assert!(pose_in_frame(&[0x1a, 0xff, 0xff, 0xff, 0xff, 0x0f]).is_err());
    }

    #[test]
    fn decodes_frame_transforms() {
        let a = encode_frame_transform("world", "a", [1.0, 2.0, 0.0], [0.0, 0.0, 0.0, 1.0]);
        let b = encode_frame_transform("a", "b", [0.0, 1.0, 0.0], [0.0, 0.0, 1.0, 0.0]);
        let mut all = Vec::new();
        msg(1, &a, &mut all);
        msg(1, &b, &mut all);
        let t = frame_transforms(&all, 1000).unwrap();
        assert_eq!(t.len(), 2);
        assert_eq!(t[1].parent, "a");
        assert_eq!(t[1].child, "b");
        assert_eq!(t[1].rotation, Some([0.0, 0.0, 1.0, 0.0]));
        assert_eq!(frame_transform(&a).unwrap().translation, [1.0, 2.0, 0.0]);
    }
}
