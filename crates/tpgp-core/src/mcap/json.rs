//! Foxglove messages in the `json` message encoding, read and written with serde_json.

use serde_json::{Value, json};

use super::{DecodeError, Decoded, RawPose, RawTransform};

/// An upper bound on the values a JSON text holds: every value but the first follows a `,`
/// or opens a container, and every key is followed by `:`. Strings are skipped whole, so
/// this counts structure only. Checked before parsing, it bounds what `serde_json::Value`
/// allocates for a payload by the budget, not by the payload's size.
fn value_bound(data: &[u8]) -> usize {
    let mut n = 1usize;
    let mut in_string = false;
    let mut escaped = false;
    for &b in data {
        if in_string {
            match b {
                _ if escaped => escaped = false,
                b'\\' => escaped = true,
                b'"' => in_string = false,
                _ => {}
            }
            continue;
        }
        match b {
            b'"' => in_string = true,
            b',' | b'[' | b'{' | b':' => n += 1,
            _ => {}
        }
    }
    n
}

fn parse(data: &[u8], max_values: usize) -> Result<Value, DecodeError> {
    if value_bound(data) > max_values {
        return Err(DecodeError::Limit { limit: max_values });
    }
    serde_json::from_slice(data)
        .map_err(|e| DecodeError::new("message", format!("a JSON document ({e})")))
}

fn number(v: &Value, key: &str, field: &'static str) -> Result<f64, DecodeError> {
    match v.get(key) {
        None | Some(Value::Null) => Ok(0.0),
        Some(x) => x.as_f64().ok_or_else(|| DecodeError::new(field, format!("a number, got {x}"))),
    }
}

fn text(v: &Value, key: &str, field: &'static str) -> Result<String, DecodeError> {
    match v.get(key) {
        None | Some(Value::Null) => Ok(String::new()),
        Some(Value::String(s)) => Ok(s.clone()),
        Some(x) => Err(DecodeError::new(field, format!("a string, got {x}"))),
    }
}

/// An integer field of a timestamp; integers stay exact (seconds times 1e9 exceeds f64's 53
/// bits), fractional seconds are accepted too.
fn time_part(t: &Value, key: &str, field: &'static str) -> Result<Option<i128>, DecodeError> {
    match t.get(key) {
        None | Some(Value::Null) => Ok(None),
        Some(x) => {
            if let Some(i) = x.as_i64() {
                return Ok(Some(i128::from(i) * 1_000_000_000));
            }
            match x.as_f64() {
                Some(f) if f.is_finite() && f.abs() < 1e12 => Ok(Some((f * 1e9).round() as i128)),
                _ => Err(DecodeError::new(field, format!("a finite number, got {x}"))),
            }
        }
    }
}

fn timestamp(v: &Value) -> Result<Option<i64>, DecodeError> {
    let Some(t) = v.get("timestamp").filter(|t| !t.is_null()) else { return Ok(None) };
    let sec = time_part(t, "sec", "timestamp.sec")?.unwrap_or(0);
    let nsec = match time_part(t, "nsec", "timestamp.nsec")? {
        Some(n) => n,
        None => time_part(t, "nanosec", "timestamp.nanosec")?.unwrap_or(0),
    } / 1_000_000_000;
    i64::try_from(sec + nsec)
        .map(Some)
        .map_err(|_| DecodeError::new("timestamp", "a time within +-292 years of 1970"))
}

