//! The record loop: stream one file's records through the MCAP linear reader and hand each
//! message of a channel that matters to its decoder.

use std::collections::{BTreeSet, HashMap};
use std::io::Read;
use std::path::Path;
use std::sync::Arc;

use super::decode::{At, ChannelDesc, Collected, Decoder, classify, handle};
use super::read::{ReadLimits, ReadOptions};
use super::record::{self, Parsed};
use super::sources::io_err;
use super::storage::unpack_message;
use super::{DecodeError, McapError, ZSTD_MAGIC};

/// Bytes handed to the MCAP reader per read: memory follows the records, not the file.
pub(super) const READ_BLOCK: usize = 1 << 20;

/// What [`for_each_record`] reports.
pub(super) enum Event<'a> {
    /// A channel, on its first sighting in the file.
    Channel(&'a Arc<::mcap::Channel<'static>>),
    /// A message on a channel already reported.
    Message { channel_id: u16, log_time: u64, data: &'a [u8] },
}

/// Fill `buf` from `input` as far as it goes; fewer bytes only at the end of the input.
pub(super) fn read_full(input: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match input.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// The MCAP library's error, or [`McapError::LimitExceeded`] when it refused a record for
/// its length (a corrupt length field, or a genuinely huge record).
pub(super) fn mcap_error(path: &Path, limits: &ReadLimits, source: ::mcap::McapError) -> McapError {
    let too_large = |what: String| McapError::LimitExceeded {
        path: path.to_path_buf(),
        what,
        limit: limits.max_record_bytes as u64,
        unit: "bytes",
        field: "max_record_bytes",
        flag: "--max-record-bytes",
    };
    match source {
        ::mcap::McapError::RecordTooLarge { opcode, len } => {
            too_large(format!("a record (opcode 0x{opcode:02x}) of {len} bytes"))
        }
        ::mcap::McapError::ChunkTooLarge(len) => too_large(format!("a chunk of {len} bytes")),
        source => McapError::Corrupt { path: path.to_path_buf(), source },
    }
}

/// The records of one file, streamed from `input` with chunks unpacked one record at a time,
/// schemas and channels linked as they come. Memory stays within the largest record.
pub(super) fn for_each_record(
    path: &Path,
    mut input: impl Read,
    limits: &ReadLimits,
    decoded_bytes: &mut u64,
    mut on: impl FnMut(Event<'_>) -> Result<(), McapError>,
) -> Result<(), McapError> {
    use ::mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let corrupt = |source| mcap_error(path, limits, source);
    let bad_record = |what| McapError::CorruptRecord { path: path.to_path_buf(), what };
    // Lengths in a damaged file are untrusted: the limit keeps a corrupt record length from
    // making the reader allocate it, and reads come in blocks so a length that runs past the
    // end of the file fails at the end instead of reserving the whole length up front.
    // CRCs are checked as the records stream by (a chunk's when its last record has been
    // read, the data section's at its end), so a flipped bit fails the read instead of
    // becoming a number.
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_record_length_limit(limits.max_record_bytes)
            .with_validate_chunk_crcs(limits.check_crcs)
            .with_validate_data_section_crc(limits.check_crcs)
            .with_validate_summary_section_crc(limits.check_crcs),
    );
    let mut links = ::mcap::read::ChannelAccumulator::<'static>::default();
    let mut seen: BTreeSet<u16> = BTreeSet::new();
    while let Some(event) = reader.next_event() {
        let (opcode, data) = match event.map_err(corrupt)? {
            LinearReadEvent::ReadRequest(need) => {
                let buf = reader.insert(need.min(READ_BLOCK));
                let n = read_full(&mut input, buf).map_err(io_err(path, "cannot read"))?;
                reader.notify_read(n);
                continue;
            }
            LinearReadEvent::Record { opcode, data } => (opcode, data),
        };
        *decoded_bytes = decoded_bytes.saturating_add(data.len() as u64 + 9);
        if *decoded_bytes > limits.max_decoded_bytes {
            return Err(McapError::LimitExceeded {
                path: path.to_path_buf(),
                what: "the recording unpacks to more bytes".to_string(),
                limit: limits.max_decoded_bytes,
                unit: "bytes",
                field: "max_decoded_bytes",
                flag: "--max-decoded-bytes",
            });
        }
        match record::parse(opcode, data).map_err(bad_record)? {
            Parsed::Schema { header, data } => {
                links.add_schema_from_slice(header, data).map_err(corrupt)?
            }
            Parsed::Channel(channel) => {
                let id = channel.id;
                links.add_channel(channel).map_err(corrupt)?;
                // The summary repeats every channel: act on the first sighting only.
                if seen.insert(id) {
                    if let Some(c) = links.get(id) {
                        on(Event::Channel(&c))?;
                    }
                }
            }
            Parsed::Message { header, data } => {
                if !seen.contains(&header.channel_id) {
                    return Err(corrupt(::mcap::McapError::UnknownChannel(
                        header.sequence,
                        header.channel_id,
                    )));
                }
                on(Event::Message {
                    channel_id: header.channel_id,
                    log_time: header.log_time,
                    data,
                })?;
            }
            Parsed::Other => {}
        }
    }
    Ok(())
}

/// The decoders of one file's channels and what they collect: fed channel by channel and
/// message by message, from an MCAP file or a rosbag2 sqlite3 database.
pub(super) struct Scanner<'a> {
    path: &'a Path,
    options: &'a ReadOptions,
    // Channel ids are per file; the decision for each is made once, from its schema alone,
    // so payloads of channels that play no part are never looked at.
    decoders: HashMap<u16, (Decoder, String, String)>,
}

