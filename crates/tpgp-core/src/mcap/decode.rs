//! Decoder dispatch: which decoder a channel's payloads get (from its schema alone), and what
//! each decoded message adds to the recording.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::Path;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use super::cdr::Budget;
use super::msgdef::MsgDef;
use super::read::{ReadLimits, ReadOptions};
use super::ros::{self, GripperPlan, PosePlan, Role, TfPlan};
use super::tf::TimedTransform;
use super::{DecodeError, McapError, RawPose, RawTransform, json, protobuf};
use crate::geometry::Pose;

/// How a channel's payloads are handled.
#[derive(Debug)]
pub(super) enum Decoder {
    PoseCdr(PosePlan),
    PoseProtobuf,
    PoseJson,
    TfCdr(TfPlan),
    TransformProtobuf,
    TransformsProtobuf,
    TransformJson,
    TransformsJson,
    GripperCdr(GripperPlan),
    GripperJson,
    Skip,
}

impl Decoder {
    /// Whether this decodes a candidate trajectory.
    pub(super) fn is_pose(&self) -> bool {
        matches!(self, Self::PoseCdr(_) | Self::PoseProtobuf | Self::PoseJson)
    }

    /// Whether payloads are CDR (and may come zstd-compressed one by one).
    pub(super) fn is_cdr(&self) -> bool {
        matches!(self, Self::PoseCdr(_) | Self::TfCdr(_) | Self::GripperCdr(_))
    }
}

pub(super) const POSE_EXPECTED: &str = "geometry_msgs/msg/PoseStamped, nav_msgs/msg/Odometry, geometry_msgs/msg/PoseWithCovarianceStamped or geometry_msgs/msg/TransformStamped (cdr), or foxglove.PoseInFrame (protobuf or json)";
pub(super) const TF_EXPECTED: &str = "tf2_msgs/msg/TFMessage (cdr) or foxglove.FrameTransforms / foxglove.FrameTransform (protobuf or json)";
pub(super) const GRIPPER_EXPECTED: &str = "std_msgs/msg/Float64, Float32, Bool or sensor_msgs/msg/JointState (cdr), or json {\"value\": x}";
/// The gripper topic when none is given.
pub const DEFAULT_GRIPPER_TOPIC: &str = "/gripper";
pub(super) const TF_STATIC_TOPIC: &str = "/tf_static";

/// A channel as the decoders see it, whichever container it came from.
pub(super) struct ChannelDesc<'a> {
    pub(super) topic: &'a str,
    /// Schema (message type) name; empty when there is none.
    pub(super) schema: &'a str,
    pub(super) schema_encoding: &'a str,
    /// The schema's text (a `ros2msg` definition), possibly empty.
    pub(super) schema_data: &'a [u8],
    pub(super) encoding: &'a str,
}

impl<'a> ChannelDesc<'a> {
    pub(super) fn of(channel: &'a ::mcap::Channel<'_>) -> Self {
        let schema = channel.schema.as_deref();
        Self {
            topic: &channel.topic,
            schema: schema.map_or("", |s| s.name.as_str()),
            schema_encoding: schema.map_or("", |s| s.encoding.as_str()),
            schema_data: schema.map_or(&[], |s| &s.data[..]),
            encoding: &channel.message_encoding,
        }
    }

    /// The definition of a CDR channel: its own `ros2msg` text, else the standard one.
    fn definition(&self, path: &Path) -> Result<MsgDef, McapError> {
        let bad = |what: String| McapError::BadSchema {
            path: path.to_path_buf(),
            topic: self.topic.to_string(),
            schema: self.schema.to_string(),
            what,
        };
        let own = (self.schema_encoding == "ros2msg" && !self.schema_data.is_empty())
            .then(|| std::str::from_utf8(self.schema_data))
            .transpose()
            .map_err(|_| bad("the ros2msg text is not UTF-8".to_string()))?;
        let text = match own {
            Some(t) => t.to_string(),
            None => ros::standard_definition(self.schema).ok_or_else(|| {
                bad(format!(
                    "the recording carries no ros2msg definition (schema encoding '{}') and the type is not one tpgp knows",
                    self.schema_encoding
                ))
            })?,
        };
        MsgDef::parse(self.schema, &text).map_err(bad)
    }
}

