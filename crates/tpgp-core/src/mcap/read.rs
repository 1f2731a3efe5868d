//! Reading: expand inputs into recordings, scan each file once with the linear reader, decode
//! only the channels that matter, then assemble a [`Demonstration`].

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use super::record::{self, Parsed};
use super::{DecodeError, McapError, RawPose, RawTransform, cdr, json, protobuf};
use crate::demo::Demonstration;
use crate::geometry::Pose;

/// Choices for reading a recording. `Default` detects everything.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReadOptions {
    /// Topic of the trajectory; `None` detects it (exactly one candidate must exist).
    pub pose_topic: Option<String>,
    /// Task frames to use, in this order; `None` takes every static child frame by name.
    pub frames: Option<Vec<String>>,
    /// Force 2 or 3 dimensions; `None` detects planar data.
    pub dim: Option<usize>,
    /// Caps on what one recording may hold.
    pub limits: ReadLimits,
}

/// Caps on one recording, so that a huge or malicious log fails with
/// [`McapError::LimitExceeded`] instead of exhausting memory. Files are streamed: memory
/// grows with what is decoded (bounded by these caps), never with the file size.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReadLimits {
    /// Most trajectory samples in one demonstration (per candidate trajectory topic).
    pub max_samples: usize,
    /// Most messages decoded from one recording: trajectory, transform and gripper messages
    /// (messages on topics tpgp does not use are skipped undecoded and not counted).
    pub max_messages: usize,
    /// Largest record in bytes: a message, schema or other record, also inside a chunk.
    pub max_record_bytes: usize,
}

impl ReadLimits {
    /// Default [`ReadLimits::max_samples`]: far beyond what a GP is trained on.
    pub const DEFAULT_MAX_SAMPLES: usize = 1_000_000;
    /// Default [`ReadLimits::max_messages`].
    pub const DEFAULT_MAX_MESSAGES: usize = 10_000_000;
    /// Default [`ReadLimits::max_record_bytes`] (256 MiB).
    pub const DEFAULT_MAX_RECORD_BYTES: usize = 256 << 20;
}

impl Default for ReadLimits {
    fn default() -> Self {
        Self {
            max_samples: Self::DEFAULT_MAX_SAMPLES,
            max_messages: Self::DEFAULT_MAX_MESSAGES,
            max_record_bytes: Self::DEFAULT_MAX_RECORD_BYTES,
        }
    }
}

/// One demonstration read from a file or bag, with where it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// The demonstration (times relative to the first trajectory sample).
    pub demo: Demonstration,
    /// Names of the task frames, in the order of `demo.frames()`.
    pub frame_names: Vec<String>,
    /// The topic the trajectory came from.
    pub trajectory_topic: String,
    /// The trajectory's frame id (the world of the demonstration).
    pub trajectory_frame: String,
    /// The topic the gripper came from, when there was one.
    pub gripper_topic: Option<String>,
    /// The file or bag directory given.
    pub source: PathBuf,
    /// The `.mcap` files read, in order.
    pub files: Vec<PathBuf>,
    /// Absolute time of the first sample, nanoseconds.
    pub start_ns: i64,
    /// Samples dropped because they repeated the previous sample's time.
    pub duplicates_dropped: usize,
}

/// A recording on disk: one `.mcap` file, or the splits of one rosbag2 directory.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Source {
    /// The file or bag directory.
    pub path: PathBuf,
    /// The `.mcap` files, in reading order.
    pub files: Vec<PathBuf>,
}

/// One channel of a recording, as listed by [`inspect`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Topic name.
    pub topic: String,
    /// Schema name (empty when the channel has none).
    pub schema: String,
    /// Schema encoding (`ros2msg`, `protobuf`, `jsonschema`, ...).
    pub schema_encoding: String,
    /// Message encoding (`cdr`, `protobuf`, `json`, ...).
    pub message_encoding: String,
    /// Messages on the channel.
    pub messages: u64,
    /// Earliest log time, nanoseconds.
    pub first_log_ns: u64,
    /// Latest log time, nanoseconds.
    pub last_log_ns: u64,
}

/// What a recording holds, without decoding any payload.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Inventory {
    /// The recording.
    pub source: Source,
    /// Its channels, by topic.
    pub channels: Vec<ChannelInfo>,
    /// Bytes in its files.
    pub bytes: u64,
}

impl Inventory {
    /// Messages in all channels.
    pub fn messages(&self) -> u64 {
        self.channels.iter().map(|c| c.messages).sum()
    }
    /// Seconds from the first to the last log time.
    pub fn duration_s(&self) -> f64 {
        let live = || self.channels.iter().filter(|c| c.messages > 0);
        let first = live().map(|c| c.first_log_ns).min();
        let last = live().map(|c| c.last_log_ns).max();
        match (first, last) {
            (Some(a), Some(b)) => b.saturating_sub(a) as f64 * 1e-9,
            _ => 0.0,
        }
    }
}

