//! Shared by the benchmarks: the cached synthetic captures and peak-memory reading.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use physquant::mcapio::{McapOut, McapSource};
use physquant::synth::{self, ShapeKind, SynthSpec};

pub fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join("physquant-bench")
}

pub fn peak_rss_mb() -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map(|kb| kb / 1024.0)
        .unwrap_or(f64::NAN)
}

/// The 450-frame capture (rendered once).
pub fn base_capture() -> PathBuf {
    let path = data_dir().join("orbit_450_1920x1440.mcap");
    if !path.exists() {
        eprintln!("rendering {} (once; about 3 minutes)...", path.display());
        let spec = SynthSpec {
            frames: 450,
            color: (1920, 1440),
            depth: (256, 192),
            ..SynthSpec::new(ShapeKind::Mug)
        };
        let mut progress = physquant::progress::Progress::new("rendering");
        synth::write_capture(&spec, &path, &mut |k, n| progress.update(k, n)).expect("synth");
    }
    path
}

/// The same capture circled `times` times: every message repeated with shifted log times.
pub fn repeated_capture(base: &Path, times: u64) -> PathBuf {
    let path = data_dir().join(format!("orbit_{}_1920x1440.mcap", 450 * times));
    if path.exists() {
        return path;
    }
    eprintln!("writing {}...", path.display());
    let src = McapSource::open(base).expect("base capture");
    let span = {
        let (a, b) = src.time_span().expect("messages");
        b - a + synth::FRAME_PERIOD_NS
    };
    let mut out = McapOut::create(&path).expect("create");
    for m in src.metadata() {
        out.metadata(&m.name, m.metadata.clone()).unwrap();
    }
    let mut ids = std::collections::BTreeMap::new();
    for ch in src.channels() {
        let schema = src.schema(ch.schema_id);
        let id = out
            .raw_channel(
                &ch.topic,
                schema.map(|s| (s.name.as_str(), s.encoding.as_str(), s.data.as_slice())),
                &ch.message_encoding,
                &ch.metadata,
            )
            .unwrap();
        ids.insert(ch.id, id);
    }
    for k in 0..times {
        for loc in src.messages() {
            let m = src.read(loc).unwrap();
            out.write_raw(ids[&m.channel.id], m.log_time + k * span, &m.data)
                .unwrap();
        }
    }
    out.finish().unwrap();
    path
}

/// Peak resident memory of the largest waited-for child process, in MB (Linux).
pub fn children_peak_rss_mb() -> f64 {
    #[repr(C)]
    struct Rusage {
        utime: [i64; 2],
        stime: [i64; 2],
        maxrss: i64,
        rest: [i64; 13],
    }
    extern "C" {
        fn getrusage(who: i32, usage: *mut Rusage) -> i32;
    }
    const RUSAGE_CHILDREN: i32 = -1;
    let mut r = Rusage {
        utime: [0; 2],
        stime: [0; 2],
        maxrss: 0,
        rest: [0; 13],
    };
    // SAFETY: getrusage writes one struct rusage, whose layout on 64-bit Linux starts with two
    // timevals and then ru_maxrss (in kB), as declared above.
    let rc = unsafe { getrusage(RUSAGE_CHILDREN, &mut r) };
    if rc == 0 {
        r.maxrss as f64 / 1024.0
    } else {
        f64::NAN
    }
}