/// Is this a trajectory channel, and of the preferred kind (PoseStamped, PoseInFrame)?
fn pose_kind(encoding: &str, schema: &str) -> Option<bool> {
    match encoding {
        "cdr" => match ros::role(schema) {
            Some(Role::Pose { primary }) => Some(primary),
            _ => None,
        },
        "protobuf" | "json" => (schema == "foxglove.PoseInFrame").then_some(true),
        _ => None,
    }
}

fn tf_decoder(path: &Path, c: &ChannelDesc<'_>) -> Result<Option<Decoder>, McapError> {
    let schema_err = |what| McapError::BadSchema {
        path: path.to_path_buf(),
        topic: c.topic.to_string(),
        schema: c.schema.to_string(),
        what,
    };
    Ok(Some(match (c.encoding, c.schema) {
        ("cdr", s) if ros::role(s) == Some(Role::Transforms) => {
            Decoder::TfCdr(TfPlan::new(c.definition(path)?).map_err(schema_err)?)
        }
        ("protobuf", "foxglove.FrameTransform") => Decoder::TransformProtobuf,
        ("protobuf", "foxglove.FrameTransforms") => Decoder::TransformsProtobuf,
        ("json", "foxglove.FrameTransform") => Decoder::TransformJson,
        ("json", "foxglove.FrameTransforms") => Decoder::TransformsJson,
        _ => return Ok(None),
    }))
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
    /// The first error on each candidate trajectory topic when none was asked for: raised
    /// only if that topic becomes the trajectory (a broken topic that is not used does not
    /// stop the read).
    pub(super) pose_errors: BTreeMap<String, McapError>,
    /// Candidate trajectory topics of the preferred types (PoseStamped, PoseInFrame).
    pub(super) primary_poses: BTreeSet<String>,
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
    /// Values kept (samples, transforms, gripper values), against [`ReadLimits::max_entries`].
    pub(super) entries: usize,
    /// Bytes read from records (chunks unpacked), against [`ReadLimits::max_decoded_bytes`].
    pub(super) decoded_bytes: u64,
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
                field: field.into_boxed_str(),
                expected,
            },
            DecodeError::Limit { limit } => McapError::LimitExceeded {
                path: self.path.to_path_buf(),
                what: format!(
                    "topic {}, message {}: the message decodes to more values",
                    self.topic, self.index
                ),
                limit: limit as u64,
                unit: "values",
                field: "max_message_entries",
                flag: "--max-message-entries",
            },
        }
    }

    /// Count `n` kept values against [`ReadLimits::max_entries`].
    pub(super) fn keep(
        &self,
        n: usize,
        limits: &ReadLimits,
        collected: &mut Collected,
    ) -> Result<(), McapError> {
        collected.entries = collected.entries.saturating_add(n);
        if collected.entries > limits.max_entries {
            return Err(McapError::LimitExceeded {
                path: self.path.to_path_buf(),
                what: format!(
                    "topic {}, message {}: the recording holds more samples, transforms and gripper values",
                    self.topic, self.index
                ),
                limit: limits.max_entries as u64,
                unit: "values",
                field: "max_entries",
                flag: "--max-entries",
            });
        }
        Ok(())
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
    channel: &ChannelDesc<'_>,
    options: &ReadOptions,
    collected: &mut Collected,
) -> Result<Decoder, McapError> {
    let topic = channel.topic;
    let schema = channel.schema;
    let encoding = channel.encoding;
    collected.channels.insert(topic.to_string(), schema.to_string());
    let unsupported = |expected| McapError::UnsupportedSchema {
        path: path.to_path_buf(),
        topic: topic.to_string(),
        schema: schema.to_string(),
        encoding: encoding.to_string(),
        expected,
    };
    let schema_err = |what| McapError::BadSchema {
        path: path.to_path_buf(),
        topic: topic.to_string(),
        schema: schema.to_string(),
        what,
    };
    let chosen = options.pose_topic.as_deref() == Some(topic);
    if let Some(primary) = pose_kind(encoding, schema) {
        if options.pose_topic.is_some() && !chosen {
            return Ok(Decoder::Skip);
        }
        let d = match encoding {
            "cdr" => {
                Decoder::PoseCdr(PosePlan::new(channel.definition(path)?).map_err(schema_err)?)
            }
            "protobuf" => Decoder::PoseProtobuf,
            _ => Decoder::PoseJson,
        };
        collected.poses.entry(topic.to_string()).or_default();
        if primary {
            collected.primary_poses.insert(topic.to_string());
        }
        return Ok(d);
    }
    if chosen {
        return Err(unsupported(POSE_EXPECTED));
    }
    if let Some(d) = tf_decoder(path, channel)? {
        return Ok(d);
    }
    if topic == "/tf" || topic == TF_STATIC_TOPIC {
        return Err(unsupported(TF_EXPECTED));
    }
    if topic == options.gripper_topic.as_deref().unwrap_or(DEFAULT_GRIPPER_TOPIC) {
        collected.gripper_topic = Some(topic.to_string());
        return match encoding {
            "cdr" if ros::role(schema) == Some(Role::Gripper) => Ok(Decoder::GripperCdr(
                GripperPlan::new(channel.definition(path)?, options.gripper_joint.as_deref())
                    .map_err(schema_err)?,
            )),
            "json" => Ok(Decoder::GripperJson),
            _ => Err(unsupported(GRIPPER_EXPECTED)),
        };
    }
    Ok(Decoder::Skip)
}