fn io_err<'a>(
    path: &'a Path,
    action: &'static str,
) -> impl FnOnce(std::io::Error) -> McapError + 'a {
    move |source| McapError::Io { path: path.to_path_buf(), action, source }
}

fn is_mcap(p: &Path) -> bool {
    p.extension().is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
}

/// Largest `metadata.yaml` read whole.
const MAX_METADATA_BYTES: u64 = 16 << 20;

/// The file list of a rosbag2 directory, from `metadata.yaml` (`relative_file_paths`), else
/// its `.mcap` files by name.
fn bag_files(dir: &Path) -> Result<Vec<PathBuf>, McapError> {
    let meta_path = dir.join("metadata.yaml");
    let size = std::fs::metadata(&meta_path).map_err(io_err(&meta_path, "cannot read"))?.len();
    if size > MAX_METADATA_BYTES {
        return Err(McapError::Rosbag {
            path: dir.to_path_buf(),
            what: format!(
                "metadata.yaml is {size} bytes; a rosbag2 metadata file is a few KiB (at most {MAX_METADATA_BYTES} bytes are read)"
            ),
        });
    }
    let meta = std::fs::read_to_string(&meta_path).map_err(io_err(&meta_path, "cannot read"))?;
    if let Some(id) = yaml_scalar(&meta, "storage_identifier") {
        if id != "mcap" {
            return Err(McapError::Rosbag {
                path: dir.to_path_buf(),
                what: format!(
                    "storage_identifier is '{id}'; only MCAP storage is read (record with `ros2 bag record -s mcap` or convert)"
                ),
            });
        }
    }
    if let Some(mode) = yaml_scalar(&meta, "compression_mode") {
        let format = yaml_scalar(&meta, "compression_format").unwrap_or_default();
        if mode.eq_ignore_ascii_case("file") && !format.is_empty() {
            return Err(McapError::Rosbag {
                path: dir.to_path_buf(),
                what: format!(
                    "the bag's files are compressed whole ({format}); decompress them or convert the bag"
                ),
            });
        }
    }
    let listed = yaml_list(&meta, "relative_file_paths");
    let files: Vec<PathBuf> = if listed.is_empty() {
        let mut found = mcap_files_in(dir)?;
        found.sort();
        found
    } else {
        listed.iter().map(|f| dir.join(f)).collect()
    };
    if files.is_empty() {
        return Err(McapError::Rosbag {
            path: dir.to_path_buf(),
            what: "no .mcap files listed in metadata.yaml or present".to_string(),
        });
    }
    Ok(files)
}

fn mcap_files_in(dir: &Path) -> Result<Vec<PathBuf>, McapError> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io_err(dir, "cannot list directory"))? {
        let p = entry.map_err(io_err(dir, "cannot list directory"))?.path();
        if p.is_file() && is_mcap(&p) {
            out.push(p);
        }
    }
    Ok(out)
}

fn unquote(s: &str) -> String {
    s.trim().trim_matches(|c| c == '"' || c == '\'').to_string()
}

/// `key: value` anywhere in a YAML text (enough for rosbag2's flat scalars).
fn yaml_scalar(text: &str, key: &str) -> Option<String> {
    text.lines().find_map(|l| {
        let rest = l.trim_start().strip_prefix(key)?.strip_prefix(':')?;
        let v = unquote(rest);
        (!v.is_empty()).then_some(v)
    })
}

/// Items of a block list `key:\n  - a\n  - b`, or a flow list `key: [a, b]`.
fn yaml_list(text: &str, key: &str) -> Vec<String> {
    let mut lines = text.lines();
    while let Some(l) = lines.next() {
        let Some(rest) = l.trim_start().strip_prefix(key).and_then(|r| r.strip_prefix(':')) else {
            continue;
        };
        let rest = rest.trim();
        if let Some(inner) = rest.strip_prefix('[').and_then(|r| r.strip_suffix(']')) {
            return inner.split(',').map(unquote).filter(|s| !s.is_empty()).collect();
        }
        let mut out = Vec::new();
        for l in lines.by_ref() {
            match l.trim_start().strip_prefix("- ") {
                Some(item) => out.push(unquote(item)),
                None if l.trim().is_empty() => {}
                None => break,
            }
        }
        return out;
    }
    Vec::new()
}

