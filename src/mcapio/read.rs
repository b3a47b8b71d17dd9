//! Streaming MCAP reading with random access.
//!
//! [`McapSource::open`] makes one pass over the file's record headers (never over chunk
//! contents when the chunk carries message indexes) and builds a catalog: schemas, channels,
//! attachments, metadata and the location of every message. [`McapSource::read`] then fetches
//! any message by decompressing only the chunk that holds it (the last chunks read are cached).
//! Memory therefore scales with the largest chunk, not with the file.
//!
//! Damage is reported, not fatal, wherever something can still be read:
//! - a file cut off mid-record (a recording that was killed) keeps every message before the cut
//!   and reports `truncated_file`;
//! - a chunk that fails its CRC or does not decompress is skipped with `damaged_chunk`;
//! - a record whose length runs past the end of a file that still has its summary is skipped by
//!   resynchronising at the next chunk the summary indexes.
//!
//! Only a file that is not MCAP at all, or holds nothing readable, is an error.
//!
//! This file holds the catalog's types and the reads; [`scan`] the pass that builds the
//! catalog and meets the damage, [`cache`] the chunk cache and the decompression of a chunk.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use bytes::Bytes;

use super::records::{
    self, op, parse_attachment_header, parse_channel, parse_chunk_header, parse_chunk_index,
    parse_footer, parse_message, parse_message_index, parse_metadata, parse_schema, ChannelRecord,
    ChunkHeader, MetadataRecord, SchemaRecord, MAGIC, MESSAGE_HEADER_LEN,
};
use crate::contracts::{Warning, WarningCode, WarningStage};

mod cache;
mod scan;

use cache::ChunkCache;
use scan::record_in;

/// Largest decompressed chunk accepted (a damaged size field must not become an allocation).
pub const MAX_CHUNK_BYTES: u64 = 1 << 30;

/// Record lengths beyond this are not a cut-off file but a record that was never closed
/// (streaming writers leave `u64::MAX` there until a chunk is finished).
const UNCLOSED_LENGTH: u64 = 1 << 62;

#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    // The I/O error is said in the message, not also chained as a source: each cause once.
    #[error("cannot open {}: {cause}", path.display())]
    Open {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("not an MCAP file ({detail}): {}", path.display())]
    NotMcap { path: PathBuf, detail: String },
    #[error(
        "the {record} record at byte {offset} was never closed (its length field is {length:#x}), \
         and no message precedes it: the writer did not finish this file: {}",
        path.display()
    )]
    Unclosed {
        path: PathBuf,
        record: &'static str,
        offset: u64,
        length: u64,
    },
    #[error("read error at byte {offset} of {}: {cause}", path.display())]
    Io {
        path: PathBuf,
        offset: u64,
        cause: std::io::Error,
    },
    #[error("{detail}: {}", path.display())]
    Damaged { path: PathBuf, detail: String },
}

/// Where the bytes come from: a file (read with positioned reads) or memory (tests, fuzzing).
enum Backing {
    File(File),
    Memory(Bytes),
}

impl Backing {
    fn read_exact_at(&self, offset: u64, buf: &mut [u8]) -> std::io::Result<()> {
        match self {
            Backing::File(f) => read_exact_at(f, offset, buf),
            Backing::Memory(b) => {
                let start = usize::try_from(offset).map_err(|_| eof())?;
                let end = start.checked_add(buf.len()).ok_or_else(eof)?;
                let src = b.get(start..end).ok_or_else(eof)?;
                buf.copy_from_slice(src);
                Ok(())
            }
        }
    }

    fn read_bytes(&self, offset: u64, len: usize) -> std::io::Result<Bytes> {
        match self {
            Backing::File(_) => {
                let mut v = vec![0u8; len];
                self.read_exact_at(offset, &mut v)?;
                Ok(Bytes::from(v))
            }
            Backing::Memory(b) => {
                let start = usize::try_from(offset).map_err(|_| eof())?;
                let end = start.checked_add(len).ok_or_else(eof)?;
                if end > b.len() {
                    return Err(eof());
                }
                Ok(b.slice(start..end))
            }
        }
    }
}

fn eof() -> std::io::Error {
    std::io::Error::new(
        std::io::ErrorKind::UnexpectedEof,
        "read past the end of the file",
    )
}

#[cfg(unix)]
fn read_exact_at(f: &File, offset: u64, buf: &mut [u8]) -> std::io::Result<()> {
    std::os::unix::fs::FileExt::read_exact_at(f, buf, offset)
}

#[cfg(windows)]
fn read_exact_at(f: &File, mut offset: u64, mut buf: &mut [u8]) -> std::io::Result<()> {
    use std::os::windows::fs::FileExt;
    while !buf.is_empty() {
        let n = f.seek_read(buf, offset)?;
        if n == 0 {
            return Err(eof());
        }
        offset += n as u64;
        buf = &mut buf[n..];
    }
    Ok(())
}

