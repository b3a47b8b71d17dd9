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

#[derive(Default)]
struct ChunkCache {
    /// Most recently used last.
    entries: Vec<(u32, Bytes)>,
}

/// Decompressed chunks kept: at least the last two read, up to eight while they fit in
/// [`CHUNK_CACHE_BYTES`]. A frame's color, depth, camera models and poses often sit in two or
/// three neighbouring chunks, and frames are decoded on several threads at once.
const CHUNK_CACHE_MIN_ENTRIES: usize = 2;
const CHUNK_CACHE_MAX_ENTRIES: usize = 8;
const CHUNK_CACHE_BYTES: usize = 16 << 20;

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

    /// The decompressed records of a chunk, from the cache or the file.
    fn chunk_data(&self, chunk: u32) -> Result<Bytes, ReadError> {
        {
            let mut cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
            if let Some(i) = cache.entries.iter().position(|(id, _)| *id == chunk) {
                let entry = cache.entries.remove(i);
                let data = entry.1.clone();
                cache.entries.push(entry);
                return Ok(data);
            }
        }
        let loc = &self.chunks[chunk as usize];
        if self
            .failed_chunks
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .contains(&chunk)
        {
            return Err(self.damaged(format!(
                "the chunk at byte {} is damaged and was skipped",
                loc.record_offset
            )));
        }
        self.decompressions
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let data = match self.decompress(loc) {
            Ok(d) => d,
            Err(detail) => {
                self.failed_chunks
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .insert(chunk);
                return Err(self.damaged(format!(
                    "the chunk at byte {} is damaged ({detail}); its messages are skipped",
                    loc.record_offset
                )));
            }
        };
        let mut cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
        cache.entries.push((chunk, data.clone()));
        while cache.entries.len() > CHUNK_CACHE_MAX_ENTRIES
            || (cache.entries.len() > CHUNK_CACHE_MIN_ENTRIES
                && cache.entries.iter().map(|e| e.1.len()).sum::<usize>() > CHUNK_CACHE_BYTES)
        {
            cache.entries.remove(0);
        }
        Ok(data)
    }

    fn decompress(&self, loc: &ChunkLoc) -> Result<Bytes, String> {
        let len = usize::try_from(loc.records_len).map_err(|_| "chunk too large".to_owned())?;
        let raw = self
            .backing
            .read_bytes(loc.records_offset, len)
            .map_err(|e| e.to_string())?;
        decompress_chunk(&loc.header, raw, loc.complete)
    }

    fn build(path: PathBuf, backing: Backing, len: u64) -> Result<Self, ReadError> {
        let mut src = McapSource {
            path,
            backing,
            len,
            profile: String::new(),
            library: String::new(),
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            messages: Vec::new(),
            by_channel: BTreeMap::new(),
            chunks: Vec::new(),
            attachments: Vec::new(),
            metadata: Vec::new(),
            warnings: Vec::new(),
            stats: ScanStats::default(),
            cache: Mutex::new(ChunkCache::default()),
            decompressions: std::sync::atomic::AtomicUsize::new(0),
            failed_chunks: Mutex::new(BTreeSet::new()),
            chunk_offsets: std::sync::OnceLock::new(),
        };
        if len < MAGIC.len() as u64 {
            return Err(ReadError::NotMcap {
                path: src.path,
                detail: format!("the file is {len} bytes long, shorter than the MCAP magic"),
            });
        }
        let mut magic = [0u8; 8];
        src.backing
            .read_exact_at(0, &mut magic)
            .map_err(|source| src.io(0, source))?;
        if &magic != MAGIC {
            return Err(ReadError::NotMcap {
                path: src.path,
                detail: "it does not start with the MCAP magic bytes".into(),
            });
        }
        let summary = src.read_summary();
        src.scan(&summary)?;
        src.finish_catalog();
        Ok(src)
    }

    /// Reads schemas, channels and chunk offsets from the summary section, when the file has
    /// one. A damaged summary is a warning: the data section is scanned anyway.
    fn read_summary(&mut self) -> SummaryInfo {
        let mut info = SummaryInfo::default();
        let footer_len = 1 + 8 + 20;
        let tail_len = footer_len + MAGIC.len() as u64;
        if self.len < MAGIC.len() as u64 + tail_len {
            return info;
        }
        let mut tail = vec![0u8; tail_len as usize];
        if self
            .backing
            .read_exact_at(self.len - tail_len, &mut tail)
            .is_err()
        {
            return info;
        }
        if &tail[footer_len as usize..] != MAGIC || tail[0] != op::FOOTER {
            return info;
        }
        let footer = match parse_footer(&tail[9..]) {
            Ok(f) => f,
            Err(_) => return info,
        };
        info.complete = true;
        let footer_offset = self.len - tail_len;
        if footer.summary_start == 0 {
            return info;
        }
        if footer.summary_start < MAGIC.len() as u64 || footer.summary_start > footer_offset {
            self.warn(
                WarningCode::DamagedSummary,
                format!(
                    "the footer points to a summary at byte {} outside the file; scanning the \
                     data section instead",
                    footer.summary_start
                ),
            );
            return info;
        }
        let summary_len = (footer_offset - footer.summary_start) as usize;
        let summary = match self.backing.read_bytes(footer.summary_start, summary_len) {
            Ok(b) => b,
            Err(_) => return info,
        };
        let mut pos = 0usize;
        let mut damaged = None;
        while pos < summary.len() {
            let Some((opcode, body)) = record_in(&summary, pos) else {
                damaged = Some(format!(
                    "the summary record at byte {} is cut short",
                    footer.summary_start + pos as u64
                ));
                break;
            };
            pos += 9 + body.len();
            let parsed = match opcode {
                op::SCHEMA => parse_schema(&body).map(|s| {
                    if s.id != 0 {
                        info.schemas.insert(s.id, s);
                    }
                }),
                op::CHANNEL => parse_channel(&body).map(|c| {
                    info.channels.insert(c.id, c);
                }),
                op::CHUNK_INDEX => parse_chunk_index(&body).map(|c| {
                    info.chunk_offsets.insert(c.chunk_start_offset);
                }),
                _ => Ok(()),
            };
            if let Err(e) = parsed {
                damaged = Some(format!(
                    "the summary's {} record at byte {} is damaged: {e}",
                    op::name(opcode),
                    footer.summary_start + pos as u64
                ));
                break;
            }
        }
        if let Some(detail) = damaged {
            self.warn(
                WarningCode::DamagedSummary,
                format!("{detail}; the data section is scanned without it"),
            );
            return SummaryInfo {
                complete: true,
                ..SummaryInfo::default()
            };
        }
        info.present = true;
        info
    }

    fn warn(&mut self, code: WarningCode, message: String) {
        self.warnings
            .push(Warning::new(WarningStage::Read, code, message));
    }

    /// One pass over the data section's record headers.
    fn scan(&mut self, summary: &SummaryInfo) -> Result<(), ReadError> {
        self.stats.has_summary = summary.present;
        self.stats.complete = summary.complete;
        for s in summary.schemas.values() {
            self.schemas.insert(s.id, Arc::new(s.clone()));
        }
        for c in summary.channels.values() {
            self.channels.insert(c.id, Arc::new(c.clone()));
        }
        let mut st = Scan {
            win: Window::new(),
            pos: MAGIC.len() as u64,
            pending: None,
            loose: Vec::new(),
            ended: false,
        };
        while st.pos < self.len {
            let pos = st.pos;
            let head = match st.win.get(&self.backing, self.len, pos, 9) {
                Ok(h) => h,
                Err(_) => {
                    if let Some(mut p) = st.pending.take() {
                        p.index_damaged = true;
                        self.finish_chunk(p, &mut st.win);
                    }
                    self.cut_warning(pos, "a record header", &st.loose);
                    break;
                }
            };
            let opcode = head[0];
            let rlen = u64::from_le_bytes(head[1..9].try_into().unwrap_or_default());
            let available = self.len - (pos + 9);
            if opcode != op::MESSAGE_INDEX {
                if let Some(p) = st.pending.take() {
                    self.finish_chunk(p, &mut st.win);
                }
            }
            if rlen > available {
                match self.overlong_record(&mut st, summary, opcode, rlen, available)? {
                    Flow::Next => continue,
                    Flow::Stop => break,
                }
            }
            self.read_record(&mut st, opcode, rlen)?;
            st.pos = pos + 9 + rlen;
            if st.ended {
                break;
            }
        }
        self.finish_scan(st, summary);
        Ok(())
    }

    /// A record that claims more bytes than the file holds: skip to the next indexed chunk, or
    /// recover what a cut-off chunk holds and stop.
    fn overlong_record(
        &mut self,
        st: &mut Scan,
        summary: &SummaryInfo,
        opcode: u8,
        rlen: u64,
        available: u64,
    ) -> Result<Flow, ReadError> {
        let pos = st.pos;
        if let Some(mut p) = st.pending.take() {
            // The chunk's index records were cut: they no longer list all its messages.
            p.index_damaged = true;
            self.finish_chunk(p, &mut st.win);
        }
        if let Some(next) = summary.chunk_offsets.range(pos + 1..).next().copied() {
            self.warn(
                WarningCode::DamagedRecord,
                format!(
                    "the {} record at byte {pos} claims {rlen} bytes, more than the file \
                     holds; skipped to the next indexed chunk at byte {next}",
                    op::name(opcode)
                ),
            );
            st.pos = next;
            return Ok(Flow::Next);
        }
        if opcode == op::CHUNK {
            // A chunk cut off (or never closed): recover what it holds.
            if let Some(p) = self.open_chunk(pos, rlen, available, &mut st.win) {
                self.finish_chunk(p, &mut st.win);
            }
        }
        let recovered = self.messages.len() + st.loose.len();
        if rlen >= UNCLOSED_LENGTH {
            if recovered == 0 {
                return Err(ReadError::Unclosed {
                    path: self.path.clone(),
                    record: op::name(opcode),
                    offset: pos,
                    length: rlen,
                });
            }
            self.warn(
                WarningCode::UnclosedRecord,
                format!(
                    "the {} record at byte {pos} was never closed; {recovered} messages \
                     before it were recovered",
                    op::name(opcode)
                ),
            );
        } else {
            self.warn(
                WarningCode::TruncatedFile,
                format!(
                    "the file ends inside a {} record at byte {pos} ({} of {rlen} bytes \
                     present): it was cut off; {recovered} messages before the cut were \
                     recovered",
                    op::name(opcode),
                    available
                ),
            );
        }
        st.ended = true;
        Ok(Flow::Stop)
    }

    /// One record of the data section, at `st.pos`, of `rlen` bytes.
    fn read_record(&mut self, st: &mut Scan, opcode: u8, rlen: u64) -> Result<(), ReadError> {
        let pos = st.pos;
        let body_at = pos + 9;
        let end = body_at + rlen;
        match opcode {
            op::HEADER | op::SCHEMA | op::CHANNEL | op::METADATA => {
                let body = match st.win.get(&self.backing, self.len, body_at, rlen as usize) {
                    Ok(b) => b.to_vec(),
                    Err(e) => return Err(self.io(body_at, e)),
                };
                if let Err(e) = self.small_record(opcode, &body) {
                    self.warn(
                        WarningCode::DamagedRecord,
                        format!(
                            "the {} record at byte {pos} is damaged: {e}",
                            op::name(opcode)
                        ),
                    );
                }
            }
            op::MESSAGE => {
                let n = (rlen as usize).min(MESSAGE_HEADER_LEN);
                let body = match st.win.get(&self.backing, self.len, body_at, n) {
                    Ok(b) => b,
                    Err(e) => return Err(self.io(body_at, e)),
                };
                match parse_message(body) {
                    Ok((h, _)) => st.loose.push((pos, end, h)),
                    Err(e) => self.warn(
                        WarningCode::DamagedRecord,
                        format!("the message record at byte {pos} is damaged: {e}"),
                    ),
                }
            }
            op::CHUNK => {
                st.pending = self.open_chunk(pos, rlen, rlen, &mut st.win);
            }
            op::MESSAGE_INDEX => {
                if let Some(p) = st.pending.as_mut() {
                    match st.win.get(&self.backing, self.len, body_at, rlen as usize) {
                        Ok(body) => match parse_message_index(body) {
                            Ok((channel, entries)) => {
                                p.indexes.push((channel, entries));
                            }
                            Err(_) => p.index_damaged = true,
                        },
                        Err(e) => return Err(self.io(body_at, e)),
                    }
                }
            }
            op::ATTACHMENT => {
                let n = (rlen as usize).min(64 * 1024);
                let body = match st.win.get(&self.backing, self.len, body_at, n) {
                    Ok(b) => b,
                    Err(e) => return Err(self.io(body_at, e)),
                };
                match parse_attachment_header(body) {
                    Ok(h) if (h.data_offset as u64).saturating_add(h.data_len) <= rlen => {
                        self.attachments.push(AttachmentInfo {
                            name: h.name,
                            media_type: h.media_type,
                            log_time: h.log_time,
                            create_time: h.create_time,
                            data_offset: body_at + h.data_offset as u64,
                            data_len: h.data_len,
                        })
                    }
                    Ok(_) => self.warn(
                        WarningCode::DamagedRecord,
                        format!(
                            "the attachment record at byte {pos} declares more data than it holds"
                        ),
                    ),
                    Err(e) => self.warn(
                        WarningCode::DamagedRecord,
                        format!("the attachment record at byte {pos} is damaged: {e}"),
                    ),
                }
            }
            op::DATA_END | op::FOOTER => {
                st.ended = true;
            }
            _ => {}
        }
        Ok(())
    }

    /// After the data section: the last chunk, warnings for a file cut in its summary or
    /// data, and the messages outside chunks, in file order.
    fn finish_scan(&mut self, mut st: Scan, summary: &SummaryInfo) {
        if let Some(p) = st.pending.take() {
            self.finish_chunk(p, &mut st.win);
        }
        let cut_reported = self
            .warnings
            .iter()
            .any(|w| w.code == WarningCode::TruncatedFile || w.code == WarningCode::UnclosedRecord);
        if st.ended && !summary.complete && !cut_reported {
            // All data is there, but the summary or footer after it was cut off.
            self.warn(
                WarningCode::TruncatedFile,
                format!(
                    "the file ends at byte {} after its data but without a complete footer: it \
                     was cut off in its summary; every message was recovered",
                    self.len
                ),
            );
        }
        if !st.ended && !summary.complete && st.pos >= self.len {
            let recovered = self.messages.len() + st.loose.len();
            self.warn(
                WarningCode::TruncatedFile,
                format!(
                    "the file ends at byte {} without a data end record or footer: it was cut \
                     off; {recovered} messages before the cut were recovered",
                    self.len
                ),
            );
        }
        for (offset, end, h) in st.loose {
            self.messages.push(MsgLoc {
                channel_id: h.channel_id,
                log_time: h.log_time,
                record_end: end,
                place: Place::File { offset },
            });
        }
        // Messages outside chunks and inside them can interleave; keep file order.
        self.messages.sort_by_key(|m| match m.place {
            Place::File { offset } => (offset, 0),
            Place::Chunk { chunk, offset } => (self.chunks[chunk as usize].record_offset, offset),
        });
    }

    fn cut_warning(
        &mut self,
        pos: u64,
        what: &str,
        loose: &[(u64, u64, super::records::MessageHeader)],
    ) {
        let recovered = self.messages.len() + loose.len();
        self.warn(
            WarningCode::TruncatedFile,
            format!(
                "the file ends inside {what} at byte {pos}: it was cut off; {recovered} messages \
                 before the cut were recovered"
            ),
        );
    }

    fn small_record(&mut self, opcode: u8, body: &[u8]) -> Result<(), String> {
        match opcode {
            op::HEADER => {
                let mut c = records::Cur::new(body);
                self.profile = c.string("header.profile")?;
                self.library = c.string("header.library")?;
            }
            op::SCHEMA => {
                let s = parse_schema(body)?;
                self.add_schema(s);
            }
            op::CHANNEL => {
                let c = parse_channel(body)?;
                self.add_channel(c);
            }
            op::METADATA => self.metadata.push(parse_metadata(body)?),
            _ => {}
        }
        Ok(())
    }

    fn add_schema(&mut self, s: SchemaRecord) {
        if s.id == 0 {
            return;
        }
        match self.schemas.get(&s.id) {
            Some(old) if **old != s => self.warn(
                WarningCode::ConflictingRecord,
                format!(
                    "schema {} is defined twice with different contents ({} and {}); the first \
                     is kept",
                    s.id, old.name, s.name
                ),
            ),
            Some(_) => {}
            None => {
                self.schemas.insert(s.id, Arc::new(s));
            }
        }
    }

    fn add_channel(&mut self, c: ChannelRecord) {
        match self.channels.get(&c.id) {
            Some(old) if **old != c => self.warn(
                WarningCode::ConflictingRecord,
                format!(
                    "channel {} is defined twice with different contents ({} and {}); the first \
                     is kept",
                    c.id, old.topic, c.topic
                ),
            ),
            Some(_) => {}
            None => {
                self.channels.insert(c.id, Arc::new(c));
            }
        }
    }

    /// Reads a chunk's header; `present` is how many body bytes the file holds.
    fn open_chunk(
        &mut self,
        pos: u64,
        rlen: u64,
        present: u64,
        win: &mut Window,
    ) -> Option<PendingChunk> {
        let body_at = pos + 9;
        let n = present.min(1024) as usize;
        let header = match win
            .get(&self.backing, self.len, body_at, n)
            .map_err(|e| e.to_string())
            .and_then(|b| parse_chunk_header(b).map_err(String::from))
        {
            Ok(h) => h,
            Err(e) => {
                self.warn(
                    WarningCode::DamagedChunk,
                    format!("the chunk at byte {pos} has a damaged header ({e}); it is skipped"),
                );
                return None;
            }
        };
        let records_offset = body_at + header.records_offset as u64;
        let declared_end = (header.records_offset as u64).checked_add(header.records_len);
        let complete = present == rlen && declared_end.is_some_and(|e| e <= rlen);
        if present == rlen && !complete {
            self.warn(
                WarningCode::DamagedChunk,
                format!(
                    "the chunk at byte {pos} declares {} bytes of records but is only {rlen} bytes \
                     long; it is skipped",
                    header.records_len
                ),
            );
            return None;
        }
        let records_len = if complete {
            header.records_len
        } else {
            present.saturating_sub(header.records_offset as u64)
        };
        if header.uncompressed_size > MAX_CHUNK_BYTES && complete {
            self.warn(
                WarningCode::DamagedChunk,
                format!(
                    "the chunk at byte {pos} claims {} bytes uncompressed (limit {MAX_CHUNK_BYTES}); \
                     it is skipped",
                    header.uncompressed_size
                ),
            );
            return None;
        }
        let id = self.chunks.len() as u32;
        self.chunks.push(ChunkLoc {
            record_offset: pos,
            records_offset,
            records_len,
            complete,
            header,
        });
        Some(PendingChunk {
            id,
            end: body_at + present,
            indexes: Vec::new(),
            index_damaged: false,
        })
    }

    /// Adds a chunk's messages to the catalog: from its message indexes when they are present
    /// and usable, otherwise by decompressing it.
    fn finish_chunk(&mut self, p: PendingChunk, _win: &mut Window) {
        let loc = self.chunks[p.id as usize].clone();
        let usable = loc.complete
            && !p.index_damaged
            && !p.indexes.is_empty()
            && p.indexes.iter().all(|(ch, entries)| {
                self.channels
                    .get(ch)
                    .is_some_and(|c| c.schema_id == 0 || self.schemas.contains_key(&c.schema_id))
                    && entries
                        .iter()
                        .all(|(_, off)| off.saturating_add(9) <= loc.header.uncompressed_size)
            });
        if usable {
            let mut found: Vec<(u64, u16, u64)> = p
                .indexes
                .iter()
                .flat_map(|(ch, entries)| entries.iter().map(move |(t, off)| (*off, *ch, *t)))
                .collect();
            found.sort_unstable();
            found.dedup();
            for (offset, channel_id, log_time) in found {
                self.messages.push(MsgLoc {
                    channel_id,
                    log_time,
                    record_end: p.end,
                    place: Place::Chunk {
                        chunk: p.id,
                        offset,
                    },
                });
            }
            self.stats.chunks_indexed += 1;
            return;
        }
        self.stats.chunks_decompressed += 1;
        let data = match self.decompress(&loc) {
            Ok(d) => d,
            Err(e) => {
                self.failed_chunks
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .insert(p.id);
                self.warn(
                    WarningCode::DamagedChunk,
                    format!(
                        "the chunk at byte {} is damaged ({e}); its messages are skipped",
                        loc.record_offset
                    ),
                );
                return;
            }
        };
        let mut pos = 0usize;
        while pos < data.len() {
            let Some((opcode, body)) = record_in(&data, pos) else {
                if loc.complete {
                    self.warn(
                        WarningCode::DamagedChunk,
                        format!(
                            "the chunk at byte {} has a cut-off record at offset {pos}; the rest \
                             of it is skipped",
                            loc.record_offset
                        ),
                    );
                }
                break;
            };
            let rec_at = pos;
            pos += 9 + body.len();
            let res = match opcode {
                op::SCHEMA => parse_schema(&body).map(|s| self.add_schema(s)),
                op::CHANNEL => parse_channel(&body).map(|c| self.add_channel(c)),
                op::MESSAGE => parse_message(&body).map(|(h, _)| {
                    self.messages.push(MsgLoc {
                        channel_id: h.channel_id,
                        log_time: h.log_time,
                        record_end: p.end,
                        place: Place::Chunk {
                            chunk: p.id,
                            offset: rec_at as u64,
                        },
                    })
                }),
                _ => Ok(()),
            };
            if let Err(e) = res {
                self.warn(
                    WarningCode::DamagedChunk,
                    format!(
                        "the {} record at offset {rec_at} of the chunk at byte {} is damaged: {e}",
                        op::name(opcode),
                        loc.record_offset
                    ),
                );
            }
        }
    }

    /// Drops messages whose channel is unknown (with a warning) and builds per-channel lists.
    fn finish_catalog(&mut self) {
        let mut unknown: BTreeMap<u16, usize> = BTreeMap::new();
        let channels = &self.channels;
        self.messages.retain(|m| {
            let known = channels.contains_key(&m.channel_id);
            if !known {
                *unknown.entry(m.channel_id).or_default() += 1;
            }
            known
        });
        for (id, n) in unknown {
            self.warn(
                WarningCode::UnknownChannel,
                format!("{n} messages name channel {id}, which the file never defines; skipped"),
            );
        }
        let mut by_channel: BTreeMap<u16, Vec<MsgLoc>> = BTreeMap::new();
        for m in &self.messages {
            by_channel.entry(m.channel_id).or_default().push(*m);
        }
        for v in by_channel.values_mut() {
            v.sort_by_key(|m| m.log_time);
        }
        self.by_channel = by_channel;
    }
}

