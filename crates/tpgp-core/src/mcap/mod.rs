//! Read demonstrations from MCAP files and rosbag2 directories; write demonstrations and
//! rollouts as MCAP.
//!
//! One `.mcap` file, or one rosbag2 directory (a `metadata.yaml` beside one or more `.mcap`
//! splits), is one demonstration. What is read:
//!
//! - **Trajectory**: `geometry_msgs/msg/PoseStamped` (`cdr`) or `foxglove.PoseInFrame`
//!   (`protobuf` or `json`). The topic is detected when exactly one such channel exists;
//!   otherwise [`ReadOptions::pose_topic`] must name it.
//! - **Task frames**: `tf2_msgs/msg/TFMessage` (on `/tf_static` and `/tf`) or
//!   `foxglove.FrameTransforms` / `foxglove.FrameTransform`. A frame is a `child_frame_id`;
//!   its pose is the latest transform at or before the first trajectory sample (the earliest
//!   one when all come later), chained through its parents into the trajectory's frame.
//!   Transforms on `/tf_static` hold at every time. Default frames: every child frame of the
//!   static transforms, sorted by name; when there are none, every child frame seen, less the
//!   trajectory's own frame and its ancestors.
//! - **Gripper** (optional): `std_msgs/msg/Float64` or `json` `{"value": x}` on `/gripper`,
//!   held from each message to the next and sampled at the trajectory's times.
//!
//! Times come from the message's own stamp, or the log time when the stamp is absent or zero,
//! and are sorted. Channels that play no part are skipped without decoding their payloads.
//! With no dimension given, data whose positions have `z = 0` and whose frames turn only
//! about `z` is read as 2D; in 3D the trajectory's orientations become the demonstration's
//! orientation channel. Forcing 2D on spatial data projects it onto the plane (yaw kept).
//!
//! # Example: read one recording
//! ```
//! use tpgp_core::mcap::{ReadOptions, read_demonstration};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/pick_place/train");
//! let r = read_demonstration(&dir.join("demo_000.mcap"), &ReadOptions::default())?;
//! assert_eq!(r.frame_names, ["object", "place"]); // the static TF children, sorted
//! assert_eq!(r.trajectory_topic, "/pose");
//! assert_eq!(r.gripper_topic.as_deref(), Some("/gripper"));
//! assert_eq!(r.demo.dim(), 3);
//! assert_eq!(r.demo.frames().len(), 2);
//! assert!(r.demo.len() > 100 && r.demo.gripper().is_some());
//! # Ok(())
//! # }
//! ```

mod assemble;
mod cdr;
mod decode;
mod frames;
mod inspect;
mod json;
mod msgdef;
mod protobuf;
mod read;
mod record;
mod ros;
mod rosbag2;
mod scan;
mod scene;
mod sources;
mod sqlite;
mod storage;
#[cfg(test)]
mod tests;
mod tf;
mod write;

use std::path::PathBuf;

pub use decode::DEFAULT_GRIPPER_TOPIC;
pub use inspect::{ChannelInfo, Inventory, inspect, inspect_bytes, inspect_with};
pub use read::{
    ReadLimits, ReadOptions, Recording, read_demonstration, read_demonstration_bytes,
    read_demonstrations, read_demonstrations_with, read_source,
};
pub use scene::{Scene, read_scene};
pub use sources::{Source, expand_inputs};
pub use write::{
    Compression, FoxgloveRollout, RolloutState, Ros2WriteOptions, write_demonstration_ros2,
    write_rollout_foxglove,
};

use crate::demo::DemoError;
use crate::geometry::Pose;

/// `ros2msg` schema text of `geometry_msgs/msg/PoseStamped`, dependencies appended.
pub const POSE_STAMPED_SCHEMA: &str = ros::POSE_STAMPED_MSG;
/// `ros2msg` schema text of `tf2_msgs/msg/TFMessage`, dependencies appended.
pub const TF_MESSAGE_SCHEMA: &str = ros::TF_MESSAGE_MSG;

/// CDR payload of a `geometry_msgs/msg/PoseStamped` (little endian); `orientation` is
/// `[x, y, z, w]`.
pub fn encode_pose_stamped(
    stamp_ns: i64,
    frame_id: &str,
    position: [f64; 3],
    orientation: [f64; 4],
) -> Vec<u8> {
    cdr::encode_pose_stamped(stamp_ns, frame_id, position, orientation)
}

