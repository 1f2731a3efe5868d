//! A hand-written CDR reader and writer for the few fixed ROS 2 types tpgp needs.
//!
//! Layout (OMG CDR as used by ROS 2): a 4-byte encapsulation header (`00 01` little endian,
//! `00 00` big endian, two option bytes), then each primitive aligned to its own size counted
//! from the end of the header. XCDR2 plain encodings (`00 06` / `00 07`) cap the alignment at
//! 4 bytes. A string is a `u32` length that includes the terminating NUL. Trailing padding
//! after the last field is accepted.

use super::{DecodeError, Decoded, RawPose, RawTransform, ZSTD_MAGIC};

/// Reads primitives from one CDR payload.
pub(crate) struct CdrReader<'a> {
    body: &'a [u8],
    pos: usize,
    little: bool,
    max_align: usize,
}

impl<'a> CdrReader<'a> {
    /// Check the encapsulation header and position the reader after it.
    pub(crate) fn new(data: &'a [u8]) -> Result<Self, DecodeError> {
        if data.len() >= 4 && data[..4] == ZSTD_MAGIC {
            return Err(DecodeError::Compressed);
        }
        let header = data.get(..4).ok_or_else(|| {
            DecodeError::new(
                "encapsulation header",
                format!("4 bytes, but the payload has only {}", data.len()),
            )
        })?;
        let (little, max_align) = match (header[0], header[1]) {
            (0, 0) => (false, 8),
            (0, 1) => (true, 8),
            (0, 6) => (false, 4),
            (0, 7) => (true, 4),
            (a, b) => {
                return Err(DecodeError::new(
                    "encapsulation header",
                    format!(
                        "a plain CDR representation (00 00, 00 01, 00 06 or 00 07), got {a:02x} {b:02x}"
                    ),
                ));
            }
        };
        Ok(Self { body: &data[4..], pos: 0, little, max_align })
    }

    fn take(&mut self, size: usize, field: &'static str) -> Result<&'a [u8], DecodeError> {
        let align = size.min(self.max_align);
        let start = self.pos.div_ceil(align) * align;
        let end = start.checked_add(size).filter(|e| *e <= self.body.len()).ok_or_else(|| {
            DecodeError::new(
                field,
                format!(
                    "{size} more bytes at offset {start}, but the payload ends at {}",
                    self.body.len()
                ),
            )
        })?;
        self.pos = end;
        Ok(&self.body[start..end])
    }

    pub(crate) fn u32(&mut self, field: &'static str) -> Result<u32, DecodeError> {
        let b = self.take(4, field)?;
        let b = [b[0], b[1], b[2], b[3]];
        Ok(if self.little { u32::from_le_bytes(b) } else { u32::from_be_bytes(b) })
    }

    pub(crate) fn i32(&mut self, field: &'static str) -> Result<i32, DecodeError> {
        Ok(self.u32(field)? as i32)
    }

    pub(crate) fn f64(&mut self, field: &'static str) -> Result<f64, DecodeError> {
        let b = self.take(8, field)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(if self.little { f64::from_le_bytes(a) } else { f64::from_be_bytes(a) })
    }

    pub(crate) fn string(&mut self, field: &'static str) -> Result<String, DecodeError> {
        let len = self.u32(field)? as usize;
        if len == 0 {
            // Some writers send an empty string as length 0 without a NUL.
            return Ok(String::new());
        }
        let bytes = self.take_unaligned(len, field)?;
        let text = bytes.strip_suffix(&[0]).ok_or_else(|| {
            DecodeError::new(field, "a NUL-terminated string (length includes the NUL)")
        })?;
        String::from_utf8(text.to_vec())
            .map_err(|_| DecodeError::new(field, "a UTF-8 string".to_string()))
    }

    fn take_unaligned(
        &mut self,
        size: usize,
        field: &'static str,
    ) -> Result<&'a [u8], DecodeError> {
        let end =
            self.pos.checked_add(size).filter(|e| *e <= self.body.len()).ok_or_else(|| {
                DecodeError::new(
                    field,
                    format!(
                        "{size} bytes at offset {}, but the payload ends at {}",
                        self.pos,
                        self.body.len()
                    ),
                )
            })?;
        let out = &self.body[self.pos..end];
        self.pos = end;
        Ok(out)
    }

    fn stamp(&mut self) -> Result<i64, DecodeError> {
        let sec = self.i32("header.stamp.sec")?;
        let nsec = self.u32("header.stamp.nanosec")?;
        Ok(i64::from(sec) * 1_000_000_000 + i64::from(nsec))
    }