pub(super) fn handle(
    decoder: &Decoder,
    at: &At<'_>,
    limits: &ReadLimits,
    log_ns: i64,
    data: &[u8],
    collected: &mut Collected,
) -> Result<(), McapError> {
    let stamp = |s: Option<i64>| s.filter(|s| *s != 0).unwrap_or(log_ns);
    let mut budget = Budget::new(limits.max_message_entries);
    let max = limits.max_message_entries;
    let transforms = match decoder {
        Decoder::Skip => return Ok(()),
        Decoder::PoseCdr(_) | Decoder::PoseProtobuf | Decoder::PoseJson => {
            let d = match decoder {
                Decoder::PoseCdr(plan) => plan.decode(data, &mut budget),
                Decoder::PoseProtobuf => protobuf::pose_in_frame(data),
                _ => json::pose_in_frame(data, max),
            }
            .map_err(|e| at.decode(e))?;
            at.finite("pose.position", &d.value.position)?;
            // Orientation is checked at assembly: unused (and possibly zero) in 2D.
            at.finite("pose.orientation", &d.value.orientation)?;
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
            return at.keep(1, limits, collected);
        }
        Decoder::GripperCdr(_) | Decoder::GripperJson => {
            let d = match decoder {
                Decoder::GripperCdr(plan) => plan.decode(data, &mut budget),
                _ => json::gripper(data, max).map(|value| super::Decoded { stamp_ns: None, value }),
            }
            .map_err(|e| at.decode(e))?;
            at.finite("data", &[d.value])?;
            collected.gripper.push((stamp(d.stamp_ns), d.value));
            return at.keep(1, limits, collected);
        }
        Decoder::TfCdr(plan) => plan.decode(data, &mut budget),
        Decoder::TransformProtobuf => protobuf::frame_transform(data).map(|t| vec![t]),
        Decoder::TransformsProtobuf => protobuf::frame_transforms(data, max),
        Decoder::TransformJson => json::frame_transform(data, max).map(|t| vec![t]),
        Decoder::TransformsJson => json::frame_transforms(data, max),
    }
    .map_err(|e| at.decode(e))?;
    at.keep(transforms.len(), limits, collected)?;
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
