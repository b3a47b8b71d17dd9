//! The one pass over the file that builds the catalog: the summary when there is one, the
//! records in order (a state machine over chunks and their message indexes), and the damage
//! it meets, reported as warnings.

use super::*;

impl McapSource {
    pub(super) fn build(path: PathBuf, backing: Backing, len: u64) -> Result<Self, ReadError> {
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
                        self.finish_chunk(p);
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
                    self.finish_chunk(p);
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
            self.finish_chunk(p);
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
                self.finish_chunk(p);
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
            self.finish_chunk(p);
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

    fn small_record(&mut self, opcode: u8, body: &[u8]) -> Result<(), crate::wire::FieldError> {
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
            .and_then(|b| parse_chunk_header(b).map_err(|e| e.to_string()))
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
    fn finish_chunk(&mut self, p: PendingChunk) {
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
pub(super) fn record_in(buf: &Bytes, pos: usize) -> Option<(u8, Bytes)> {
    let head = buf.get(pos..pos.checked_add(9)?)?;
    let len = usize::try_from(u64::from_le_bytes(head[1..9].try_into().ok()?)).ok()?;
    let start = pos + 9;
    let end = start.checked_add(len)?;
    if end > buf.len() {
        return None;
    }
    Some((head[0], buf.slice(start..end)))
}
