//! ROS message definitions (`ros2msg`, and ROS 1's `.msg` text): parsed once per channel so
//! that one CDR decoder reads any message type by its field names.
//!
//! The text is the definition of the top-level type, then each type it depends on after a
//! line of `=` and a line `MSG: package/Name`, the way rosbag2 and the MCAP ROS 2 writers
//! embed it. A field is `type name [default]`; `type NAME=value` is a constant and takes no
//! space in a message; `#` starts a comment. Types are primitives, `string<=N`, nested types
//! (`package/Name`, `package/msg/Name`, or `Name` from the same package), each optionally an
//! array: `T[N]` (fixed), `T[]` or `T[<=N]` (a sequence, length first).

use std::collections::HashMap;

/// A primitive field type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Prim {
    Bool,
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    I64,
    U64,
    F32,
    F64,
    /// A `u32` length including the NUL, then the bytes.
    String,
    /// A `u32` count of 2- or 4-byte units; read and skipped.
    WString,
}

impl Prim {
    fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "bool" => Self::Bool,
            "int8" => Self::I8,
            "uint8" | "byte" | "char" => Self::U8,
            "int16" => Self::I16,
            "uint16" => Self::U16,
            "int32" => Self::I32,
            "uint32" => Self::U32,
            "int64" => Self::I64,
            "uint64" => Self::U64,
            "float32" => Self::F32,
            "float64" => Self::F64,
            "string" => Self::String,
            "wstring" => Self::WString,
            _ => return None,
        })
    }

    /// Size in bytes of the fixed part (the length prefix for strings).
    pub(crate) fn size(self) -> usize {
        match self {
            Self::Bool | Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 | Self::String | Self::WString => 4,
            Self::I64 | Self::U64 | Self::F64 => 8,
        }
    }
}

/// What a field holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Ty {
    Prim(Prim),
    /// Index of a type in [`MsgDef::types`].
    Msg(usize),
}

/// One value, a fixed number, or a length-prefixed sequence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Shape {
    One,
    Fixed(usize),
    Sequence,
}

/// One field of a message type.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Field {
    pub(crate) name: String,
    pub(crate) ty: Ty,
    pub(crate) shape: Shape,
}

/// One message type.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct MsgType {
    /// `package/Name`.
    pub(crate) name: String,
    pub(crate) fields: Vec<Field>,
    /// Fewest bytes one value takes (alignment aside): sequence counts are checked against it.
    pub(crate) min_size: usize,
}

/// A parsed definition: the top-level type (index 0) and every type it uses.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct MsgDef {
    pub(crate) types: Vec<MsgType>,
}

/// Most types one definition may hold, and the deepest nesting: far beyond any ROS message.
const MAX_TYPES: usize = 4096;
const MAX_DEPTH: usize = 64;

/// Strip `/msg/` so `geometry_msgs/msg/Pose` and `geometry_msgs/Pose` name one type.
pub(crate) fn normalise(name: &str) -> String {
    match name.split_once("/msg/") {
        Some((pkg, rest)) => format!("{pkg}/{rest}"),
        None => name.to_string(),
    }
}

struct RawField {
    ty: String,
    name: String,
    shape: Shape,
}

fn parse_field(line: &str, type_name: &str) -> Result<Option<RawField>, String> {
    let line = line.split('#').next().unwrap_or("").trim();
    if line.is_empty() {
        return Ok(None);
    }
    let mut tokens = line.split_whitespace();
    let (Some(ty), Some(name)) = (tokens.next(), tokens.next()) else {
        return Err(format!("{type_name}: line '{line}' is not 'type name'"));
    };
    // `type NAME=value` or `type NAME = value`: a constant, no space in the message.
    if name.contains('=') || tokens.next().is_some_and(|t| t.starts_with('=')) {
        return Ok(None);
    }
    let (base, shape) = match ty.split_once('[') {
        None => (ty, Shape::One),
        Some((base, rest)) => {
            let inner = rest
                .strip_suffix(']')
                .ok_or_else(|| format!("{type_name}: field {name}: array type '{ty}' lacks ']'"))?;
            if inner.is_empty() || inner.starts_with("<=") {
                (base, Shape::Sequence)
            } else {
                let n: usize = inner.parse().map_err(|_| {
                    format!("{type_name}: field {name}: array length '{inner}' is not a number")
                })?;
                (base, Shape::Fixed(n))
            }
        }
    };
    // Bounded strings (`string<=10`) read as strings.
    let base = base.split("<=").next().unwrap_or(base);
    Ok(Some(RawField { ty: base.to_string(), name: name.to_string(), shape }))
}

