//! Bad input never panics, never allocates without bound, and always names the file and what
//! is wrong. Real fixtures are cut and bit-flipped many times.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use physquant::capture::decode::{self, MessageKind};
use physquant::mcapio::{McapSource, ReadError};

/// Counts this thread's live heap bytes and their peak.
struct Counting;

thread_local! {
    static LIVE: Cell<isize> = const { Cell::new(0) };
    static PEAK: Cell<isize> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = LIVE.try_with(|l| {
            let v = l.get() + layout.size() as isize;
            l.set(v);
            let _ = PEAK.try_with(|p| p.set(p.get().max(v)));
        });
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        let _ = LIVE.try_with(|l| l.set(l.get() - layout.size() as isize));
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

/// Runs `f` and returns the peak heap growth it caused on this thread.
fn peak_during(f: impl FnOnce()) -> isize {
    let base = LIVE.with(Cell::get);
    PEAK.with(|p| p.set(base));
    f();
    PEAK.with(Cell::get) - base
}

fn fixture(rel: &str) -> Vec<u8> {
    std::fs::read(crate::common::fixtures().join(rel)).unwrap()
}

const FIXTURES: &[&str] = &[
    "ros2/realsense_d435/rs_d435_ros2.mcap",
    "mcap_edge/compressed.mcap",
    "ros2/rosbags_rs/test_bag_mcap.mcap",
    "ros2/rosbag2/talker/talker.mcap",
    "ros2/rosbag2/cdr_test/cdr_test_0.mcap",
];

/// Log time and payload of every message that reads.
type Read = Vec<(u64, Vec<u8>)>;

/// Everything a reader of a capture does with a file: catalog, read, decode.
fn read_everything(name: &str, bytes: Vec<u8>) -> Result<(McapSource, Read), ReadError> {
    let src = McapSource::from_bytes(name, bytes)?;
    let mut out = Vec::new();
    for loc in src.messages() {
        if let Ok(m) = src.read(loc) {
            let schema = src
                .schema(m.channel.schema_id)
                .map(|s| s.name.clone())
                .unwrap_or_default();
            let kind = MessageKind::classify(&schema, &m.channel.message_encoding);
            if kind.is_raw_image() || kind.is_compressed_image() {
                let _ = decode::decode_image(kind, &m.data);
            } else if kind.is_camera_model() {
                let _ = decode::decode_camera(kind, &m.data);
            } else if kind.is_transform() {
                let _ = decode::decode_transforms(kind, &m.data);
            }
            out.push((m.log_time, m.data.to_vec()));
        }
    }
    Ok((src, out))
}

/// Deterministic positions spread over the file, plus its interesting edges.
fn positions(len: usize, n: usize, seed: u64) -> Vec<usize> {
    let mut rng = physquant::geometry::Rng::new(seed);
    let mut v: Vec<usize> = (0..n).map(|_| rng.below(len)).collect();
    v.extend([
        8,
        9,
        16,
        17,
        len.saturating_sub(1),
        len.saturating_sub(8),
        len.saturating_sub(30),
    ]);
    v.retain(|p| *p < len);
    v.sort_unstable();
    v.dedup();
    v
}

#[test]
fn a_file_cut_anywhere_keeps_every_message_before_the_cut() {
    for rel in FIXTURES {
        let full = fixture(rel);
        let src = McapSource::from_bytes(*rel, full.clone()).unwrap();
        let all: Vec<_> = src.messages().to_vec();
        let datas: Vec<Vec<u8>> = all
            .iter()
            .map(|l| src.read(l).unwrap().data.to_vec())
            .collect();
        for cut in positions(full.len(), 60, 11).into_iter().chain([0, 4]) {
            let name = format!("{rel} cut at {cut}");
            let bytes = full[..cut].to_vec();
            let limit = 64 << 20;
            let mut result = None;
            let peak = peak_during(|| result = Some(read_everything(&name, bytes)));
            assert!(peak < limit, "{name}: peak allocation {peak} bytes");
            let must = all.iter().filter(|l| l.record_end as usize <= cut).count();
            match result.unwrap() {
                Err(e) => {
                    // Only a cut inside the magic may fail outright; anywhere else the
                    // messages before the cut are recovered.
                    let msg = e.to_string();
                    assert!(
                        cut < 8 && msg.contains("not an MCAP"),
                        "{name} ({must} messages before the cut): {msg}"
                    );
                    assert!(
                        msg.contains(rel),
                        "{name}: error does not name the file: {msg}"
                    );
                }
                Ok((cut_src, got)) => {
                    assert!(
                        cut_src
                            .warnings()
                            .iter()
                            .any(|w| w.code == physquant::contracts::WarningCode::TruncatedFile),
                        "{name}: no truncation warning: {:?}",
                        cut_src.warnings()
                    );
                    assert!(
                        got.len() >= must,
                        "{name}: {} messages recovered, {must} lie before the cut",
                        got.len()
                    );
                    assert!(got.len() <= all.len());
                    for (i, (t, d)) in got.iter().enumerate() {
                        assert_eq!(*t, all[i].log_time, "{name}: message {i} differs");
                        assert_eq!(d, &datas[i], "{name}: message {i} data differs");
                    }
                }
            }
        }
    }
}

#[test]
fn bit_flips_never_panic_and_stay_bounded() {
    let mut outcomes = [0usize; 3];
    for rel in FIXTURES {
        let full = fixture(rel);
        let limit = 64 << 20;
        for (k, pos) in positions(full.len(), 80, 29).into_iter().enumerate() {
            for bit in [0u8, 5] {
                let mut bytes = full.clone();
                bytes[pos] ^= 1 << ((bit as usize + k) % 8);
                let name = format!("{rel} flipped at {pos}");
                let mut result = None;
                let peak = peak_during(|| result = Some(read_everything(&name, bytes)));
                assert!(peak < limit, "{name}: peak allocation {peak} bytes");
                match result.unwrap() {
                    Err(e) => {
                        assert!(e.to_string().contains(rel), "{name}: {e}");
                        outcomes[0] += 1;
                    }
                    Ok((src, _)) if src.warnings().is_empty() => outcomes[1] += 1,
                    Ok(_) => outcomes[2] += 1,
                }
            }
        }
    }
    // Most flips land in message payloads; some must be caught by the CRCs and checks.
    assert!(outcomes[2] > 0, "no flip was ever reported: {outcomes:?}");
}

#[test]
fn a_corrupt_chunk_is_skipped_and_the_others_still_read() {
    let rel = "mcap_edge/compressed.mcap";
    let full = fixture(rel);
    let src = McapSource::from_bytes(rel, full.clone()).unwrap();
    let all = src.messages().to_vec();
    let target = all[all.len() / 2];
    let chunk = target.chunk().unwrap();
    // Damage the middle of that chunk's record (its compressed data).
    let chunk_end = target.record_end as usize;
    let in_chunk: Vec<_> = all.iter().filter(|l| l.chunk() == Some(chunk)).collect();
    let mut bytes = full.clone();
    for b in &mut bytes[chunk_end - 40..chunk_end - 30] {
        *b ^= 0x5A;
    }
    let damaged = McapSource::from_bytes(rel, bytes).unwrap();
    let mut failed = 0;
    for (i, loc) in damaged.messages().iter().enumerate() {
        match damaged.read(loc) {
            Ok(m) => {
                assert_ne!(loc.chunk(), Some(chunk));
                assert_eq!(m.data, src.read(&all[i]).unwrap().data);
            }
            Err(e) => {
                assert_eq!(loc.chunk(), Some(chunk));
                let msg = e.to_string();
                assert!(msg.contains("damaged") && msg.contains(rel), "{msg}");
                failed += 1;
            }
        }
    }
    assert_eq!(failed, in_chunk.len());
    assert_eq!(damaged.messages().len(), all.len());
}

#[test]
fn chunk_not_closed_is_a_clear_error() {
    let path = crate::common::fixtures().join("mcap_edge/chunk_not_closed.mcap");
    let mut result = None;
    let peak = peak_during(|| result = Some(McapSource::open(&path)));
    assert!(peak < 1 << 20, "peak allocation {peak}");
    let msg = result.unwrap().unwrap_err().to_string();
    assert!(
        msg.contains("never closed") && msg.contains("chunk_not_closed.mcap"),
        "{msg}"
    );
}

#[test]
fn random_bytes_are_a_clear_error() {
    let mut rng = physquant::geometry::Rng::new(5);
    for n in [0usize, 3, 8, 100, 100_000] {
        let bytes: Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
        let msg = McapSource::from_bytes("noise.bin", bytes)
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("not an MCAP file") && msg.contains("noise.bin"),
            "{msg}"
        );
    }
    // Valid magic, then noise: no panic, a clear outcome.
    for seed in 0..50 {
        let mut rng = physquant::geometry::Rng::new(seed);
        let mut bytes = b"\x89MCAP0\r\n".to_vec();
        bytes.extend((0..4096).map(|_| rng.next_u64() as u8));
        match McapSource::from_bytes("noise.mcap", bytes) {
            Ok(src) => assert!(!src.warnings().is_empty()),
            Err(e) => assert!(e.to_string().contains("noise.mcap")),
        }
    }
}

