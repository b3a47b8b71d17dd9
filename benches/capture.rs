//! Capture reading benchmark: `cargo bench --bench capture`.
//!
//! Makes (once, cached under the target directory) a 450-frame synthetic capture with
//! 1920x1440 JPEG color and 256x192 depth, and a 4x longer one (the same orbit circled four
//! times). Each measurement runs in a fresh child process so that its peak resident memory
//! (VmHWM) is its own:
//! - full decode of every frame (frames per second),
//! - sampling the paper's 15 frames (spread evenly) from each capture: open, catalog, read, decode.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

mod common;

use common::{base_capture, data_dir, peak_rss_mb, repeated_capture};
use physquant::capture::{Capture, CaptureOptions};
use physquant::pipeline::sample;

fn child(scenario: &str, file: &Path) {
    let t = Instant::now();
    let cap = Capture::open(file, &CaptureOptions::default()).expect("capture");
    let opened = t.elapsed().as_secs_f64();
    let (frames, ok) = match scenario {
        "sample15" => {
            let idx = sample::targets(cap.frame_count(), None);
            let frames = cap.load_frames(&idx);
            let ok = frames.iter().filter(|f| f.is_ok()).count();
            (idx.len(), ok)
        }
        "decode_all" => {
            let idx: Vec<usize> = (0..cap.frame_count()).collect();
            let mut ok = 0;
            cap.for_each_frame(&idx, |_, f| ok += usize::from(f.is_ok()));
            (idx.len(), ok)
        }
        other => panic!("unknown scenario {other}"),
    };
    let secs = t.elapsed().as_secs_f64();
    assert_eq!(frames, ok, "every frame decodes");
    println!(
        "{{\"seconds\": {secs:.4}, \"open_seconds\": {opened:.4}, \"frames\": {frames}, \"peak_rss_mb\": {:.1}}}",
        peak_rss_mb()
    );
}

struct Measured {
    seconds: f64,
    open_seconds: f64,
    frames: f64,
    peak_rss_mb: f64,
}

fn measure(scenario: &str, file: &Path) -> Measured {
    let out = Command::new(std::env::current_exe().unwrap())
        .args(["--child", scenario])
        .arg(file)
        .output()
        .expect("run child");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("child JSON");
    Measured {
        seconds: v["seconds"].as_f64().unwrap(),
        open_seconds: v["open_seconds"].as_f64().unwrap(),
        frames: v["frames"].as_f64().unwrap(),
        peak_rss_mb: v["peak_rss_mb"].as_f64().unwrap(),
    }
}

/// The median run of `runs` (by time), with the fastest and slowest times and the highest
/// peak memory of them all.
fn median_of(scenario: &str, file: &Path, runs: usize) -> (Measured, String) {
    let mut all: Vec<Measured> = (0..runs).map(|_| measure(scenario, file)).collect();
    all.sort_by(|a, b| a.seconds.total_cmp(&b.seconds));
    let spread = format!(
        "median of {runs}, {:.3}-{:.3} s, max peak {:.1} MB",
        all[0].seconds,
        all[runs - 1].seconds,
        all.iter().map(|m| m.peak_rss_mb).fold(0.0, f64::max)
    );
    (all.swap_remove(runs / 2), spread)
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    if args.first().map(String::as_str) == Some("--child") {
        child(&args[1], Path::new(&args[2]));
        return;
    }
    std::fs::create_dir_all(data_dir()).unwrap();
    let base = base_capture();
    let long = repeated_capture(&base, 4);
    let size = |p: &Path| {
        std::fs::metadata(p)
            .map(|m| m.len() as f64 / 1e6)
            .unwrap_or(0.0)
    };
    println!("capture benchmark (each figure: median of runs in fresh processes)");
    println!("  {} ({:.0} MB)", base.display(), size(&base));
    println!("  {} ({:.0} MB)", long.display(), size(&long));

    let (full, spread) = median_of("decode_all", &base, 3);
    println!(
        "full decode, 450 frames:        {:7.2} s  {:6.1} frames/s  peak RSS {:6.1} MB  ({spread})",
        full.seconds,
        full.frames / full.seconds,
        full.peak_rss_mb
    );
    let (full_long, spread) = median_of("decode_all", &long, 3);
    println!(
        "full decode, 1800 frames:       {:7.2} s  {:6.1} frames/s  peak RSS {:6.1} MB  ({spread})",
        full_long.seconds,
        full_long.frames / full_long.seconds,
        full_long.peak_rss_mb
    );
    let (s450, spread) = median_of("sample15", &base, 5);
    println!(
        "sample 15 frames of 450:        {:7.3} s  (open {:.3} s)  peak RSS {:6.1} MB  ({spread})",
        s450.seconds, s450.open_seconds, s450.peak_rss_mb
    );
    let (s1800, spread) = median_of("sample15", &long, 5);
    println!(
        "sample 15 frames of 1800:       {:7.3} s  (open {:.3} s)  peak RSS {:6.1} MB  ({spread})",
        s1800.seconds, s1800.open_seconds, s1800.peak_rss_mb
    );
    println!(
        "4x longer capture, same frames: {:7.2}x the time",
        s1800.seconds / s450.seconds
    );
    println!("goals: sampling < 0.5 s; 4x longer < 1.3x; peak RSS < 300 MB");
}