/// Expand inputs into recordings: a `.mcap` file is one; a directory with `metadata.yaml` is
/// one rosbag2 bag; any other directory contributes its `.mcap` files and its bag
/// subdirectories, sorted by name.
pub fn expand_inputs(inputs: &[PathBuf]) -> Result<Vec<Source>, McapError> {
    let mut out = Vec::new();
    for input in inputs {
        let meta = std::fs::metadata(input).map_err(io_err(input, "cannot read"))?;
        if meta.is_file() {
            out.push(Source { path: input.clone(), files: vec![input.clone()] });
        } else if input.join("metadata.yaml").is_file() {
            out.push(Source { path: input.clone(), files: bag_files(input)? });
        } else {
            let mut entries = Vec::new();
            for entry in std::fs::read_dir(input).map_err(io_err(input, "cannot list directory"))? {
                entries.push(entry.map_err(io_err(input, "cannot list directory"))?.path());
            }
            entries.sort();
            let before = out.len();
            for p in entries {
                if p.is_file() && is_mcap(&p) {
                    out.push(Source { path: p.clone(), files: vec![p] });
                } else if p.is_dir() && p.join("metadata.yaml").is_file() {
                    let files = bag_files(&p)?;
                    out.push(Source { path: p, files });
                }
            }
            if out.len() == before {
                return Err(McapError::NoInputs {
                    path: input.clone(),
                    what: "directory holds no .mcap files and no rosbag2 bags (metadata.yaml)"
                        .to_string(),
                });
            }
        }
    }
    if out.is_empty() {
        return Err(McapError::NoInputs {
            path: PathBuf::from("(no inputs)"),
            what: "give at least one .mcap file, rosbag2 directory or folder".to_string(),
        });
    }
    Ok(out)
}

/// How a channel's payloads are handled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Decoder {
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

const POSE_EXPECTED: &str =
    "geometry_msgs/msg/PoseStamped (cdr) or foxglove.PoseInFrame (protobuf or json)";
const TF_EXPECTED: &str = "tf2_msgs/msg/TFMessage (cdr) or foxglove.FrameTransforms / foxglove.FrameTransform (protobuf or json)";
const GRIPPER_EXPECTED: &str = "std_msgs/msg/Float64 (cdr) or json {\"value\": x}";
const GRIPPER_TOPIC: &str = "/gripper";
const TF_STATIC_TOPIC: &str = "/tf_static";

fn pose_decoder(encoding: &str, schema: &str) -> Option<Decoder> {
    match (encoding, schema) {
        ("cdr", "geometry_msgs/msg/PoseStamped" | "geometry_msgs/PoseStamped") => {
            Some(Decoder::PoseCdr)
        }
        ("protobuf", "foxglove.PoseInFrame") => Some(Decoder::PoseProtobuf),
        ("json", "foxglove.PoseInFrame") => Some(Decoder::PoseJson),
        _ => None,
    }
}

fn tf_decoder(encoding: &str, schema: &str) -> Option<Decoder> {
    match (encoding, schema) {
        ("cdr", "tf2_msgs/msg/TFMessage" | "tf2_msgs/TFMessage") => Some(Decoder::TfCdr),
        ("protobuf", "foxglove.FrameTransform") => Some(Decoder::TransformProtobuf),
        ("protobuf", "foxglove.FrameTransforms") => Some(Decoder::TransformsProtobuf),
        ("json", "foxglove.FrameTransform") => Some(Decoder::TransformJson),
        ("json", "foxglove.FrameTransforms") => Some(Decoder::TransformsJson),
        _ => None,
    }
}

fn schema_name(channel: &::mcap::Channel<'_>) -> String {
    channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default()
}

/// One trajectory sample before assembly.
struct Sample {
    time_ns: i64,
    index: usize,
    pose: RawPose,
}

/// One transform with the time it holds from (`None`: static, always).
struct TimedTransform {
    time_ns: Option<i64>,
    parent: String,
    pose: Pose,
}

/// Everything collected from the files of one recording.
#[derive(Default)]
struct Collected {
    /// Topic -> schema, for error messages.
    channels: BTreeMap<String, String>,
    /// Candidate trajectory topics and their samples.
    poses: BTreeMap<String, Vec<Sample>>,
    /// Child frame -> its transforms.
    transforms: BTreeMap<String, Vec<TimedTransform>>,
    /// Children of static transforms.
    static_children: BTreeSet<String>,
    gripper: Vec<(i64, f64)>,
    gripper_topic: Option<String>,
    /// Messages decoded per topic, for indices in errors.
    counts: HashMap<String, usize>,
    /// Messages decoded in all, against [`ReadLimits::max_messages`].
    decoded: usize,
}

impl Collected {
    fn topics(&self) -> String {
        if self.channels.is_empty() {
            return "(none)".to_string();
        }
        self.channels.iter().map(|(t, s)| format!("{t} [{s}]")).collect::<Vec<_>>().join(", ")
    }
}

/// Context of one message, for errors.
struct At<'a> {
    path: &'a Path,
    topic: &'a str,
    schema: &'a str,
    index: usize,
}