/// Regression: a file cut inside the message-index records after a chunk used to index the
/// chunk from the partial index list and drop the messages of the channels whose index was cut.
#[test]
fn a_cut_inside_message_indexes_keeps_every_message_of_the_chunk() {
    let mut buf = std::io::Cursor::new(Vec::new());
    {
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .create(&mut buf)
            .unwrap();
        let a = w.add_channel(0, "/a", "raw", &Default::default()).unwrap();
        let b = w.add_channel(0, "/b", "raw", &Default::default()).unwrap();
        // Two chunks: the first defines the channels, the second is indexed.
        for (i, ch) in [a, b, a, b].into_iter().enumerate() {
            if i == 2 {
                w.flush().unwrap();
            }
            let header = mcap::records::MessageHeader {
                channel_id: ch,
                sequence: i as u32,
                log_time: i as u64,
                publish_time: i as u64,
            };
            w.write_to_known_channel(&header, &[i as u8; 8]).unwrap();
        }
        w.finish().unwrap();
    }
    let full = buf.into_inner();
    let src = McapSource::from_bytes("two.mcap", full.clone()).unwrap();
    assert_eq!(src.messages().len(), 4);
    // Message index records follow the chunk: one per channel, one entry each (9 + 2 + 4 + 16
    // bytes). Cut inside the second.
    let chunk_end = src.messages()[2].record_end as usize;
    let cut = chunk_end + 31 + 10;
    let cut_src = McapSource::from_bytes("two.mcap", full[..cut].to_vec()).unwrap();
    assert_eq!(cut_src.messages().len(), 4, "{:?}", cut_src.warnings());
    let w = &cut_src.warnings()[0];
    assert_eq!(w.code, physquant::contracts::WarningCode::TruncatedFile);
    assert!(
        w.message.contains("4 messages before the cut"),
        "{}",
        w.message
    );
}