/// CDR payload of a `tf2_msgs/msg/TFMessage` holding one transform `parent -> name` per
/// frame, all stamped `stamp_ns`.
pub fn encode_tf_message(stamp_ns: i64, parent: &str, frames: &[(String, Pose)]) -> Vec<u8> {
    let t: Vec<RawTransform> = frames
        .iter()
        .map(|(name, f)| {
            let q = f.rotation.quaternion();
            RawTransform {
                stamp_ns: Some(stamp_ns),
                parent: parent.to_string(),
                child: name.clone(),
                translation: [f.translation.x, f.translation.y, f.translation.z],
                rotation: Some([q.i, q.j, q.k, q.w]),
            }
        })
        .collect();
    cdr::encode_tf_message(stamp_ns, &t)
}

/// First four bytes of a zstd frame: rosbag2 with per-message compression puts them where a
/// CDR encapsulation header belongs.
pub(crate) const ZSTD_MAGIC: [u8; 4] = [0x28, 0xb5, 0x2f, 0xfd];

/// What went wrong reading or writing MCAP data. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum McapError {
    /// The output could not be written safely ([`crate::file`]).
    #[error(transparent)]
    Output(#[from] crate::file::FileError),
    /// The file or directory could not be read or written.
    #[error("{}: {action}: {source}", path.display())]
    Io {
        /// The path.
        path: PathBuf,
        /// What was being done ("cannot read", "cannot create temporary file", ...).
        action: &'static str,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The MCAP container is damaged or cut short.
    #[error("{}: not a readable MCAP file (truncated or corrupt): {source}", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// The MCAP library's error.
        source: ::mcap::McapError,
    },
    /// A record of the MCAP container does not parse.
    #[error("{}: not a readable MCAP file (truncated or corrupt): {what}", path.display())]
    CorruptRecord {
        /// The file.
        path: PathBuf,
        /// Which record and field, and why.
        what: String,
    },
    /// An input path holds nothing to read.
    #[error("{}: {what}", path.display())]
    NoInputs {
        /// The path given.
        path: PathBuf,
        /// What was expected there.
        what: String,
    },
    /// A rosbag2 directory that cannot be read as MCAP.
    #[error("{}: rosbag2 directory: {what}", path.display())]
    Rosbag {
        /// The bag directory.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// No trajectory channel at all.
    #[error(
        "{}: no trajectory topic: expected a channel of geometry_msgs/msg/PoseStamped, nav_msgs/msg/Odometry, PoseWithCovarianceStamped or TransformStamped (cdr) or foxglove.PoseInFrame (protobuf or json), or a TF frame named with --pose-frame; channels present: {topics}",
        path.display()
    )]
    NoPoseTopic {
        /// The file or bag.
        path: PathBuf,
        /// The channels present, as `topic [schema]`.
        topics: String,
    },
    /// More than one trajectory channel and none chosen.
    #[error(
        "{}: {} possible trajectory topics ({}); choose one with --pose-topic",
        path.display(), candidates.len(), candidates.join(", ")
    )]
    AmbiguousPoseTopic {
        /// The file or bag.
        path: PathBuf,
        /// The candidate topics.
        candidates: Vec<String>,
    },
    /// The chosen trajectory topic is not in the file.
    #[error("{}: trajectory topic {topic} not found; channels present: {topics}", path.display())]
    PoseTopicNotFound {
        /// The file or bag.
        path: PathBuf,
        /// The topic asked for.
        topic: String,
        /// The channels present.
        topics: String,
    },
    /// A selected topic's message definition cannot be used.
    #[error("{}: topic {topic} ({schema}): message definition: {what}", path.display())]
    BadSchema {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// The schema name.
        schema: String,
        /// What is wrong with it.
        what: String,
    },
    /// A selected topic carries a schema or encoding tpgp cannot decode.
    #[error(
        "{}: topic {topic} has schema '{schema}' with message encoding '{encoding}'; expected {expected}",
        path.display()
    )]
    UnsupportedSchema {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Its schema name (empty when it has none).
        schema: String,
        /// Its message encoding.
        encoding: String,
        /// What would have been accepted.
        expected: &'static str,
    },
    /// A message payload does not decode as its schema says.
    #[error(
        "{}: topic {topic} ({schema}), message {index}: field {field}: expected {expected}",
        path.display()
    )]
    Decode {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// The schema name.
        schema: String,
        /// Index of the message on its topic (0-based).
        index: usize,
        /// The field being read (a dotted path).
        field: Box<str>,
        /// What was expected there.
        expected: String,
    },
    /// rosbag2 compressed each payload on its own ("compression_mode: message").
    #[error(
        "{}: topic {topic}: message payloads are zstd-compressed one by one (rosbag2 per-message compression); tpgp reads plain or chunk-compressed MCAP: record without `--compression-mode message` (MCAP storage presets compress chunks instead) or convert the bag with `ros2 bag convert`",
        path.display()
    )]
    CompressedPayload {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
    },
    /// The trajectory topic has no messages.
    #[error("{}: trajectory topic {topic} has no messages", path.display())]
    EmptyTrajectory {
        /// The file or bag.
        path: PathBuf,
        /// The topic.
        topic: String,
    },
    /// NaN or infinity in a pose.
    #[error("{}: topic {topic}, message {index}: {field} is not finite ({value})", path.display())]
    NonFinite {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Index of the message on its topic.
        index: usize,
        /// The field.
        field: String,
        /// The value.
        value: f64,
    },
    /// A quaternion of zero length.
    #[error(
        "{}: topic {topic}, message {index}: {field} is the zero quaternion; expected a unit quaternion",
        path.display()
    )]
    ZeroQuaternion {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Index of the message on its topic.
        index: usize,
        /// The field.
        field: String,
    },
    /// The trajectory switches frame mid-way.
    #[error(
        "{}: topic {topic}: message {index} is in frame '{got}' but the first message is in '{expected}'",
        path.display()
    )]
    MixedTrajectoryFrames {
        /// The file or bag.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Index of the (time-sorted) message.
        index: usize,
        /// Its frame.
        got: String,
        /// The first message's frame.
        expected: String,
    },
    /// A requested task frame has no transform.
    #[error("{}: frame '{frame}' not found; frames in the transforms: {}", path.display(), list_or_none(available))]
    FrameNotFound {
        /// The file or bag.
        path: PathBuf,
        /// The frame asked for.
        frame: String,
        /// The child frames that exist.
        available: Vec<String>,
    },
    /// No task frame could be chosen.
    #[error(
        "{}: no task frames: expected transforms on /tf_static or /tf (tf2_msgs/msg/TFMessage) or foxglove.FrameTransforms; frames in the transforms: {}",
        path.display(), list_or_none(available)
    )]
    NoFrames {
        /// The file or bag.
        path: PathBuf,
        /// The child frames that exist (none of them usable as a task frame).
        available: Vec<String>,
    },
    /// More candidate task frames than are taken by default.
    #[error(
        "{}: {count} candidate task frames ({frames}), more than the {limit} taken by default; name the task frames with --frame NAME (repeat it)",
        path.display()
    )]
    TooManyFrames {
        /// The file or bag.
        path: PathBuf,
        /// How many candidates.
        count: usize,
        /// Some of their names.
        frames: String,
        /// The most taken by default.
        limit: usize,
    },
    /// A task frame's transform chain does not reach the trajectory's frame.
    #[error(
        "{}: frame '{frame}' is not connected to the trajectory frame '{trajectory_frame}' (its chain: {chain})",
        path.display()
    )]
    FrameNotConnected {
        /// The file or bag.
        path: PathBuf,
        /// The task frame.
        frame: String,
        /// The trajectory's frame.
        trajectory_frame: String,
        /// The chain of parents that was followed.
        chain: String,
    },
    /// A recording over one of the [`ReadLimits`].
    #[error(
        "{}: {what}, over the limit of {limit} {unit} (ReadLimits::{field}); if the file is genuine, raise the limit (tpgp: {flag})",
        path.display()
    )]
    LimitExceeded {
        /// The file.
        path: PathBuf,
        /// What went over.
        what: String,
        /// The limit in force.
        limit: u64,
        /// Its unit ("samples", "messages", "bytes").
        unit: &'static str,
        /// The [`ReadLimits`] field that sets it.
        field: &'static str,
        /// The `tpgp` option that sets it.
        flag: &'static str,
    },
    /// Dimension other than 2 or 3 requested.
    #[error("dimension must be 2 or 3, got {0}")]
    BadDimension(usize),
    /// The data read does not form a valid demonstration.
    #[error("{}: {source}", path.display())]
    Demo {
        /// The file or bag.
        path: PathBuf,
        /// What is wrong with it.
        source: DemoError,
    },
    /// Recordings of one set disagree.
    #[error("{}: {what}", path.display())]
    Inconsistent {
        /// The odd recording.
        path: PathBuf,
        /// How it differs from the first.
        what: String,
    },
    /// Arguments to a writer that do not fit together.
    #[error("{}: {what}", path.display())]
    InvalidInput {
        /// The output path.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// The MCAP writer failed.
    #[error("{}: writing MCAP failed: {source}", path.display())]
    Write {
        /// The output path.
        path: PathBuf,
        /// The MCAP library's error.
        source: ::mcap::McapError,
    },
}