#[derive(Default)]
struct SummaryInfo {
    present: bool,
    complete: bool,
    schemas: BTreeMap<u16, SchemaRecord>,
    channels: BTreeMap<u16, ChannelRecord>,
    chunk_offsets: BTreeSet<u64>,
}

/// Where a scan of the data section is.
struct Scan {
    win: Window,
    pos: u64,
    /// The chunk whose message indexes may follow.
    pending: Option<PendingChunk>,
    /// Messages outside chunks: their record's offset and end, and header.
    loose: Vec<(u64, u64, super::records::MessageHeader)>,
    /// A data end, footer or cut was met.
    ended: bool,
}

/// What a scan does after a damaged record.
enum Flow {
    /// Go on at `Scan::pos`.
    Next,
    Stop,
}

struct PendingChunk {
    id: u32,
    end: u64,
    indexes: Vec<(u16, Vec<(u64, u64)>)>,
    index_damaged: bool,
}

/// A read-ahead window over the file for the header scan: record headers and the small
/// records around chunks are served from one read.
struct Window {
    start: u64,
    data: Vec<u8>,
}

const WINDOW_BYTES: usize = 16 * 1024;

impl Window {
    fn new() -> Self {
        Self {
            start: 0,
            data: Vec::new(),
        }
    }

    fn get(
        &mut self,
        backing: &Backing,
        file_len: u64,
        offset: u64,
        len: usize,
    ) -> std::io::Result<&[u8]> {
        let end = offset.checked_add(len as u64).ok_or_else(eof)?;
        if end > file_len {
            return Err(eof());
        }
        let have = offset >= self.start && end <= self.start + self.data.len() as u64;
        if !have {
            let want = (len.max(WINDOW_BYTES) as u64).min(file_len - offset) as usize;
            self.data.resize(want, 0);
            backing.read_exact_at(offset, &mut self.data)?;
            self.start = offset;
        }
        let from = (offset - self.start) as usize;
        Ok(&self.data[from..from + len])
    }
}

