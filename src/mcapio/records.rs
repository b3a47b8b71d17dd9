//! Bounds-checked parsing of MCAP record bodies.
//!
//! The reader needs the byte offset of every record (for random access and for resynchronising
//! after damage) and must never allocate from a length field it has not checked against the bytes
//! it holds. These parsers work on a body slice that was already read, so every length is checked
//! against that slice before anything is copied.

use std::collections::BTreeMap;

use crate::wire::Cursor;
pub use crate::wire::FieldError;

/// The MCAP magic, at both ends of a file.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Record opcodes (MCAP specification).
pub mod op {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const MESSAGE_INDEX: u8 = 0x07;
    pub const CHUNK_INDEX: u8 = 0x08;
    pub const ATTACHMENT: u8 = 0x09;
    pub const ATTACHMENT_INDEX: u8 = 0x0A;
    pub const STATISTICS: u8 = 0x0B;
    pub const METADATA: u8 = 0x0C;
    pub const METADATA_INDEX: u8 = 0x0D;
    pub const SUMMARY_OFFSET: u8 = 0x0E;
    pub const DATA_END: u8 = 0x0F;

    /// A name for messages.
    pub fn name(opcode: u8) -> &'static str {
        match opcode {
            HEADER => "header",
            FOOTER => "footer",
            SCHEMA => "schema",
            CHANNEL => "channel",
            MESSAGE => "message",
            CHUNK => "chunk",
            MESSAGE_INDEX => "message index",
            CHUNK_INDEX => "chunk index",
            ATTACHMENT => "attachment",
            ATTACHMENT_INDEX => "attachment index",
            STATISTICS => "statistics",
            METADATA => "metadata",
            METADATA_INDEX => "metadata index",
            SUMMARY_OFFSET => "summary offset",
            DATA_END => "data end",
            _ => "unknown",
        }
    }
}

/// A cursor over a record body (little-endian, packed); every read names the field it was
/// reading when it fails.
pub struct Cur<'a>(Cursor<'a>);

pub type FieldResult<T> = Result<T, FieldError>;

impl<'a> Cur<'a> {
    pub fn new(buf: &'a [u8]) -> Self {
        Self(Cursor::new(buf, "record", None))
    }

    pub fn remaining(&self) -> usize {
        self.0.remaining()
    }

    pub fn position(&self) -> usize {
        self.0.position()
    }

    pub fn bytes(&mut self, n: usize, field: &str) -> FieldResult<&'a [u8]> {
        self.0.take(n, field)
    }

    fn array<const N: usize>(&mut self, field: &str) -> FieldResult<[u8; N]> {
        self.0.array(field)
    }

    pub fn u16(&mut self, field: &str) -> FieldResult<u16> {
        Ok(u16::from_le_bytes(self.array(field)?))
    }

    pub fn u32(&mut self, field: &str) -> FieldResult<u32> {
        Ok(u32::from_le_bytes(self.array(field)?))
    }

    pub fn u64(&mut self, field: &str) -> FieldResult<u64> {
        Ok(u64::from_le_bytes(self.array(field)?))
    }

    /// A u32-length-prefixed UTF-8 string.
    pub fn string(&mut self, field: &str) -> FieldResult<String> {
        let len = self.u32(field)? as usize;
        let b = self.bytes(len, field)?;
        String::from_utf8(b.to_vec()).map_err(|_| FieldError::NotUtf8 {
            field: field.to_owned(),
        })
    }

    /// A u32-length-prefixed byte array.
    pub fn bytes_u32(&mut self, field: &str) -> FieldResult<&'a [u8]> {
        let len = self.u32(field)? as usize;
        self.bytes(len, field)
    }

    /// A u64-length-prefixed byte array.
    pub fn bytes_u64(&mut self, field: &str) -> FieldResult<&'a [u8]> {
        let len = self.u64(field)?;
        let len = usize::try_from(len).map_err(|_| FieldError::TooLong {
            field: field.to_owned(),
        })?;
        self.bytes(len, field)
    }

    /// A map<string, string> prefixed by its length in bytes.
    pub fn string_map(&mut self, field: &str) -> FieldResult<BTreeMap<String, String>> {
        let body = self.bytes_u32(field)?;
        let mut c = Cur::new(body);
        let mut out = BTreeMap::new();
        while c.remaining() > 0 {
            let k = c.string(field)?;
            let v = c.string(field)?;
            if out.insert(k.clone(), v).is_some() {
                return Err(FieldError::RepeatedKey {
                    field: field.to_owned(),
                    key: k,
                });
            }
        }
        Ok(out)
    }

    pub fn rest(&mut self) -> &'a [u8] {
        self.0.rest()
    }
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SchemaRecord {
    pub id: u16,
    pub name: String,
    pub encoding: String,
    pub data: Vec<u8>,
}

