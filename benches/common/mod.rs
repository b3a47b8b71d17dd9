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
/// child's maximum resident set size as the kernel reports it when the child is reaped
/// (`wait4`'s resource usage), so nothing samples the child while it runs. (Polling its
/// `/proc` status every 25 ms, as this did before, took the child's memory-map lock each time
/// and added some 0.04 s to a 0.4 s replay on this 2-core machine.)
pub fn run_measured(cmd: &mut std::process::Command) -> (std::process::Output, f64, f64) {
    use std::io::Read;
    use std::os::unix::process::ExitStatusExt;
    use std::process::Stdio;
    let start = std::time::Instant::now();
    // Reaped by wait4 below, which std's Child does not know about.
    #[allow(clippy::zombie_processes)]
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    let drain = |pipe: Option<Box<dyn Read + Send>>| {
        std::thread::spawn(move || {
            let mut buf = Vec::new();
            if let Some(mut p) = pipe {
                let _ = p.read_to_end(&mut buf);
            }
            buf
        })
    };
    let stdout = drain(
        child
            .stdout
            .take()
            .map(|p| Box::new(p) as Box<dyn Read + Send>),
    );
    let stderr = drain(
        child
            .stderr
            .take()
            .map(|p| Box::new(p) as Box<dyn Read + Send>),
    );
    let pid = child.id() as libc::pid_t;
    let mut status = 0;
    // SAFETY: an all-zero rusage is a valid value of the plain C struct that wait4 fills.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: pid is our own unreaped child; status and usage are valid for writes.
    let reaped = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    assert_eq!(reaped, pid, "wait4: {}", std::io::Error::last_os_error());
    let wall = start.elapsed().as_secs_f64();
    let out = std::process::Output {
        status: std::process::ExitStatus::from_raw(status),
        stdout: stdout.join().unwrap_or_default(),
        stderr: stderr.join().unwrap_or_default(),
    };
    // ru_maxrss is in kilobytes on Linux.
    (out, wall, usage.ru_maxrss as f64 / 1024.0)
}
