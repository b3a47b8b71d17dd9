//! The replay pipeline end to end: accuracy on synthetic captures with ground truth, the
//! transparent-object case, run files that replay alone, real captures.

use std::path::Path;
use std::process::Command;

use physquant::capture::{Capture, CaptureOptions};
use physquant::contracts::{Summary, TargetHint, WarningCode};
use physquant::pipeline::{self, ReplaySettings};
use physquant::synth::{self, ShapeKind, SynthSpec};

fn render(
    dir: &Path,
    name: &str,
    shape: ShapeKind,
    size: &[f64],
    distance: f64,
    seed: u64,
) -> std::path::PathBuf {
    let path = dir.join(format!("{name}.mcap"));
    let spec = SynthSpec {
        size_m: size.to_vec(),
        frames: 24,
        fps: 1.6,
        seed,
        distance_m: Some(distance),
        ..SynthSpec::new(shape)
    };
    synth::write_capture(&spec, &path, &mut |_, _| {}).unwrap();
    path
}

fn replay(path: &Path, settings: &ReplaySettings) -> Summary {
    let cap = Capture::open(path, &CaptureOptions::default()).unwrap();
    pipeline::run(&cap, settings, None, &mut [])
        .unwrap()
        .summary
}

/// A synthetic object: name, shape, `--size-m`, true length/width/height, true volume.
type Case = (&'static str, ShapeKind, &'static [f64], [f64; 3], f64);

fn within(got: f64, want: f64, tol: f64) -> bool {
    (got / want - 1.0).abs() <= tol
}

#[test]
fn box_cylinder_and_sphere_sizes_within_3_percent_and_volumes_within_10() {
    let tmp = crate::common::TempDir::new("accuracy");
    let cases: [Case; 3] = [
        (
            "box",
            ShapeKind::Box,
            &[0.10, 0.06, 0.05],
            [0.10, 0.06, 0.05],
            0.10 * 0.06 * 0.05,
        ),
        (
            "cylinder",
            ShapeKind::Cylinder,
            &[0.07, 0.10],
            [0.07, 0.07, 0.10],
            std::f64::consts::PI * 0.035 * 0.035 * 0.10,
        ),
        (
            "sphere",
            ShapeKind::Sphere,
            &[0.07],
            [0.07, 0.07, 0.07],
            4.0 / 3.0 * std::f64::consts::PI * 0.035f64.powi(3),
        ),
    ];
    let mut report = Vec::new();
    for (name, shape, size, want, volume) in cases {
        for distance in [0.3, 0.5] {
            let path = render(
                tmp.path(),
                &format!("{name}_{distance}"),
                shape,
                size,
                distance,
                4,
            );
            let s = replay(&path, &ReplaySettings::default());
            let got = s.size_m.expect("a size");
            let v = s.volume_m3.expect("a volume");
            let ok = within(got.length, want[0], 0.03)
                && within(got.width, want[1], 0.03)
                && within(got.height, want[2], 0.03)
                && within(v, volume, 0.10);
            report.push(format!(
                "{name} at {distance} m: {:.4} x {:.4} x {:.4} m (want {want:?}), {v:.3e} m³ (want {volume:.3e}){}",
                got.length,
                got.width,
                got.height,
                if ok { "" } else { "  <-- out of tolerance" }
            ));
        }
    }
    let text = report.join("\n");
    assert!(!text.contains("out of tolerance"), "{text}");
}

#[test]
fn the_glass_is_flagged_depth_through_object_and_still_measured() {
    let glass = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/glass.mcap");
    let s = replay(&glass, &ReplaySettings::default());
    let through = s
        .warnings
        .iter()
        .filter(|w| w.code == WarningCode::DepthThroughObject)
        .count();
    assert!(through >= s.frames_used.len() / 2, "{:?}", s.warnings);
    // The silhouettes still give a shape: a 7 cm x 10 cm glass, measured 7.5 x 10.7 cm (MnRE
    // 0.94); the bounds let a regression of about 10% through, not 40%.
    let size = s.size_m.expect("a size from the silhouettes");
    assert!(
        (0.068..0.083).contains(&size.width) && (0.096..0.118).contains(&size.height),
        "{size:?}"
    );
    let mass = s.mass_kg.unwrap();
    assert!(
        s.mnre.unwrap() > 0.85,
        "mass {mass} vs {:?}",
        s.true_mass_kg
    );
}