/// The record (opcode, body) starting at `pos` of `buf`, if it is complete.
fn record_in(buf: &Bytes, pos: usize) -> Option<(u8, Bytes)> {
    let head = buf.get(pos..pos.checked_add(9)?)?;
    let len = usize::try_from(u64::from_le_bytes(head[1..9].try_into().ok()?)).ok()?;
    let start = pos + 9;
    let end = start.checked_add(len)?;
    if end > buf.len() {
        return None;
    }
    Some((head[0], buf.slice(start..end)))
}

/// The most a chunk's output buffer is given up front.
const PREALLOCATE_MAX_BYTES: u64 = 32 << 20;

/// Decompresses a chunk's records, checking size and CRC. For a chunk cut off by the end of the
/// file (`complete == false`) it returns whatever prefix decompresses.
pub(crate) fn decompress_chunk(
    header: &ChunkHeader,
    raw: Bytes,
    complete: bool,
) -> Result<Bytes, String> {
    let limit = if complete {
        header.uncompressed_size.min(MAX_CHUNK_BYTES)
    } else {
        MAX_CHUNK_BYTES
    };
    // The output's room, reserved once from the declared size (growing a buffer through a
    // megabyte-sized chunk costs more than decompressing it), but never from a size the raw
    // bytes could not plausibly hold: a damaged header must not make a large allocation.
    let room = limit
        .min(raw.len() as u64 * 16 + (1 << 16))
        .min(PREALLOCATE_MAX_BYTES) as usize;
    let out = match header.compression.as_str() {
        "" => raw,
        "zstd" => {
            let mut out = Vec::with_capacity(room);
            let res = zstd::stream::read::Decoder::new(&raw[..])
                .and_then(|d| d.take(limit + 1).read_to_end(&mut out));
            match res {
                Ok(_) => Bytes::from(out),
                Err(_) if !complete => Bytes::from(out),
                Err(e) => return Err(format!("zstd: {e}")),
            }
        }
        "lz4" => {
            let mut out = Vec::with_capacity(room);
            let res = lz4_flex::frame::FrameDecoder::new(&raw[..])
                .take(limit + 1)
                .read_to_end(&mut out);
            match res {
                Ok(_) => Bytes::from(out),
                Err(_) if !complete => Bytes::from(out),
                Err(e) => return Err(format!("lz4: {e}")),
            }
        }
        other => return Err(format!("unsupported compression {other:?}")),
    };
    if complete {
        if out.len() as u64 != header.uncompressed_size {
            return Err(format!(
                "it decompresses to {} bytes, not the {} its header declares",
                out.len(),
                header.uncompressed_size
            ));
        }
        if header.uncompressed_crc != 0 {
            let crc = crc32fast::hash(&out);
            if crc != header.uncompressed_crc {
                return Err(format!(
                    "CRC mismatch: {crc:#010x} computed, {:#010x} recorded",
                    header.uncompressed_crc
                ));
            }
        }
    }
    Ok(out)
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