fn list_or_none(v: &[String]) -> String {
    if v.is_empty() { "(none)".to_string() } else { v.join(", ") }
}

/// A payload that does not decode; the reader adds file, topic and schema.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum DecodeError {
    /// A zstd frame where a CDR header belongs.
    Compressed,
    /// A field that is missing or malformed.
    Field { field: String, expected: String },
    /// The message decodes to more values than [`ReadLimits::max_message_entries`].
    Limit { limit: usize },
}

impl DecodeError {
    pub(crate) fn new(field: impl Into<String>, expected: impl Into<String>) -> Self {
        Self::Field { field: field.into(), expected: expected.into() }
    }

    /// The same error one level up: `name` is prepended to the field path.
    pub(crate) fn within(self, name: &str) -> Self {
        match self {
            Self::Field { field, expected } => {
                let field = if field.is_empty() {
                    name.to_string()
                } else if field.starts_with('[') {
                    format!("{name}{field}")
                } else if field.starts_with('(') {
                    format!("{name} {field}")
                } else {
                    format!("{name}.{field}")
                };
                Self::Field { field, expected }
            }
            other => other,
        }
    }
}

/// A decoded value and the stamp it carried, if any.
pub(crate) struct Decoded<T> {
    pub(crate) stamp_ns: Option<i64>,
    pub(crate) value: T,
}