/// A large capture of incompressible payloads between 256 KiB and 3 MiB, written the way
/// physquant writes every file (zstd chunks of about 1 MiB, message indexes, a summary).
fn large_capture(path: &std::path::Path) -> (usize, usize) {
    let mut out = physquant::mcapio::McapOut::create(path).unwrap();
    let ch = out
        .raw_channel("/camera/color/image_raw", None, "raw", &Default::default())
        .unwrap();
    let mut state = 0x9e37_79b9_7f4a_7c15_u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let (mut total, mut largest) = (0, 0);
    for i in 0..48u64 {
        let len = 256 * 1024 + (next() % (3 * 1024 * 1024 - 256 * 1024)) as usize;
        let data: Vec<u8> = (0..len.div_ceil(8))
            .flat_map(|_| next().to_le_bytes())
            .take(len)
            .collect();
        out.write_raw(ch, 1_000_000_000 + i * 33_000_000, &data)
            .unwrap();
        total += len;
        largest = largest.max(len);
    }
    out.finish().unwrap();
    (total, largest)
}

#[test]
fn opening_decompresses_nothing_and_a_streaming_read_is_bounded_by_the_cache() {
    let tmp = crate::common::TempDir::new("large-capture");
    let path = tmp.join("large.mcap");
    let (total, largest) = large_capture(&path);
    assert!(total > 60 << 20, "{total} bytes of payload");
    let mut src = None;
    let open_peak = peak_during(|| src = Some(McapSource::open(&path).unwrap()));
    let src = src.unwrap();
    // Positions come from the message indexes: nothing was decompressed to find them.
    assert_eq!(src.messages().len(), 48);
    assert_eq!(src.stats().chunks_decompressed, 0, "{:?}", src.stats());
    assert!(src.stats().chunks_indexed >= 24, "{:?}", src.stats());
    assert_eq!(src.chunk_decompressions(), 0);
    assert!(open_peak < 1 << 20, "opening took {open_peak} bytes");
    // Reading every message in order holds the cache (at least two chunks, at most 16 MiB
    // beyond those) and the chunk being decompressed, never the file.
    let mut seen = 0;
    let read_peak = peak_during(|| {
        for loc in src.messages() {
            let m = src.read(loc).unwrap();
            seen += m.data.len();
        }
    });
    assert_eq!(seen, total);
    assert!(src.chunk_decompressions() >= 24);
    let chunk = largest + (1 << 20);
    let bound = (16 << 20) + 3 * chunk;
    assert!(
        read_peak < bound as isize,
        "reading {} MiB took {} MiB at peak (bound {} MiB)",
        total >> 20,
        read_peak >> 20,
        bound >> 20
    );
    assert!(read_peak < total as isize / 2, "{read_peak} of {total}");
}

#[test]
fn checking_every_message_decompresses_each_chunk_once() {
    // A capture whose chunks hold color, depth, camera models and poses together: checked
    // topic by topic, each chunk would be decompressed once per topic.
    let tmp = crate::common::TempDir::new("check-chunks");
    let path = tmp.join("orbit.mcap");
    let spec = physquant::synth::SynthSpec {
        frames: 40,
        color: (640, 480),
        ..physquant::synth::SynthSpec::new(physquant::synth::ShapeKind::Box)
    };
    physquant::synth::write_capture(&spec, &path, &mut |_, _| {}).unwrap();
    let src = McapSource::open(&path).unwrap();
    let topics = physquant::capture::roles::describe_topics(&src);
    let (checks, warnings) = physquant::inspect::check_messages(&src, &topics);
    assert!(warnings.is_empty(), "{warnings:?}");
    assert!(checks.len() >= 4, "{checks:?}");
    assert!(
        checks.iter().all(|c| c.decoded == 40 && c.failed == 0),
        "{checks:?}"
    );
    let chunks = src.stats().chunks_indexed;
    assert!(chunks >= 2, "{:?}", src.stats());
    assert_eq!(src.chunk_decompressions(), chunks, "{:?}", src.stats());
}
