//! CDR, the wire format of ROS 2 messages: one decoder driven by the message definition
//! ([`MsgDef`]) that reads any type into a [`Value`] tree, and a writer for the few types
//! tpgp writes.
//!
//! Layout (OMG CDR as used by ROS 2): a 4-byte encapsulation header (`00 01` little endian,
//! `00 00` big endian, two option bytes), then each primitive aligned to its own size counted
//! from the end of the header. XCDR2 plain encodings (`00 06` / `00 07`) cap the alignment at
//! 4 bytes. A string is a `u32` length that includes the terminating NUL; a sequence a `u32`
//! count, then its elements; a fixed array its elements. Trailing padding after the last field
//! is accepted.

use super::msgdef::{MsgDef, Prim, Shape, Ty};
pub(crate) use super::ros::{FLOAT64_MSG, POSE_STAMPED_MSG, TF_MESSAGE_MSG};
use super::{DecodeError, RawTransform, ZSTD_MAGIC};

/// A decoded value.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Value {
    Bool(bool),
    Int(i64),
    UInt(u64),
    Float(f64),
    Str(String),
    /// A fixed array or a sequence.
    List(Vec<Value>),
    /// A nested message: its fields in definition order.
    Msg(Vec<Value>),
}

impl Value {
    /// The value at a path of field indices.
    pub(crate) fn at(&self, path: &[usize]) -> Option<&Value> {
        let mut v = self;
        for k in path {
            match v {
                Value::Msg(fields) => v = fields.get(*k)?,
                _ => return None,
            }
        }
        Some(v)
    }

    /// A number as `f64` (integers converted).
    pub(crate) fn as_f64(&self) -> Option<f64> {
        match *self {
            Value::Float(x) => Some(x),
            Value::Int(i) => Some(i as f64),
            Value::UInt(u) => Some(u as f64),
            Value::Bool(b) => Some(if b { 1.0 } else { 0.0 }),
            _ => None,
        }
    }

    /// An integer as `i64`.
    pub(crate) fn as_i64(&self) -> Option<i64> {
        match *self {
            Value::Int(i) => Some(i),
            Value::UInt(u) => i64::try_from(u).ok(),
            _ => None,
        }
    }
}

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

    fn remaining(&self) -> usize {
        self.body.len().saturating_sub(self.pos)
    }

    /// `size` bytes aligned to `size` (capped by the encoding's largest alignment).
    fn take(&mut self, size: usize) -> Result<&'a [u8], String> {
        let align = size.clamp(1, self.max_align);
        let start = self.pos.div_ceil(align) * align;
        self.take_at(start, size)
    }

    fn take_at(&mut self, start: usize, size: usize) -> Result<&'a [u8], String> {
        let end = start.checked_add(size).filter(|e| *e <= self.body.len()).ok_or_else(|| {
            format!(
                "{size} more bytes at offset {start}, but the payload ends at {}",
                self.body.len()
            )
        })?;
        self.pos = end;
        Ok(&self.body[start..end])
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], String> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        if !self.little {
            a.reverse();
        }
        Ok(a)
    }

    fn u32(&mut self) -> Result<u32, String> {
        self.array().map(u32::from_le_bytes)
    }

    fn string(&mut self) -> Result<String, String> {
        let len = self.u32()? as usize;
        if len == 0 {
            // Some writers send an empty string as length 0 without a NUL.
            return Ok(String::new());
        }
        let bytes = self.take_at(self.pos, len)?;
        let text = bytes
            .strip_suffix(&[0])
            .ok_or_else(|| "a NUL-terminated string (length includes the NUL)".to_string())?;
        String::from_utf8(text.to_vec()).map_err(|_| "a UTF-8 string".to_string())
    }

    fn prim(&mut self, p: Prim) -> Result<Value, String> {
        Ok(match p {
            Prim::Bool => Value::Bool(self.take(1)?[0] != 0),
            Prim::I8 => Value::Int(i64::from(self.take(1)?[0] as i8)),
            Prim::U8 => Value::UInt(u64::from(self.take(1)?[0])),
            Prim::I16 => Value::Int(i64::from(i16::from_le_bytes(self.array()?))),
            Prim::U16 => Value::UInt(u64::from(u16::from_le_bytes(self.array()?))),
            Prim::I32 => Value::Int(i64::from(i32::from_le_bytes(self.array()?))),
            Prim::U32 => Value::UInt(u64::from(u32::from_le_bytes(self.array()?))),
            Prim::I64 => Value::Int(i64::from_le_bytes(self.array()?)),
            Prim::U64 => Value::UInt(u64::from_le_bytes(self.array()?)),
            Prim::F32 => Value::Float(f64::from(f32::from_le_bytes(self.array()?))),
            Prim::F64 => Value::Float(f64::from_le_bytes(self.array()?)),
            Prim::String => Value::Str(self.string()?),
            Prim::WString => {
                return Err("a type tpgp reads (wstring fields are not supported)".to_string());
            }
        })
    }
}