    fn xyz(&mut self, names: [&'static str; 3]) -> Result<[f64; 3], DecodeError> {
        Ok([self.f64(names[0])?, self.f64(names[1])?, self.f64(names[2])?])
    }

    fn quat(&mut self, names: [&'static str; 4]) -> Result<[f64; 4], DecodeError> {
        Ok([self.f64(names[0])?, self.f64(names[1])?, self.f64(names[2])?, self.f64(names[3])?])
    }
}

/// Decode `geometry_msgs/msg/PoseStamped`.
pub(crate) fn pose_stamped(data: &[u8]) -> Result<Decoded<RawPose>, DecodeError> {
    let mut r = CdrReader::new(data)?;
    let stamp = r.stamp()?;
    let frame_id = r.string("header.frame_id")?;
    let position = r.xyz(["pose.position.x", "pose.position.y", "pose.position.z"])?;
    let orientation = r.quat([
        "pose.orientation.x",
        "pose.orientation.y",
        "pose.orientation.z",
        "pose.orientation.w",
    ])?;
    Ok(Decoded { stamp_ns: Some(stamp), value: RawPose { frame_id, position, orientation } })
}

/// Decode `tf2_msgs/msg/TFMessage`.
pub(crate) fn tf_message(data: &[u8]) -> Result<Vec<RawTransform>, DecodeError> {
    let mut r = CdrReader::new(data)?;
    let count = r.u32("transforms (sequence length)")? as usize;
    // Each transform takes at least 64 bytes; refuse counts the payload cannot hold before
    // allocating for them.
    if count > data.len() / 8 {
        return Err(DecodeError::new(
            "transforms (sequence length)",
            format!("a count that fits in {} bytes, got {count}", data.len()),
        ));
    }
    let mut out = Vec::with_capacity(count);
    for _ in 0..count {
        let stamp = r.stamp()?;
        let parent = r.string("transforms[].header.frame_id")?;
        let child = r.string("transforms[].child_frame_id")?;
        let translation = r.xyz([
            "transforms[].transform.translation.x",
            "transforms[].transform.translation.y",
            "transforms[].transform.translation.z",
        ])?;
        let rotation = r.quat([
            "transforms[].transform.rotation.x",
            "transforms[].transform.rotation.y",
            "transforms[].transform.rotation.z",
            "transforms[].transform.rotation.w",
        ])?;
        out.push(RawTransform {
            stamp_ns: Some(stamp),
            parent,
            child,
            translation,
            rotation: Some(rotation),
        });
    }
    Ok(out)
}

/// Decode `std_msgs/msg/Float64`.
pub(crate) fn float64(data: &[u8]) -> Result<f64, DecodeError> {
    CdrReader::new(data)?.f64("data")
}

/// Writes a little-endian CDR payload.
pub(crate) struct CdrWriter {
    buf: Vec<u8>,
}

impl CdrWriter {
    pub(crate) fn new() -> Self {
        Self { buf: vec![0, 1, 0, 0] }
    }

    fn align(&mut self, size: usize) {
        while (self.buf.len() - 4) % size != 0 {
            self.buf.push(0);
        }
    }

    pub(crate) fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub(crate) fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub(crate) fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub(crate) fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    pub(crate) fn stamp(&mut self, ns: i64) {
        self.i32(ns.div_euclid(1_000_000_000) as i32);
        self.u32(ns.rem_euclid(1_000_000_000) as u32);
    }

    pub(crate) fn finish(self) -> Vec<u8> {
        self.buf
    }
}

/// Encode `geometry_msgs/msg/PoseStamped`.
pub(crate) fn encode_pose_stamped(
    stamp_ns: i64,
    frame_id: &str,
    p: [f64; 3],
    q: [f64; 4],
) -> Vec<u8> {
    let mut w = CdrWriter::new();
    w.stamp(stamp_ns);
    w.string(frame_id);
    for v in p.into_iter().chain(q) {
        w.f64(v);
    }
    w.finish()
}

/// Encode `tf2_msgs/msg/TFMessage`.
pub(crate) fn encode_tf_message(stamp_ns: i64, transforms: &[RawTransform]) -> Vec<u8> {
    let mut w = CdrWriter::new();
    w.u32(transforms.len() as u32);
    for t in transforms {
        w.stamp(t.stamp_ns.unwrap_or(stamp_ns));
        w.string(&t.parent);
        w.string(&t.child);
        for v in t.translation.into_iter().chain(t.rotation.unwrap_or([0.0, 0.0, 0.0, 1.0])) {
            w.f64(v);
        }
    }
    w.finish()
}

/// Encode `std_msgs/msg/Float64`.
pub(crate) fn encode_float64(v: f64) -> Vec<u8> {
    let mut w = CdrWriter::new();
    w.f64(v);
    w.finish()
}

/// `ros2msg` definition of `geometry_msgs/msg/PoseStamped`, dependencies appended the way
/// rosbag2 writes them.
pub(crate) const POSE_STAMPED_MSG: &str = "std_msgs/Header header
geometry_msgs/Pose pose
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/Pose
geometry_msgs/Point position
geometry_msgs/Quaternion orientation
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
";

/// `ros2msg` definition of `tf2_msgs/msg/TFMessage`.
pub(crate) const TF_MESSAGE_MSG: &str = "geometry_msgs/TransformStamped[] transforms
================================================================================
MSG: geometry_msgs/TransformStamped
std_msgs/Header header
string child_frame_id
geometry_msgs/Transform transform
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/Transform
geometry_msgs/Vector3 translation
geometry_msgs/Quaternion rotation
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
";

/// `ros2msg` definition of `std_msgs/msg/Float64`.
pub(crate) const FLOAT64_MSG: &str = "float64 data\n";

#[cfg(test)]
mod tests {
    use super::*;

    /// A PoseStamped laid out by hand from the CDR rules, independent of the writer.
    fn hand_pose_stamped(big: bool) -> Vec<u8> {
        let mut v: Vec<u8> = vec![0, if big { 0 } else { 1 }, 0, 0];
        let u32b = |x: u32| if big { x.to_be_bytes() } else { x.to_le_bytes() };
        let f64b = |x: f64| if big { x.to_be_bytes() } else { x.to_le_bytes() };
        v.extend(u32b(7)); // sec
        v.extend(u32b(500)); // nanosec
        v.extend(u32b(6)); // "world\0"
        v.extend(b"world\0"); // offset now 8 + 4 + 6 = 18
        v.extend([0u8; 6]); // pad to 24
        for x in [1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0] {
            v.extend(f64b(x));
        }
        v
    }

    #[test]
    fn reads_hand_laid_pose_stamped_both_endians() {
        for big in [false, true] {
            let d = pose_stamped(&hand_pose_stamped(big)).unwrap();
            assert_eq!(d.stamp_ns, Some(7_000_000_500));
            assert_eq!(d.value.frame_id, "world");
            assert_eq!(d.value.position, [1.0, 2.0, 3.0]);
            assert_eq!(d.value.orientation, [0.0, 0.0, 0.0, 1.0]);
        }
    }

    #[test]
    fn writer_matches_hand_layout_and_accepts_padding() {
        let mut ours =
            encode_pose_stamped(7_000_000_500, "world", [1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 1.0]);
        assert_eq!(ours, hand_pose_stamped(false));
        ours.extend([0, 0, 0]);
        assert!(pose_stamped(&ours).is_ok());
    }

    #[test]
    fn tf_round_trip() {
        let t = vec![
            RawTransform {
                stamp_ns: Some(5),
                parent: "world".into(),
                child: "a".into(),
                translation: [1.0, 2.0, 3.0],
                rotation: Some([0.0, 0.0, 0.6, 0.8]),
            },
            RawTransform {
                stamp_ns: Some(-1_500_000_000),
                parent: "a".into(),
                child: "bb".into(),
                translation: [4.0, 5.0, 6.0],
                rotation: Some([0.0, 0.0, 0.0, 1.0]),
            },
        ];
        let back = tf_message(&encode_tf_message(0, &t)).unwrap();
        assert_eq!(back, t);
        assert_eq!(float64(&encode_float64(0.25)).unwrap(), 0.25);
    }

    #[test]
    fn hostile_payloads_error_not_panic() {
        let good = encode_tf_message(0, &[]);
        assert!(tf_message(&good).unwrap().is_empty());
        assert!(matches!(
            pose_stamped(&[0x28, 0xb5, 0x2f, 0xfd, 1, 2, 3]),
            Err(DecodeError::Compressed)
        ));
        let full = hand_pose_stamped(false);
        for cut in 0..full.len() {
            assert!(pose_stamped(&full[..cut]).is_err(), "cut at {cut}");
        }
        // Huge sequence count and huge string length.
        let mut w = CdrWriter::new();
        w.u32(u32::MAX);
        assert!(tf_message(&w.finish()).is_err());
        let mut w = CdrWriter::new();
        w.stamp(0);
        w.u32(u32::MAX);
        assert!(pose_stamped(&w.finish()).is_err());
        assert!(pose_stamped(&[1, 1, 0, 0, 0, 0, 0, 0]).is_err());
    }
}
