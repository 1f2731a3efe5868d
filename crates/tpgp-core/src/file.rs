//! One file layer for everything tpgp writes and reads back: a versioned JSON envelope, one
//! error type, and one safe atomic write.
//!
//! **Envelope.** A model file is `{"format": NAME, "version": N, "model": {...}}`. The format
//! name and version are read first, so another kind of file or a newer version is named as
//! such before its contents are parsed ([`Format::from_json`]).
//!
//! **Writing** ([`write_atomic`], [`write_with`]) goes through a temporary file
//! `.NAME.tmp-PID-N` in the target's directory, synced and renamed onto the target, so a
//! reader sees the old file or the complete new one and a failure leaves the old one in place
//! (the temporary file is removed; one left behind by a killed earlier run is removed by the
//! next write to the same target once its process is gone). Before anything is written the
//! target is checked ([`check_output`]):
//! - it must be a regular file or not exist: a directory, a device (`/dev/null`), a FIFO or a
//!   terminal (`/dev/stdout`) is refused, since the rename would replace it by a file;
//! - it must not be one of the command's inputs (the same file by device and inode, also
//!   through links or inside an input directory);
//! - a symbolic link is written through: its target gets the new contents and the link stays
//!   (a link to nothing is refused);
//! - a file being replaced keeps its permissions.

use std::fs::{File, Metadata};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// Turns the contents of a file of an older version (given) into the current version's, in
/// place, or says why it cannot.
pub type Upgrade = fn(u64, &mut serde_json::Value) -> Result<(), String>;

/// A kind of versioned JSON file.
#[derive(Debug, Clone, Copy)]
pub struct Format {
    /// The `format` field.
    pub name: &'static str,
    /// The `version` field this build writes.
    pub version: u32,
    /// The oldest version this build reads; older versions than `version` go through `upgrade`.
    pub oldest: u32,
    /// Turns the contents of a file of an older version (given) into this version's, in place.
    pub upgrade: Option<Upgrade>,
    /// What errors call it ("tpgp model", "TP-GMM model").
    pub describe: &'static str,
}

/// Errors reading or writing a tpgp file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FileError {
    /// The file could not be read or written.
    #[error("{}: {action}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What failed ("cannot read", "cannot write").
        action: &'static str,
        /// Cause.
        source: std::io::Error,
    },
    /// Not JSON, truncated or with missing fields.
    #[error("{}: not a valid {describe} file ({message})", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// The kind of file expected.
        describe: &'static str,
        /// What the parser said.
        message: String,
    },
    /// Another kind of file.
    #[error("{}: format is '{found}', expected {expected}", path.display())]
    WrongFormat {
        /// The file.
        path: PathBuf,
        /// Format name found.
        found: String,
        /// The format names accepted, quoted.
        expected: String,
    },
    /// A format version this build cannot read.
    #[error("{}: {describe} file format version {found}, this tpgp reads {}", path.display(), versions(*oldest, *supported))]
    UnsupportedVersion {
        /// The file.
        path: PathBuf,
        /// The kind of file.
        describe: &'static str,
        /// Version found.
        found: u64,
        /// Oldest version this build reads.
        oldest: u32,
        /// Version this build writes (the newest it reads).
        supported: u32,
    },
    /// Parsed, but the contents are inconsistent.
    #[error("{}: invalid {describe}: {message}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The kind of file.
        describe: &'static str,
        /// What is wrong.
        message: String,
    },
    /// The output exists and is not a regular file.
    #[error("{}: is {kind}, not a regular file; give a file name for the output", path.display())]
    NotRegular {
        /// The output.
        path: PathBuf,
        /// What it is ("a directory", "a device", ...).
        kind: &'static str,
    },
    /// The output is a symbolic link to nothing.
    #[error("{}: is a symbolic link to a missing file; give a file name for the output", path.display())]
    DanglingLink {
        /// The output.
        path: PathBuf,
    },
    /// The output is one of the inputs.
    #[error("{}: is also an input ({}); write the output to another file", path.display(), input.display())]
    SameAsInput {
        /// The output.
        path: PathBuf,
        /// The input it is.
        input: PathBuf,
    },
}

/// "version 2" or "versions 1 to 2", for messages.
fn versions(oldest: u32, newest: u32) -> String {
    if oldest >= newest {
        format!("version {newest}")
    } else {
        format!("versions {oldest} to {newest}")
    }
}

/// An [`FileError::Io`] of `path`.
pub fn io_error<'a>(
    path: &'a Path,
    action: &'static str,
) -> impl FnOnce(std::io::Error) -> FileError + 'a {
    move |source| FileError::Io { path: path.to_path_buf(), action, source }
}

#[derive(Serialize)]
struct Out<'a, T> {
    format: &'static str,
    version: u32,
    model: &'a T,
}