/// A pose as it appears in a message, before validation.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct RawPose {
    pub(crate) frame_id: String,
    pub(crate) position: [f64; 3],
    /// `[x, y, z, w]`.
    pub(crate) orientation: [f64; 4],
}

/// One parent -> child transform as it appears in a message.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct RawTransform {
    pub(crate) stamp_ns: Option<i64>,
    pub(crate) parent: String,
    pub(crate) child: String,
    pub(crate) translation: [f64; 3],
    /// `[x, y, z, w]`; `None` when the message left it out (identity).
    pub(crate) rotation: Option<[f64; 4]>,
}

/// Entry points for the fuzz targets in `fuzz/`: each runs every payload decoder of one
/// encoding on arbitrary bytes. The decoders themselves stay private; this is no stable API.
#[doc(hidden)]
pub mod fuzzing {
    use super::{cdr, json, msgdef, protobuf, ros};

    /// Run the schema-driven CDR decoder with the standard definition of every type tpgp
    /// reads on `data`; how many accepted it.
    pub fn cdr(data: &[u8]) -> usize {
        ros::fuzz_standard(data, LIMIT)
    }

    /// Parse a message definition and decode a payload with it: `data` is the definition
    /// text, a NUL byte, then the payload. How many values it decoded to.
    pub fn cdr_schema(data: &[u8]) -> usize {
        let split = data.iter().position(|b| *b == 0).unwrap_or(data.len());
        let Ok(text) = std::str::from_utf8(&data[..split]) else { return 0 };
        let Ok(def) = msgdef::MsgDef::parse("fuzz/Message", text) else { return 0 };
        let payload = data.get(split + 1..).unwrap_or(&[]);
        let mut budget = cdr::Budget::new(LIMIT);
        match cdr::decode(&def, payload, &mut budget) {
            Ok(_) => LIMIT - budget.entries_left,
            Err(_) => 0,
        }
    }

    /// Read `data` as a rosbag2 sqlite3 database (written to a temporary `.db3` file):
    /// inspect it, then read it as a demonstration. How many of the two succeeded.
    pub fn sqlite(data: &[u8]) -> usize {
        let path = std::env::temp_dir().join(format!("tpgp-fuzz-{}.db3", std::process::id()));
        if std::fs::write(&path, data).is_err() {
            return 0;
        }
        let source = super::Source { path: path.clone(), files: vec![path.clone()] };
        let inspected = usize::from(super::inspect(&source).is_ok());
        let read = usize::from(super::read_source(&source, &Default::default()).is_ok());
        let _ = std::fs::remove_file(&path);
        inspected + read
    }

    /// The per-message value budget the fuzz entry points decode under.
    const LIMIT: usize = 100_000;

    /// Run the protobuf decoders (PoseInFrame, FrameTransform, FrameTransforms) on `data`.
    pub fn protobuf(data: &[u8]) -> usize {
        usize::from(protobuf::pose_in_frame(data).is_ok())
            + usize::from(protobuf::frame_transform(data).is_ok())
            + usize::from(protobuf::frame_transforms(data, LIMIT).is_ok())
    }

    /// Run the JSON decoders (PoseInFrame, FrameTransform(s), gripper) on `data`.
    pub fn json(data: &[u8]) -> usize {
        usize::from(json::pose_in_frame(data, LIMIT).is_ok())
            + usize::from(json::frame_transform(data, LIMIT).is_ok())
            + usize::from(json::frame_transforms(data, LIMIT).is_ok())
            + usize::from(json::gripper(data, LIMIT).is_ok())
    }
}
