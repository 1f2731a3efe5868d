//! Bounds-checked parsing of the three MCAP records the reader acts on (schema, channel,
//! message); every other record is skipped unparsed.
//!
//! `mcap::parse_record` reserves the declared length of each string before reading it, so a
//! single corrupt length field in a small file asks for a 4 GiB allocation (found by the
//! `mcap_read` fuzz target). Here every length is checked against the bytes of the record first.

use std::collections::BTreeMap;

use ::mcap::records::{Channel, MessageHeader, SchemaHeader, op};

/// A record as the reader needs it.
pub(crate) enum Parsed<'a> {
    Schema {
        header: SchemaHeader,
        data: &'a [u8],
    },
    Channel(Channel),
    Message {
        header: MessageHeader,
        data: &'a [u8],
    },
    /// Any other opcode.
    Other,
}

struct Fields<'a> {
    data: &'a [u8],
    pos: usize,
    record: &'static str,
}

impl<'a> Fields<'a> {
    fn take(&mut self, n: usize, field: &str) -> Result<&'a [u8], String> {
        let end = self.pos.checked_add(n).filter(|e| *e <= self.data.len()).ok_or_else(|| {
            format!(
                "{} record: {field} needs {n} bytes at offset {}, but the record has {}",
                self.record,
                self.pos,
                self.data.len()
            )
        })?;
        let out = &self.data[self.pos..end];
        self.pos = end;
        Ok(out)
    }

    fn array<const N: usize>(&mut self, field: &str) -> Result<[u8; N], String> {
        let mut out = [0; N];
        out.copy_from_slice(self.take(N, field)?);
        Ok(out)
    }

    fn u16(&mut self, field: &str) -> Result<u16, String> {
        self.array(field).map(u16::from_le_bytes)
    }

    fn u32(&mut self, field: &str) -> Result<u32, String> {
        self.array(field).map(u32::from_le_bytes)
    }

    fn u64(&mut self, field: &str) -> Result<u64, String> {
        self.array(field).map(u64::from_le_bytes)
    }

    /// A `u32` byte length, then that many bytes.
    fn prefixed(&mut self, field: &str) -> Result<&'a [u8], String> {
        let len = self.u32(field)?;
        self.take(len as usize, field)
    }

    fn string(&mut self, field: &str) -> Result<String, String> {
        let bytes = self.prefixed(field)?;
        String::from_utf8(bytes.to_vec())
            .map_err(|_| format!("{} record: {field} is not UTF-8", self.record))
    }
}

/// Parse one record's body. Fields a later MCAP version appends are ignored, as the
/// specification asks.
pub(crate) fn parse(opcode: u8, data: &[u8]) -> Result<Parsed<'_>, String> {
    match opcode {
        op::SCHEMA => {
            let mut f = Fields { data, pos: 0, record: "schema" };
            let id = f.u16("id")?;
            let name = f.string("name")?;
            let encoding = f.string("encoding")?;
            let data = f.prefixed("data")?;
            Ok(Parsed::Schema { header: SchemaHeader { id, name, encoding }, data })
        }
        op::CHANNEL => {
            let mut f = Fields { data, pos: 0, record: "channel" };
            let id = f.u16("id")?;
            let schema_id = f.u16("schema_id")?;
            let topic = f.string("topic")?;
            let message_encoding = f.string("message_encoding")?;
            let map = f.prefixed("metadata")?;
            let mut m = Fields { data: map, pos: 0, record: "channel" };
            let mut metadata = BTreeMap::new();
            while m.pos < map.len() {
                let key = m.string("metadata key")?;
                let value = m.string("metadata value")?;
                if metadata.insert(key, value).is_some() {
                    return Err(format!("channel record of {topic}: duplicate metadata key"));
                }
            }
            Ok(Parsed::Channel(Channel { id, schema_id, topic, message_encoding, metadata }))
        }
        op::MESSAGE => {
            let mut f = Fields { data, pos: 0, record: "message" };
            let channel_id = f.u16("channel_id")?;
            let sequence = f.u32("sequence")?;
            let log_time = f.u64("log_time")?;
            let publish_time = f.u64("publish_time")?;
            let header = MessageHeader { channel_id, sequence, log_time, publish_time };
            Ok(Parsed::Message { header, data: &data[f.pos..] })
        }
        _ => Ok(Parsed::Other),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn string(s: &str, out: &mut Vec<u8>) {
        out.extend_from_slice(&(s.len() as u32).to_le_bytes());
        out.extend_from_slice(s.as_bytes());
    }

    #[test]
    fn parses_channel_and_refuses_lengths_past_the_record() {
        let mut body = Vec::new();
        body.extend_from_slice(&3u16.to_le_bytes());
        body.extend_from_slice(&1u16.to_le_bytes());
        string("/pose", &mut body);
        string("cdr", &mut body);
        let mut map = Vec::new();
        string("k", &mut map);
        string("v", &mut map);
        body.extend_from_slice(&(map.len() as u32).to_le_bytes());
        body.extend_from_slice(&map);
        let Ok(Parsed::Channel(c)) = parse(op::CHANNEL, &body) else { panic!("a channel") };
        assert_eq!((c.id, c.schema_id, c.topic.as_str()), (3, 1, "/pose"));
        assert_eq!(c.metadata.get("k").map(String::as_str), Some("v"));
        // The topic claims 4 GiB: an error naming the field, not an allocation.
        let mut bad = body.clone();
        bad[4..8].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = parse(op::CHANNEL, &bad).err().expect("refused");
        assert!(e.contains("topic needs 4294967295 bytes"), "{e}");
        // Every cut of the record is an error, never a panic.
        for n in 0..body.len() {
            assert!(parse(op::CHANNEL, &body[..n]).is_err(), "cut at {n}");
        }
    }

    #[test]
    fn parses_message_header_and_payload() {
        let mut body = Vec::new();
        body.extend_from_slice(&7u16.to_le_bytes());
        body.extend_from_slice(&9u32.to_le_bytes());
        body.extend_from_slice(&11u64.to_le_bytes());
        body.extend_from_slice(&12u64.to_le_bytes());
        body.extend_from_slice(b"xyz");
        let Ok(Parsed::Message { header, data }) = parse(op::MESSAGE, &body) else {
            panic!("a message")
        };
        assert_eq!((header.channel_id, header.sequence, header.log_time), (7, 9, 11));
        assert_eq!(data, b"xyz");
        assert!(parse(op::MESSAGE, &body[..21]).is_err());
        assert!(matches!(parse(0x42, &[]), Ok(Parsed::Other)));
    }
}