impl<'a> Scanner<'a> {
    pub(super) fn new(path: &'a Path, options: &'a ReadOptions) -> Self {
        Self { path, options, decoders: HashMap::new() }
    }

    /// A channel, on its first sighting; `Ok(true)` when its messages will be decoded.
    pub(super) fn channel(
        &mut self,
        id: u16,
        channel: &ChannelDesc<'_>,
        collected: &mut Collected,
    ) -> Result<bool, McapError> {
        let d = classify(self.path, channel, self.options, collected)?;
        let wanted = !matches!(d, Decoder::Skip);
        self.decoders.insert(id, (d, channel.topic.to_string(), channel.schema.to_string()));
        Ok(wanted)
    }

    /// One message of a channel already seen.
    pub(super) fn message(
        &self,
        channel_id: u16,
        log_time: u64,
        data: &[u8],
        collected: &mut Collected,
    ) -> Result<(), McapError> {
        let limits = &self.options.limits;
        let Some((decoder, topic, schema)) = self.decoders.get(&channel_id) else {
            return Ok(());
        };
        if matches!(decoder, Decoder::Skip) {
            return Ok(());
        }
        if collected.decoded >= limits.max_messages {
            return Err(McapError::LimitExceeded {
                path: self.path.to_path_buf(),
                what: "the recording has more trajectory, transform and gripper messages"
                    .to_string(),
                limit: limits.max_messages as u64,
                unit: "messages",
                field: "max_messages",
                flag: "--max-messages",
            });
        }
        collected.decoded += 1;
        let count = collected.counts.entry(topic.clone()).or_default();
        let index = *count;
        *count += 1;
        let at = At { path: self.path, topic, schema, index };
        let log_ns = i64::try_from(log_time).unwrap_or(i64::MAX);
        if collected.pose_errors.contains_key(topic) {
            return Ok(());
        }
        // rosbag2 `compression_mode: message` puts a zstd frame where the CDR payload was.
        let result = if decoder.is_cdr() && data.starts_with(&ZSTD_MAGIC) {
            unpack_message(data, limits.max_record_bytes)
                .map_err(|e| at.decode(DecodeError::new("(zstd-compressed payload)", e)))
                .and_then(|unpacked| handle(decoder, &at, limits, log_ns, &unpacked, collected))
        } else {
            handle(decoder, &at, limits, log_ns, data, collected)
        };
        match result {
            // A candidate trajectory nobody asked for: its error counts only if it is chosen.
            Err(e)
                if decoder.is_pose()
                    && self.options.pose_topic.is_none()
                    && !matches!(e, McapError::LimitExceeded { .. }) =>
            {
                collected.pose_errors.insert(topic.clone(), e);
                Ok(())
            }
            r => r,
        }
    }
}

/// Scan one MCAP file into `collected`.
pub(super) fn scan(
    path: &Path,
    input: impl Read,
    options: &ReadOptions,
    collected: &mut Collected,
) -> Result<(), McapError> {
    let mut scanner = Scanner::new(path, options);
    let mut decoded_bytes = collected.decoded_bytes;
    let result =
        for_each_record(path, input, &options.limits, &mut decoded_bytes, |event| match event {
            Event::Channel(channel) => {
                scanner.channel(channel.id, &ChannelDesc::of(channel), collected).map(|_| ())
            }
            Event::Message { channel_id, log_time, data } => {
                scanner.message(channel_id, log_time, data, collected)
            }
        });
    collected.decoded_bytes = decoded_bytes;
    result
}
