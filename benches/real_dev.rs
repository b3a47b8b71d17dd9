//! Accuracy on real captures: `cargo bench --bench real_dev`.
//!
//! Replays every capture of `../shared/fixtures/real_dev` (real RGB-D frames with ground
//! truth in `truth.json`) with its target box and label, the geometry backend and the
//! defaults, and prints per object:
//! - the size error of the two largest extents, against `size_m` (the object's true size)
//!   where it is known, else `visible_extent_m` (what one view can support);
//! - the mask's IoU with the reference mask (`masks/<name>.png`) on the first frame;
//! - where the mass is known, the estimate, its ratio to the truth and the paper's MnRE term
//!   min(m/m̂, m̂/m).
//!
//! Then the medians, and the goals: a median size error of at most 10%, and every known mass
//! within a factor of 1.5. Exits 1 when a goal is missed.

use std::path::{Path, PathBuf};
use std::time::Instant;

use physquant::capture::{Capture, CaptureOptions};
use physquant::contracts::TargetHint;
use physquant::geometry::median;
use physquant::pipeline::{self, ReplaySettings};
use serde_json::Value;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/fixtures/real_dev")
}

fn pct(v: f64) -> String {
    format!("{:.1}%", 100.0 * v)
}

/// The IoU of the replay's first-frame mask with `masks/<name>.png` (255 = object), when
/// there is a reference mask of the same size.
fn mask_iou(dir: &Path, file: &str, replay: &pipeline::Replay) -> Option<f64> {
    let name = file.strip_suffix(".mcap")?;
    let path = dir.join("masks").join(format!("{name}.png"));
    if !path.exists() {
        return None;
    }
    let reference = match image::open(&path) {
        Ok(i) => i.to_luma8(),
        Err(e) => {
            eprintln!("warning: {}: {e}", path.display());
            return None;
        }
    };
    let mask = replay.frames.first()?.detection.as_ref()?.mask_color.full();
    if (mask.width, mask.height) != reference.dimensions() {
        eprintln!(
            "warning: {} is {}x{}, the mask {}x{}",
            path.display(),
            reference.width(),
            reference.height(),
            mask.width,
            mask.height
        );
        return None;
    }
    let reference = physquant::geometry::Mask {
        width: reference.width(),
        height: reference.height(),
        data: reference.as_raw().iter().map(|px| *px >= 128).collect(),
    };
    physquant::diff::iou(&mask, &reference)
}