#[test]
fn a_run_file_replays_alone_to_the_same_summary() {
    let tmp = crate::common::TempDir::new("runfile");
    let mug = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/mug.mcap");
    let run = tmp.join("run.mcap");
    let json = |args: &[&str]| -> serde_json::Value {
        let out = crate::common::run_in(tmp.path(), args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let first = json(&[
        "replay",
        mug.to_str().unwrap(),
        "--results",
        run.to_str().unwrap(),
        "--json",
        "--object",
        "coffee mug",
    ]);
    // The run file stands alone: no capture beside it.
    let again = json(&["replay", run.to_str().unwrap(), "--json"]);
    let strip = |mut v: serde_json::Value| {
        let o = v.as_object_mut().unwrap();
        o.remove("capture");
        o.remove("timings_ms");
        v
    };
    assert_eq!(
        strip(first.clone()),
        strip(again),
        "the run file replays to a different summary"
    );
    assert_eq!(first["object"], "coffee mug");
    // Every result channel of the contract is in the run file.
    let src = physquant::mcapio::McapSource::open(&run).unwrap();
    for topic in [
        "/physquant/detection",
        "/physquant/mask",
        "/physquant/scale",
        "/physquant/prompt_image/object_detection",
        "/physquant/prompt_image/scale_estimation",
        "/physquant/prompt_image/cross_section",
        "/physquant/cross_section",
        "/physquant/estimate",
        "/camera/color/image",
        "/camera/depth/image",
    ] {
        let ch = src
            .channel_by_topic(topic)
            .unwrap_or_else(|| panic!("{topic} missing"));
        assert!(!src.channel_messages(ch.id).is_empty(), "{topic} is empty");
    }
}

#[test]
fn the_json_summary_has_every_contract_key() {
    let tmp = crate::common::TempDir::new("json");
    let box_ = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/box.mcap");
    let out = crate::common::run_in(tmp.path(), &["replay", box_.to_str().unwrap(), "--json"]);
    // A recording with a known label and nothing wrong: exit 0, and the default .rrd beside.
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(tmp.join("box.rrd").is_file());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // Every key is there; a geometry run of a capture with ground truth knows all of them but
    // the model's name and reasoning, which are null (never absent).
    let known = [
        "capture",
        "object",
        "backend",
        "frames_used",
        "tools",
        "tools_reason",
        "bbox_px",
        "extent_m",
        "size_m",
        "volume_m3",
        "mass_kg",
        "mass_interval_kg",
        "answer_text",
        "parsed",
        "warnings",
        "timings_ms",
        "true_mass_kg",
        "mnre",
        "geometry_mass_kg",
    ];
    for key in known {
        let value = v
            .get(key)
            .unwrap_or_else(|| panic!("key {key} is missing from {v}"));
        assert!(!value.is_null(), "key {key} is null in {v}");
    }
    for key in ["model", "reasoning"] {
        assert!(v.get(key).is_some_and(|x| x.is_null()), "key {key}: {v}");
    }
    assert_eq!(v["true_mass_kg"], 0.15);
    assert_eq!(v["geometry_mass_kg"], v["mass_kg"]);
    for axis in ["x", "y"] {
        assert!(v["extent_m"][axis].as_f64().is_some(), "{v}");
    }
    for side in ["length", "width", "height"] {
        assert!(v["size_m"][side].as_f64().is_some(), "{v}");
    }
    assert_eq!(v["backend"], "geometry");
    assert!(v["model"].is_null());
    assert_eq!(v["parsed"], true);
    // Every timed stage, and nothing else.
    let stages = physquant::contracts::stages::Stage::ALL;
    for t in stages {
        assert!(v["timings_ms"][t.name()].is_u64(), "timing {t}");
    }
    assert_eq!(v["timings_ms"].as_object().unwrap().len(), stages.len());
    let answer = v["answer_text"].as_str().unwrap();
    assert!(answer.contains("Answer: "), "{answer}");
    // The wooden box's mass from pine-like wood: measured MnRE 0.82; within 1.33x of the
    // truth, so that a 20% regression shows.
    assert!(v["mnre"].as_f64().unwrap() > 0.75, "{v}");
}

#[test]
fn nothing_on_the_table_is_a_clear_error() {
    use physquant::capture::writer::{CaptureWriter, DepthEncoding, FrameOut};
    use physquant::contracts::CaptureMeta;
    // A bare table seen from above: depth of a plane, a plain color image.
    let tmp = crate::common::TempDir::new("empty");
    let path = tmp.join("empty.mcap");
    let k = synth::color_intrinsics(160, 120, 60.0);
    let mut depth = physquant::geometry::DepthMap::new(160, 120);
    for v in 0..120 {
        for u in 0..160 {
            depth.set(u, v, 0.8 + 0.002 * v as f32);
        }
    }
    let img = image::RgbImage::from_pixel(160, 120, image::Rgb([120, 90, 60]));
    let jpeg = synth::jpeg(&img, 90).unwrap();
    let mut w =
        CaptureWriter::create(&path, &CaptureMeta::default(), DepthEncoding::Millimetres).unwrap();
    for i in 0..3 {
        w.frame(&FrameOut {
            log_time_ns: i * 1_000_000_000,
            color: &jpeg,
            color_format: "jpeg",
            color_k: &k,
            depth: &depth,
            depth_k: &k,
            world_from_camera: None,
        })
        .unwrap();
    }
    w.finish().unwrap();
    let cap = Capture::open(&path, &CaptureOptions::default()).unwrap();
    let err = pipeline::run(&cap, &ReplaySettings::default(), None, &mut [])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("no object found in any of the 3 sampled frames") && err.contains("--roi"),
        "{err}"
    );
    assert!(err.contains("empty.mcap"), "{err}");
}

#[test]
fn realsense_capture_with_an_roi_gives_plausible_extents() {
    let path = crate::common::fixtures().join("ros2/realsense_d435/rs_d435_ros2.mcap");
    let settings = ReplaySettings {
        object: Some("backpack".into()),
        hint: TargetHint {
            roi: Some([215.0, 262.0, 362.0, 445.0]),
            point: None,
        },
        ..ReplaySettings::default()
    };
    let s = replay(&path, &settings);
    let size = s.size_m.unwrap();
    // A backpack on a chair, partly in view: measured 38.9 x 32.9 x 39.6 cm; its true size
    // is not known, so the bounds hold it to within 15% of that (the ROI's own metric size
    // below is the independent check).
    for (got, measured) in [
        (size.length, 0.389),
        (size.width, 0.329),
        (size.height, 0.396),
    ] {
        assert!((got / measured - 1.0).abs() < 0.15, "{size:?}");
    }
    // An independent measure: the ROI's metric size at the median depth inside it, from the
    // color camera's own focal lengths. The paper's image-plane lengths of the target lie
    // within the box (grown by the detection's margin); the depth camera's focal length (390
    // px against the color camera's 613) would make them 1.57 times too long. The box's lower
    // part holds the chair's seat, which the cut leaves out (the backpack rests on it), so the
    // height is 0.73 of the box's: the lower bound is 0.65.
    let cap = Capture::open(&path, &CaptureOptions::default()).unwrap();
    let f = cap.load_frame(0).unwrap();
    let depth = f.depth_in_color();
    let roi = [215u32, 262, 362, 445];
    let mut zs: Vec<f64> = (roi[1]..roi[3])
        .flat_map(|v| (roi[0]..roi[2]).map(move |u| (u, v)))
        .map(|(u, v)| depth.get(u, v) as f64)
        .filter(|z| *z > 0.0)
        .collect();
    let z = physquant::geometry::median(&mut zs).unwrap();
    let roi_w = (roi[2] - roi[0]) as f64 * z / f.color_k.fx;
    let roi_h = (roi[3] - roi[1]) as f64 * z / f.color_k.fy;
    let r = pipeline::run(&cap, &settings, None, &mut []).unwrap();
    let sc = r.frames[0].scale.as_ref().unwrap();
    let (lx, ly) = (sc.literal_x_m.unwrap(), sc.literal_y_m.unwrap());
    assert!(
        (0.75 * roi_w..1.25 * roi_w).contains(&lx) && (0.65 * roi_h..1.25 * roi_h).contains(&ly),
        "image-plane lengths {lx:.3} x {ly:.3} m against the ROI's {roi_w:.3} x {roi_h:.3} m at \
         {z:.3} m"
    );
    // The extents add the depth between the extreme points (the backpack leans away: its
    // left edge is 35 cm deeper than its right): longer, but not by the wrong focal length's
    // factor on top.
    let e = s.extent_m.unwrap();
    let (x, y) = (e.x.unwrap(), e.y.unwrap());
    assert!(
        (lx..1.8 * lx).contains(&x) && (ly..1.8 * ly).contains(&y),
        "extents {x:.3} x {y:.3} m against image-plane lengths {lx:.3} x {ly:.3} m"
    );
    let b = s.bbox_px.unwrap();
    assert!(
        b[0] >= 190.0 && b[2] <= 390.0,
        "the box stays around the ROI: {b:?}"
    );
}

#[test]
fn tabletop_frames_replay_with_an_roi_to_plausible_sizes() {
    let tmp = crate::common::TempDir::new("tabletop");
    let dir = crate::common::fixtures().join("rgbd_frames/uoc_tabletop");
    let out = tmp.join("scene4.mcap");
    // Converted here, with the folder's own intrinsics.
    let status = Command::new(crate::common::bin())
        .args(["import", "frames", "--color"])
        .arg(dir.join("000004-color.png"))
        .arg("--depth")
        .arg(dir.join("000004-depth.png"))
        .args([
            "--fx", "612.937", "--fy", "613.173", "--cx", "322.549", "--cy", "248.158",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let measure = |roi: [f64; 4], object: &str| {
        replay(
            &out,
            &ReplaySettings {
                object: Some(object.into()),
                hint: TargetHint {
                    roi: Some(roi),
                    point: None,
                },
                ..ReplaySettings::default()
            },
        )
    };
    // A disinfecting-wipes canister (about 10.7 cm across, 19 cm tall; its top leaves the
    // frame) and a plastic cup (about 8 cm across, 9 cm tall).
    let wipes = measure([180.0, 20.0, 290.0, 225.0], "disinfecting wipes");
    let z = wipes.size_m.unwrap();
    // Measured 10.3 x 10.2 cm across (within 5% of 10.7) and 22.3 cm tall: taller than the
    // canister, its lid cut by the frame's top edge and bounded only by the prompt box.
    assert!(
        (0.096..0.118).contains(&z.width) && (0.096..0.118).contains(&z.length),
        "{z:?}"
    );
    assert!((0.17..0.25).contains(&z.height), "{z:?}");
    let cup = measure([420.0, 220.0, 500.0, 330.0], "plastic cup");
    let z = cup.size_m.unwrap();
    // Measured 7.1 x 6.7 x 8.6 cm: the widths within 20% of 8 cm, the height within 15% of
    // 9 cm.
    assert!(
        (0.064..0.096).contains(&z.width) && (0.064..0.096).contains(&z.length),
        "{z:?}"
    );
    assert!((0.0765..0.1035).contains(&z.height), "{z:?}");
    assert_eq!(cup.frames_used, vec![0]);
}

#[test]
fn the_readme_headline_holds() {
    // README: `cargo run --release -- replay recordings/mug.mcap` prints the estimate, "about
    // 0.38 kg for a 0.36 kg mug".
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    assert!(
        readme.contains("about 0.38 kg for a 0.36 kg mug"),
        "the README's headline changed: update this test with it"
    );
    let tmp = crate::common::TempDir::new("headline");
    let mug = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/mug.mcap");
    let out = crate::common::run_in(tmp.path(), &["replay", mug.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{stdout}");
    let first = stdout.lines().next().unwrap_or_default();
    let kg: f64 = first
        .strip_prefix("mug: ")
        .and_then(|r| r.split(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("not the estimate line: {first:?}"));
    assert!((kg - 0.38).abs() < 0.015, "{first}");
    assert!(stdout.contains("ground truth 0.360 kg"), "{stdout}");
}

#[test]
fn synthetic_captures_of_the_default_length_come_out_within_three_percent() {
    // 90 frames (3 s): the paper's 15 views spread over the orbit, not one per second.
    let tmp = crate::common::TempDir::new("default-length");
    for (shape, size, want) in [
        ("box", "0.06,0.158,0.21", vec![0.21, 0.158, 0.06]),
        ("cylinder", "0.066,0.12", vec![0.12, 0.066, 0.066]),
        ("sphere", "0.07", vec![0.07, 0.07, 0.07]),
    ] {
        let file = tmp.join(format!("{shape}.mcap"));
        let f = file.to_str().unwrap();
        let o = crate::common::run_in(
            tmp.path(),
            &["synth", f, "--shape", shape, "--size-m", size],
        );
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        let o = crate::common::run_in(tmp.path(), &["replay", f, "--json"]);
        let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(s["frames_used"].as_array().unwrap().len(), 15, "{shape}");
        let z = &s["size_m"];
        let mut got: Vec<f64> = ["length", "width", "height"]
            .iter()
            .map(|k| z[k].as_f64().unwrap())
            .collect();
        got.sort_by(|a, b| b.total_cmp(a));
        for (g, w) in got.iter().zip(&want) {
            assert!(
                (g / w - 1.0).abs() <= 0.03,
                "{shape}: {got:?} against {want:?}"
            );
        }
    }
}

#[test]
fn a_frame_cut_short_is_skipped_with_a_warning_though_its_pixels_are_never_decoded() {
    use physquant::capture::writer::{CaptureWriter, DepthEncoding, FrameOut};
    use physquant::pipeline::FrameSource;
    let tmp = crate::common::TempDir::new("cut-short");
    let whole = render(
        tmp.path(),
        "whole",
        ShapeKind::Box,
        &[0.1, 0.06, 0.05],
        0.5,
        3,
    );
    // The same capture with frame 6's JPEG cut in half (a partly written frame): its header
    // is intact, its end-of-image marker is gone.
    let cap = Capture::open(&whole, &CaptureOptions::default()).unwrap();
    let cut = tmp.path().join("cut.mcap");
    let mut w = CaptureWriter::create(&cut, cap.meta(), DepthEncoding::Millimetres).unwrap();
    for i in 0..cap.frame_count() {
        let f = cap.load_frame(i).unwrap();
        let jpeg = &f.color.encoded_image().expect("JPEG frames").bytes;
        let bytes = if i == 6 {
            &jpeg[..jpeg.len() / 2]
        } else {
            &jpeg[..]
        };
        w.frame(&FrameOut {
            log_time_ns: f.log_time_ns,
            color: bytes,
            color_format: "jpeg",
            color_k: &f.color_k,
            depth: &f.depth,
            depth_k: &f.depth_k,
            world_from_camera: f.world_from_camera.as_ref(),
        })
        .unwrap();
    }
    w.finish().unwrap();
    // Without a prompt or a model no stage needs frame 6's pixels; it is still refused.
    let settings = ReplaySettings {
        frames: Some(cap.frame_count()),
        ..ReplaySettings::default()
    };
    let s = replay(&cut, &settings);
    assert!(!s.frames_used.contains(&6), "{:?}", s.frames_used);
    assert_eq!(s.frames_used.len(), cap.frame_count() - 1);
    let w = s
        .warnings
        .iter()
        .find(|w| w.code == WarningCode::FrameUnreadable)
        .expect("a frame_unreadable warning");
    assert!(
        w.message.contains("frame 6") && w.message.contains("cut short"),
        "{}",
        w.message
    );
}