pub fn parse_schema(body: &[u8]) -> FieldResult<SchemaRecord> {
    let mut c = Cur::new(body);
    Ok(SchemaRecord {
        id: c.u16("schema.id")?,
        name: c.string("schema.name")?,
        encoding: c.string("schema.encoding")?,
        data: c.bytes_u32("schema.data")?.to_vec(),
    })
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelRecord {
    pub id: u16,
    pub schema_id: u16,
    pub topic: String,
    pub message_encoding: String,
    pub metadata: BTreeMap<String, String>,
}

pub fn parse_channel(body: &[u8]) -> FieldResult<ChannelRecord> {
    let mut c = Cur::new(body);
    Ok(ChannelRecord {
        id: c.u16("channel.id")?,
        schema_id: c.u16("channel.schema_id")?,
        topic: c.string("channel.topic")?,
        message_encoding: c.string("channel.message_encoding")?,
        metadata: c.string_map("channel.metadata")?,
    })
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MessageHeader {
    pub channel_id: u16,
    pub sequence: u32,
    pub log_time: u64,
    pub publish_time: u64,
}

/// Length of a message record's fixed header.
pub const MESSAGE_HEADER_LEN: usize = 2 + 4 + 8 + 8;

pub fn parse_message(body: &[u8]) -> FieldResult<(MessageHeader, &[u8])> {
    let mut c = Cur::new(body);
    let header = MessageHeader {
        channel_id: c.u16("message.channel_id")?,
        sequence: c.u32("message.sequence")?,
        log_time: c.u64("message.log_time")?,
        publish_time: c.u64("message.publish_time")?,
    };
    Ok((header, c.rest()))
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChunkHeader {
    pub message_start_time: u64,
    pub message_end_time: u64,
    pub uncompressed_size: u64,
    pub uncompressed_crc: u32,
    pub compression: String,
    /// Declared length of the (compressed) records that follow.
    pub records_len: u64,
    /// Offset of the records within the chunk body.
    pub records_offset: usize,
}

/// Parses a chunk's fixed fields from the start of its body (the records themselves may be
/// absent from `body`: the caller reads them separately).
pub fn parse_chunk_header(body: &[u8]) -> FieldResult<ChunkHeader> {
    let mut c = Cur::new(body);
    let message_start_time = c.u64("chunk.message_start_time")?;
    let message_end_time = c.u64("chunk.message_end_time")?;
    let uncompressed_size = c.u64("chunk.uncompressed_size")?;
    let uncompressed_crc = c.u32("chunk.uncompressed_crc")?;
    let compression = c.string("chunk.compression")?;
    let records_len = c.u64("chunk.records")?;
    Ok(ChunkHeader {
        message_start_time,
        message_end_time,
        uncompressed_size,
        uncompressed_crc,
        compression,
        records_len,
        records_offset: c.position(),
    })
}

/// Entries of a message index record: (log_time, offset of the message record in the
/// uncompressed chunk).
pub fn parse_message_index(body: &[u8]) -> FieldResult<(u16, Vec<(u64, u64)>)> {
    let mut c = Cur::new(body);
    let channel_id = c.u16("message_index.channel_id")?;
    let entries = c.bytes_u32("message_index.records")?;
    if entries.len() % 16 != 0 {
        return Err(FieldError::Ragged {
            field: "message_index.records".into(),
            len: entries.len(),
            entry: 16,
        });
    }
    let mut out = Vec::with_capacity(entries.len() / 16);
    let mut e = Cur::new(entries);
    while e.remaining() > 0 {
        out.push((
            e.u64("message_index.log_time")?,
            e.u64("message_index.offset")?,
        ));
    }
    Ok((channel_id, out))
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MetadataRecord {
    pub name: String,
    pub metadata: BTreeMap<String, String>,
}

pub fn parse_metadata(body: &[u8]) -> FieldResult<MetadataRecord> {
    let mut c = Cur::new(body);
    Ok(MetadataRecord {
        name: c.string("metadata.name")?,
        metadata: c.string_map("metadata.metadata")?,
    })
}

/// An attachment's fields; the data stays in the file until asked for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AttachmentHeader {
    pub log_time: u64,
    pub create_time: u64,
    pub name: String,
    pub media_type: String,
    /// Offset of the data within the record body, and its length.
    pub data_offset: usize,
    pub data_len: u64,
}

pub fn parse_attachment_header(body: &[u8]) -> FieldResult<AttachmentHeader> {
    let mut c = Cur::new(body);
    let log_time = c.u64("attachment.log_time")?;
    let create_time = c.u64("attachment.create_time")?;
    let name = c.string("attachment.name")?;
    let media_type = c.string("attachment.media_type")?;
    let data_len = c.u64("attachment.data")?;
    Ok(AttachmentHeader {
        log_time,
        create_time,
        name,
        media_type,
        data_offset: c.position(),
        data_len,
    })
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Footer {
    pub summary_start: u64,
    pub summary_offset_start: u64,
    pub summary_crc: u32,
}

pub fn parse_footer(body: &[u8]) -> FieldResult<Footer> {
    let mut c = Cur::new(body);
    Ok(Footer {
        summary_start: c.u64("footer.summary_start")?,
        summary_offset_start: c.u64("footer.summary_offset_start")?,
        summary_crc: c.u32("footer.summary_crc")?,
    })
}

/// Chunk index fields the reader uses to resynchronise after a damaged record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChunkIndexRecord {
    pub chunk_start_offset: u64,
    pub chunk_length: u64,
}

pub fn parse_chunk_index(body: &[u8]) -> FieldResult<ChunkIndexRecord> {
    let mut c = Cur::new(body);
    let _start = c.u64("chunk_index.message_start_time")?;
    let _end = c.u64("chunk_index.message_end_time")?;
    Ok(ChunkIndexRecord {
        chunk_start_offset: c.u64("chunk_index.chunk_start_offset")?,
        chunk_length: c.u64("chunk_index.chunk_length")?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn string_length_beyond_the_record_is_an_error_not_an_allocation() {
        let mut body = vec![1, 0];
        body.extend_from_slice(&u32::MAX.to_le_bytes());
        let err = parse_schema(&body).unwrap_err();
        assert!(
            matches!(&err, FieldError::Short { field, need, .. } if field == "schema.name" && *need == u32::MAX as usize),
            "{err}"
        );
    }

    #[test]
    fn message_index_entries_must_be_whole() {
        let mut body = vec![3, 0];
        body.extend_from_slice(&5u32.to_le_bytes());
        body.extend_from_slice(&[0; 5]);
        assert_eq!(
            parse_message_index(&body).unwrap_err(),
            FieldError::Ragged {
                field: "message_index.records".into(),
                len: 5,
                entry: 16
            }
        );
    }

    #[test]
    fn duplicate_map_keys_are_rejected() {
        let mut map = Vec::new();
        for _ in 0..2 {
            for s in ["k", "v"] {
                map.extend_from_slice(&(s.len() as u32).to_le_bytes());
                map.extend_from_slice(s.as_bytes());
            }
        }
        let mut body = Vec::new();
        body.extend_from_slice(&1u32.to_le_bytes());
        body.push(b'n');
        body.extend_from_slice(&(map.len() as u32).to_le_bytes());
        body.extend_from_slice(&map);
        assert!(matches!(
            parse_metadata(&body).unwrap_err(),
            FieldError::RepeatedKey { key, .. } if key == "k"
        ));
    }
}
