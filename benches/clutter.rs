//! Segmentation and size in clutter: `cargo bench --bench clutter`.
//!
//! Renders the synthetic clutter suite (`physquant synth --scene clutter --suite`: five
//! scenes of touching cans of one colour, a can standing on a can, a ball in a bowl, a
//! two-coloured object lying on its side, a box seen face-on and a box cut by the image edge,
//! seen by a stereo depth camera) and replays every object with its prompt box and label,
//! the geometry backend and the defaults. Per target: the mask's IoU with the truth mask of
//! the first frame, the error of each sorted extent against the true size, the mass against
//! the truth, and whether the size is within what the prompt box allows.
//!
//! Goals: IoU >= 0.85 for every target; median size error <= 5% (objects cut by the image
//! edge are judged by IoU only: their size cannot be seen); nothing larger than its prompt
//! box allows. Exits 1 when a goal is missed.
//!
//! `cargo bench --bench clutter -- --frames 10` renders each scene as ten posed frames along
//! a 29° arc (a wrist camera's pass, every view on one side of the objects) and replays those.

mod common;

use std::time::Instant;

use physquant::capture::{Capture, CaptureOptions};
use physquant::contracts::{FuseMethod, TargetHint};
use physquant::geometry::median;
use physquant::pipeline::{self, ReplaySettings};
use physquant::synth::clutter::{self, ClutterRow};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let frames = args
        .iter()
        .position(|a| a == "--frames")
        .map(|i| {
            args.get(i + 1)
                .and_then(|v| v.parse::<usize>().ok())
                .expect("--frames takes a number of frames")
        })
        .unwrap_or(1);
    let dir = if frames == 1 {
        common::data_dir().join("clutter")
    } else {
        common::data_dir().join(format!("clutter_{frames}_frames"))
    };
    let started = Instant::now();
    let manifest = clutter::write_suite(&dir, frames, &mut |_, _, _| {}).expect("clutter suite");
    eprintln!(
        "rendered the suite in {:.1} s",
        started.elapsed().as_secs_f64()
    );
    let rows: Vec<ClutterRow> = std::fs::read_to_string(&manifest)
        .expect("manifest")
        .lines()
        .map(|l| serde_json::from_str(l).expect("row"))
        .collect();
    println!("| scene | target | relation | IoU | size (cm) | truth (cm) | errors | mass / truth | in box | primitive | hidden |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    let (mut ious, mut errors, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
    let (mut low_iou, mut too_big) = (Vec::new(), Vec::new());
    let started = Instant::now();
    for row in &rows {
        let path = dir.join(&row.path);
        let cap = Capture::open(&path, &CaptureOptions::default()).expect("capture");
        let (_, truth_img) = clutter::read_truth(&path, 0).expect("truth");
        let settings = ReplaySettings {
            object: Some(row.object.clone()),
            hint: TargetHint {
                roi: Some(row.roi),
                point: None,
            },
            ..ReplaySettings::default()
        };
        let name = format!("{} {}", row.path.trim_end_matches(".mcap"), row.name);
        let replay = match pipeline::run(&cap, &settings, None, &mut []) {
            Ok(r) => r,
            Err(e) => {
                println!(
                    "| {name} | {} | {} | replay failed: {e} |",
                    row.object, row.relation
                );
                low_iou.push(name);
                continue;
            }
        };
        let iou = replay.frames[0]
            .detection
            .as_ref()
            .map(|d| {
                let m = d.mask_color.full();
                let (mut inter, mut union) = (0usize, 0usize);
                for (i, t) in truth_img.as_raw().iter().enumerate() {
                    let (a, b) = (m.data.get(i).copied().unwrap_or(false), *t == row.id);
                    inter += (a && b) as usize;
                    union += (a || b) as usize;
                }
                inter as f64 / union.max(1) as f64
            })
            .unwrap_or(0.0);
        ious.push(iou);
        if iou < 0.85 {
            low_iou.push(name.clone());
        }
        let s = &replay.summary;
        let size = s.size_m.map(|z| {
            let mut v = [z.length, z.width, z.height];
            v.sort_by(|a, b| b.total_cmp(a));
            v
        });
        let errs: Option<Vec<f64>> = size.map(|g| {
            g.iter()
                .zip(&row.size_m)
                .map(|(g, t)| (g / t - 1.0).abs())
                .collect()
        });
        if let (Some(e), false) = (&errs, row.cut_by_edge) {
            errors.extend(e.iter().copied());
        }
        // The box back-projected at the object's far depth, with the margin the method uses.
        let bounded = match (&size, replay.fused.as_ref()) {
            (Some(g), Some(f)) => {
                // Carving's points are in the world frame: the first frame's camera sees them.
                let camera_from_world = match f.method {
                    FuseMethod::VoxelCarving | FuseMethod::SilhouetteCarving => cap
                        .load_frame(0)
                        .ok()
                        .and_then(|fr| fr.world_from_camera)
                        .map(|w| w.inverse()),
                    _ => None,
                }
                .unwrap_or_else(nalgebra::Isometry3::identity);
                let far = f
                    .points
                    .iter()
                    .map(|p| {
                        let q = nalgebra::Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                        (camera_from_world * q).z
                    })
                    .fold(0.0f64, f64::max);
                let r = row.roi;
                let fx = clutter::intrinsics().fx;
                let allowed = ((r[2] - r[0]) / fx).hypot((r[3] - r[1]) / fx) * far * 1.1 + 0.01;
                g[0] <= allowed + 1e-9
            }
            _ => true,
        };
        if !bounded {
            too_big.push(name.clone());
        }
        let ratio = s.mass_kg.map(|m| m / row.mass_kg);
        if let Some(r) = ratio {
            ratios.push(r.min(1.0 / r));
        }
        let cm = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{:.1}", x * 100.0))
                .collect::<Vec<_>>()
                .join(" x ")
        };
        println!(
            "| {name} | {} | {} | {iou:.3} | {} | {} | {} | {} | {} | {} | {} |",
            row.object,
            row.relation,
            size.as_ref().map(|g| cm(g)).unwrap_or_else(|| "-".into()),
            cm(&row.size_m),
            errs.map(|e| {
                let t = e
                    .iter()
                    .map(|x| format!("{:.1}%", 100.0 * x))
                    .collect::<Vec<_>>()
                    .join(" / ");
                if row.cut_by_edge {
                    format!("({t}, cut by the edge)")
                } else {
                    t
                }
            })
            .unwrap_or_else(|| "-".into()),
            ratio
                .map(|r| format!("{r:.2}"))
                .unwrap_or_else(|| "-".into()),
            if bounded { "yes" } else { "NO" },
            s.primitive
                .as_ref()
                .map(|p| p.kind.name())
                .unwrap_or("fused"),
            s.primitive
                .as_ref()
                .and_then(|p| p.hidden.as_ref())
                .map(|h| h.from.name())
                .unwrap_or("-"),
        );
    }
    let min_iou = ious.iter().copied().fold(f64::INFINITY, f64::min);
    let med_err = median(&mut errors.clone());
    let mnre = (!ratios.is_empty()).then(|| ratios.iter().sum::<f64>() / ratios.len() as f64);
    println!();
    println!(
        "{} targets in {:.1} s: IoU min {:.3}, median {:.3}; median size error {} over {} extents; mass MnRE {}",
        rows.len(),
        started.elapsed().as_secs_f64(),
        min_iou,
        median(&mut ious.clone()).unwrap_or(0.0),
        med_err
            .map(|m| format!("{:.1}%", 100.0 * m))
            .unwrap_or_else(|| "-".into()),
        errors.len(),
        mnre.map(|m| format!("{m:.2}")).unwrap_or_else(|| "-".into()),
    );
    let iou_ok = low_iou.is_empty();
    let size_ok = med_err.is_some_and(|m| m <= 0.05);
    let box_ok = too_big.is_empty();
    println!(
        "goals: IoU >= 0.85 everywhere: {}; median size error <= 5%: {}; nothing larger than its box allows: {}",
        if iou_ok { "met".to_owned() } else { format!("MISSED ({})", low_iou.join(", ")) },
        if size_ok { "met" } else { "MISSED" },
        if box_ok { "met".to_owned() } else { format!("MISSED ({})", too_big.join(", ")) },
    );
    if !(iou_ok && size_ok && box_ok) {
        std::process::exit(1);
    }
}
