//! Inspection: what a recording holds (channels, message counts, times), decoding no payload.

use std::collections::{BTreeMap, HashMap};
use std::io::Read;
use std::path::Path;

use super::McapError;
use super::decode::schema_name;
use super::read::ReadLimits;
use super::scan::{Event, for_each_record};
use super::sources::{Source, io_err};
use super::sqlite::inspect_db3;
use super::storage::{Opened, open_recording};

/// One channel of a recording, as listed by [`inspect`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Topic name.
    pub topic: String,
    /// Schema name (empty when the channel has none).
    pub schema: String,
    /// Schema encoding (`ros2msg`, `protobuf`, `jsonschema`, ...).
    pub schema_encoding: String,
    /// Message encoding (`cdr`, `protobuf`, `json`, ...).
    pub message_encoding: String,
    /// Messages on the channel.
    pub messages: u64,
    /// Earliest log time, nanoseconds.
    pub first_log_ns: u64,
    /// Latest log time, nanoseconds.
    pub last_log_ns: u64,
}

/// What a recording holds, without decoding any payload.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Inventory {
    /// The recording.
    pub source: Source,
    /// Its channels, by topic.
    pub channels: Vec<ChannelInfo>,
    /// Bytes in its files.
    pub bytes: u64,
}

impl Inventory {
    /// Messages in all channels.
    pub fn messages(&self) -> u64 {
        self.channels.iter().map(|c| c.messages).sum()
    }
    /// Seconds from the first to the last log time.
    pub fn duration_s(&self) -> f64 {
        let live = || self.channels.iter().filter(|c| c.messages > 0);
        let first = live().map(|c| c.first_log_ns).min();
        let last = live().map(|c| c.last_log_ns).max();
        match (first, last) {
            (Some(a), Some(b)) => b.saturating_sub(a) as f64 * 1e-9,
            _ => 0.0,
        }
    }
}

/// List a recording's channels with message counts and times, decoding no payload.
pub fn inspect(source: &Source) -> Result<Inventory, McapError> {
    inspect_with(source, &ReadLimits::default())
}

/// [`inspect`] under given limits (those on records and bytes apply; nothing is decoded).
pub fn inspect_with(source: &Source, limits: &ReadLimits) -> Result<Inventory, McapError> {
    let mut tally = Tally::default();
    for path in &source.files {
        tally.bytes += std::fs::metadata(path).map_err(io_err(path, "cannot read"))?.len();
        match open_recording(path, limits)? {
            Opened::Mcap(input) => tally.add(path, input, limits)?,
            Opened::Db3(db, _temp) => {
                for c in inspect_db3(path, &db, limits)? {
                    let key = (c.topic.clone(), c.schema.clone());
                    let entry = tally.by_topic.entry(key).or_insert(ChannelInfo {
                        first_log_ns: u64::MAX,
                        messages: 0,
                        ..c.clone()
                    });
                    if c.messages > 0 {
                        entry.messages += c.messages;
                        entry.first_log_ns = entry.first_log_ns.min(c.first_log_ns);
                        entry.last_log_ns = entry.last_log_ns.max(c.last_log_ns);
                    }
                }
            }
        }
    }
    Ok(tally.finish(source))
}

/// [`inspect`] of the bytes of one `.mcap` file held in memory; `name` names it.
pub fn inspect_bytes(bytes: &[u8], name: &Path) -> Result<Inventory, McapError> {
    let mut tally = Tally { bytes: bytes.len() as u64, ..Tally::default() };
    tally.add(name, bytes, &ReadLimits::default())?;
    let source = Source { path: name.to_path_buf(), files: vec![name.to_path_buf()] };
    Ok(tally.finish(&source))
}

/// Channels and message counts gathered over the files of one recording.
#[derive(Default)]
pub(super) struct Tally {
    by_topic: BTreeMap<(String, String), ChannelInfo>,
    bytes: u64,
    /// Bytes of records read, against [`ReadLimits::max_decoded_bytes`].
    decoded_bytes: u64,
}

impl Tally {
    fn add(&mut self, path: &Path, input: impl Read, limits: &ReadLimits) -> Result<(), McapError> {
        let by_topic = &mut self.by_topic;
        let mut keys: HashMap<u16, (String, String)> = HashMap::new();
        for_each_record(path, input, limits, &mut self.decoded_bytes, |event| {
            match event {
                Event::Channel(c) => {
                    let key = (c.topic.clone(), schema_name(c));
                    by_topic.entry(key.clone()).or_insert_with(|| ChannelInfo {
                        topic: c.topic.clone(),
                        schema: schema_name(c),
                        schema_encoding: c
                            .schema
                            .as_ref()
                            .map(|s| s.encoding.clone())
                            .unwrap_or_default(),
                        message_encoding: c.message_encoding.clone(),
                        messages: 0,
                        first_log_ns: u64::MAX,
                        last_log_ns: 0,
                    });
                    keys.insert(c.id, key);
                }
                Event::Message { channel_id, log_time, .. } => {
                    if let Some(info) = keys.get(&channel_id).and_then(|k| by_topic.get_mut(k)) {
                        info.messages += 1;
                        info.first_log_ns = info.first_log_ns.min(log_time);
                        info.last_log_ns = info.last_log_ns.max(log_time);
                    }
                }
            }
            Ok(())
        })
    }

    fn finish(mut self, source: &Source) -> Inventory {
        for c in self.by_topic.values_mut() {
            if c.messages == 0 {
                c.first_log_ns = 0;
            }
        }
        Inventory {
            source: source.clone(),
            channels: self.by_topic.into_values().collect(),
            bytes: self.bytes,
        }
    }
}