#[derive(Deserialize)]
struct Header {
    format: Option<String>,
    version: Option<u64>,
}

#[derive(Deserialize)]
struct In<T> {
    model: T,
}

/// The `format` field of `text`, when it is a JSON object that has one.
pub fn format_name(text: &str) -> Option<String> {
    serde_json::from_str::<Header>(text).ok().and_then(|h| h.format)
}

impl Format {
    /// `contents` in the envelope, as JSON.
    pub fn to_json<T: Serialize>(&self, contents: &T) -> String {
        let out = Out { format: self.name, version: self.version, model: contents };
        // Serialising plain structs of numbers and strings to a String cannot fail.
        serde_json::to_string(&out).unwrap_or_default()
    }

    /// The contents of `text`, after checking the format name and version; `path` only names
    /// the source in errors. Validation of the contents is the caller's.
    pub fn from_json<T: DeserializeOwned>(&self, text: &str, path: &Path) -> Result<T, FileError> {
        let parse = |message: String| FileError::Parse {
            path: path.to_path_buf(),
            describe: self.describe,
            message,
        };
        let header: Header = serde_json::from_str(text).map_err(|e| parse(e.to_string()))?;
        match header.format.as_deref() {
            Some(name) if name == self.name => {}
            other => {
                return Err(FileError::WrongFormat {
                    path: path.to_path_buf(),
                    found: other.unwrap_or("(no format field)").to_string(),
                    expected: format!("'{}'", self.name),
                });
            }
        }
        let version = match header.version {
            Some(v) if (u64::from(self.oldest)..=u64::from(self.version)).contains(&v) => v,
            Some(found) => {
                return Err(FileError::UnsupportedVersion {
                    path: path.to_path_buf(),
                    describe: self.describe,
                    found,
                    oldest: self.oldest,
                    supported: self.version,
                });
            }
            None => return Err(parse("missing field `version`".into())),
        };
        let file: In<T> = match self.upgrade {
            Some(upgrade) if version < u64::from(self.version) => {
                let mut value: serde_json::Value =
                    serde_json::from_str(text).map_err(|e| parse(e.to_string()))?;
                upgrade(version, &mut value["model"]).map_err(parse)?;
                serde_json::from_value(value).map_err(|e| parse(e.to_string()))?
            }
            _ => serde_json::from_str(text).map_err(|e| parse(e.to_string()))?,
        };
        Ok(file.model)
    }

    /// An [`FileError::Invalid`] for a file of this format.
    pub fn invalid(&self, path: &Path, message: String) -> FileError {
        FileError::Invalid { path: path.to_path_buf(), describe: self.describe, message }
    }
}

/// Read a whole file as text.
pub fn read_to_string(path: &Path) -> Result<String, FileError> {
    std::fs::read_to_string(path).map_err(io_error(path, "cannot read"))
}

/// What a non-regular file is, for messages.
fn kind(meta: &Metadata) -> &'static str {
    let t = meta.file_type();
    if t.is_dir() {
        return "a directory";
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_char_device() || t.is_block_device() {
            return "a device";
        }
        if t.is_fifo() {
            return "a FIFO";
        }
        if t.is_socket() {
            return "a socket";
        }
    }
    "not a regular file"
}

/// Whether `a` and `b` are the same file.
fn same_file(a: &Metadata, b: &Metadata) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        a.dev() == b.dev() && a.ino() == b.ino()
    }
    #[cfg(not(unix))]
    {
        let _ = (a, b);
        false
    }
}

/// Entries visited at most when looking for the output inside an input directory.
const MAX_INPUT_ENTRIES: usize = 100_000;

/// Whether `target` is `input` or, for an input directory, a file inside it (a rosbag2 bag or a
/// folder of recordings, two levels deep).
fn is_input(target: &Metadata, input: &Path, depth: usize, budget: &mut usize) -> bool {
    let Ok(meta) = std::fs::metadata(input) else { return false };
    if same_file(target, &meta) {
        return true;
    }
    if !meta.is_dir() || depth == 0 {
        return false;
    }
    let Ok(entries) = std::fs::read_dir(input) else { return false };
    for entry in entries.flatten() {
        if *budget == 0 {
            return false;
        }
        *budget -= 1;
        if is_input(target, &entry.path(), depth - 1, budget) {
            return true;
        }
    }
    false
}

/// A path of the device and process trees (`/dev/null`, `/dev/stdout`, `/proc/self/fd/1`):
/// never a file to replace, even where it leads to one (a redirected stdout).
fn is_special(p: &Path) -> bool {
    (p.starts_with("/dev") && !p.starts_with("/dev/shm")) || p.starts_with("/proc")
}

/// Links followed at most (the kernel's own limit is 40).
const MAX_LINKS: usize = 40;

