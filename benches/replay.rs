//! Replay benchmark: `cargo bench --bench replay`.
//!
//! `physquant replay` on the 450-frame 1920x1440 synthetic capture (15 frames sampled, the
//! paper's default), writing the .rrd and the run file, as a user runs it. Each run is a fresh
//! process: wall time, the per-stage breakdown from its `--json` summary, and its peak
//! resident memory.

mod common;

fn main() {
    let base = common::base_capture();
    let out = common::data_dir();
    let mut runs = Vec::new();
    for i in 0..7 {
        let rrd = out.join(format!("replay_{i}.rrd"));
        let run = out.join(format!("replay_{i}.mcap"));
        let (summary, wall, peak) = common::replay_measured(&base, &rrd, &run);
        let size = |p: &std::path::Path| {
            std::fs::metadata(p)
                .map(|m| m.len() as f64 / 1e6)
                .unwrap_or(0.0)
        };
        runs.push((wall, summary, size(&rrd), size(&run), peak));
    }
    runs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let peak = runs.iter().map(|r| r.4).fold(0.0, f64::max);
    let (wall, summary, rrd_mb, run_mb, _) = &runs[runs.len() / 2];
    println!(
        "replay benchmark: {} (450 frames, 1920x1440 JPEG + 256x192 depth)",
        base.display()
    );
    println!(
        "  frames used {}, mass {:.3} kg (truth {:.3} kg)",
        summary["frames_used"]
            .as_array()
            .map(|a| a.len())
            .unwrap_or(0),
        summary["mass_kg"].as_f64().unwrap_or(f64::NAN),
        summary["true_mass_kg"].as_f64().unwrap_or(f64::NAN)
    );
    println!(
        "  wall time (median of 7): {wall:.3} s   [all: {}]",
        runs.iter()
            .map(|r| format!("{:.3}", r.0))
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!("  per stage (ms): {}", summary["timings_ms"]);
    println!("  peak RSS (largest of the 7 runs): {peak:.1} MB");
    println!("  outputs: .rrd {rrd_mb:.1} MB, run file {run_mb:.1} MB");
    println!("goals: at most 0.8 s wall (the floor is about 0.4 s: 15 JPEG decodes and the arithmetic on their depth), peak RSS under 300 MB");
}
