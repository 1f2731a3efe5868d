//! Decoder dispatch: which decoder a channel's payloads get (from its schema alone), and what
//! each decoded message adds to the recording.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::Path;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use super::read::{ReadLimits, ReadOptions};
use super::tf::TimedTransform;
use super::{DecodeError, McapError, RawPose, RawTransform, cdr, json, protobuf};
use crate::geometry::Pose;

/// How a channel's payloads are handled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Decoder {
    PoseCdr,
    PoseProtobuf,
    PoseJson,
    TfCdr,
    TransformProtobuf,
    TransformsProtobuf,
    TransformJson,
    TransformsJson,
    GripperCdr,
    GripperJson,
    Skip,
}

pub(super) const POSE_EXPECTED: &str =
    "geometry_msgs/msg/PoseStamped (cdr) or foxglove.PoseInFrame (protobuf or json)";
pub(super) const TF_EXPECTED: &str = "tf2_msgs/msg/TFMessage (cdr) or foxglove.FrameTransforms / foxglove.FrameTransform (protobuf or json)";
pub(super) const GRIPPER_EXPECTED: &str = "std_msgs/msg/Float64 (cdr) or json {\"value\": x}";
pub(super) const GRIPPER_TOPIC: &str = "/gripper";
pub(super) const TF_STATIC_TOPIC: &str = "/tf_static";

pub(super) fn pose_decoder(encoding: &str, schema: &str) -> Option<Decoder> {
    match (encoding, schema) {
        ("cdr", "geometry_msgs/msg/PoseStamped" | "geometry_msgs/PoseStamped") => {
            Some(Decoder::PoseCdr)
        }
        ("protobuf", "foxglove.PoseInFrame") => Some(Decoder::PoseProtobuf),
        ("json", "foxglove.PoseInFrame") => Some(Decoder::PoseJson),
        _ => None,
    }
}

pub(super) fn tf_decoder(encoding: &str, schema: &str) -> Option<Decoder> {
    match (encoding, schema) {
        ("cdr", "tf2_msgs/msg/TFMessage" | "tf2_msgs/TFMessage") => Some(Decoder::TfCdr),
        ("protobuf", "foxglove.FrameTransform") => Some(Decoder::TransformProtobuf),
        ("protobuf", "foxglove.FrameTransforms") => Some(Decoder::TransformsProtobuf),
        ("json", "foxglove.FrameTransform") => Some(Decoder::TransformJson),
        ("json", "foxglove.FrameTransforms") => Some(Decoder::TransformsJson),
        _ => None,
    }
}

pub(super) fn schema_name(channel: &::mcap::Channel<'_>) -> String {
    channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default()
}

/// One trajectory sample before assembly.
pub(super) struct Sample {
    pub(super) time_ns: i64,
    pub(super) index: usize,
    pub(super) pose: RawPose,
}

/// Everything collected from the files of one recording.
#[derive(Default)]
pub(super) struct Collected {
    /// Topic -> schema, for error messages.
    pub(super) channels: BTreeMap<String, String>,
    /// Candidate trajectory topics and their samples.
    pub(super) poses: BTreeMap<String, Vec<Sample>>,
    /// Child frame -> its transforms.
    pub(super) transforms: BTreeMap<String, Vec<TimedTransform>>,
    /// Children of static transforms.
    pub(super) static_children: BTreeSet<String>,
    pub(super) gripper: Vec<(i64, f64)>,
    pub(super) gripper_topic: Option<String>,
    /// Messages decoded per topic, for indices in errors.
    pub(super) counts: HashMap<String, usize>,
    /// Messages decoded in all, against [`ReadLimits::max_messages`].
    pub(super) decoded: usize,
}

impl Collected {
    pub(super) fn topics(&self) -> String {
        if self.channels.is_empty() {
            return "(none)".to_string();
        }
        self.channels.iter().map(|(t, s)| format!("{t} [{s}]")).collect::<Vec<_>>().join(", ")
    }
}

/// Context of one message, for errors.
pub(super) struct At<'a> {
    pub(super) path: &'a Path,
    pub(super) topic: &'a str,
    pub(super) schema: &'a str,
    pub(super) index: usize,
}

impl At<'_> {
    pub(super) fn decode(&self, e: DecodeError) -> McapError {
        match e {
            DecodeError::Compressed => McapError::CompressedPayload {
                path: self.path.to_path_buf(),
                topic: self.topic.to_string(),
            },
            DecodeError::Field { field, expected } => McapError::Decode {
                path: self.path.to_path_buf(),
                topic: self.topic.to_string(),
                schema: self.schema.to_string(),
                index: self.index,
                field,
                expected,
            },
        }
    }

    pub(super) fn finite(&self, field: &str, values: &[f64]) -> Result<(), McapError> {
        const AXES: [&str; 4] = ["x", "y", "z", "w"];
        for (v, axis) in values.iter().zip(AXES) {
            if !v.is_finite() {
                return Err(McapError::NonFinite {
                    path: self.path.to_path_buf(),
                    topic: self.topic.to_string(),
                    index: self.index,
                    field: format!("{field}.{axis}"),
                    value: *v,
                });
            }
        }
        Ok(())
    }

    pub(super) fn quaternion(
        &self,
        field: &str,
        q: [f64; 4],
    ) -> Result<UnitQuaternion<f64>, McapError> {
        self.finite(field, &q)?;
        let quat = Quaternion::new(q[3], q[0], q[1], q[2]);
        if quat.norm() < 1e-9 {
            return Err(McapError::ZeroQuaternion {
                path: self.path.to_path_buf(),
                topic: self.topic.to_string(),
                index: self.index,
                field: field.to_string(),
            });
        }
        Ok(UnitQuaternion::from_quaternion(quat))
    }

    pub(super) fn transform(&self, t: &RawTransform) -> Result<Pose, McapError> {
        self.finite("translation", &t.translation)?;
        let rotation = match t.rotation {
            Some(q) => self.quaternion(&format!("rotation of '{}'", t.child), q)?,
            None => UnitQuaternion::identity(),
        };
        Ok(Pose { translation: Vector3::from(t.translation), rotation })
    }
}