/// What one message may decode to: a count of values, so that a small payload that claims
/// millions of entries fails instead of filling memory.
pub(crate) struct Budget {
    pub(crate) entries_left: usize,
    pub(crate) limit: usize,
}

impl Budget {
    pub(crate) fn new(limit: usize) -> Self {
        Self { entries_left: limit, limit }
    }

    fn spend(&mut self, n: usize) -> Result<(), DecodeError> {
        if n > self.entries_left {
            return Err(DecodeError::Limit { limit: self.limit });
        }
        self.entries_left -= n;
        Ok(())
    }
}

/// Decode one payload as the top-level type of `def`.
pub(crate) fn decode(def: &MsgDef, data: &[u8], budget: &mut Budget) -> Result<Value, DecodeError> {
    let mut r = CdrReader::new(data)?;
    decode_msg(def, 0, &mut r, budget)
}

fn decode_msg(
    def: &MsgDef,
    ty: usize,
    r: &mut CdrReader<'_>,
    budget: &mut Budget,
) -> Result<Value, DecodeError> {
    let t = &def.types[ty];
    budget.spend(1)?;
    let mut fields = Vec::with_capacity(t.fields.len());
    for f in &t.fields {
        let within = |e: DecodeError| e.within(&f.name);
        let v = match f.shape {
            Shape::One => decode_one(def, f.ty, r, budget).map_err(within)?,
            Shape::Fixed(n) => decode_list(def, f.ty, n, r, budget).map_err(within)?,
            Shape::Sequence => {
                let n =
                    r.u32().map_err(|e| DecodeError::new("(sequence length)", e)).map_err(within)?
                        as usize;
                // Every element takes at least its smallest encoding: a count the rest of the
                // payload cannot hold is refused before anything is allocated for it.
                let min = match f.ty {
                    Ty::Prim(p) => p.size(),
                    Ty::Msg(j) => def.types[j].min_size,
                }
                .max(1);
                if n.saturating_mul(min) > r.remaining() {
                    return Err(within(DecodeError::new(
                        "(sequence length)",
                        format!(
                            "a count that fits in the {} bytes left, got {n} elements of at least {min} bytes",
                            r.remaining()
                        ),
                    )));
                }
                decode_list(def, f.ty, n, r, budget).map_err(within)?
            }
        };
        fields.push(v);
    }
    Ok(Value::Msg(fields))
}

fn decode_one(
    def: &MsgDef,
    ty: Ty,
    r: &mut CdrReader<'_>,
    budget: &mut Budget,
) -> Result<Value, DecodeError> {
    match ty {
        Ty::Prim(p) => {
            budget.spend(1)?;
            r.prim(p).map_err(|e| DecodeError::new("", e))
        }
        Ty::Msg(j) => decode_msg(def, j, r, budget),
    }
}

