//! rosbag2's sqlite3 storage (`.db3`): the `topics` table gives the channels, the
//! `message_definitions` table (ROS 2 Iron and later) their `ros2msg` text, and the
//! `messages` table the CDR payloads, which go through the same decoders as MCAP messages.
//!
//! The database is untrusted: it is opened read-only with SQLite's own length limit set to
//! the record limit, so no single blob can be larger, and messages of channels that play no
//! part are never read.

use std::collections::HashMap;
use std::path::Path;

use rusqlite::{Connection, OpenFlags, limits::Limit};

use super::McapError;
use super::decode::{ChannelDesc, Collected};
use super::inspect::ChannelInfo;
use super::read::{ReadLimits, ReadOptions};
use super::scan::Scanner;

fn db_err(path: &Path) -> impl Fn(rusqlite::Error) -> McapError + '_ {
    move |e| match e {
        rusqlite::Error::SqliteFailure(f, _) if f.code == rusqlite::ErrorCode::TooBig => {
            McapError::CorruptRecord {
                path: path.to_path_buf(),
                what: "a message is larger than the record limit (--max-record-bytes)".to_string(),
            }
        }
        e => McapError::CorruptRecord {
            path: path.to_path_buf(),
            what: format!("not a readable rosbag2 sqlite3 database: {e}"),
        },
    }
}

struct Topic {
    id: i64,
    name: String,
    ty: String,
    encoding: String,
}

