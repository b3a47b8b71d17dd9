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
        let progress = physquant::cli::progress::Progress::new("rendering");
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

/// `physquant replay CAPTURE --save RRD --results RUN --json` as a user runs it: its summary,
/// wall time and peak resident memory (MB). Exit code 0 or 3 (warnings) is required.
pub fn replay_measured(capture: &Path, rrd: &Path, run: &Path) -> (serde_json::Value, f64, f64) {
    let (res, wall, peak) = run_measured(
        std::process::Command::new(env!("CARGO_BIN_EXE_physquant"))
            .arg("replay")
            .arg(capture)
            .arg("--save")
            .arg(rrd)
            .arg("--results")
            .arg(run)
            .arg("--json"),
    );
    assert!(
        res.status.code().is_some_and(|c| c == 0 || c == 3),
        "{}",
        String::from_utf8_lossy(&res.stderr)
    );
    let summary = serde_json::from_slice(&res.stdout).expect("summary");
    (summary, wall, peak)
}

/// Runs a command and returns its output, wall time and peak resident memory (MB): the
/// child's own VmHWM (reset at exec, never decreasing), read until it exits.
pub fn run_measured(cmd: &mut std::process::Command) -> (std::process::Output, f64, f64) {
    use std::process::Stdio;
    let start = std::time::Instant::now();
    let child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    let status_path = format!("/proc/{}/status", child.id());
    let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let watcher = {
        let done = done.clone();
        std::thread::spawn(move || {
            let mut peak_kb = 0.0f64;
            while !done.load(std::sync::atomic::Ordering::Relaxed) {
                if let Ok(s) = std::fs::read_to_string(&status_path) {
                    if let Some(kb) = s
                        .lines()
                        .find_map(|l| l.strip_prefix("VmHWM:"))
                        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
                    {
                        peak_kb = peak_kb.max(kb);
                    }
                }
                // Not more often: each read of the status file takes the child's memory-map lock,
                // and polling every 5 ms added about 0.1 s to a 0.5 s replay here. VmHWM is a
                // high-water mark, so a read after the peak still sees it.
                std::thread::sleep(std::time::Duration::from_millis(25));
            }
            peak_kb
        })
    };
    let out = child.wait_with_output().expect("wait");
    let wall = start.elapsed().as_secs_f64();
    done.store(true, std::sync::atomic::Ordering::Relaxed);
    let peak = watcher.join().unwrap_or(f64::NAN) / 1024.0;
    (out, wall, peak)
}