fn is_separator(line: &str) -> bool {
    let t = line.trim();
    t.len() >= 3 && t.bytes().all(|b| b == b'=')
}

impl MsgDef {
    /// Parse the definition of `name` (its `ros2msg` text, dependencies appended).
    pub(crate) fn parse(name: &str, text: &str) -> Result<Self, String> {
        let root = normalise(name);
        let mut sections: Vec<(String, Vec<&str>)> = vec![(root.clone(), Vec::new())];
        for line in text.lines() {
            if is_separator(line) {
                sections.push((String::new(), Vec::new()));
                continue;
            }
            let Some(last) = sections.last_mut() else { continue };
            if last.0.is_empty() {
                if let Some(n) = line.trim().strip_prefix("MSG:") {
                    last.0 = normalise(n.trim());
                    continue;
                }
                if line.trim().is_empty() {
                    continue;
                }
                return Err(format!(
                    "after a '====' separator, expected 'MSG: package/Name', got '{}'",
                    line.trim()
                ));
            }
            last.1.push(line);
        }
        if sections.len() > MAX_TYPES {
            return Err(format!("{} types in one definition; at most {MAX_TYPES}", sections.len()));
        }
        let index: HashMap<String, usize> =
            sections.iter().enumerate().rev().map(|(i, s)| (s.0.clone(), i)).collect();
        let mut types = Vec::with_capacity(sections.len());
        for (type_name, lines) in &sections {
            let package = type_name.split('/').next().unwrap_or("");
            let mut fields = Vec::new();
            for line in lines {
                let Some(f) = parse_field(line, type_name)? else { continue };
                let ty = match Prim::parse(&f.ty) {
                    Some(p) => Ty::Prim(p),
                    None => {
                        let full = match f.ty.as_str() {
                            "Header" => "std_msgs/Header".to_string(),
                            "time" => "builtin_interfaces/Time".to_string(),
                            "duration" => "builtin_interfaces/Duration".to_string(),
                            t if t.contains('/') => normalise(t),
                            t => format!("{package}/{t}"),
                        };
                        let i = index.get(&full).or_else(|| {
                            // ROS 1 spells the time types as primitives, ROS 2 as messages.
                            let alt = full.replace("builtin_interfaces/", "std_msgs/");
                            index.get(&alt)
                        });
                        match i {
                            Some(i) => Ty::Msg(*i),
                            None if full.starts_with("builtin_interfaces/") => {
                                // Not spelled out: both are {int32 sec, uint32 nanosec}.
                                Ty::Msg(usize::MAX)
                            }
                            None => {
                                return Err(format!(
                                    "{type_name}: field {} has type {full}, which the definition does not include",
                                    f.name
                                ));
                            }
                        }
                    }
                };
                fields.push(Field { name: f.name, ty, shape: f.shape });
            }
            types.push(MsgType { name: type_name.clone(), fields, min_size: 0 });
        }
        // A time type used but not spelled out gets its standard layout.
        if types.iter().any(|t| t.fields.iter().any(|f| f.ty == Ty::Msg(usize::MAX))) {
            let time = types.len();
            types.push(MsgType {
                name: "builtin_interfaces/Time".to_string(),
                fields: vec![
                    Field { name: "sec".into(), ty: Ty::Prim(Prim::I32), shape: Shape::One },
                    Field { name: "nanosec".into(), ty: Ty::Prim(Prim::U32), shape: Shape::One },
                ],
                min_size: 0,
            });
            for t in &mut types {
                for f in &mut t.fields {
                    if f.ty == Ty::Msg(usize::MAX) {
                        f.ty = Ty::Msg(time);
                    }
                }
            }
        }
        let mut def = Self { types };
        def.check_and_size()?;
        Ok(def)
    }

    /// Refuse recursive types (a message cannot contain itself) and compute each type's
    /// smallest encoding.
    fn check_and_size(&mut self) -> Result<(), String> {
        // 0 unvisited, 1 in progress, 2 done.
        let mut state = vec![0u8; self.types.len()];
        for i in 0..self.types.len() {
            self.visit(i, &mut state, 0)?;
        }
        Ok(())
    }