/// Where a message's record lives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Place {
    /// In chunk `chunk`, at `offset` within its decompressed records.
    Chunk { chunk: u32, offset: u64 },
    /// Directly in the data section, the record's opcode at byte `offset` of the file.
    File { offset: u64 },
}

/// A message in the catalog: enough to sort, select and fetch it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MsgLoc {
    pub channel_id: u16,
    pub log_time: u64,
    /// Byte just past the record that holds the message (the chunk, or the message record).
    pub record_end: u64,
    place: Place,
}

impl MsgLoc {
    /// The chunk holding this message, if it is chunked (for grouping reads).
    pub fn chunk(&self) -> Option<u32> {
        match self.place {
            Place::Chunk { chunk, .. } => Some(chunk),
            Place::File { .. } => None,
        }
    }
}

/// A message fetched from the file.
#[derive(Debug, Clone)]
pub struct Message {
    pub channel: Arc<ChannelRecord>,
    pub sequence: u32,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: Bytes,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AttachmentInfo {
    pub name: String,
    pub media_type: String,
    pub log_time: u64,
    pub create_time: u64,
    data_offset: u64,
    pub data_len: u64,
}

#[derive(Debug, Clone)]
struct ChunkLoc {
    /// Byte of the chunk record's opcode.
    record_offset: u64,
    /// Absolute offset of the compressed records.
    records_offset: u64,
    /// Compressed bytes present in the file (less than declared when the file was cut).
    records_len: u64,
    /// The whole chunk is present.
    complete: bool,
    header: ChunkHeader,
}

/// How the catalog was built, for `inspect` and the benchmarks.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct ScanStats {
    /// Chunks whose messages came from their message indexes.
    pub chunks_indexed: usize,
    /// Chunks that had to be decompressed to find their messages.
    pub chunks_decompressed: usize,
    /// The file has a readable summary section.
    pub has_summary: bool,
    /// The file ends with a complete footer and magic.
    pub complete: bool,
}

/// An opened MCAP file: its catalog and random access to its messages.
pub struct McapSource {
    path: PathBuf,
    backing: Backing,
    len: u64,
    pub profile: String,
    pub library: String,
    schemas: BTreeMap<u16, Arc<SchemaRecord>>,
    channels: BTreeMap<u16, Arc<ChannelRecord>>,
    messages: Vec<MsgLoc>,
    by_channel: BTreeMap<u16, Vec<MsgLoc>>,
    chunks: Vec<ChunkLoc>,
    attachments: Vec<AttachmentInfo>,
    metadata: Vec<MetadataRecord>,
    warnings: Vec<Warning>,
    stats: ScanStats,
    cache: Mutex<ChunkCache>,
    failed_chunks: Mutex<BTreeSet<u32>>,
    /// Chunks decompressed to read messages (each miss of the cache).
    decompressions: std::sync::atomic::AtomicUsize,
    /// Per chunk, the sorted offsets of its messages (built on the first [`Self::data_len`]).
    chunk_offsets: std::sync::OnceLock<BTreeMap<u32, Vec<u64>>>,
}

impl std::fmt::Debug for McapSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapSource")
            .field("path", &self.path)
            .field("channels", &self.channels.len())
            .field("messages", &self.messages.len())
            .finish_non_exhaustive()
    }
}

