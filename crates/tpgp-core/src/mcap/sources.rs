//! Input discovery: which recordings the paths on a command line name.

use std::path::{Path, PathBuf};

use super::McapError;
use super::rosbag2::bag_files;

/// A recording on disk: one `.mcap` file, or the splits of one rosbag2 directory.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Source {
    /// The file or bag directory.
    pub path: PathBuf,
    /// The `.mcap` files, in reading order.
    pub files: Vec<PathBuf>,
}

pub(super) fn io_err<'a>(
    path: &'a Path,
    action: &'static str,
) -> impl FnOnce(std::io::Error) -> McapError + 'a {
    move |source| McapError::Io { path: path.to_path_buf(), action, source }
}

pub(super) fn is_mcap(p: &Path) -> bool {
    p.extension().is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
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
