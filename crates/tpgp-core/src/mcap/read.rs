//! Reading demonstrations: the options and limits, and the entry points that scan each file
//! of a recording ([`super::scan`]) and assemble a [`Demonstration`] ([`super::assemble`]).

use std::path::{Path, PathBuf};

use super::McapError;
use super::assemble::assemble;
use super::decode::Collected;
use super::scan::{open, scan};
use super::sources::{Source, expand_inputs};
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
