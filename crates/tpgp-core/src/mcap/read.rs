//! Reading demonstrations: the options and limits, and the entry points that scan each file
//! of a recording ([`super::scan`]) and assemble a [`Demonstration`] ([`super::assemble`]).

use std::path::{Path, PathBuf};

use super::McapError;
use super::assemble::assemble;
use super::decode::Collected;
use super::scan::scan;
use super::sources::{Source, expand_inputs};
use super::sqlite::scan_db3;
use super::storage::{Opened, open_recording};
use crate::demo::Demonstration;

/// Choices for reading a recording. `Default` detects everything.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReadOptions {
    /// Topic of the trajectory; `None` detects it (exactly one candidate must exist).
    pub pose_topic: Option<String>,
    /// Task frames to use, in this order; `None` takes every static child frame by name.
    pub frames: Option<Vec<String>>,
    /// Force 2 or 3 dimensions; `None` detects planar data.
    pub dim: Option<usize>,
    /// Topic of the gripper; `None` reads [`DEFAULT_GRIPPER_TOPIC`](super::DEFAULT_GRIPPER_TOPIC)
    /// when present.
    pub gripper_topic: Option<String>,
    /// The joint of a `sensor_msgs/msg/JointState` gripper topic (needed when it has several).
    pub gripper_joint: Option<String>,
    /// Take the trajectory from this TF frame (its `child_frame_id`) instead of a pose topic:
    /// its pose in the root of its tree at each of its stamps, parents interpolated there.
    pub pose_frame: Option<String>,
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
    /// Most values one message may decode to (fields, array elements, transforms).
    pub max_message_entries: usize,
    /// Most values kept from one recording: trajectory samples, transforms, gripper values.
    pub max_entries: usize,
    /// Most bytes read from one recording's records, chunks unpacked (bounds the time a
    /// small, highly compressed file can take).
    pub max_decoded_bytes: u64,
    /// Check the CRCs of chunks and of the data section (on by default).
    pub check_crcs: bool,
}

impl ReadLimits {
    /// Default [`ReadLimits::max_samples`]: far beyond what a GP is trained on.
    pub const DEFAULT_MAX_SAMPLES: usize = 1_000_000;
    /// Default [`ReadLimits::max_messages`].
    pub const DEFAULT_MAX_MESSAGES: usize = 10_000_000;
    /// Default [`ReadLimits::max_record_bytes`] (64 MiB: a large point cloud or image).
    pub const DEFAULT_MAX_RECORD_BYTES: usize = 64 << 20;
    /// Default [`ReadLimits::max_message_entries`]: a TF message of thousands of frames.
    pub const DEFAULT_MAX_MESSAGE_ENTRIES: usize = 100_000;
    /// Default [`ReadLimits::max_entries`] (about 200 MB of transforms).
    pub const DEFAULT_MAX_ENTRIES: usize = 2_000_000;
    /// Default [`ReadLimits::max_decoded_bytes`] (16 GiB).
    pub const DEFAULT_MAX_DECODED_BYTES: u64 = 16 << 30;
}

impl Default for ReadLimits {
    fn default() -> Self {
        Self {
            max_samples: Self::DEFAULT_MAX_SAMPLES,
            max_messages: Self::DEFAULT_MAX_MESSAGES,
            max_record_bytes: Self::DEFAULT_MAX_RECORD_BYTES,
            max_message_entries: Self::DEFAULT_MAX_MESSAGE_ENTRIES,
            max_entries: Self::DEFAULT_MAX_ENTRIES,
            max_decoded_bytes: Self::DEFAULT_MAX_DECODED_BYTES,
            check_crcs: true,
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
    /// What the reader decided or noticed that a user should hear: dropped samples, time
    /// gaps, moving frames, frames left out (one line each, for stderr).
    pub notes: Vec<String>,
}

/// Read one recording (a file, or the splits of a bag, in order).
pub fn read_source(source: &Source, options: &ReadOptions) -> Result<Recording, McapError> {
    let mut collected = Collected::default();
    for file in &source.files {
        match open_recording(file, &options.limits)? {
            Opened::Mcap(input) => scan(file, input, options, &mut collected)?,
            Opened::Db3(db, _temp) => scan_db3(file, &db, options, &mut collected)?,
        }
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
    note_identical(&mut out);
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

/// Note recordings that repeat an earlier one exactly (a file copied twice trains a model
/// that is surer than the data warrant).
fn note_identical(recordings: &mut [Recording]) {
    use std::collections::HashMap;
    use std::hash::{Hash, Hasher};
    let mut seen: HashMap<u64, usize> = HashMap::new();
    for i in 0..recordings.len() {
        let d = &recordings[i].demo;
        let mut h = std::collections::hash_map::DefaultHasher::new();
        for p in d.positions() {
            for v in p.iter() {
                v.to_bits().hash(&mut h);
            }
        }
        for f in d.frames() {
            for v in f.translation.iter() {
                v.to_bits().hash(&mut h);
            }
        }
        let key = h.finish();
        if let Some(&j) = seen.get(&key) {
            if recordings[j].demo.positions() == d.positions() {
                let earlier = recordings[j].source.display().to_string();
                recordings[i].notes.push(format!(
                    "holds the same demonstration as {earlier} (same positions and frames); a repeated demonstration counts twice"
                ));
            }
        } else {
            seen.insert(key, i);
        }
    }
}