/// The file a write to `path` replaces: `path` itself, or the file a symbolic link at `path`
/// points to (links are written through). A link through the device or process trees is
/// refused (`/dev/stdout` names a stream, even when it leads to a redirected regular file).
fn resolve(path: &Path) -> Result<PathBuf, FileError> {
    let stream = || FileError::NotRegular { path: path.to_path_buf(), kind: "a device or stream" };
    let start = std::path::absolute(path).map_err(io_error(path, "cannot write"))?;
    let mut at = start.clone();
    for _ in 0..MAX_LINKS {
        if is_special(&at) {
            return Err(stream());
        }
        match std::fs::symlink_metadata(&at) {
            Ok(m) if m.file_type().is_symlink() => {
                let next = std::fs::read_link(&at).map_err(io_error(path, "cannot write"))?;
                at = match at.parent() {
                    Some(dir) => dir.join(next),
                    None => next,
                };
            }
            Ok(_) => return Ok(at),
            // Nothing there yet: a new file.
            Err(_) if at == start => return Ok(at),
            Err(_) => return Err(FileError::DanglingLink { path: path.to_path_buf() }),
        }
    }
    Err(FileError::DanglingLink { path: path.to_path_buf() })
}

/// Refuse an output that cannot be written safely (see the module's documentation): not a
/// regular file, one of `inputs` (files or directories), or a link to nothing. Also the check
/// a command makes before spending time on its work.
pub fn check_output(path: &Path, inputs: &[&Path]) -> Result<(), FileError> {
    let target = resolve(path)?;
    let Ok(meta) = std::fs::metadata(&target) else { return Ok(()) };
    if !meta.is_file() {
        return Err(FileError::NotRegular { path: path.to_path_buf(), kind: kind(&meta) });
    }
    let mut budget = MAX_INPUT_ENTRIES;
    for input in inputs {
        if is_input(&meta, input, 2, &mut budget) {
            return Err(FileError::SameAsInput {
                path: path.to_path_buf(),
                input: input.to_path_buf(),
            });
        }
    }
    Ok(())
}

/// Remove `.NAME.tmp-PID-N` files in `dir` left by a process that no longer runs (a run killed
/// while writing). Only where a process's liveness can be told (Linux's /proc).
fn remove_stale(dir: &Path, name: &str) {
    if !Path::new("/proc/self").exists() {
        return;
    }
    let prefix = format!(".{name}.tmp-");
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        let file_name = entry.file_name();
        let Some(rest) = file_name.to_str().and_then(|n| n.strip_prefix(&prefix)) else {
            continue;
        };
        let Some(pid) = rest.split('-').next().and_then(|p| p.parse::<u32>().ok()) else {
            continue;
        };
        let regular = entry.file_type().is_ok_and(|t| t.is_file());
        if regular && pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// Write `path` atomically and safely (see the module's documentation): `write` fills a
/// temporary file beside the target, which is then synced, given the replaced file's
/// permissions and renamed onto the target. On any error the temporary file is removed and
/// the target is untouched. `inputs` are the files and directories the command read, which the
/// output must not be.
pub fn write_with<E: From<FileError>>(
    path: &Path,
    inputs: &[&Path],
    write: impl FnOnce(&mut File) -> Result<(), E>,
) -> Result<(), E> {
    check_output(path, inputs)?;
    let target = resolve(path)?;
    let dir = match target.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let Some(name) = target.file_name().map(|n| n.to_string_lossy().into_owned()) else {
        return Err(FileError::NotRegular { path: path.to_path_buf(), kind: "a directory" }.into());
    };
    remove_stale(&dir, &name);
    // Unique per process and call, and never opened if it exists: two threads writing the
    // same path must not write into one temporary file.
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let tmp = dir.join(format!(".{name}.tmp-{}-{n}", std::process::id()));
    let mut file = File::options()
        .write(true)
        .create_new(true)
        .open(&tmp)
        .map_err(io_error(path, "cannot write"))?;
    let result = write(&mut file).and_then(|()| {
        file.sync_all().map_err(io_error(path, "cannot write"))?;
        drop(file);
        if let Ok(old) = std::fs::metadata(&target) {
            std::fs::set_permissions(&tmp, old.permissions())
                .map_err(io_error(path, "cannot write"))?;
        }
        std::fs::rename(&tmp, &target).map_err(io_error(path, "cannot write"))?;
        // Persist the rename itself; a directory that cannot be opened is not an error.
        if let Ok(d) = File::open(&dir) {
            let _ = d.sync_all();
        }
        Ok(())
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Write `bytes` to `path` with [`write_with`].
pub fn write_atomic(path: &Path, bytes: &[u8], inputs: &[&Path]) -> Result<(), FileError> {
    write_with(path, inputs, |f| f.write_all(bytes).map_err(io_error(path, "cannot write")))
}
