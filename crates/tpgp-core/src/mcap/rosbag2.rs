//! rosbag2 directories: the file list and storage settings of `metadata.yaml`, read by a
//! small hand-written reader for the flat keys rosbag2 writes.

use std::path::{Path, PathBuf};

use super::McapError;
use super::sources::{io_err, is_recording_file};

/// Largest `metadata.yaml` read whole.
pub(super) const MAX_METADATA_BYTES: u64 = 16 << 20;

/// Storage plugins whose files tpgp reads.
const STORAGES: [&str; 2] = ["mcap", "sqlite3"];

/// The file list of a rosbag2 directory, from `metadata.yaml` (`relative_file_paths`), else
/// its recording files by name. The listed paths are untrusted: each must stay inside the
/// bag directory and be a regular file (no `..`, no absolute path, no device or FIFO).
pub(super) fn bag_files(dir: &Path) -> Result<Vec<PathBuf>, McapError> {
    let bad = |what: String| McapError::Rosbag { path: dir.to_path_buf(), what };
    let meta_path = dir.join("metadata.yaml");
    let meta = std::fs::metadata(&meta_path).map_err(io_err(&meta_path, "cannot read"))?;
    if !meta.is_file() {
        return Err(bad("metadata.yaml is not a regular file".to_string()));
    }
    let size = meta.len();
    if size > MAX_METADATA_BYTES {
        return Err(bad(format!(
            "metadata.yaml is {size} bytes; a rosbag2 metadata file is a few KiB (at most {MAX_METADATA_BYTES} bytes are read)"
        )));
    }
    let meta = std::fs::read_to_string(&meta_path).map_err(io_err(&meta_path, "cannot read"))?;
    if let Some(id) = yaml_scalar(&meta, "storage_identifier") {
        if !STORAGES.contains(&id.as_str()) {
            return Err(bad(format!(
                "storage_identifier is '{id}'; tpgp reads {} storage (convert with `ros2 bag convert`)",
                STORAGES.join(" and ")
            )));
        }
    }
    if let Some(mode) = yaml_scalar(&meta, "compression_mode") {
        let format = yaml_scalar(&meta, "compression_format").unwrap_or_default();
        if !mode.is_empty() && !format.is_empty() && !format.eq_ignore_ascii_case("zstd") {
            return Err(bad(format!(
                "compression_format is '{format}'; tpgp reads zstd-compressed bags only"
            )));
        }
    }
    let listed = yaml_list(&meta, "relative_file_paths");
    let files: Vec<PathBuf> = if listed.is_empty() {
        let mut found = mcap_files_in(dir)?;
        found.sort();
        found
    } else {
        let mut files = Vec::with_capacity(listed.len());
        for f in &listed {
            files.push(
                inside(dir, f).map_err(|what| bad(format!("relative_file_paths: '{f}' {what}")))?,
            );
        }
        files
    };
    if files.is_empty() {
        return Err(bad(
            "no recording files (.mcap, .db3) listed in metadata.yaml or present".to_string()
        ));
    }
    Ok(files)
}

/// `dir/rel` when it names a regular file inside `dir`.
fn inside(dir: &Path, rel: &str) -> Result<PathBuf, String> {
    use std::path::Component;
    let relative = Path::new(rel);
    if !relative.components().all(|c| matches!(c, Component::Normal(_))) {
        return Err(
            "is not a plain path inside the bag directory (absolute, or with '..')".to_string()
        );
    }
    let path = dir.join(relative);
    let meta = std::fs::metadata(&path).map_err(|e| format!("cannot be read: {e}"))?;
    if !meta.is_file() {
        return Err("is not a regular file".to_string());
    }
    // A symbolic link may point anywhere: the file it names must be inside the bag too.
    let real = path.canonicalize().map_err(|e| format!("cannot be resolved: {e}"))?;
    let root = dir.canonicalize().map_err(|e| format!("bag directory cannot be resolved: {e}"))?;
    if !real.starts_with(&root) {
        return Err(format!("resolves to {}, outside the bag directory", real.display()));
    }
    Ok(path)
}

pub(super) fn mcap_files_in(dir: &Path) -> Result<Vec<PathBuf>, McapError> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io_err(dir, "cannot list directory"))? {
        let p = entry.map_err(io_err(dir, "cannot list directory"))?.path();
        if p.is_file() && is_recording_file(&p) {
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

    #[test]
    fn listed_paths_stay_inside_the_bag() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("a.mcap"), b"x").unwrap();
        assert!(inside(dir.path(), "a.mcap").is_ok());
        for bad in ["../a.mcap", "/etc/passwd", "sub/../a.mcap", "missing.mcap", "."] {
            assert!(inside(dir.path(), bad).is_err(), "{bad}");
        }
        #[cfg(unix)]
        {
            std::os::unix::fs::symlink("/dev/null", dir.path().join("dev.mcap")).unwrap();
            assert_eq!(inside(dir.path(), "dev.mcap").unwrap_err(), "is not a regular file");
            let outside = tempfile::NamedTempFile::new().unwrap();
            std::os::unix::fs::symlink(outside.path(), dir.path().join("out.mcap")).unwrap();
            assert!(inside(dir.path(), "out.mcap").unwrap_err().contains("outside"));
        }
    }
}