    fn visit(&mut self, i: usize, state: &mut [u8], depth: usize) -> Result<usize, String> {
        match state[i] {
            2 => return Ok(self.types[i].min_size),
            1 => return Err(format!("type {} contains itself", self.types[i].name)),
            _ => {}
        }
        if depth > MAX_DEPTH {
            return Err(format!("types nested deeper than {MAX_DEPTH}"));
        }
        state[i] = 1;
        let mut size = 0usize;
        for k in 0..self.types[i].fields.len() {
            let f = &self.types[i].fields[k];
            let (ty, shape) = (f.ty, f.shape);
            let one = match ty {
                Ty::Prim(p) => p.size(),
                Ty::Msg(j) => self.visit(j, state, depth + 1)?,
            };
            size = size.saturating_add(match shape {
                Shape::One => one,
                Shape::Fixed(n) => one.saturating_mul(n),
                Shape::Sequence => 4,
            });
        }
        state[i] = 2;
        self.types[i].min_size = size;
        Ok(size)
    }

    /// Index of field `name` in type `ty`.
    pub(crate) fn field(&self, ty: usize, name: &str) -> Option<usize> {
        self.types.get(ty)?.fields.iter().position(|f| f.name == name)
    }

    /// The field indices of a dotted path from the top-level type, and the type and shape
    /// of its last field; `None` when a name is missing or passes through a non-message.
    pub(crate) fn path(&self, dotted: &str) -> Option<(Vec<usize>, Ty, Shape)> {
        self.path_in(0, dotted)
    }

    /// [`MsgDef::path`] from type `ty`.
    pub(crate) fn path_in(&self, ty: usize, dotted: &str) -> Option<(Vec<usize>, Ty, Shape)> {
        let mut ty = ty;
        let mut out = Vec::new();
        let mut last = None;
        for name in dotted.split('.') {
            if last.is_some() {
                match last {
                    Some((Ty::Msg(j), Shape::One)) => ty = j,
                    _ => return None,
                }
            }
            let k = self.field(ty, name)?;
            let f = &self.types[ty].fields[k];
            out.push(k);
            last = Some((f.ty, f.shape));
        }
        let (t, s) = last?;
        Some((out, t, s))
    }

    /// The top-level type's name (`package/Name`).
    pub(crate) fn name(&self) -> &str {
        &self.types[0].name
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mcap::ros::{POSE_STAMPED_MSG, TF_MESSAGE_MSG};

    #[test]
    fn parses_nested_definitions() {
        let d = MsgDef::parse("geometry_msgs/msg/PoseStamped", POSE_STAMPED_MSG).unwrap();
        assert_eq!(d.name(), "geometry_msgs/PoseStamped");
        let (p, ty, shape) = d.path("pose.orientation.w").unwrap();
        assert_eq!(p, vec![1, 1, 3]);
        assert_eq!((ty, shape), (Ty::Prim(Prim::F64), Shape::One));
        // stamp (8) + frame_id (4) + 7 doubles.
        assert_eq!(d.types[0].min_size, 8 + 4 + 56);
        assert!(d.path("pose.nothing").is_none());
        assert!(d.path("header.stamp.sec.x").is_none());
        let tf = MsgDef::parse("tf2_msgs/msg/TFMessage", TF_MESSAGE_MSG).unwrap();
        let (_, _, shape) = tf.path("transforms").unwrap();
        assert_eq!(shape, Shape::Sequence);
    }

    #[test]
    fn constants_comments_arrays_and_bounds() {
        let text = "# a comment\nuint8 OPEN=0\nuint8 CLOSED = 1\nstring<=8 label  # bounded\nfloat64[3] v\nint32[<=4] w\nstring[] names\nHeader header\n====\nMSG: std_msgs/Header\ntime stamp\nstring frame_id\n";
        let d = MsgDef::parse("pkg/Thing", text).unwrap();
        let names: Vec<&str> = d.types[0].fields.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["label", "v", "w", "names", "header"]);
        assert_eq!(d.types[0].fields[1].shape, Shape::Fixed(3));
        assert_eq!(d.types[0].fields[2].shape, Shape::Sequence);
        // `time` without a definition gets {sec, nanosec}.
        let (_, ty, _) = d.path("header.stamp.nanosec").unwrap();
        assert_eq!(ty, Ty::Prim(Prim::U32));
    }

    #[test]
    fn refuses_what_cannot_be_decoded() {
        for (text, want) in [
            ("pkg/Missing m\n", "does not include"),
            ("float64[x] v\n", "not a number"),
            ("float64\n", "not 'type name'"),
            ("A a\n====\nMSG: pkg/A\nB b\n====\nMSG: pkg/B\nA a\n", "contains itself"),
            ("float64 x\n====\nfloat64 y\n", "MSG:"),
        ] {
            let e = MsgDef::parse("pkg/T", text).unwrap_err();
            assert!(e.contains(want), "{text:?}: {e}");
        }
    }
}
