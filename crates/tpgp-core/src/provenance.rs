//! Where a model came from: the recordings it was trained on (files with sizes and SHA-256
//! digests, topics, frame ids, durations), the training configuration and the tpgp version.
//!
//! Kept in the model file ([`crate::model::Model::provenance`], optional, so files written
//! before it existed still load) and shown by `tpgp inspect MODEL`, so a model found on a
//! robot months later can be traced to its data and settings.

use serde::{Deserialize, Serialize};

/// What a model was trained from and with.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Provenance {
    /// Version of tpgp that trained the model.
    pub tpgp_version: String,
    /// The recordings, in training order (empty when trained from arrays, e.g. in Python).
    pub sources: Vec<SourceRecord>,
    /// The training configuration in effect (the JSON of `--config` with the seed applied, or
    /// the configuration validation chose).
    pub config: serde_json::Value,
    /// The validation table that chose the configuration, when one did.
    pub validation: Option<crate::tuning::TuneReport>,
}

/// One recording a model was trained on.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SourceRecord {
    /// The `.mcap` file or rosbag2 directory, as given.
    pub path: String,
    /// The files read, with their sizes and digests.
    pub files: Vec<FileDigest>,
    /// The trajectory's topic.
    pub trajectory_topic: String,
    /// The trajectory's frame id.
    pub trajectory_frame: String,
    /// The gripper's topic, when one was read.
    pub gripper_topic: Option<String>,
    /// The task frames' ids, in the model's order.
    pub frame_names: Vec<String>,
    /// Trajectory samples read.
    pub samples: usize,
    /// Seconds from the first to the last sample.
    pub duration_s: f64,
    /// Time stamp of the first sample, nanoseconds.
    pub start_ns: i64,
}

/// A file's size and SHA-256 digest.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FileDigest {
    /// The file.
    pub path: String,
    /// Its size in bytes.
    pub bytes: u64,
    /// SHA-256 of its contents, lower-case hex.
    pub sha256: String,
}

impl Provenance {
    /// Provenance of a model trained by this build with `config`, from no files.
    pub fn new(config: serde_json::Value) -> Provenance {
        Provenance {
            tpgp_version: env!("CARGO_PKG_VERSION").to_string(),
            sources: Vec::new(),
            config,
            validation: None,
        }
    }

    /// Total bytes of all source files.
    pub fn source_bytes(&self) -> u64 {
        self.sources.iter().flat_map(|s| &s.files).map(|f| f.bytes).sum()
    }
}

#[cfg(feature = "mcap")]
mod read {
    use std::io::Read;
    use std::path::Path;

    use sha2::{Digest, Sha256};

    use super::{FileDigest, Provenance, SourceRecord};
    use crate::file::FileError;
    use crate::mcap::Recording;

    impl Provenance {
        /// Provenance of a model trained with `config` on `recordings` (each file is read
        /// once more, to digest it).
        pub fn from_recordings(
            recordings: &[Recording],
            config: serde_json::Value,
        ) -> Result<Provenance, FileError> {
            let mut p = Provenance::new(config);
            for r in recordings {
                let files = r.files.iter().map(|f| digest(f)).collect::<Result<_, _>>()?;
                let d = &r.demo;
                p.sources.push(SourceRecord {
                    path: r.source.display().to_string(),
                    files,
                    trajectory_topic: r.trajectory_topic.clone(),
                    trajectory_frame: r.trajectory_frame.clone(),
                    gripper_topic: r.gripper_topic.clone(),
                    frame_names: r.frame_names.clone(),
                    samples: d.len(),
                    duration_s: d.times().last().copied().unwrap_or(0.0),
                    start_ns: r.start_ns,
                });
            }
            Ok(p)
        }
    }

    /// Size and SHA-256 of the file at `path`, read in blocks.
    pub fn digest(path: &Path) -> Result<FileDigest, FileError> {
        let io = |source| FileError::Io { path: path.to_path_buf(), action: "cannot read", source };
        let mut file = std::fs::File::open(path).map_err(io)?;
        let mut hasher = Sha256::new();
        let mut buf = vec![0u8; 1 << 16];
        let mut bytes = 0u64;
        loop {
            let n = file.read(&mut buf).map_err(io)?;
            if n == 0 {
                break;
            }
            hasher.update(&buf[..n]);
            bytes += n as u64;
        }
        let sha256 = hasher.finalize().iter().map(|b| format!("{b:02x}")).collect();
        Ok(FileDigest { path: path.display().to_string(), bytes, sha256 })
    }
}

#[cfg(feature = "mcap")]
pub use read::digest;

#[cfg(all(test, feature = "mcap"))]
mod tests {
    use super::*;

    #[test]
    fn digest_matches_known_sha256() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("abc.txt");
        std::fs::write(&path, b"abc").unwrap();
        let d = digest(&path).unwrap();
        assert_eq!(d.bytes, 3);
        // FIPS 180-2, appendix B.1.
        assert_eq!(d.sha256, "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
        let missing = digest(&dir.path().join("nope")).unwrap_err();
        assert!(crate::error_message(&missing).contains("nope: cannot read"));
    }
}
