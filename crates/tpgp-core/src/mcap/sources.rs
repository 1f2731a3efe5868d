//! Input discovery: which recordings the paths on a command line name.

use std::path::{Path, PathBuf};

use super::McapError;
use super::rosbag2::bag_files;

/// A recording on disk: one `.mcap` file, or the splits of one rosbag2 directory.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Source {
    /// The file or bag directory.
    pub path: PathBuf,
    /// The recording files (`.mcap`, `.db3`, possibly `.zstd`), in reading order.
    pub files: Vec<PathBuf>,
}

pub(super) fn io_err<'a>(
    path: &'a Path,
    action: &'static str,
) -> impl FnOnce(std::io::Error) -> McapError + 'a {
    move |source| McapError::Io { path: path.to_path_buf(), action, source }
}

/// How a recording file is stored, from its name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Storage {
    Mcap,
    Sqlite,
}

/// The storage of a file named `x.mcap`, `x.db3`, or either with `.zstd` (a rosbag2 bag
/// compressed file by file); the flag says whether it is compressed.
pub(super) fn storage_of(p: &Path) -> Option<(Storage, bool)> {
    let name = p.file_name()?.to_str()?.to_ascii_lowercase();
    let (base, zstd) = match name.strip_suffix(".zstd") {
        Some(b) => (b, true),
        None => (name.as_str(), false),
    };
    if base.ends_with(".mcap") {
        Some((Storage::Mcap, zstd))
    } else if base.ends_with(".db3") {
        Some((Storage::Sqlite, zstd))
    } else {
        None
    }
}

pub(super) fn is_recording_file(p: &Path) -> bool {
    storage_of(p).is_some()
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
                if p.is_file() && is_recording_file(&p) {
                    out.push(Source { path: p.clone(), files: vec![p] });
                } else if p.is_dir() && p.join("metadata.yaml").is_file() {
                    let files = bag_files(&p)?;
                    out.push(Source { path: p, files });
                }
            }
            if out.len() == before {
                return Err(McapError::NoInputs {
                    path: input.clone(),
                    what:
                        "directory holds no .mcap or .db3 files and no rosbag2 bags (metadata.yaml)"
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
