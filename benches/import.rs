//! Import benchmark: `cargo bench --bench import`.
//!
//! Builds (once, cached) a 450-frame Record3D archive from the synthetic 1920x1440 capture:
//! its JPEGs as they are, its depth as LZFSE float32 metres at 256x192 with confidence maps,
//! its poses in ARKit form. Then times `physquant import r3d` in a fresh process.

mod common;
#[path = "../tests/common/r3d.rs"]
mod r3d;

use std::process::Command;

use physquant::capture::{Capture, CaptureOptions};

fn build_r3d() -> std::path::PathBuf {
    let path = common::data_dir().join("orbit_450_1920x1440.r3d");
    if path.exists() {
        return path;
    }
    eprintln!("writing {} (once)...", path.display());
    let cap = Capture::open(common::base_capture(), &CaptureOptions::default()).expect("capture");
    let first = cap.load_frame(0).unwrap();
    let k = first.color_k;
    let mut frames = Vec::new();
    for i in 0..cap.frame_count() {
        let f = cap.load_frame(i).unwrap();
        let jpeg = f.color.encoded_image().expect("JPEG frames").bytes.clone();
        // Back to ARKit: OpenCV camera in a z-up world → OpenGL camera in a y-up world.
        let pose = f.world_from_camera.unwrap();
        let y_up = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
            1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0,
        ));
        let cv_to_gl = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
            1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0,
        ));
        let r = y_up * pose.rotation.to_rotation_matrix() * cv_to_gl;
        let q = nalgebra::UnitQuaternion::from_rotation_matrix(&r);
        let t = y_up * pose.translation.vector;
        frames.push(r3d::R3dFrame {
            jpeg,
            depth: f
                .depth
                .data
                .iter()
                .map(|d| if *d > 0.0 { *d } else { f32::NAN })
                .collect(),
            conf: Some(
                f.depth
                    .data
                    .iter()
                    .map(|d| if *d > 0.0 { 2 } else { 0 })
                    .collect(),
            ),
            pose: Some([q.i, q.j, q.k, q.w, t.x, t.y, t.z]),
            coeffs: Some([k.fx, k.fy, k.cx, k.cy]),
            timestamp: i as f64 / 30.0,
            depth_blob: None,
        });
    }
    let spec = r3d::R3dSpec {
        w: k.width,
        h: k.height,
        dw: first.depth.width,
        dh: first.depth.height,
        k: [k.fx, 0.0, 0.0, 0.0, k.fy, 0.0, k.cx, k.cy, 1.0],
        fps: 30.0,
        frames,
        extra: Vec::new(),
        metadata: None,
    };
    r3d::write_r3d(&path, &spec);
    path
}

fn main() {
    let src = build_r3d();
    let exe = env!("CARGO_BIN_EXE_physquant");
    let mut times = Vec::new();
    let mut peak: f64 = 0.0;
    let out = common::data_dir().join("imported.mcap");
    for _ in 0..3 {
        let (o, wall, p) = common::run_measured(
            Command::new(exe)
                .args(["import", "r3d"])
                .arg(&src)
                .arg(&out),
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        times.push(wall);
        peak = peak.max(p);
    }
    times.sort_by(f64::total_cmp);
    let size = |p: &std::path::Path| {
        std::fs::metadata(p)
            .map(|m| m.len() as f64 / 1e6)
            .unwrap_or(0.0)
    };
    println!(
        "import benchmark: {} ({:.0} MB, 450 frames 1920x1440 JPEG + 256x192 depth)",
        src.display(),
        size(&src)
    );
    println!(
        "  import r3d: {:.2} s median of 3 ({:.0} frames/s), peak RSS {:.1} MB, output {:.0} MB",
        times[1],
        450.0 / times[1],
        peak,
        size(&out)
    );
    println!("goal: 100 frames/s or more");
}
