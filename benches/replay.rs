//! Replay benchmark: `cargo bench --bench replay`.
//!
//! `physquant replay` on the 450-frame 1920x1440 synthetic capture (15 frames sampled, the
//! paper's default), writing the .rrd and the run file, as a user runs it. Each run is a fresh
//! process: wall time, the per-stage breakdown from its `--json` summary, and its peak
//! resident memory. Beside it, when a `rerun` binary is on PATH, Rerun's own `rerun mcap
//! convert` of the same file (all 450 frames) as the yardstick, in the same session.

mod common;

fn main() {
    let base = common::base_capture();
    let out = common::data_dir();
    const RUNS: usize = 5;
    let rerun = which("rerun");
    let mut runs = Vec::new();
    let mut converts = Vec::new();
    for i in 0..RUNS {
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
    // Rerun's runs after ours, not interleaved: each writes a 165 MB .rrd, and the kernel's
    // writeback of it slowed the replay that followed by about 0.2 s here.
    for _ in 0..RUNS {
        if let Some(bin) = &rerun {
            let out_rrd = out.join("rerun_convert.rrd");
            let (res, wall, peak) = common::run_measured(
                std::process::Command::new(bin)
                    .args(["mcap", "convert"])
                    .arg(&base)
                    .arg("-o")
                    .arg(&out_rrd),
            );
            assert!(
                res.status.success(),
                "{}",
                String::from_utf8_lossy(&res.stderr)
            );
            let _ = std::fs::remove_file(&out_rrd);
            converts.push((wall, peak));
        }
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
        "  wall time (median of {RUNS}): {wall:.3} s   [all: {}]",
        runs.iter()
            .map(|r| format!("{:.3}", r.0))
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!("  per stage (ms): {}", summary["timings_ms"]);
    println!("  peak RSS (largest of the {RUNS} runs): {peak:.1} MB");
    println!("  outputs: .rrd {rrd_mb:.1} MB, run file {run_mb:.1} MB");
    if converts.is_empty() {
        println!("rerun mcap convert: skipped (no rerun binary on PATH)");
    } else {
        converts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (cwall, _) = converts[converts.len() / 2];
        let cpeak = converts.iter().map(|c| c.1).fold(0.0, f64::max);
        println!(
            "rerun mcap convert of the whole file (median of {RUNS}): {cwall:.3} s   [all: {}], peak RSS {cpeak:.1} MB",
            converts
                .iter()
                .map(|c| format!("{:.3}", c.0))
                .collect::<Vec<_>>()
                .join(", ")
        );
        println!("  ratio replay / convert: {:.2}", wall / cwall);
    }
    println!("goals: replay at most 0.6 s wall and no slower than rerun mcap convert (ratio <= 1.0), peak RSS under 300 MB");
}

/// The first executable `name` on PATH.
fn which(name: &str) -> Option<std::path::PathBuf> {
    std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|d| d.join(name))
            .find(|p| p.is_file())
    })
}