fn main() {
    // `cargo bench` passes `--bench`; nothing else is taken.
    let dir = fixtures();
    let truth_path = dir.join("truth.json");
    let truth: Value = match std::fs::read(&truth_path) {
        Ok(b) => serde_json::from_slice(&b).unwrap_or_else(|e| {
            eprintln!("error: {} is not JSON: {e}", truth_path.display());
            std::process::exit(2)
        }),
        Err(e) => {
            eprintln!("error: cannot read {}: {e}", truth_path.display());
            std::process::exit(2)
        }
    };
    let captures = truth["captures"].as_array().cloned().unwrap_or_default();
    println!("| capture | object | mask IoU | primitive | size (cm) | reference (cm) | size error | mass (kg) | truth (kg) | ratio | MnRE | warnings |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    let (mut size_errors, mut mnres, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
    let mut ious = Vec::new();
    let started = Instant::now();
    for c in &captures {
        let file = c["file"].as_str().unwrap_or_default();
        let label = c["object"].as_str().map(str::to_owned);
        let roi: Option<[f64; 4]> = c["roi"].as_array().and_then(|a| {
            let v: Vec<f64> = a.iter().filter_map(Value::as_f64).collect();
            (v.len() == 4).then(|| [v[0], v[1], v[2], v[3]])
        });
        let cap = match Capture::open(dir.join(file), &CaptureOptions::default()) {
            Ok(c) => c,
            Err(e) => {
                eprintln!("error: {file}: {e}");
                std::process::exit(2)
            }
        };
        let settings = ReplaySettings {
            object: label.clone(),
            hint: TargetHint { roi, point: None },
            ..ReplaySettings::default()
        };
        let replay = match pipeline::run(&cap, &settings, None, &mut []) {
            Ok(r) => r,
            Err(e) => {
                println!(
                    "| {file} | {} | replay failed: {e} |",
                    label.unwrap_or_default()
                );
                continue;
            }
        };
        let s = &replay.summary;
        let iou = mask_iou(&dir, file, &replay);
        ious.extend(iou);
        let reference: Option<Vec<f64>> = c["size_m"]
            .as_array()
            .or_else(|| c["visible_extent_m"].as_array())
            .map(|a| a.iter().filter_map(Value::as_f64).collect());
        let size = s.size_m.as_ref().map(|z| {
            let mut v = vec![z.length, z.width, z.height];
            v.sort_by(|a, b| b.total_cmp(a));
            v
        });
        let err = match (&size, &reference) {
            (Some(got), Some(want)) if want.len() >= 2 => {
                let e: Vec<f64> = got
                    .iter()
                    .zip(want)
                    .take(2)
                    .map(|(g, t)| (g / t - 1.0).abs())
                    .collect();
                size_errors.extend(e.iter().copied());
                Some(e)
            }
            _ => None,
        };
        let truth_kg = c["mass_kg"].as_f64();
        let (ratio, mnre) = match (s.mass_kg, truth_kg) {
            (Some(m), Some(t)) => {
                let r = m / t;
                ratios.push(r);
                mnres.push(r.min(1.0 / r));
                (Some(r), Some(r.min(1.0 / r)))
            }
            _ => (None, None),
        };
        let cm = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{:.1}", x * 100.0))
                .collect::<Vec<_>>()
                .join(" x ")
        };
        let mut codes: Vec<&str> = s.warnings.iter().map(|w| w.code.name()).collect();
        codes.sort();
        codes.dedup();
        println!(
            "| {file} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            label.as_deref().unwrap_or("-"),
            iou.map(|v| format!("{v:.3}")).unwrap_or_else(|| "-".into()),
            s.primitive
                .as_ref()
                .map(|p| format!("{} ({:.1} mm)", p.kind.name(), p.residual_m * 1000.0))
                .unwrap_or_else(|| "fused".into()),
            size.as_deref().map(cm).unwrap_or_else(|| "-".into()),
            reference.as_deref().map(cm).unwrap_or_else(|| "-".into()),
            err.map(|e| format!("{} / {}", pct(e[0]), pct(e[1])))
                .unwrap_or_else(|| "-".into()),
            s.mass_kg
                .map(|m| format!("{m:.3}"))
                .unwrap_or_else(|| "-".into()),
            truth_kg
                .map(|m| format!("{m:.3}"))
                .unwrap_or_else(|| "-".into()),
            ratio
                .map(|r| format!("{r:.2}"))
                .unwrap_or_else(|| "-".into()),
            mnre.map(|r| format!("{r:.2}"))
                .unwrap_or_else(|| "-".into()),
            codes.join(", "),
        );
    }
    let med_size = median(&mut size_errors.clone());
    let mean_mnre = (!mnres.is_empty()).then(|| mnres.iter().sum::<f64>() / mnres.len() as f64);
    println!();
    println!(
        "mask IoU against the reference masks: median {}, min {} over {} masks",
        median(&mut ious.clone())
            .map(|v| format!("{v:.3}"))
            .unwrap_or_else(|| "-".into()),
        ious.iter()
            .copied()
            .reduce(f64::min)
            .map(|v| format!("{v:.3}"))
            .unwrap_or_else(|| "-".into()),
        ious.len()
    );
    println!(
        "median size error of the two largest extents: {} over {} extents; MnRE (mean of min(m/m̂, m̂/m)) {} over {} masses; {:.1} s",
        med_size.map(pct).unwrap_or_else(|| "-".into()),
        size_errors.len(),
        mean_mnre.map(|m| format!("{m:.2}")).unwrap_or_else(|| "-".into()),
        mnres.len(),
        started.elapsed().as_secs_f64()
    );
    let size_ok = med_size.is_some_and(|m| m <= 0.10);
    let mass_ok = ratios.iter().all(|r| (1.0 / 1.5..=1.5).contains(r));
    println!(
        "goals: median size error <= 10%: {}; every known mass within 1.5x: {}",
        if size_ok { "met" } else { "MISSED" },
        if mass_ok { "met" } else { "MISSED" }
    );
    if !(size_ok && mass_ok) {
        std::process::exit(1);
    }
}