fn vector3(v: Option<&Value>, names: [&'static str; 3]) -> Result<[f64; 3], DecodeError> {
    let Some(v) = v.filter(|v| !v.is_null()) else { return Ok([0.0; 3]) };
    Ok([number(v, "x", names[0])?, number(v, "y", names[1])?, number(v, "z", names[2])?])
}

fn quaternion(
    v: Option<&Value>,
    names: [&'static str; 4],
) -> Result<Option<[f64; 4]>, DecodeError> {
    let Some(v) = v.filter(|v| !v.is_null()) else { return Ok(None) };
    Ok(Some([
        number(v, "x", names[0])?,
        number(v, "y", names[1])?,
        number(v, "z", names[2])?,
        number(v, "w", names[3])?,
    ]))
}

/// Decode `foxglove.PoseInFrame`.
pub(crate) fn pose_in_frame(data: &[u8], max: usize) -> Result<Decoded<RawPose>, DecodeError> {
    let v = parse(data, max)?;
    let pose = v
        .get("pose")
        .ok_or_else(|| DecodeError::new("pose", "an object with position and orientation"))?;
    let position =
        vector3(pose.get("position"), ["pose.position.x", "pose.position.y", "pose.position.z"])?;
    let orientation = quaternion(
        pose.get("orientation"),
        ["pose.orientation.x", "pose.orientation.y", "pose.orientation.z", "pose.orientation.w"],
    )?
    .unwrap_or([0.0, 0.0, 0.0, 1.0]);
    Ok(Decoded {
        stamp_ns: timestamp(&v)?,
        value: RawPose { frame_id: text(&v, "frame_id", "frame_id")?, position, orientation },
    })
}

fn transform_value(v: &Value) -> Result<RawTransform, DecodeError> {
    Ok(RawTransform {
        stamp_ns: timestamp(v)?,
        parent: text(v, "parent_frame_id", "parent_frame_id")?,
        child: text(v, "child_frame_id", "child_frame_id")?,
        translation: vector3(
            v.get("translation"),
            ["translation.x", "translation.y", "translation.z"],
        )?,
        rotation: quaternion(
            v.get("rotation"),
            ["rotation.x", "rotation.y", "rotation.z", "rotation.w"],
        )?,
    })
}

/// Decode `foxglove.FrameTransform`.
pub(crate) fn frame_transform(data: &[u8], max: usize) -> Result<RawTransform, DecodeError> {
    transform_value(&parse(data, max)?)
}

/// Decode `foxglove.FrameTransforms`.
pub(crate) fn frame_transforms(data: &[u8], max: usize) -> Result<Vec<RawTransform>, DecodeError> {
    let v = parse(data, max)?;
    let list = v
        .get("transforms")
        .and_then(Value::as_array)
        .ok_or_else(|| DecodeError::new("transforms", "an array of FrameTransform objects"))?;
    list.iter().map(transform_value).collect()
}

/// Decode a gripper message `{"value": x}` (a bare number is accepted too).
pub(crate) fn gripper(data: &[u8], max: usize) -> Result<f64, DecodeError> {
    let v = parse(data, max)?;
    let x = if v.is_number() { Some(&v) } else { v.get("value").or_else(|| v.get("data")) };
    x.and_then(Value::as_f64).ok_or_else(|| DecodeError::new("value", "a number in {\"value\": x}"))
}

fn stamp_json(ns: i64) -> Value {
    json!({"sec": ns.div_euclid(1_000_000_000), "nsec": ns.rem_euclid(1_000_000_000)})
}

fn pose_json(p: [f64; 3], q: [f64; 4]) -> Value {
    json!({
        "position": {"x": p[0], "y": p[1], "z": p[2]},
        "orientation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]},
    })
}

/// Encode `foxglove.PoseInFrame`.
pub(crate) fn encode_pose_in_frame(ns: i64, frame: &str, p: [f64; 3], q: [f64; 4]) -> Vec<u8> {
    json!({"timestamp": stamp_json(ns), "frame_id": frame, "pose": pose_json(p, q)})
        .to_string()
        .into_bytes()
}

/// Encode `foxglove.PosesInFrame`.
pub(crate) fn encode_poses_in_frame(
    ns: i64,
    frame: &str,
    poses: &[([f64; 3], [f64; 4])],
) -> Vec<u8> {
    let poses: Vec<Value> = poses.iter().map(|(p, q)| pose_json(*p, *q)).collect();
    json!({"timestamp": stamp_json(ns), "frame_id": frame, "poses": poses}).to_string().into_bytes()
}

/// Encode `foxglove.FrameTransforms`.
pub(crate) fn encode_frame_transforms(ns: i64, transforms: &[RawTransform]) -> Vec<u8> {
    let list: Vec<Value> = transforms
        .iter()
        .map(|t| {
            let q = t.rotation.unwrap_or([0.0, 0.0, 0.0, 1.0]);
            json!({
                "timestamp": stamp_json(t.stamp_ns.unwrap_or(ns)),
                "parent_frame_id": t.parent,
                "child_frame_id": t.child,
                "translation": {"x": t.translation[0], "y": t.translation[1], "z": t.translation[2]},
                "rotation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]},
            })
        })
        .collect();
    json!({"transforms": list}).to_string().into_bytes()
}

const TIME: &str = r#"{"type":"object","title":"time","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}}"#;
const VECTOR3: &str = r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}}"#;
const QUATERNION: &str = r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}"#;

fn pose_schema() -> String {
    format!(
        r#"{{"type":"object","properties":{{"position":{VECTOR3},"orientation":{QUATERNION}}}}}"#
    )
}

/// JSON schema of `foxglove.PoseInFrame`.
pub(crate) fn pose_in_frame_schema() -> String {
    format!(
        r#"{{"title":"foxglove.PoseInFrame","type":"object","properties":{{"timestamp":{TIME},"frame_id":{{"type":"string"}},"pose":{}}}}}"#,
        pose_schema()
    )
}