fn open_db(path: &Path, db: &Path, limits: &ReadLimits) -> Result<Connection, McapError> {
    let err = db_err(path);
    let conn = Connection::open_with_flags(
        db,
        OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(&err)?;
    let max_blob = i32::try_from(limits.max_record_bytes).unwrap_or(i32::MAX);
    conn.set_limit(Limit::SQLITE_LIMIT_LENGTH, max_blob).map_err(&err)?;
    // A hostile schema may not run functions; damaged pages are found, not trusted.
    conn.execute_batch("PRAGMA trusted_schema = OFF; PRAGMA cell_size_check = ON;")
        .map_err(&err)?;
    Ok(conn)
}

/// The channels of a `.db3` file with message counts and times, decoding no payload.
pub(super) fn inspect_db3(
    path: &Path,
    db: &Path,
    limits: &ReadLimits,
) -> Result<Vec<ChannelInfo>, McapError> {
    let err = db_err(path);
    let conn = open_db(path, db, limits)?;
    let mut stmt = conn
        .prepare(
            "SELECT t.name, t.type, t.serialization_format, count(m.id), min(m.timestamp), max(m.timestamp) \
             FROM topics t LEFT JOIN messages m ON m.topic_id = t.id GROUP BY t.id ORDER BY t.name",
        )
        .map_err(&err)?;
    let mut rows = stmt.query([]).map_err(&err)?;
    let mut out = Vec::new();
    while let Some(row) = rows.next().map_err(&err)? {
        let count: i64 = row.get(3).map_err(&err)?;
        let first: Option<i64> = row.get(4).map_err(&err)?;
        let last: Option<i64> = row.get(5).map_err(&err)?;
        out.push(ChannelInfo {
            topic: row.get(0).map_err(&err)?,
            schema: row.get(1).map_err(&err)?,
            schema_encoding: "ros2msg".to_string(),
            message_encoding: row.get(2).map_err(&err)?,
            messages: u64::try_from(count).unwrap_or(0),
            first_log_ns: first.and_then(|t| u64::try_from(t).ok()).unwrap_or(0),
            last_log_ns: last.and_then(|t| u64::try_from(t).ok()).unwrap_or(0),
        });
        if out.len() > usize::from(u16::MAX) {
            return Err(McapError::CorruptRecord {
                path: path.to_path_buf(),
                what: "more than 65535 topics".to_string(),
            });
        }
    }
    Ok(out)
}

/// Scan one `.db3` file (`db`, read for `path`) into `collected`.
pub(super) fn scan_db3(
    path: &Path,
    db: &Path,
    options: &ReadOptions,
    collected: &mut Collected,
) -> Result<(), McapError> {
    let err = db_err(path);
    let limits = &options.limits;
    let conn = open_db(path, db, limits)?;

    let mut topics = Vec::new();
    {
        let mut stmt = conn
            .prepare("SELECT id, name, type, serialization_format FROM topics ORDER BY id")
            .map_err(&err)?;
        let mut rows = stmt.query([]).map_err(&err)?;
        while let Some(row) = rows.next().map_err(&err)? {
            if topics.len() >= usize::from(u16::MAX) {
                return Err(McapError::CorruptRecord {
                    path: path.to_path_buf(),
                    what: "more than 65535 topics".to_string(),
                });
            }
            topics.push(Topic {
                id: row.get(0).map_err(&err)?,
                name: row.get(1).map_err(&err)?,
                ty: row.get(2).map_err(&err)?,
                encoding: row.get(3).map_err(&err)?,
            });
        }
    }
    let definitions = message_definitions(&conn, topics.len()).map_err(&err)?;

    let mut scanner = Scanner::new(path, options);
    let mut wanted: HashMap<i64, u16> = HashMap::new();
    for (k, t) in topics.iter().enumerate() {
        let id = k as u16;
        let (schema_encoding, text) =
            definitions.get(&t.ty).map_or(("", &[][..]), |(e, d)| (e.as_str(), d.as_bytes()));
        let desc = ChannelDesc {
            topic: &t.name,
            schema: &t.ty,
            schema_encoding,
            schema_data: text,
            encoding: &t.encoding,
        };
        if scanner.channel(id, &desc, collected)? {
            wanted.insert(t.id, id);
        }
    }
    if wanted.is_empty() {
        return Ok(());
    }
    let ids: Vec<String> = wanted.keys().map(i64::to_string).collect();
    let sql = format!(
        "SELECT topic_id, timestamp, data FROM messages WHERE topic_id IN ({}) ORDER BY id",
        ids.join(",")
    );
    let mut stmt = conn.prepare(&sql).map_err(&err)?;
    let mut rows = stmt.query([]).map_err(&err)?;
    while let Some(row) = rows.next().map_err(&err)? {
        let topic: i64 = row.get(0).map_err(&err)?;
        let stamp: i64 = row.get(1).map_err(&err)?;
        let data = row.get_ref(2).map_err(&err)?;
        let data = data.as_blob().map_err(|_| McapError::CorruptRecord {
            path: path.to_path_buf(),
            what: "messages.data is not a blob".to_string(),
        })?;
        collected.decoded_bytes = collected.decoded_bytes.saturating_add(data.len() as u64);
        if collected.decoded_bytes > limits.max_decoded_bytes {
            return Err(McapError::LimitExceeded {
                path: path.to_path_buf(),
                what: "the recording holds more message bytes".to_string(),
                limit: limits.max_decoded_bytes,
                unit: "bytes",
                field: "max_decoded_bytes",
                flag: "--max-decoded-bytes",
            });
        }
        let Some(&id) = wanted.get(&topic) else { continue };
        scanner.message(id, u64::try_from(stamp).unwrap_or(0), data, collected)?;
    }
    Ok(())
}

/// Type name -> (encoding, text) from `message_definitions`, when the bag has that table.
fn message_definitions(
    conn: &Connection,
    max: usize,
) -> rusqlite::Result<HashMap<String, (String, String)>> {
    let mut out = HashMap::new();
    let exists: i64 = conn.query_row(
        "SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name = 'message_definitions'",
        [],
        |r| r.get(0),
    )?;
    if exists == 0 {
        return Ok(out);
    }
    let mut stmt = conn.prepare(
        "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions",
    )?;
    let mut rows = stmt.query([])?;
    while let Some(row) = rows.next()? {
        // One definition per topic type is all that is used.
        if out.len() > max {
            break;
        }
        out.insert(row.get(0)?, (row.get(1)?, row.get(2)?));
    }
    Ok(out)
}
