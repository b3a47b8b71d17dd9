//! Memory on a large capture: `cargo bench --bench large`.
//!
//! The 450-frame 1920x1440 capture repeated to at least 2 GB, then `physquant replay` (15
//! frames sampled, .rrd and run file written) on both, each a fresh process: peak resident
//! memory must not grow with the file (a catalog of message places, a bounded chunk cache and
//! the sampled frames are all a run holds).

mod common;

fn replay(capture: &std::path::Path, tag: &str) -> (f64, f64, usize) {
    let out = common::data_dir();
    let (summary, wall, peak) = common::replay_measured(
        capture,
        &out.join(format!("large_{tag}.rrd")),
        &out.join(format!("large_{tag}.mcap")),
    );
    let frames = summary["frames_used"].as_array().map(Vec::len).unwrap_or(0);
    (wall, peak, frames)
}

fn main() {
    let base = common::base_capture();
    let base_len = std::fs::metadata(&base).expect("base").len();
    let times = (2_000_000_000u64).div_ceil(base_len).max(1);
    let big = common::repeated_capture(&base, times);
    let big_len = std::fs::metadata(&big).expect("large").len();
    let (w0, p0, f0) = replay(&base, "base");
    let (w1, p1, f1) = replay(&big, "2gb");
    println!("large-capture benchmark (replay, 15 frames sampled, .rrd and run file)");
    println!(
        "  {:>8.1} MB, {:>5} frames: wall {w0:.2} s, peak RSS {p0:.1} MB ({f0} frames used)",
        base_len as f64 / 1e6,
        450
    );
    println!(
        "  {:>8.1} MB, {:>5} frames: wall {w1:.2} s, peak RSS {p1:.1} MB ({f1} frames used)",
        big_len as f64 / 1e6,
        450 * times
    );
    println!(
        "  peak ratio {:.3}; goal: a file {}x as large needs at most 1.25x the memory",
        p1 / p0,
        times
    );
    std::fs::remove_file(&big).ok();
    if p1 > 1.25 * p0 {
        eprintln!("goal missed");
        std::process::exit(1);
    }
}