/// JSON schema of `foxglove.PosesInFrame`.
pub(crate) fn poses_in_frame_schema() -> String {
    format!(
        r#"{{"title":"foxglove.PosesInFrame","type":"object","properties":{{"timestamp":{TIME},"frame_id":{{"type":"string"}},"poses":{{"type":"array","items":{}}}}}}}"#,
        pose_schema()
    )
}

/// JSON schema of `foxglove.FrameTransforms`.
pub(crate) fn frame_transforms_schema() -> String {
    format!(
        r#"{{"title":"foxglove.FrameTransforms","type":"object","properties":{{"transforms":{{"type":"array","items":{{"type":"object","properties":{{"timestamp":{TIME},"parent_frame_id":{{"type":"string"}},"child_frame_id":{{"type":"string"}},"translation":{VECTOR3},"rotation":{QUATERNION}}}}}}}}}}}"#
    )
}

/// JSON schema of `/rollout/state` for the given frames.
pub(crate) fn rollout_state_schema(frames: &[String]) -> String {
    let per_frame: Vec<Value> = frames.iter().map(|_| json!({"type": "number"})).collect();
    let props: serde_json::Map<String, Value> = frames.iter().cloned().zip(per_frame).collect();
    json!({
        "title": "tpgp.RolloutState",
        "type": "object",
        "properties": {
            "timestamp": serde_json::from_str::<Value>(TIME).unwrap_or(Value::Null),
            "phi": {"type": "number"},
            "alpha": {"type": "object", "properties": props.clone()},
            "variance": {"type": "object", "properties": props},
            "gripper": {"type": "number"},
        },
    })
    .to_string()
}

/// Encode step `i` of a rollout's state.
pub(crate) fn encode_rollout_state(
    ns: i64,
    frames: &[String],
    state: &super::write::RolloutState<'_>,
    i: usize,
) -> Vec<u8> {
    let per_frame = |rows: &[Vec<f64>]| -> Value {
        let row = rows.get(i);
        frames
            .iter()
            .enumerate()
            .filter_map(|(k, n)| row.and_then(|r| r.get(k)).map(|v| (n.clone(), json!(v))))
            .collect::<serde_json::Map<String, Value>>()
            .into()
    };
    let mut v = json!({
        "timestamp": stamp_json(ns),
        "phi": state.phi.get(i),
        "alpha": per_frame(state.alpha),
        "variance": per_frame(state.variance),
    });
    if let Some(g) = state.gripper.and_then(|g| g.get(i)) {
        v["gripper"] = json!(g);
    }
    v.to_string().into_bytes()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_rejects() {
        let b = encode_pose_in_frame(-5, "w", [1.0, 2.0, 3.0], [0.0, 0.0, 0.6, 0.8]);
        let d = pose_in_frame(&b, 1000).unwrap();
        assert_eq!(d.stamp_ns, Some(-5));
        let big =
            encode_pose_in_frame(1_700_000_000_123_456_789, "w", [0.0; 3], [0.0, 0.0, 0.0, 1.0]);
        assert_eq!(pose_in_frame(&big, 1000).unwrap().stamp_ns, Some(1_700_000_000_123_456_789));
        assert_eq!(d.value.position, [1.0, 2.0, 3.0]);
        assert_eq!(d.value.frame_id, "w");
        let t = RawTransform {
            stamp_ns: Some(9),
            parent: "w".into(),
            child: "c".into(),
            translation: [1.0, 0.0, 0.0],
            rotation: Some([0.0, 0.0, 0.0, 1.0]),
        };
        assert_eq!(
            frame_transforms(&encode_frame_transforms(0, std::slice::from_ref(&t)), 1000).unwrap(),
            vec![t]
        );
        assert_eq!(gripper(br#"{"value": 0.5}"#, 1000).unwrap(), 0.5);
        assert!(gripper(br#"{"value": "x"}"#, 1000).is_err());
        assert!(pose_in_frame(b"{", 1000).is_err());
        assert!(pose_in_frame(br#"{"pose": {"position": {"x": "a"}}}"#, 1000).is_err());
        // A payload of more values than the budget is refused before it is parsed; commas
        // inside strings do not count.
        let many = format!("[{}]", vec!["0"; 200].join(","));
        assert_eq!(gripper(many.as_bytes(), 100), Err(DecodeError::Limit { limit: 100 }));
        assert_eq!(value_bound(br#"{"a": "x,y,\",z"}"#), 3);
        for s in [pose_in_frame_schema(), poses_in_frame_schema(), frame_transforms_schema()] {
            let _: Value = serde_json::from_str(&s).unwrap();
        }
    }
}
