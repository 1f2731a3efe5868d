//! rosbag2 directories: the file list and storage settings of `metadata.yaml`, read by a
//! small hand-written reader for the flat keys rosbag2 writes.

use std::path::{Path, PathBuf};

use super::McapError;
use super::sources::{io_err, is_mcap};

/// Largest `metadata.yaml` read whole.
pub(super) const MAX_METADATA_BYTES: u64 = 16 << 20;

/// The file list of a rosbag2 directory, from `metadata.yaml` (`relative_file_paths`), else
/// its `.mcap` files by name.
pub(super) fn bag_files(dir: &Path) -> Result<Vec<PathBuf>, McapError> {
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

pub(super) fn mcap_files_in(dir: &Path) -> Result<Vec<PathBuf>, McapError> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io_err(dir, "cannot list directory"))? {
        let p = entry.map_err(io_err(dir, "cannot list directory"))?.path();
        if p.is_file() && is_mcap(&p) {
            out.push(p);
        }
    }
    Ok(out)
}

pub(super) fn unquote(s: &str) -> String {
    s.trim().trim_matches(|c| c == '"' || c == '\'').to_string()
}

/// `key: value` anywhere in a YAML text (enough for rosbag2's flat scalars).
pub(super) fn yaml_scalar(text: &str, key: &str) -> Option<String> {
    text.lines().find_map(|l| {
        let rest = l.trim_start().strip_prefix(key)?.strip_prefix(':')?;
        let v = unquote(rest);
        (!v.is_empty()).then_some(v)
    })
}

/// Items of a block list `key:\n  - a\n  - b`, or a flow list `key: [a, b]`.
pub(super) fn yaml_list(text: &str, key: &str) -> Vec<String> {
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
}
