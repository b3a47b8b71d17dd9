//! The chunk cache: decompressed chunks kept for the next reads, and the decompression of a
//! chunk's records with its size and CRC checked.

use super::*;

#[derive(Default)]
pub(super) struct ChunkCache {
    /// Most recently used last.
    entries: Vec<(u32, Bytes)>,
}

/// Decompressed chunks kept: at least the last two read, up to eight while they fit in
/// [`CHUNK_CACHE_BYTES`]. A frame's color, depth, camera models and poses often sit in two or
/// three neighbouring chunks, and frames are decoded on several threads at once.
const CHUNK_CACHE_MIN_ENTRIES: usize = 2;
const CHUNK_CACHE_MAX_ENTRIES: usize = 8;
const CHUNK_CACHE_BYTES: usize = 16 << 20;

impl McapSource {
    /// The decompressed records of a chunk, from the cache or the file.
    pub(super) fn chunk_data(&self, chunk: u32) -> Result<Bytes, ReadError> {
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

    pub(super) fn decompress(&self, loc: &ChunkLoc) -> Result<Bytes, ChunkError> {
        let len = usize::try_from(loc.records_len).map_err(|_| ChunkError::TooLarge)?;
        let raw = self
            .backing
            .read_bytes(loc.records_offset, len)
            .map_err(|e| ChunkError::Read(e.to_string()))?;
        decompress_chunk(&loc.header, raw, loc.complete)
    }
}

/// Why a chunk's records cannot be had (the text goes inside "the chunk at byte N is damaged
/// (...)").
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub(super) enum ChunkError {
    #[error("chunk too large")]
    TooLarge,
    #[error("{0}")]
    Read(String),
    #[error("{compression}: {detail}")]
    Decompress {
        compression: &'static str,
        detail: String,
    },
    #[error("unsupported compression {0:?}")]
    UnsupportedCompression(String),
    #[error("it decompresses to {got} bytes, not the {declared} its header declares")]
    Size { got: usize, declared: u64 },
    #[error("CRC mismatch: {computed:#010x} computed, {recorded:#010x} recorded")]
    Crc { computed: u32, recorded: u32 },
}

/// The most a chunk's output buffer is given up front.
const PREALLOCATE_MAX_BYTES: u64 = 32 << 20;

/// Decompresses a chunk's records, checking size and CRC. For a chunk cut off by the end of the
/// file (`complete == false`) it returns whatever prefix decompresses.
pub(super) fn decompress_chunk(
    header: &ChunkHeader,
    raw: Bytes,
    complete: bool,
) -> Result<Bytes, ChunkError> {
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
    // All a decoder gives, or, for a chunk cut off by the end of the file, the prefix it gave
    // before failing.
    let drain = |compression: &'static str,
                 decoder: std::io::Result<Box<dyn Read + '_>>|
     -> Result<Bytes, ChunkError> {
        let mut out = Vec::with_capacity(room);
        match decoder.and_then(|d| d.take(limit + 1).read_to_end(&mut out)) {
            Ok(_) => Ok(Bytes::from(out)),
            Err(_) if !complete => Ok(Bytes::from(out)),
            Err(e) => Err(ChunkError::Decompress {
                compression,
                detail: e.to_string(),
            }),
        }
    };
    let out = match header.compression.as_str() {
        "" => raw,
        "zstd" => drain(
            "zstd",
            zstd::stream::read::Decoder::new(&raw[..]).map(|d| Box::new(d) as Box<dyn Read>),
        )?,
        "lz4" => drain(
            "lz4",
            Ok(Box::new(lz4_flex::frame::FrameDecoder::new(&raw[..]))),
        )?,
        other => return Err(ChunkError::UnsupportedCompression(other.to_owned())),
    };
    if complete {
        if out.len() as u64 != header.uncompressed_size {
            return Err(ChunkError::Size {
                got: out.len(),
                declared: header.uncompressed_size,
            });
        }
        if header.uncompressed_crc != 0 {
            let crc = crc32fast::hash(&out);
            if crc != header.uncompressed_crc {
                return Err(ChunkError::Crc {
                    computed: crc,
                    recorded: header.uncompressed_crc,
                });
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(records: &[u8], compression: &str, crc: u32) -> ChunkHeader {
        ChunkHeader {
            message_start_time: 0,
            message_end_time: 0,
            uncompressed_size: records.len() as u64,
            uncompressed_crc: crc,
            compression: compression.to_owned(),
            records_len: records.len() as u64,
            records_offset: 0,
        }
    }

    #[test]
    fn a_damaged_chunk_says_which_check_failed() {
        let records = b"some records".to_vec();
        let good = crc32fast::hash(&records);
        let raw = || Bytes::from(records.clone());
        assert_eq!(
            decompress_chunk(&header(&records, "", good), raw(), true).unwrap(),
            raw()
        );
        let e = decompress_chunk(&header(&records, "", good ^ 1), raw(), true).unwrap_err();
        assert_eq!(
            e,
            ChunkError::Crc {
                computed: good,
                recorded: good ^ 1
            }
        );
        assert!(e.to_string().starts_with("CRC mismatch: 0x"), "{e}");
        let mut long = header(&records, "", 0);
        long.uncompressed_size += 1;
        assert_eq!(
            decompress_chunk(&long, raw(), true).unwrap_err(),
            ChunkError::Size {
                got: records.len(),
                declared: records.len() as u64 + 1
            }
        );
        assert_eq!(
            decompress_chunk(&header(&records, "brotli", 0), raw(), true).unwrap_err(),
            ChunkError::UnsupportedCompression("brotli".into())
        );
        let e = decompress_chunk(&header(&records, "zstd", 0), raw(), true).unwrap_err();
        assert!(
            matches!(
                e,
                ChunkError::Decompress {
                    compression: "zstd",
                    ..
                }
            ),
            "{e}"
        );
    }
}