pub(super) fn classify(
    path: &Path,
    channel: &::mcap::Channel<'_>,
    options: &ReadOptions,
    collected: &mut Collected,
) -> Result<Decoder, McapError> {
    let topic = channel.topic.as_str();
    let schema = schema_name(channel);
    let encoding = channel.message_encoding.as_str();
    collected.channels.insert(topic.to_string(), schema.clone());
    let unsupported = |expected| McapError::UnsupportedSchema {
        path: path.to_path_buf(),
        topic: topic.to_string(),
        schema: schema.clone(),
        encoding: encoding.to_string(),
        expected,
    };
    let chosen = options.pose_topic.as_deref() == Some(topic);
    if let Some(d) = pose_decoder(encoding, &schema) {
        if options.pose_topic.is_none() || chosen {
            collected.poses.entry(topic.to_string()).or_default();
            return Ok(d);
        }
        return Ok(Decoder::Skip);
    }
    if chosen {
        return Err(unsupported(POSE_EXPECTED));
    }
    if let Some(d) = tf_decoder(encoding, &schema) {
        return Ok(d);
    }
    if topic == "/tf" || topic == TF_STATIC_TOPIC {
        return Err(unsupported(TF_EXPECTED));
    }
    if topic == GRIPPER_TOPIC {
        collected.gripper_topic = Some(topic.to_string());
        return match (encoding, schema.as_str()) {
            ("cdr", "std_msgs/msg/Float64" | "std_msgs/Float64") => Ok(Decoder::GripperCdr),
            ("json", _) => Ok(Decoder::GripperJson),
            _ => Err(unsupported(GRIPPER_EXPECTED)),
        };
    }
    Ok(Decoder::Skip)
}

pub(super) fn handle(
    decoder: Decoder,
    at: &At<'_>,
    limits: &ReadLimits,
    log_ns: i64,
    data: &[u8],
    collected: &mut Collected,
) -> Result<(), McapError> {
    let stamp = |s: Option<i64>| s.filter(|s| *s != 0).unwrap_or(log_ns);
    let transforms = match decoder {
        Decoder::Skip => return Ok(()),
        Decoder::PoseCdr | Decoder::PoseProtobuf | Decoder::PoseJson => {
            let d = match decoder {
                Decoder::PoseCdr => cdr::pose_stamped(data),
                Decoder::PoseProtobuf => protobuf::pose_in_frame(data),
                _ => json::pose_in_frame(data),
            }
            .map_err(|e| at.decode(e))?;
            at.finite("pose.position", &d.value.position)?;
            at.quaternion("pose.orientation", d.value.orientation)?;
            let sample = Sample { time_ns: stamp(d.stamp_ns), index: at.index, pose: d.value };
            let samples = collected.poses.entry(at.topic.to_string()).or_default();
            if samples.len() >= limits.max_samples {
                return Err(McapError::LimitExceeded {
                    path: at.path.to_path_buf(),
                    what: format!("trajectory topic {} has more samples", at.topic),
                    limit: limits.max_samples as u64,
                    unit: "samples",
                    field: "max_samples",
                    flag: "--max-samples",
                });
            }
            samples.push(sample);
            return Ok(());
        }
        Decoder::GripperCdr | Decoder::GripperJson => {
            let v = if decoder == Decoder::GripperCdr {
                cdr::float64(data)
            } else {
                json::gripper(data)
            }
            .map_err(|e| at.decode(e))?;
            at.finite("data", &[v])?;
            collected.gripper.push((log_ns, v));
            return Ok(());
        }
        Decoder::TfCdr => cdr::tf_message(data),
        Decoder::TransformProtobuf => protobuf::frame_transform(data).map(|t| vec![t]),
        Decoder::TransformsProtobuf => protobuf::frame_transforms(data),
        Decoder::TransformJson => json::frame_transform(data).map(|t| vec![t]),
        Decoder::TransformsJson => json::frame_transforms(data),
    }
    .map_err(|e| at.decode(e))?;
    let is_static = at.topic == TF_STATIC_TOPIC;
    for t in transforms {
        let pose = at.transform(&t)?;
        if is_static {
            collected.static_children.insert(t.child.clone());
        }
        let time_ns = (!is_static).then(|| stamp(t.stamp_ns));
        collected.transforms.entry(t.child).or_default().push(TimedTransform {
            time_ns,
            parent: t.parent,
            pose,
        });
    }
    Ok(())
}