impl McapSource {
    /// Opens and catalogs an MCAP file.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, ReadError> {
        let path = path.as_ref().to_path_buf();
        let file = File::open(&path).map_err(|source| ReadError::Open {
            path: path.clone(),
            cause: source,
        })?;
        let len = file
            .metadata()
            .map_err(|source| ReadError::Open {
                path: path.clone(),
                cause: source,
            })?
            .len();
        Self::build(path, Backing::File(file), len)
    }

    /// Catalogs an MCAP file held in memory; `name` is used in messages.
    pub fn from_bytes(
        name: impl Into<PathBuf>,
        bytes: impl Into<Bytes>,
    ) -> Result<Self, ReadError> {
        let bytes = bytes.into();
        let len = bytes.len() as u64;
        Self::build(name.into(), Backing::Memory(bytes), len)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn file_len(&self) -> u64 {
        self.len
    }

    pub fn schemas(&self) -> impl Iterator<Item = &Arc<SchemaRecord>> {
        self.schemas.values()
    }

    pub fn schema(&self, id: u16) -> Option<&Arc<SchemaRecord>> {
        self.schemas.get(&id)
    }

    /// Channels sorted by id.
    pub fn channels(&self) -> impl Iterator<Item = &Arc<ChannelRecord>> {
        self.channels.values()
    }

    pub fn channel(&self, id: u16) -> Option<&Arc<ChannelRecord>> {
        self.channels.get(&id)
    }

    pub fn channel_by_topic(&self, topic: &str) -> Option<&Arc<ChannelRecord>> {
        self.channels.values().find(|c| c.topic == topic)
    }

    /// Every message, in file order.
    pub fn messages(&self) -> &[MsgLoc] {
        &self.messages
    }

    /// One channel's messages, sorted by log time (file order among equal times).
    pub fn channel_messages(&self, channel_id: u16) -> &[MsgLoc] {
        self.by_channel
            .get(&channel_id)
            .map(Vec::as_slice)
            .unwrap_or(&[])
    }

    pub fn attachments(&self) -> &[AttachmentInfo] {
        &self.attachments
    }

    pub fn metadata(&self) -> &[MetadataRecord] {
        &self.metadata
    }

    /// The first metadata record with this name.
    pub fn metadata_named(&self, name: &str) -> Option<&MetadataRecord> {
        self.metadata.iter().find(|m| m.name == name)
    }

    /// Damage found while cataloguing (truncation, bad chunks, unreadable summary).
    pub fn warnings(&self) -> &[Warning] {
        &self.warnings
    }

    pub fn stats(&self) -> &ScanStats {
        &self.stats
    }

    /// Earliest and latest message log times.
    pub fn time_span(&self) -> Option<(u64, u64)> {
        let min = self.messages.iter().map(|m| m.log_time).min()?;
        let max = self.messages.iter().map(|m| m.log_time).max()?;
        Some((min, max))
    }

    /// How many chunks reads have decompressed so far (opening decompresses only chunks whose
    /// message indexes are missing; see [`ScanStats`]).
    pub fn chunk_decompressions(&self) -> usize {
        self.decompressions
            .load(std::sync::atomic::Ordering::Relaxed)
    }

    /// The length of a message's data, from the catalog alone (no chunk is decompressed): in
    /// a chunk, the distance to the next message's record (or to the chunk's end) less the
    /// record's header. A schema or channel record between two messages (once per channel)
    /// counts toward the message before it, so it is an upper bound there; exact otherwise.
    pub fn data_len(&self, loc: &MsgLoc) -> Option<u64> {
        const OVERHEAD: u64 = 9 + MESSAGE_HEADER_LEN as u64;
        let end = match loc.place {
            Place::File { offset } => return loc.record_end.checked_sub(offset + OVERHEAD),
            Place::Chunk { chunk, offset } => {
                let offsets = self.chunk_offsets.get_or_init(|| {
                    let mut by_chunk: BTreeMap<u32, Vec<u64>> = BTreeMap::new();
                    for m in &self.messages {
                        if let Place::Chunk { chunk, offset } = m.place {
                            by_chunk.entry(chunk).or_default().push(offset);
                        }
                    }
                    for v in by_chunk.values_mut() {
                        v.sort_unstable();
                        v.dedup();
                    }
                    by_chunk
                });
                let here = offsets.get(&chunk)?;
                let next = here.partition_point(|&o| o <= offset);
                match here.get(next) {
                    Some(&n) => n,
                    None => self.chunks.get(chunk as usize)?.header.uncompressed_size,
                }
                .checked_sub(offset)?
            }
        };
        end.checked_sub(OVERHEAD)
    }

    /// Fetches one message.
    pub fn read(&self, loc: &MsgLoc) -> Result<Message, ReadError> {
        let (record, at) = match loc.place {
            Place::Chunk { chunk, offset } => {
                let data = self.chunk_data(chunk)?;
                let start = usize::try_from(offset).unwrap_or(usize::MAX);
                let Some(rec) = record_in(&data, start) else {
                    return Err(self.damaged(format!(
                        "message at offset {offset} of the chunk at byte {} is not a complete \
                         record",
                        self.chunks[chunk as usize].record_offset
                    )));
                };
                (
                    rec,
                    format!(
                        "chunk at byte {}",
                        self.chunks[chunk as usize].record_offset
                    ),
                )
            }
            Place::File { offset } => {
                let mut head = [0u8; 9];
                self.backing
                    .read_exact_at(offset, &mut head)
                    .map_err(|source| self.io(offset, source))?;
                let len = u64::from_le_bytes(head[1..9].try_into().unwrap_or_default());
                if head[0] != op::MESSAGE || len > self.len.saturating_sub(offset + 9) {
                    return Err(self.damaged(format!(
                        "the message record at byte {offset} has changed or is damaged"
                    )));
                }
                let body = self
                    .backing
                    .read_bytes(offset + 9, len as usize)
                    .map_err(|source| self.io(offset, source))?;
                ((op::MESSAGE, body), format!("byte {offset}"))
            }
        };
        let (opcode, body) = record;
        if opcode != op::MESSAGE {
            return Err(self.damaged(format!("expected a message record at {at}")));
        }
        let (header, _) =
            parse_message(&body).map_err(|e| self.damaged(format!("message at {at}: {e}")))?;
        let channel = self.channels.get(&header.channel_id).ok_or_else(|| {
            self.damaged(format!(
                "message at {at} names channel {} which the file never defines",
                header.channel_id
            ))
        })?;
        Ok(Message {
            channel: channel.clone(),
            sequence: header.sequence,
            log_time: header.log_time,
            publish_time: header.publish_time,
            data: body.slice(MESSAGE_HEADER_LEN..),
        })
    }

    /// The data of an attachment.
    pub fn read_attachment(&self, a: &AttachmentInfo) -> Result<Bytes, ReadError> {
        let len = usize::try_from(a.data_len).map_err(|_| self.damaged("attachment too large"))?;
        self.backing
            .read_bytes(a.data_offset, len)
            .map_err(|source| self.io(a.data_offset, source))
    }

    fn damaged(&self, detail: impl Into<String>) -> ReadError {
        ReadError::Damaged {
            path: self.path.clone(),
            detail: detail.into(),
        }
    }

    fn io(&self, offset: u64, source: std::io::Error) -> ReadError {
        ReadError::Io {
            path: self.path.clone(),
            offset,
            cause: source,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write as _;

    fn record(op: u8, body: &[u8]) -> Vec<u8> {
        let mut r = vec![op];
        r.extend_from_slice(&(body.len() as u64).to_le_bytes());
        r.extend_from_slice(body);
        r
    }

    fn string(s: &str) -> Vec<u8> {
        let mut v = (s.len() as u32).to_le_bytes().to_vec();
        v.extend_from_slice(s.as_bytes());
        v
    }

    /// A file of one LZ4 chunk (a channel and two messages), as other writers make them.
    fn lz4_file(messages: &[(u64, &[u8])]) -> Vec<u8> {
        let mut inner = Vec::new();
        let mut channel = 1u16.to_le_bytes().to_vec();
        channel.extend_from_slice(&0u16.to_le_bytes());
        channel.extend(string("/data"));
        channel.extend(string("json"));
        channel.extend_from_slice(&0u32.to_le_bytes());
        inner.extend(record(op::CHANNEL, &channel));
        for (i, (t, data)) in messages.iter().enumerate() {
            let mut m = 1u16.to_le_bytes().to_vec();
            m.extend_from_slice(&(i as u32).to_le_bytes());
            m.extend_from_slice(&t.to_le_bytes());
            m.extend_from_slice(&t.to_le_bytes());
            m.extend_from_slice(data);
            inner.extend(record(op::MESSAGE, &m));
        }
        let mut enc = lz4_flex::frame::FrameEncoder::new(Vec::new());
        enc.write_all(&inner).unwrap();
        let compressed = enc.finish().unwrap();
        let mut chunk = messages[0].0.to_le_bytes().to_vec();
        chunk.extend_from_slice(&messages[messages.len() - 1].0.to_le_bytes());
        chunk.extend_from_slice(&(inner.len() as u64).to_le_bytes());
        chunk.extend_from_slice(&crc32fast::hash(&inner).to_le_bytes());
        chunk.extend(string("lz4"));
        chunk.extend_from_slice(&(compressed.len() as u64).to_le_bytes());
        chunk.extend_from_slice(&compressed);
        let mut header = string("");
        header.extend(string("a writer using LZ4"));
        let mut file = MAGIC.to_vec();
        file.extend(record(op::HEADER, &header));
        file.extend(record(op::CHUNK, &chunk));
        file.extend(record(op::DATA_END, &0u32.to_le_bytes()));
        file.extend(record(op::FOOTER, &[0u8; 20]));
        file.extend_from_slice(MAGIC);
        file
    }

    #[test]
    fn lz4_chunks_decompress() {
        let msgs: [(u64, &[u8]); 2] = [(10, b"{\"a\": 1}"), (20, b"{\"b\": [1, 2, 3]}")];
        let src = McapSource::from_bytes("lz4.mcap", lz4_file(&msgs)).unwrap();
        assert!(src.warnings().is_empty(), "{:?}", src.warnings());
        let got: Vec<(u64, Vec<u8>)> = src
            .messages()
            .iter()
            .map(|loc| {
                let m = src.read(loc).unwrap();
                (m.log_time, m.data.to_vec())
            })
            .collect();
        let want: Vec<(u64, Vec<u8>)> = msgs.iter().map(|(t, d)| (*t, d.to_vec())).collect();
        assert_eq!(got, want);
    }
}
