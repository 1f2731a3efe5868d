//! Opening one recording file by its storage: an MCAP stream (unpacked on the fly when the
//! bag compressed it whole with zstd), or a sqlite3 database (unpacked to a temporary file
//! first, since SQLite reads files, not streams). ROS 1 bags are refused with the converter
//! to use.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use super::McapError;
use super::read::ReadLimits;
use super::sources::{Storage, io_err, storage_of};

/// First bytes of a ROS 1 bag.
const ROS1_MAGIC: &[u8] = b"#ROSBAG V";

/// A recording file ready to read.
pub(super) enum Opened {
    /// MCAP bytes.
    Mcap(Box<dyn Read>),
    /// A sqlite3 database on disk (a temporary copy when the original was compressed).
    Db3(PathBuf, Option<TempFile>),
}

/// A file removed when dropped.
pub(super) struct TempFile(PathBuf);

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

fn ros1_error(path: &Path) -> McapError {
    McapError::NoInputs {
        path: path.to_path_buf(),
        what: "is a ROS 1 bag; tpgp reads ROS 2 recordings (MCAP, rosbag2 sqlite3 or MCAP bags): convert it with `rosbags-convert --src FILE.bag --dst DIR` (pip install rosbags)".to_string(),
    }
}

/// Open `path` for reading under `limits`.
pub(super) fn open_recording(path: &Path, limits: &ReadLimits) -> Result<Opened, McapError> {
    let (storage, zstd) = storage_of(path).unwrap_or((Storage::Mcap, false));
    let file = std::fs::File::open(path).map_err(io_err(path, "cannot read"))?;
    let mut reader = BufReader::new(file);
    let head = reader.fill_buf().map_err(io_err(path, "cannot read"))?;
    if head.starts_with(ROS1_MAGIC) {
        return Err(ros1_error(path));
    }
    match (storage, zstd) {
        (Storage::Mcap, false) => Ok(Opened::Mcap(Box::new(reader))),
        (Storage::Mcap, true) => {
            let decoder = zstd::stream::read::Decoder::with_buffer(reader)
                .map_err(io_err(path, "cannot read"))?;
            Ok(Opened::Mcap(Box::new(ZstdErrors { inner: decoder })))
        }
        (Storage::Sqlite, false) => Ok(Opened::Db3(path.to_path_buf(), None)),
        (Storage::Sqlite, true) => {
            let temp = std::env::temp_dir().join(format!(
                ".tpgp-{}-{}.db3",
                std::process::id(),
                TEMP_COUNTER.fetch_add(1, Ordering::Relaxed)
            ));
            let mut out = std::fs::File::options()
                .write(true)
                .create_new(true)
                .open(&temp)
                .map_err(io_err(&temp, "cannot create temporary file"))?;
            let guard = TempFile(temp.clone());
            let decoder = zstd::stream::read::Decoder::with_buffer(reader)
                .map_err(io_err(path, "cannot read"))?;
            let mut limited = decoder.take(limits.max_decoded_bytes.saturating_add(1));
            let n = std::io::copy(&mut limited, &mut out).map_err(|source| McapError::Io {
                path: path.to_path_buf(),
                action: "cannot unpack (zstd)",
                source,
            })?;
            if n > limits.max_decoded_bytes {
                return Err(McapError::LimitExceeded {
                    path: path.to_path_buf(),
                    what: "the compressed database unpacks to more bytes".to_string(),
                    limit: limits.max_decoded_bytes,
                    unit: "bytes",
                    field: "max_decoded_bytes",
                    flag: "--max-decoded-bytes",
                });
            }
            Ok(Opened::Db3(temp, Some(guard)))
        }
    }
}

/// A zstd stream whose errors say that it is one (the MCAP reader reports I/O errors as
/// they come).
struct ZstdErrors<R> {
    inner: R,
}

impl<R: Read> Read for ZstdErrors<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        self.inner.read(buf).map_err(|e| std::io::Error::new(e.kind(), format!("zstd: {e}")))
    }
}

/// Unpack one zstd-compressed message payload (rosbag2 `compression_mode: message`), at most
/// `limit` bytes.
pub(super) fn unpack_message(data: &[u8], limit: usize) -> Result<Vec<u8>, String> {
    let decoder = zstd::stream::read::Decoder::new(data).map_err(|e| format!("zstd: {e}"))?;
    let mut out = Vec::new();
    decoder
        .take(limit as u64 + 1)
        .read_to_end(&mut out)
        .map_err(|e| format!("a zstd frame ({e})"))?;
    if out.len() > limit {
        return Err(format!(
            "a payload of at most {limit} bytes once unpacked (--max-record-bytes)"
        ));
    }
    Ok(out)
}
