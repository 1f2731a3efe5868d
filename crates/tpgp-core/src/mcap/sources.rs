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

/// Deepest folder level [`expand_inputs`] searches below a given folder (a guard against
/// symbolic-link cycles).
pub const MAX_SEARCH_DEPTH: usize = 16;

/// Expand inputs into recordings: a `.mcap` (or `.db3`) file is one; a directory with `metadata.yaml` is
/// one rosbag2 bag; any other directory contributes the recording files and bags found in it
/// and, recursively, in its subfolders, sorted by path.
pub fn expand_inputs(inputs: &[PathBuf]) -> Result<Vec<Source>, McapError> {
    let mut out = Vec::new();
    for input in inputs {
        let meta = std::fs::metadata(input).map_err(io_err(input, "cannot read"))?;
        if meta.is_file() {
            out.push(Source { path: input.clone(), files: vec![input.clone()] });
        } else if input.join("metadata.yaml").is_file() {
            out.push(Source { path: input.clone(), files: bag_files(input)? });
        } else {
            let before = out.len();
            search_folder(input, 0, &mut out)?;
            if out.len() == before {
                return Err(McapError::NoInputs {
                    path: input.clone(),
                    what: "directory holds no .mcap or .db3 files and no rosbag2 bags (metadata.yaml), \
                           nor do its subfolders"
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

/// The recordings in `dir` and its subfolders (a bag's folder is one recording, not searched
/// further), in path order.
fn search_folder(dir: &Path, depth: usize, out: &mut Vec<Source>) -> Result<(), McapError> {
    let mut entries = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io_err(dir, "cannot list directory"))? {
        entries.push(entry.map_err(io_err(dir, "cannot list directory"))?.path());
    }
    entries.sort();
    for p in entries {
        if p.is_file() && is_recording_file(&p) {
            out.push(Source { path: p.clone(), files: vec![p] });
        } else if p.is_dir() && p.join("metadata.yaml").is_file() {
            let files = bag_files(&p)?;
            out.push(Source { path: p, files });
        } else if p.is_dir() && depth < MAX_SEARCH_DEPTH {
            search_folder(&p, depth + 1, out)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn folders_are_searched_recursively() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path();
        let nested = root.join("day1/robot_a");
        std::fs::create_dir_all(&nested).unwrap();
        std::fs::create_dir_all(root.join("empty/deeper")).unwrap();
        for p in [root.join("top.mcap"), nested.join("demo.mcap"), nested.join("notes.txt")] {
            std::fs::write(p, b"").unwrap();
        }
        let found = expand_inputs(&[root.to_path_buf()]).unwrap();
        let paths: Vec<_> = found.iter().map(|s| s.path.strip_prefix(root).unwrap()).collect();
        assert_eq!(paths, [Path::new("day1/robot_a/demo.mcap"), Path::new("top.mcap")]);
        let e = expand_inputs(&[root.join("empty")]).unwrap_err().to_string();
        assert!(e.contains("empty") && e.contains("subfolders"), "{e}");
    }
}