fn decode_list(
    def: &MsgDef,
    ty: Ty,
    n: usize,
    r: &mut CdrReader<'_>,
    budget: &mut Budget,
) -> Result<Value, DecodeError> {
    budget.spend(1)?;
    // Check the budget before reserving: a fixed array's length comes from the schema.
    if n > budget.entries_left {
        return Err(DecodeError::Limit { limit: budget.limit });
    }
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        out.push(decode_one(def, ty, r, budget).map_err(|e| e.within(&format!("[{i}]")))?);
    }
    Ok(Value::List(out))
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mcap::ros::{POSE_STAMPED_MSG, PosePlan, TF_MESSAGE_MSG, TfPlan};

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

    fn pose_plan() -> PosePlan {
        PosePlan::new(MsgDef::parse("geometry_msgs/msg/PoseStamped", POSE_STAMPED_MSG).unwrap())
            .unwrap()
    }

    fn budget() -> Budget {
        Budget::new(10_000)
    }

    #[test]
    fn reads_hand_laid_pose_stamped_both_endians() {
        let plan = pose_plan();
        for big in [false, true] {
            let d = plan.decode(&hand_pose_stamped(big), &mut budget()).unwrap();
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
        assert!(pose_plan().decode(&ours, &mut budget()).is_ok());
    }

    #[test]
    fn decodes_every_primitive_sequence_and_array() {
        let text = "bool b\nint8 i8\nuint16 u16\nint64 i64\nfloat32 f32\nuint8[3] bytes\nstring[] names\nfloat64[] xs\n";
        let def = MsgDef::parse("pkg/All", text).unwrap();
        let mut w = CdrWriter::new();
        w.buf.push(1); // b
        w.buf.push(0xfe); // i8 = -2
        w.buf.extend(7u16.to_le_bytes()); // aligned to 2: offset 2
        w.buf.extend([0u8; 4]); // pad 4 -> 8
        w.buf.extend((-9i64).to_le_bytes());
        w.buf.extend(1.5f32.to_le_bytes());
        w.buf.extend([1, 2, 3]);
        w.u32(2);
        w.string("a");
        w.string("");
        w.u32(1);
        w.f64(0.25);
        let v = decode(&def, &w.finish(), &mut budget()).unwrap();
        let Value::Msg(f) = v else { panic!("a message") };
        assert_eq!(f[0], Value::Bool(true));
        assert_eq!(f[1], Value::Int(-2));
        assert_eq!(f[2], Value::UInt(7));
        assert_eq!(f[3], Value::Int(-9));
        assert_eq!(f[4], Value::Float(1.5));
        assert_eq!(f[5], Value::List(vec![Value::UInt(1), Value::UInt(2), Value::UInt(3)]));
        assert_eq!(f[6], Value::List(vec![Value::Str("a".into()), Value::Str(String::new())]));
        assert_eq!(f[7], Value::List(vec![Value::Float(0.25)]));
    }

    #[test]
    fn hostile_payloads_error_not_panic() {
        let tf =
            TfPlan::new(MsgDef::parse("tf2_msgs/msg/TFMessage", TF_MESSAGE_MSG).unwrap()).unwrap();
        let good = encode_tf_message(0, &[]);
        assert!(tf.decode(&good, &mut budget()).unwrap().is_empty());
        let plan = pose_plan();
        assert!(matches!(
            plan.decode(&[0x28, 0xb5, 0x2f, 0xfd, 1, 2, 3], &mut budget()),
            Err(DecodeError::Compressed)
        ));
        let full = hand_pose_stamped(false);
        for cut in 0..full.len() {
            assert!(plan.decode(&full[..cut], &mut budget()).is_err(), "cut at {cut}");
        }
        // A sequence count the payload cannot hold, named by its field.
        let mut w = CdrWriter::new();
        w.u32(u32::MAX);
        match tf.decode(&w.finish(), &mut budget()) {
            Err(DecodeError::Field { field, .. }) => {
                assert_eq!(field, "transforms (sequence length)")
            }
            other => panic!("{other:?}"),
        }
        // A count that fits the bytes but not the budget: a limit, found before allocating.
        let def = MsgDef::parse("pkg/Bytes", "uint8[] data\n").unwrap();
        let mut w = CdrWriter::new();
        w.u32(5000);
        w.buf.extend(vec![0u8; 5000]);
        assert!(matches!(
            decode(&def, &w.finish(), &mut Budget::new(100)),
            Err(DecodeError::Limit { limit: 100 })
        ));
        let mut w = CdrWriter::new();
        w.stamp(0);
        w.u32(u32::MAX);
        assert!(plan.decode(&w.finish(), &mut budget()).is_err());
        assert!(plan.decode(&[1, 1, 0, 0, 0, 0, 0, 0], &mut budget()).is_err());
    }
}