impl At<'_> {
    fn decode(&self, e: DecodeError) -> McapError {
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

    fn finite(&self, field: &str, values: &[f64]) -> Result<(), McapError> {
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

    fn quaternion(&self, field: &str, q: [f64; 4]) -> Result<UnitQuaternion<f64>, McapError> {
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

    fn transform(&self, t: &RawTransform) -> Result<Pose, McapError> {
        self.finite("translation", &t.translation)?;
        let rotation = match t.rotation {
            Some(q) => self.quaternion(&format!("rotation of '{}'", t.child), q)?,
            None => UnitQuaternion::identity(),
        };
        Ok(Pose { translation: Vector3::from(t.translation), rotation })
    }
}

fn classify(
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

fn handle(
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

/// Bytes handed to the MCAP reader per read: memory follows the records, not the file.
const READ_BLOCK: usize = 1 << 20;

/// What [`for_each_record`] reports.
enum Event<'a> {
    /// A channel, on its first sighting in the file.
    Channel(&'a Arc<::mcap::Channel<'static>>),
    /// A message on a channel already reported.
    Message { channel_id: u16, log_time: u64, data: &'a [u8] },
}

/// Fill `buf` from `input` as far as it goes; fewer bytes only at the end of the input.
fn read_full(input: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match input.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// The MCAP library's error, or [`McapError::LimitExceeded`] when it refused a record for
/// its length (a corrupt length field, or a genuinely huge record).
fn mcap_error(path: &Path, limits: &ReadLimits, source: ::mcap::McapError) -> McapError {
    let too_large = |what: String| McapError::LimitExceeded {
        path: path.to_path_buf(),
        what,
        limit: limits.max_record_bytes as u64,
        unit: "bytes",
        field: "max_record_bytes",
        flag: "--max-record-bytes",
    };
    match source {
        ::mcap::McapError::RecordTooLarge { opcode, len } => {
            too_large(format!("a record (opcode 0x{opcode:02x}) of {len} bytes"))
        }
        ::mcap::McapError::ChunkTooLarge(len) => too_large(format!("a chunk of {len} bytes")),
        source => McapError::Corrupt { path: path.to_path_buf(), source },
    }
}

/// The records of one file, streamed from `input` with chunks unpacked one record at a time,
/// schemas and channels linked as they come. Memory stays within the largest record.
fn for_each_record(
    path: &Path,
    mut input: impl Read,
    limits: &ReadLimits,
    mut on: impl FnMut(Event<'_>) -> Result<(), McapError>,
) -> Result<(), McapError> {
    use ::mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let corrupt = |source| mcap_error(path, limits, source);
    let bad_record = |what| McapError::CorruptRecord { path: path.to_path_buf(), what };
    // Lengths in a damaged file are untrusted: the limit keeps a corrupt record length from
    // making the reader allocate it, and reads come in blocks so a length that runs past the
    // end of the file fails at the end instead of reserving the whole length up front.
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default().with_record_length_limit(limits.max_record_bytes),
    );
    let mut links = ::mcap::read::ChannelAccumulator::<'static>::default();
    let mut seen: BTreeSet<u16> = BTreeSet::new();
    while let Some(event) = reader.next_event() {
        let (opcode, data) = match event.map_err(corrupt)? {
            LinearReadEvent::ReadRequest(need) => {
                let buf = reader.insert(need.min(READ_BLOCK));
                let n = read_full(&mut input, buf).map_err(io_err(path, "cannot read"))?;
                reader.notify_read(n);
                continue;
            }
            LinearReadEvent::Record { opcode, data } => (opcode, data),
        };
        match record::parse(opcode, data).map_err(bad_record)? {
            Parsed::Schema { header, data } => {
                links.add_schema_from_slice(header, data).map_err(corrupt)?
            }
            Parsed::Channel(channel) => {
                let id = channel.id;
                links.add_channel(channel).map_err(corrupt)?;
                // The summary repeats every channel: act on the first sighting only.
                if seen.insert(id) {
                    if let Some(c) = links.get(id) {
                        on(Event::Channel(&c))?;
                    }
                }
            }
            Parsed::Message { header, data } => {
                if !seen.contains(&header.channel_id) {
                    return Err(corrupt(::mcap::McapError::UnknownChannel(
                        header.sequence,
                        header.channel_id,
                    )));
                }
                on(Event::Message {
                    channel_id: header.channel_id,
                    log_time: header.log_time,
                    data,
                })?;
            }
            Parsed::Other => {}
        }
    }
    Ok(())
}

fn open(path: &Path) -> Result<std::fs::File, McapError> {
    std::fs::File::open(path).map_err(io_err(path, "cannot read"))
}

fn scan(
    path: &Path,
    input: impl Read,
    options: &ReadOptions,
    collected: &mut Collected,
) -> Result<(), McapError> {
    let limits = &options.limits;
    // Channel ids are per file; the decision for each is made once, from its schema alone,
    // so payloads of channels that play no part are never looked at.
    let mut decoders: HashMap<u16, (Decoder, String, String)> = HashMap::new();
    for_each_record(path, input, limits, |event| match event {
        Event::Channel(channel) => {
            let d = classify(path, channel, options, collected)?;
            decoders.insert(channel.id, (d, channel.topic.clone(), schema_name(channel)));
            Ok(())
        }
        Event::Message { channel_id, log_time, data } => {
            let Some((decoder, topic, schema)) = decoders.get(&channel_id) else {
                return Ok(());
            };
            if *decoder == Decoder::Skip {
                return Ok(());
            }
            if collected.decoded >= limits.max_messages {
                return Err(McapError::LimitExceeded {
                    path: path.to_path_buf(),
                    what: "the recording has more trajectory, transform and gripper messages"
                        .to_string(),
                    limit: limits.max_messages as u64,
                    unit: "messages",
                    field: "max_messages",
                    flag: "--max-messages",
                });
            }
            collected.decoded += 1;
            let count = collected.counts.entry(topic.clone()).or_default();
            let index = *count;
            *count += 1;
            let at = At { path, topic, schema, index };
            let log_ns = i64::try_from(log_time).unwrap_or(i64::MAX);
            handle(*decoder, &at, limits, log_ns, data, collected)
        }
    })
}

/// The transform that holds at `t0`: the latest static-or-earlier one; when all come later,
/// the earliest (a frame first published just after the recording starts).
fn pick(list: &[TimedTransform], t0: i64) -> Option<&TimedTransform> {
    let key = |t: &&TimedTransform| t.time_ns.unwrap_or(i64::MIN);
    list.iter()
        .filter(|t| t.time_ns.is_none_or(|s| s <= t0))
        .max_by_key(key)
        .or_else(|| list.iter().min_by_key(key))
}

/// Walk from `frame` to the root of its tree at time `t0`: the pose of `frame` in the root,
/// the root's name, and the chain followed.
fn chain_to_root(
    transforms: &BTreeMap<String, Vec<TimedTransform>>,
    frame: &str,
    t0: i64,
) -> Result<(Pose, String, Vec<String>), Vec<String>> {
    let mut pose = Pose::identity();
    let mut current = frame.to_string();
    let mut chain = vec![current.clone()];
    while let Some(list) = transforms.get(&current) {
        let Some(t) = pick(list, t0) else { break };
        pose = t.pose.compose(&pose);
        current = t.parent.clone();
        if chain.contains(&current) || chain.len() > 256 {
            chain.push(current);
            return Err(chain);
        }
        chain.push(current.clone());
    }
    Ok((pose, current, chain))
}

fn frame_pose(
    path: &Path,
    transforms: &BTreeMap<String, Vec<TimedTransform>>,
    frame: &str,
    trajectory_frame: &str,
    t0: i64,
) -> Result<Pose, McapError> {
    let not_connected = |chain: Vec<String>| McapError::FrameNotConnected {
        path: path.to_path_buf(),
        frame: frame.to_string(),
        trajectory_frame: trajectory_frame.to_string(),
        chain: chain.join(" -> "),
    };
    let (root_from_frame, root, chain) =
        chain_to_root(transforms, frame, t0).map_err(not_connected)?;
    if trajectory_frame.is_empty() {
        // A trajectory without a frame id lives in the root of the frame tree.
        return Ok(root_from_frame);
    }
    if chain.iter().any(|c| c == trajectory_frame) {
        // The trajectory frame sits on the frame's own chain: compose only up to it.
        let (to_traj, _, _) = chain_to_root_until(transforms, frame, trajectory_frame, t0);
        return Ok(to_traj);
    }
    let (root_from_traj, traj_root, traj_chain) =
        chain_to_root(transforms, trajectory_frame, t0).map_err(not_connected)?;
    if traj_root != root {
        let mut all = chain;
        all.push(format!("(trajectory frame chain: {})", traj_chain.join(" -> ")));
        return Err(not_connected(all));
    }
    Ok(root_from_traj.inverse().compose(&root_from_frame))
}

fn chain_to_root_until(
    transforms: &BTreeMap<String, Vec<TimedTransform>>,
    frame: &str,
    stop: &str,
    t0: i64,
) -> (Pose, String, Vec<String>) {
    let mut pose = Pose::identity();
    let mut current = frame.to_string();
    let mut chain = vec![current.clone()];
    while current != stop {
        let Some(list) = transforms.get(&current) else { break };
        let Some(t) = pick(list, t0) else { break };
        pose = t.pose.compose(&pose);
        current = t.parent.clone();
        chain.push(current.clone());
        if chain.len() > 256 {
            break;
        }
    }
    (pose, current, chain)
}

/// Names of the trajectory frame and its ancestors: never task frames by default.
fn ancestry(
    transforms: &BTreeMap<String, Vec<TimedTransform>>,
    frame: &str,
    t0: i64,
) -> Vec<String> {
    match chain_to_root(transforms, frame, t0) {
        Ok((_, _, chain)) | Err(chain) => chain,
    }
}

fn hold_at(samples: &[(i64, f64)], t: i64) -> f64 {
    // Zero-order hold; before the first message, its value.
    let i = samples.partition_point(|(s, _)| *s <= t);
    samples.get(i.saturating_sub(1)).map_or(0.0, |(_, v)| *v)
}

fn assemble(
    source: &Source,
    options: &ReadOptions,
    mut c: Collected,
) -> Result<Recording, McapError> {
    let path = source.path.as_path();
    if let Some(dim) = options.dim {
        if dim != 2 && dim != 3 {
            return Err(McapError::BadDimension(dim));
        }
    }
    let topic = match &options.pose_topic {
        Some(t) => {
            if !c.poses.contains_key(t) {
                return Err(McapError::PoseTopicNotFound {
                    path: path.to_path_buf(),
                    topic: t.clone(),
                    topics: c.topics(),
                });
            }
            t.clone()
        }
        None => {
            let candidates: Vec<String> = c.poses.keys().cloned().collect();
            match candidates.as_slice() {
                [] => {
                    return Err(McapError::NoPoseTopic {
                        path: path.to_path_buf(),
                        topics: c.topics(),
                    });
                }
                [one] => one.clone(),
                _ => {
                    return Err(McapError::AmbiguousPoseTopic {
                        path: path.to_path_buf(),
                        candidates,
                    });
                }
            }
        }
    };
    let mut samples = c.poses.remove(&topic).unwrap_or_default();
    if samples.is_empty() {
        return Err(McapError::EmptyTrajectory { path: path.to_path_buf(), topic });
    }
    samples.sort_by_key(|s| s.time_ns);
    let before = samples.len();
    samples.dedup_by_key(|s| s.time_ns);
    let duplicates_dropped = before - samples.len();
    let trajectory_frame = samples[0].pose.frame_id.clone();
    if let Some(s) = samples.iter().find(|s| s.pose.frame_id != trajectory_frame) {
        return Err(McapError::MixedTrajectoryFrames {
            path: path.to_path_buf(),
            topic,
            index: s.index,
            got: s.pose.frame_id.clone(),
            expected: trajectory_frame,
        });
    }
    let t0 = samples[0].time_ns;

    let available: Vec<String> = c.transforms.keys().cloned().collect();
    let frame_names: Vec<String> = match &options.frames {
        Some(names) => {
            for n in names {
                if !c.transforms.contains_key(n) {
                    return Err(McapError::FrameNotFound {
                        path: path.to_path_buf(),
                        frame: n.clone(),
                        available,
                    });
                }
            }
            names.clone()
        }
        None => {
            let exclude = ancestry(&c.transforms, &trajectory_frame, t0);
            let pool: Vec<String> = if c.static_children.is_empty() {
                available.clone()
            } else {
                c.static_children.iter().cloned().collect()
            };
            pool.into_iter().filter(|n| !exclude.contains(n)).collect()
        }
    };
    if frame_names.is_empty() {
        return Err(McapError::NoFrames { path: path.to_path_buf(), available });
    }
    let mut frames = Vec::with_capacity(frame_names.len());
    for n in &frame_names {
        frames.push(frame_pose(path, &c.transforms, n, &trajectory_frame, t0)?);
    }

    let positions: Vec<Vector3<f64>> =
        samples.iter().map(|s| Vector3::from(s.pose.position)).collect();
    let planar =
        positions.iter().all(|p| p.z.abs() <= 1e-9) && frames.iter().all(|f| f.is_planar(1e-9));
    let dim = options.dim.unwrap_or(if planar { 2 } else { 3 });
    let times: Vec<f64> = samples.iter().map(|s| (s.time_ns - t0) as f64 * 1e-9).collect();
    let demo_err = |source| McapError::Demo { path: path.to_path_buf(), source };
    let mut demo = if dim == 2 {
        let flat: Vec<Vector3<f64>> =
            positions.iter().map(|p| Vector3::new(p.x, p.y, 0.0)).collect();
        let mut planar_frames = Vec::with_capacity(frames.len());
        for f in &frames {
            let yaw = yaw_of(&f.rotation);
            planar_frames.push(Pose::planar(f.translation.x, f.translation.y, yaw).map_err(
                |e| McapError::Inconsistent { path: path.to_path_buf(), what: e.to_string() },
            )?);
        }
        Demonstration::new(2, times, flat, planar_frames).map_err(demo_err)?
    } else {
        let orientations: Vec<UnitQuaternion<f64>> = samples
            .iter()
            .map(|s| {
                let q = s.pose.orientation;
                UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2]))
            })
            .collect();
        Demonstration::new(3, times, positions, frames)
            .and_then(|d| d.with_orientations(orientations))
            .map_err(demo_err)?
    };
    let gripper_topic = if c.gripper.is_empty() { None } else { c.gripper_topic.clone() };
    if !c.gripper.is_empty() {
        c.gripper.sort_by_key(|g| g.0);
        let g: Vec<f64> = samples.iter().map(|s| hold_at(&c.gripper, s.time_ns)).collect();
        demo = demo.with_gripper(g).map_err(demo_err)?;
    }
    Ok(Recording {
        demo,
        frame_names,
        trajectory_topic: topic,
        trajectory_frame,
        gripper_topic,
        source: source.path.clone(),
        files: source.files.clone(),
        start_ns: t0,
        duplicates_dropped,
    })
}

/// Heading of a rotation: the angle of its x axis in the plane (robust for near-planar input).
fn yaw_of(q: &UnitQuaternion<f64>) -> f64 {
    let x = q * Vector3::x();
    x.y.atan2(x.x)
}

/// Read one recording (a file, or the splits of a bag, in order).
pub fn read_source(source: &Source, options: &ReadOptions) -> Result<Recording, McapError> {
    let mut collected = Collected::default();
    for file in &source.files {
        scan(file, std::io::BufReader::new(open(file)?), options, &mut collected)?;
    }
    assemble(source, options, collected)
}

/// Read one demonstration from the bytes of one `.mcap` file held in memory; `name` only
/// names the source in errors and in the [`Recording`].
pub fn read_demonstration_bytes(
    bytes: &[u8],
    name: &Path,
    options: &ReadOptions,
) -> Result<Recording, McapError> {
    let source = Source { path: name.to_path_buf(), files: vec![name.to_path_buf()] };
    let mut collected = Collected::default();
    scan(name, bytes, options, &mut collected)?;
    assemble(&source, options, collected)
}

/// Read one `.mcap` file or rosbag2 directory as one demonstration.
pub fn read_demonstration(path: &Path, options: &ReadOptions) -> Result<Recording, McapError> {
    let sources = expand_inputs(std::slice::from_ref(&path.to_path_buf()))?;
    match sources.as_slice() {
        [one] => read_source(one, options),
        _ => Err(McapError::NoInputs {
            path: path.to_path_buf(),
            what: format!(
                "a single .mcap file or rosbag2 directory, but this holds {} recordings",
                sources.len()
            ),
        }),
    }
}

/// Read every recording under `inputs` (see [`expand_inputs`]), one demonstration each.
///
/// All must agree on the task frames; with no dimension given, a set that mixes planar and
/// spatial recordings is read as 3D throughout.
pub fn read_demonstrations(
    inputs: &[PathBuf],
    options: &ReadOptions,
) -> Result<Vec<Recording>, McapError> {
    read_demonstrations_with(inputs, options, &mut |_, _, _| {})
}

/// [`read_demonstrations`] that reports each recording before reading it, as
/// `(index, total, path)` (for progress bars).
pub fn read_demonstrations_with(
    inputs: &[PathBuf],
    options: &ReadOptions,
    progress: &mut dyn FnMut(usize, usize, &Path),
) -> Result<Vec<Recording>, McapError> {
    let sources = expand_inputs(inputs)?;
    let mut out = Vec::with_capacity(sources.len());
    for (i, s) in sources.iter().enumerate() {
        progress(i, sources.len(), &s.path);
        out.push(read_source(s, options)?);
    }
    if options.dim.is_none() && out.iter().any(|r| r.demo.dim() != out[0].demo.dim()) {
        let spatial = ReadOptions { dim: Some(3), ..options.clone() };
        return read_demonstrations_with(inputs, &spatial, progress);
    }
    if let Some(first) = out.first() {
        for r in &out[1..] {
            if r.frame_names != first.frame_names {
                return Err(McapError::Inconsistent {
                    path: r.source.clone(),
                    what: format!(
                        "task frames [{}] differ from [{}] in {}; pick them with --frame",
                        r.frame_names.join(", "),
                        first.frame_names.join(", "),
                        first.source.display()
                    ),
                });
            }
        }
    }
    Ok(out)
}

/// List a recording's channels with message counts and times, decoding no payload.
pub fn inspect(source: &Source) -> Result<Inventory, McapError> {
    inspect_with(source, &ReadLimits::default())
}

/// [`inspect`] under given limits (only [`ReadLimits::max_record_bytes`] applies).
pub fn inspect_with(source: &Source, limits: &ReadLimits) -> Result<Inventory, McapError> {
    let mut tally = Tally::default();
    for path in &source.files {
        let file = open(path)?;
        tally.bytes += file.metadata().map_err(io_err(path, "cannot read"))?.len();
        tally.add(path, std::io::BufReader::new(file), limits)?;
    }
    Ok(tally.finish(source))
}

/// [`inspect`] of the bytes of one `.mcap` file held in memory; `name` names it.
pub fn inspect_bytes(bytes: &[u8], name: &Path) -> Result<Inventory, McapError> {
    let mut tally = Tally { bytes: bytes.len() as u64, ..Tally::default() };
    tally.add(name, bytes, &ReadLimits::default())?;
    let source = Source { path: name.to_path_buf(), files: vec![name.to_path_buf()] };
    Ok(tally.finish(&source))
}

/// Channels and message counts gathered over the files of one recording.
#[derive(Default)]
struct Tally {
    by_topic: BTreeMap<(String, String), ChannelInfo>,
    bytes: u64,
}

impl Tally {
    fn add(&mut self, path: &Path, input: impl Read, limits: &ReadLimits) -> Result<(), McapError> {
        let by_topic = &mut self.by_topic;
        let mut keys: HashMap<u16, (String, String)> = HashMap::new();
        for_each_record(path, input, limits, |event| {
            match event {
                Event::Channel(c) => {
                    let key = (c.topic.clone(), schema_name(c));
                    by_topic.entry(key.clone()).or_insert_with(|| ChannelInfo {
                        topic: c.topic.clone(),
                        schema: schema_name(c),
                        schema_encoding: c
                            .schema
                            .as_ref()
                            .map(|s| s.encoding.clone())
                            .unwrap_or_default(),
                        message_encoding: c.message_encoding.clone(),
                        messages: 0,
                        first_log_ns: u64::MAX,
                        last_log_ns: 0,
                    });
                    keys.insert(c.id, key);
                }
                Event::Message { channel_id, log_time, .. } => {
                    if let Some(info) = keys.get(&channel_id).and_then(|k| by_topic.get_mut(k)) {
                        info.messages += 1;
                        info.first_log_ns = info.first_log_ns.min(log_time);
                        info.last_log_ns = info.last_log_ns.max(log_time);
                    }
                }
            }
            Ok(())
        })
    }

    fn finish(mut self, source: &Source) -> Inventory {
        for c in self.by_topic.values_mut() {
            if c.messages == 0 {
                c.first_log_ns = 0;
            }
        }
        Inventory {
            source: source.clone(),
            channels: self.by_topic.into_values().collect(),
            bytes: self.bytes,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaml_bits() {
        let meta = "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n  relative_file_paths:\n    - a_0.mcap\n    - \"a_1.mcap\"\n  duration:\n    nanoseconds: 5\n";
        assert_eq!(yaml_scalar(meta, "storage_identifier").as_deref(), Some("mcap"));
        assert_eq!(yaml_list(meta, "relative_file_paths"), vec!["a_0.mcap", "a_1.mcap"]);
        assert_eq!(
            yaml_list("relative_file_paths: [x.mcap, 'y.mcap']", "relative_file_paths"),
            vec!["x.mcap", "y.mcap"]
        );
    }

    #[test]
    fn hold() {
        let g = [(10, 1.0), (20, 2.0)];
        assert_eq!(hold_at(&g, 5), 1.0);
        assert_eq!(hold_at(&g, 10), 1.0);
        assert_eq!(hold_at(&g, 19), 1.0);
        assert_eq!(hold_at(&g, 25), 2.0);
    }

    #[test]
    fn chains_frames_through_parents() {
        let mut t = BTreeMap::new();
        let world_a = Pose::planar(1.0, 0.0, std::f64::consts::FRAC_PI_2).unwrap();
        let a_b = Pose::planar(2.0, 0.0, 0.0).unwrap();
        let world_base = Pose::planar(0.0, 5.0, 0.0).unwrap();
        t.insert(
            "a".to_string(),
            vec![TimedTransform { time_ns: None, parent: "world".into(), pose: world_a }],
        );
        t.insert(
            "b".to_string(),
            vec![
                TimedTransform { time_ns: Some(0), parent: "a".into(), pose: a_b },
                // A later pose must not be used for t0 = 5.
                TimedTransform { time_ns: Some(10), parent: "a".into(), pose: Pose::identity() },
            ],
        );
        t.insert(
            "base".to_string(),
            vec![TimedTransform { time_ns: None, parent: "world".into(), pose: world_base }],
        );
        let p = frame_pose(Path::new("x"), &t, "b", "world", 5).unwrap();
        // b's origin: world_a applied to (2, 0) = (1, 2).
        assert!((p.translation - Vector3::new(1.0, 2.0, 0.0)).norm() < 1e-12);
        let q = frame_pose(Path::new("x"), &t, "b", "base", 5).unwrap();
        assert!((q.translation - Vector3::new(1.0, -3.0, 0.0)).norm() < 1e-12);
        let r = frame_pose(Path::new("x"), &t, "b", "a", 5).unwrap();
        assert!((r.translation - Vector3::new(2.0, 0.0, 0.0)).norm() < 1e-12);
        assert!(matches!(
            frame_pose(Path::new("x"), &t, "b", "elsewhere", 5),
            Err(McapError::FrameNotConnected { .. })
        ));
        // A cycle is an error, not a hang.
        t.insert(
            "world".to_string(),
            vec![TimedTransform { time_ns: None, parent: "b".into(), pose: Pose::identity() }],
        );
        assert!(frame_pose(Path::new("x"), &t, "b", "zzz", 5).is_err());
    }
}
