//! Real clutter: regression tests for the failure kinds of touching neighbours, from a real
//! cluttered RealSense frame (../shared/fixtures/rgbd_frames/uoc_tabletop, frame 3: a soup can
//! standing on a tin of meat, a mustard bottle, an orange and black drill lying on its side,
//! bowls, a mug, a bottle), and the synthetic clutter scene with its truth masks.

use std::path::{Path, PathBuf};

use physquant::capture::{Capture, CaptureOptions};
use physquant::contracts::stages::TargetFrom;
use physquant::contracts::{TargetHint, WarningCode, Warnings};
use physquant::pipeline::{self, Replay, ReplaySettings};

/// Frame `n` of the tabletop folder as a one-frame capture in `dir`.
fn tabletop(dir: &Path, n: usize) -> PathBuf {
    let src = crate::common::fixtures().join("rgbd_frames/uoc_tabletop");
    // camera_params.json of the folder; depth in millimetres.
    let k = [612.937, 613.173, 322.549, 248.158];
    one_pair(
        &src.join(format!("{n:06}-color.png")),
        &src.join(format!("{n:06}-depth.png")),
        k,
        None,
        &dir.join(format!("tabletop_{n}.mcap")),
    )
}

/// The TUM RGB-D benchmark's Kinect frame (an office desk: bottles before a partition, a blue
/// mug, a toy plane) as a one-frame capture in `dir`: the TUM default intrinsics, depth in
/// 1/5000 m.
fn tum_desk(dir: &Path) -> PathBuf {
    let src = crate::common::fixtures().join("rgbd_frames/tum_single");
    one_pair(
        &src.join("TUM_color.png"),
        &src.join("TUM_depth.png"),
        [525.0, 525.0, 319.5, 239.5],
        Some(5000.0),
        &dir.join("tum_desk.mcap"),
    )
}

/// A colour and depth pair as a one-frame capture `out`, with intrinsics `[fx, fy, cx, cy]`.
fn one_pair(
    color: &Path,
    depth: &Path,
    [fx, fy, cx, cy]: [f64; 4],
    depth_scale: Option<f64>,
    out: &Path,
) -> PathBuf {
    assert!(color.exists(), "missing fixture {}", color.display());
    let opts = physquant::import::frames::FramesOptions {
        color: Some(color.to_owned()),
        depth: Some(depth.to_owned()),
        fx: Some(fx),
        fy: Some(fy),
        cx: Some(cx),
        cy: Some(cy),
        depth_scale,
        fps: 30.0,
        ..Default::default()
    };
    physquant::import::frames::import(None, out, &opts, &mut Warnings::new(), &mut |_, _| {})
        .unwrap();
    out.to_owned()
}

fn replay(path: &Path, label: &str, roi: [f64; 4]) -> Replay {
    let cap = Capture::open(path, &CaptureOptions::default()).unwrap();
    let settings = ReplaySettings {
        object: Some(label.to_owned()),
        hint: TargetHint {
            roi: Some(roi),
            point: None,
        },
        ..ReplaySettings::default()
    };
    pipeline::run(&cap, &settings, None, &mut []).unwrap()
}

/// Scene `seed` of the synthetic clutter suite, written to `dir`: its path, its truth and
/// the first frame's truth id image.
fn synthetic_scene(
    dir: &Path,
    seed: u64,
) -> (
    PathBuf,
    physquant::synth::clutter::SceneTruth,
    image::GrayImage,
) {
    use physquant::synth::clutter::{self, ClutterSpec};
    let path = dir.join("scene.mcap");
    let spec = ClutterSpec {
        seed,
        ..ClutterSpec::default()
    };
    let truth = clutter::write_clutter(&spec, &path, &mut |_, _| {}).unwrap();
    let (_, ids) = clutter::read_truth(&path, 0).unwrap();
    (path, truth, ids)
}

/// Whether the replay warned with `code`.
fn warned(r: &Replay, code: WarningCode) -> bool {
    r.summary.warnings.iter().any(|w| w.code == code)
}

/// Asserts that the replay's depth was found to pass through the object, which was then
/// measured from its silhouette on the plane.
fn assert_from_silhouette(r: &Replay) {
    assert!(
        warned(r, WarningCode::DepthThroughObject),
        "{:?}",
        r.summary.warnings
    );
    assert_eq!(
        r.fused.as_ref().expect("a shape").method,
        physquant::contracts::FuseMethod::SilhouetteOnPlane
    );
}

fn sorted_size(r: &Replay) -> [f64; 3] {
    let s = r.summary.size_m.expect("a size");
    let mut v = [s.length, s.width, s.height];
    v.sort_by(|a, b| b.total_cmp(a));
    v
}

/// The IoU of a mask with object `id` of a truth id image, and how many of the mask's
/// pixels lie on object `other`.
fn against_truth(
    m: &physquant::geometry::Mask,
    ids: &image::GrayImage,
    id: u8,
    other: u8,
) -> (f64, usize) {
    let (mut inter, mut union, mut on_other) = (0usize, 0usize, 0usize);
    for (i, t) in ids.as_raw().iter().enumerate() {
        let (a, b) = (m.data[i], *t == id);
        inter += (a && b) as usize;
        union += (a || b) as usize;
        on_other += (a && *t == other) as usize;
    }
    (inter as f64 / union.max(1) as f64, on_other)
}

#[test]
fn a_can_standing_on_a_can_is_cut_at_the_contact_and_measured_from_it() {
    let tmp = crate::common::TempDir::new("clutter-stack");
    let cap = tabletop(tmp.path(), 3);
    // The soup can standing on the tin of meat: before, cut together with the tin below and
    // measured from the table, 18.6 cm tall; a condensed soup can is 10.2 cm.
    let roi = [105.0, 130.0, 190.0, 235.0];
    let r = replay(&cap, "soup can", roi);
    let d = r.frames[0].detection.as_ref().unwrap();
    let sep = d.separation.as_ref().expect("the cut's separation");
    assert!(sep.neighbour_patches >= 1, "{sep:?}");
    let rests = sep.rests_on_m.expect("it stands on the tin");
    assert!((0.04..0.10).contains(&rests), "{rests}");
    // The mask stays above the tin: nothing of it below the box's bottom (plus the margin).
    let m = d.mask_color.full();
    let lowest = (0..m.height)
        .rev()
        .find(|&y| (0..m.width).any(|x| m.get(x, y)));
    assert!(lowest.unwrap() <= 241, "{lowest:?}");
    let size = sorted_size(&r);
    assert!((0.09..0.125).contains(&size[0]), "{size:?}");
    let p = r.summary.primitive.as_ref().unwrap();
    assert!(p.base_height_m > 0.04, "{p:?}");
    assert!(r
        .summary
        .separation
        .as_deref()
        .unwrap()
        .contains("stands on another object"));
    assert_eq!(r.summary.detections[0].box_from, TargetFrom::UserRoi);
}

#[test]
fn a_two_coloured_drill_keeps_both_colours_and_its_length() {
    let tmp = crate::common::TempDir::new("clutter-drill");
    let cap = tabletop(tmp.path(), 3);
    // Before: only the orange part was kept, 9.1 cm long.
    let r = replay(&cap, "power drill", [335.0, 99.0, 440.0, 200.0]);
    let m = r.frames[0].detection.as_ref().unwrap().mask_color.full();
    // A black pixel of the grip and an orange one of the body.
    for (x, y) in [(365, 140), (390, 180)] {
        assert!(m.get(x, y), "({x}, {y}) is the drill but not in its mask");
    }
    let size = sorted_size(&r);
    assert!(size[0] >= 0.15, "{size:?}");
    // A drill is now a label the table knows.
    assert!(
        !warned(&r, WarningCode::UnknownObjectLabel),
        "{:?}",
        r.summary.warnings
    );
}

#[test]
fn a_drill_whose_chuck_touches_a_mug_keeps_its_grip_and_battery() {
    // Frame 2's drill lies on its side with its black chuck against the blue mug's handle:
    // the barrel's surface patch runs on into the mug, out of the box, so it counted as a
    // neighbour, and the black grip, nearer its colour than the orange battery's, was
    // refused as that neighbour's part. When the barrel then joined the target, the refusal
    // stood: the mask was the barrel alone (336-434 x 102-143), the drill "stood on another
    // object" 3.8 cm up, 16.1 x 7.6 x 5.9 cm and 0.23 kg.
    let tmp = crate::common::TempDir::new("clutter-drill-mug");
    let cap = tabletop(tmp.path(), 2);
    let r = replay(&cap, "power drill", [330.0, 95.0, 430.0, 198.0]);
    let det = r.frames[0].detection.as_ref().expect("a detection");
    let m = det.mask_color.full();
    // The grip and the battery (color image, looked at).
    for (x, y) in [(373, 144), (397, 177)] {
        assert!(m.get(x, y), "({x}, {y}) is the drill but not in its mask");
    }
    let sep = det.separation.as_ref().expect("a cut");
    assert_eq!(sep.rests_on_m, None, "{sep:?}");
    // Measured: 17.6 x 10.8 x 9.5 cm.
    let size = sorted_size(&r);
    assert!(size[0] > 0.16 && size[1] > 0.09, "{size:?}");
}

#[test]
fn the_tin_under_the_can_is_never_fitted_thinner_than_what_is_seen() {
    let tmp = crate::common::TempDir::new("clutter-thin");
    let cap = tabletop(tmp.path(), 3);
    // The tin of meat below the soup can. Its upright elliptic fit had an 8 mm axis and was
    // used; then it was refused as thinner than what is seen. Since the cut splits a patch at
    // the bridge to a neighbour, the tin's mask no longer gives that fit at all (the rule
    // itself is pinned by primitive::tests::a_fit_thinner_than_the_visible_points_is_refused_
    // and_one_as_wide_is_not); what holds on the real frame is that every refusal says why and
    // the shape used is as large as what is seen.
    let r = replay(&cap, "potted meat can", [105.0, 215.0, 200.0, 298.0]);
    let p = r.summary.primitive.as_ref().unwrap();
    assert!(
        p.refused.iter().all(|f| !f.reason.is_empty()),
        "{:?}",
        p.refused
    );
    // What is used is at least as large as what is seen, along every axis.
    let h = p.hidden.as_ref().unwrap();
    assert!(h.chosen_m >= h.seen_m - 1e-9, "{h:?}");
    assert!(p.extents_m.iter().all(|e| *e >= 0.03), "{p:?}");
    let v = r.summary.volume_m3.unwrap();
    assert!(v > 2.5e-4, "{v}");
}

#[test]
fn a_box_the_cut_finds_nothing_in_is_bounded_by_the_box() {
    let tmp = crate::common::TempDir::new("clutter-fallback");
    let cap = tabletop(tmp.path(), 3);
    // A box over bare table: nothing stands there; the fallback must not take the whole
    // frustum (before: the table far behind and the floor made 86 cm objects).
    let roi = [20.0, 330.0, 140.0, 420.0];
    let r = replay(&cap, "plastic bowl", roi);
    let codes: Vec<WarningCode> = r.summary.warnings.iter().map(|w| w.code).collect();
    assert!(
        codes.contains(&WarningCode::RoiFallback) || codes.contains(&WarningCode::CutImplausible),
        "{codes:?}"
    );
    if let Some(size) = r.summary.size_m {
        let c = Capture::open(&cap, &CaptureOptions::default()).unwrap();
        let f = physquant::pipeline::FrameSource::load(&c, 0).unwrap();
        let d = r.frames[0].detection.as_ref().unwrap();
        let view = physquant::pipeline::detect::DepthView::of(&f);
        let ff = physquant::pipeline::fuse::FuseFrame {
            frame: 0,
            view,
            mask: &d.mask,
            plane: d.plane,
            world_from_camera: None,
            through_object: false,
            prompt_box: Some(roi),
            rests_on: None,
            user_prompt: true,
        };
        let bound = physquant::pipeline::fuse::prompt_bound(&ff).unwrap();
        for e in [size.length, size.width, size.height] {
            assert!(e <= bound + 1e-9, "{e} > {bound}");
        }
        assert!(bound < 0.4, "{bound}");
    }
}

#[test]
fn in_the_synthetic_clutter_scene_each_target_is_itself() {
    let tmp = crate::common::TempDir::new("clutter-synth");
    // Scene 2. `cargo bench --bench clutter` measures all five; in scenes 1 and 4 the bowl
    // touching the face-on box lends it a piece of its rim (a known limit, in the bench's
    // table).
    let (path, truth, ids) = synthetic_scene(tmp.path(), 2);
    let mut failures = Vec::new();
    for o in &truth.objects {
        let Some(roi) = o.roi else { continue };
        if o.cut_by_edge {
            continue;
        }
        let r = replay(&path, &o.object, roi);
        let m = r.frames[0].detection.as_ref().unwrap().mask_color.full();
        let (iou, _) = against_truth(&m, &ids, o.id, o.id);
        let size = sorted_size(&r);
        let worst = size
            .iter()
            .zip(&o.extents_m)
            .map(|(g, t)| (g / t - 1.0).abs())
            .fold(0.0, f64::max);
        // Measured: IoU 0.84–1.00 and every extent within 13% on this scene; the bounds
        // leave a few points of room for the renderer's noise.
        if iou < 0.8 || worst > 0.16 {
            failures.push(format!(
                "{} ({}): IoU {iou:.3}, size {size:?} against {:?}",
                o.name, o.relation, o.extents_m
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn a_bowl_keeps_its_inside_floor_around_the_ball_it_holds() {
    // Scene 1 of the clutter suite: a plastic bowl holding a tennis ball. The bowl's inside
    // floor lies within millimetres of the table, so the support term took it for the table
    // and the mask kept only the wall and the rim (IoU 0.83). The floor is enclosed by the
    // bowl and its inner wall runs on into it without a step in depth: it is the bowl's.
    // The ball stays out.
    let tmp = crate::common::TempDir::new("clutter-bowl");
    let (path, truth, ids) = synthetic_scene(tmp.path(), 1);
    let ball = truth.objects.iter().find(|o| o.name == "ball").unwrap().id;
    let ball_px = ids.as_raw().iter().filter(|t| **t == ball).count();
    let iou_of = |name: &str| {
        let o = truth.objects.iter().find(|o| o.name == name).unwrap();
        let r = replay(&path, &o.object, o.roi.unwrap());
        let m = r.frames[0].detection.as_ref().unwrap().mask_color.full();
        against_truth(&m, &ids, o.id, ball)
    };
    let (iou, on_ball) = iou_of("bowl");
    assert!(iou > 0.95, "bowl IoU {iou:.3}");
    // Where the ball touches the bowl's floor its lowest pixels are at the floor's height.
    assert!(
        on_ball * 50 < ball_px,
        "the bowl's mask takes {on_ball} of the ball's {ball_px} pixels"
    );
    let (iou, _) = iou_of("ball");
    assert!(iou > 0.95, "ball IoU {iou:.3}");
}

#[test]
fn touching_cans_of_one_colour_are_cut_apart_at_the_valley_between_them() {
    // Scene 3 of the clutter suite: two red soup cans side by side, the right one in front.
    // The concave crease band between them stopped short of their lids, so the two were one
    // surface patch joined by a bridge of a few cells, and the band itself (a strip of the
    // left can) was left for colour to decide: the same red, so the right can's mask took
    // it (IoU 0.825, 9% of the mask on the left can). The patch is now split at the bridge
    // (the box is a hard bound and the left can reaches out of it), and each cell of the
    // band goes to the side its surface rises toward.
    let tmp = crate::common::TempDir::new("clutter-cans");
    let (path, truth, ids) = synthetic_scene(tmp.path(), 3);
    let left = truth.objects.iter().find(|o| o.name == "can_left").unwrap();
    let right = truth
        .objects
        .iter()
        .find(|o| o.name == "can_right")
        .unwrap();
    let r = replay(&path, &right.object, right.roi.unwrap());
    let m = r.frames[0].detection.as_ref().unwrap().mask_color.full();
    let (iou, on_left) = against_truth(&m, &ids, right.id, left.id);
    let px = m.data.iter().filter(|b| **b).count();
    // Measured: IoU 0.935 with none of the mask on the left can (before: 747 of 5975 pixels).
    assert!(iou > 0.9, "right can IoU {iou:.3}");
    assert!(
        on_left * 100 < 3 * px,
        "{on_left} of the mask's {px} pixels lie on the left can"
    );
}

#[test]
fn on_the_shelf_the_pack_the_depth_sees_through_is_fused_within_its_box() {
    // The real shelf capture: a pack of chenille stems (36.7 x 10.8 x 4.5 cm, the model's
    // box) lying on the shiny bin floor, its plastic seen through by the depth. It gave no
    // volume ("carving removed every voxel": the first view's mask was a sliver of the book
    // beside it, and the boxes carried from it missed the pack). Measured now: 14.9 x 8.9 x
    // 4.1 cm. The length is short: the pack's far end lies behind the red book in the views
    // from the side and behind its own front in the view from the front. The width and
    // height are seen.
    let path = crate::common::fixtures().join("real_dev/apc_shelf.mcap");
    let r = replay(&path, "chenille stems", [320.0, 370.0, 516.0, 480.0]);
    let codes: Vec<WarningCode> = r.summary.warnings.iter().map(|w| w.code).collect();
    assert!(!codes.contains(&WarningCode::FusionFailed), "{codes:?}");
    let sep = r.frames[0]
        .detection
        .as_ref()
        .unwrap()
        .separation
        .as_ref()
        .unwrap();
    assert!(
        sep.describe().starts_with("colour alone"),
        "{}",
        sep.describe()
    );
    // What the sensor sees through does not change with the view: every view the prompt is
    // carried to is cut by colour alone too. Frame 2 looks at the pack's front end, with the red
    // book standing in the box: its depth-led cut kept 23 x 15 px of the 173 x 77 px
    // box; by colour it keeps the pack's face, 158 px wide (looked at).
    for f in &r.frames {
        let d = f.detection.as_ref().expect("a detection in every view");
        let sep = d.separation.as_ref().expect("a cut in every view");
        assert!(
            sep.by_colour_alone(),
            "frame {}: {}",
            f.index,
            sep.describe()
        );
    }
    let d2 = r.frames[2].detection.as_ref().unwrap();
    let (b, p) = (d2.bbox_px, d2.prompt_box_px.expect("a carried box"));
    assert!(b[2] - b[0] > 0.7 * (p[2] - p[0]), "{b:?} in {p:?}");
    let s = r.summary.size_m.expect("a size");
    let mut e = [s.length, s.width, s.height];
    e.sort_by(|a, b| b.total_cmp(a));
    assert!(e[0] > 0.12 && e[0] < 0.367 * 1.1, "{e:?}");
    assert!((e[1] / 0.108 - 1.0).abs() < 0.2, "{e:?}");
    assert!((e[2] / 0.045 - 1.0).abs() < 0.2, "{e:?}");
}

#[test]
fn a_box_cut_by_the_image_edge_keeps_its_face_in_shadow() {
    // Scene 3 of the clutter suite: a cardboard box cut off by the image's left edge. Its
    // front face, in shadow, is the table's colour; it is one surface patch with the box's
    // top, but the patch's preference (1.5 nats) was less than what colour said, so the
    // mask kept the lit faces alone (IoU 0.709). The target's patches now weigh as much as
    // another object's patch does against it (4 nats either way).
    let tmp = crate::common::TempDir::new("clutter-edge");
    let (path, truth, ids) = synthetic_scene(tmp.path(), 3);
    let o = truth.objects.iter().find(|o| o.name == "edge_box").unwrap();
    let r = replay(&path, &o.object, o.roi.unwrap());
    let m = r.frames[0].detection.as_ref().unwrap().mask_color.full();
    let (iou, _) = against_truth(&m, &ids, o.id, o.id);
    // Measured: 0.891.
    assert!(iou > 0.85, "edge box IoU {iou:.3}");
}

#[test]
fn a_box_seen_over_its_top_is_as_deep_as_the_top_reaches() {
    // The real sugar box of the development set (YCB 004: 17.6 x 9.2 x 4.5 cm in its
    // reference), standing, seen from above a corner. Its hidden extent was the free-space
    // bound, 11.6 cm (a step of the bound's 5% search more or less with a pixel of the
    // mask: 12.2 cm). Where the top is seen, the silhouette's far boundary is the top's far
    // edge: the rays of the mask's boundary pixels, met with the plane of the top, reach
    // 8.6 cm.
    let path = crate::common::fixtures().join("real_dev/sugar.mcap");
    let r = replay(&path, "sugar box", [338.0, 88.0, 459.0, 330.0]);
    let p = r.summary.primitive.as_ref().expect("a primitive");
    let hidden = p.hidden.as_ref().expect("the hidden extent's record");
    assert_eq!(
        hidden.from,
        physquant::contracts::stages::HiddenFrom::Silhouette,
        "{hidden:?}"
    );
    assert!(
        (hidden.chosen_m / 0.092 - 1.0).abs() < 0.12,
        "hidden extent {:.3} m for 0.092",
        hidden.chosen_m
    );
    // The bound stays a bound: at least the chosen extent.
    assert!(
        hidden.bound_m.is_none_or(|b| b >= hidden.chosen_m),
        "{hidden:?}"
    );
    let e = sorted_size(&r);
    assert!((e[0] / 0.176 - 1.0).abs() < 0.05, "{e:?}");
}

#[test]
fn a_tin_of_luncheon_meat_is_a_box_and_not_a_can() {
    // Frame 0 of the real tabletop folder: a tin of potted meat (YCB 010, 10.0 x 8.4 x
    // 5.2 cm), lying among cans. "Can" read as round: it was fitted as an upright cylinder
    // as deep as it is wide, 9.0 x 8.4 x 7.3 cm. Luncheon meat comes in rectangular tins:
    // the label now names a box, and the box's top gives its depth.
    let tmp = crate::common::TempDir::new("clutter-meat");
    let cap = tabletop(tmp.path(), 0);
    let r = replay(&cap, "potted meat can", [25.0, 262.0, 120.0, 352.0]);
    let p = r.summary.primitive.as_ref().expect("a primitive");
    assert_eq!(p.kind, physquant::contracts::PrimitiveKind::Box, "{p:?}");
    let e = sorted_size(&r);
    for (got, want) in e.iter().zip([0.100, 0.084, 0.052]) {
        // Measured: 9.7 x 8.4 x 5.1 cm.
        assert!((got / want - 1.0).abs() < 0.12, "{e:?}");
    }
}

#[test]
fn an_oval_bottle_is_bounded_by_its_rounded_back_not_a_boxs_corners() {
    // Frame 0 of the real tabletop folder: a mustard bottle (YCB 006, 19.0 x 9.6 x 5.8 cm,
    // oval) seen over a corner of its broad face. Fitted as a free hull, its hidden depth
    // was bounded where the hull's back corners entered the free space beside the bottle:
    // 3.8 cm. A bottle is round about the vertical, so its back is probed with the ellipse
    // inside the footprint, and it is an upright (elliptic) cylinder.
    let tmp = crate::common::TempDir::new("clutter-mustard");
    let cap = tabletop(tmp.path(), 0);
    let r = replay(&cap, "mustard bottle", [253.0, 43.0, 315.0, 157.0]);
    let p = r.summary.primitive.as_ref().expect("a primitive");
    assert_eq!(
        p.kind,
        physquant::contracts::PrimitiveKind::UprightCylinder,
        "{p:?}"
    );
    let e = sorted_size(&r);
    // Measured: 18.6 x 8.9 x 5.1 cm.
    assert!((e[0] / 0.190 - 1.0).abs() < 0.05, "{e:?}");
    assert!((e[2] / 0.058 - 1.0).abs() < 0.15, "{e:?}");
}

#[test]
fn a_bottles_neck_and_cap_do_not_fill_its_cylinder() {
    // The real mustard bottle of the development set (YCB 006, 0.603 kg), standing alone:
    // fitted as an upright cylinder 18.9 cm high, as wide as its body up to the cap's top,
    // it held 770 mL and weighed 0.76 kg (1.26x). Above its shoulder the view's points span
    // ever less of the body's width; each slice there holds its width squared.
    let path = crate::common::fixtures().join("real_dev/mustard.mcap");
    let r = replay(&path, "mustard bottle", [351.0, 87.0, 486.0, 342.0]);
    let p = r.summary.primitive.as_ref().expect("a primitive");
    assert_eq!(
        p.kind,
        physquant::contracts::PrimitiveKind::UprightCylinder,
        "{p:?}"
    );
    let [a, b, h] = p.extents_m;
    let cylinder = std::f64::consts::FRAC_PI_4 * a * b * h;
    let v = r.summary.volume_m3.expect("a volume");
    // Measured: 639 mL of the cylinder's 770, and the primitive's record says so.
    assert!(v < 0.9 * cylinder, "{v} of {cylinder}");
    assert!(v > 0.7 * cylinder, "{v} of {cylinder}");
    let share = p.profile_fill.expect("an upright cylinder's top fill");
    assert!(
        (share - v / cylinder).abs() < 1e-9,
        "{share} vs {}",
        v / cylinder
    );
    let m = r.summary.mass_kg.expect("a mass");
    // Measured: 0.632 kg.
    assert!((m / 0.603 - 1.0).abs() < 0.15, "{m}");
}

#[test]
fn posed_views_on_one_side_complete_the_back_with_the_primitive_not_the_grid() {
    // Ten posed frames of synthetic scenes 1 and 3 along a 29° arc (a robot's wrist camera
    // moving past the table): every view faces the objects' fronts, so no silhouette bounds
    // their backs and the carved hull ran back to its grid: the can standing on the tin
    // measured 15.3 x 7.5 x 6.8 cm and 2.9x its mass. The prompt view's primitive, fitted to
    // what all views see inside the hull, completes the back. In scene 3 the tin's top, a
    // small level plane that the can's prompt box touches more than the table, must stay a
    // contact and not become the support (it did: 6.5 x 6.1 x 5.2 cm, mask IoU 0.54).
    use physquant::synth::clutter::{self, ClutterSpec};
    for seed in [1, 3] {
        let tmp = crate::common::TempDir::new("clutter-posed");
        let path = tmp.path().join("posed.mcap");
        let spec = ClutterSpec {
            seed,
            frames: 10,
            ..ClutterSpec::default()
        };
        let truth = clutter::write_clutter(&spec, &path, &mut |_, _| {}).unwrap();
        let can = truth
            .objects
            .iter()
            .find(|o| o.name == "stacked_can")
            .expect("the stacked can");
        let r = replay(&path, &can.object, can.roi.expect("a prompt box"));
        assert_eq!(r.summary.frames_used.len(), 10);
        let e = sorted_size(&r);
        for (got, want) in e.iter().zip(can.extents_m) {
            // Measured: 10.0 x 6.6 x 6.5 cm (scene 1), 10.0 x 6.5 x 6.3 (scene 3) for
            // 10.1 x 6.6 x 6.6.
            assert!((got / want - 1.0).abs() < 0.08, "scene {seed}: {e:?}");
        }
        assert!(r.summary.primitive.is_some(), "{:?}", r.summary.primitive);
        let m = r.summary.mass_kg.expect("a mass");
        assert!(
            (m / can.mass_kg - 1.0).abs() < 0.25,
            "scene {seed}: {m} kg for {}",
            can.mass_kg
        );
    }
}

#[test]
fn a_white_bowls_floor_near_the_table_is_not_depth_through_it() {
    // Frame 3 of the real tabletop folder: a shallow white bowl seen from above. Its floor
    // lies within a centimetre of the table and fills 56% of the mask, so the depth was read
    // as passing through the object ("transparent or reflective?"), and the scale tool fell
    // back to the plane. Its rim stands above the table: it is an open vessel.
    let tmp = crate::common::TempDir::new("clutter-bowl");
    let cap = tabletop(tmp.path(), 3);
    let r = replay(&cap, "bowl", [398.0, 210.0, 531.0, 315.0]);
    let codes: Vec<WarningCode> = r.summary.warnings.iter().map(|w| w.code).collect();
    assert!(
        !codes.contains(&WarningCode::DepthThroughObject),
        "{codes:?}"
    );
    let e = sorted_size(&r);
    // Measured: 13.5 x 13.5 x 4.5 cm.
    assert!(
        e[0] > 0.12 && e[0] < 0.16 && e[2] > 0.035 && e[2] < 0.06,
        "{e:?}"
    );
}

#[test]
fn an_object_on_a_low_table_rests_on_the_table_not_the_floor_beneath() {
    // Frame 5 of the real tabletop folder: food containers and a bag of coffee on a coffee
    // table over a carpet. The table's top and the carpet are parallel planes, both under the
    // prompt's middle; the carpet, the larger, was the support, so the containers measured
    // from the floor: 58 cm tall, held to their prompt boxes. The prompt box sees the table
    // around the object's foot and next to nothing of the floor.
    let tmp = crate::common::TempDir::new("clutter-low-table");
    let cap = tabletop(tmp.path(), 5);
    for (label, roi) in [
        ("food container", [341.0, 140.0, 550.0, 266.0]),
        ("bag of coffee", [71.0, 54.0, 199.0, 129.0]),
    ] {
        let r = replay(&cap, label, roi);
        let s = r.summary.size_m.expect("a size");
        // Measured: 8.1 and 7.2 cm tall.
        assert!(s.height > 0.05 && s.height < 0.12, "{label}: {s:?}");
        let codes: Vec<WarningCode> = r.summary.warnings.iter().map(|w| w.code).collect();
        assert!(
            !codes.contains(&WarningCode::SizeBounded),
            "{label}: {codes:?}"
        );
    }
}

#[test]
fn a_neighbour_the_box_margin_clips_is_not_taken_for_a_flat_target() {
    // Frame 6 of the real tabletop folder: a black and white marker lying on the table, 2 cm
    // high at 0.95 m, beside a bag of coffee and the foot of a wipes canister. Its depth
    // stands nowhere above the plane's noise and the colour cut found nothing, so the
    // standing component nearest the box was taken instead: the canister's foot and the
    // bag's edge, clipped to the box's margin (mask box [118, 179, 167, 210], outside the
    // prompt's top left corner), with no warning. A component that does not reach the box's
    // middle is not the target: the box is the bounded fallback, and it says so.
    let tmp = crate::common::TempDir::new("clutter-marker");
    let cap = tabletop(tmp.path(), 6);
    let roi = [125.0, 185.0, 198.0, 246.0];
    let r = replay(&cap, "marker", roi);
    let codes: Vec<WarningCode> = r.summary.warnings.iter().map(|w| w.code).collect();
    assert!(
        codes.contains(&WarningCode::RoiFallback) || codes.contains(&WarningCode::CutImplausible),
        "{codes:?}"
    );
    let det = r.frames[0].detection.as_ref().expect("a detection");
    let b = det.bbox_px;
    assert!(
        b[0] >= roi[0] - 4.0
            && b[1] >= roi[1] - 4.0
            && b[2] <= roi[2] + 4.0
            && b[3] <= roi[3] + 4.0,
        "{b:?}"
    );
}

#[test]
fn a_clear_cup_is_measured_from_its_silhouette_not_the_table_behind_it() {
    // Frame 6 of the real tabletop folder: a translucent pink plastic cup, its depth a smear
    // between its front wall, its inside and the table behind: its top rows read 3.9 cm
    // above the table where its silhouette says 6.4 cm. Fitted to those points it was
    // 12.3 x 6.9 x 6.8 cm (11.4 x 6.8 x 4.1 while the support plane was a slice through the
    // objects' tops). Frames 4 and 8 see the same cup's surface: 8.6 x 7.1 x 7.1 and
    // 8.3 x 7.1 x 7.0 cm. A round thing standing on the plane is measured from its
    // silhouette: its foot on the plane, its width there, as deep as wide, its height where
    // the silhouette's top rays reach its far side.
    let tmp = crate::common::TempDir::new("clutter-clear-cup");
    let cap = tabletop(tmp.path(), 6);
    let r = replay(&cap, "plastic cup", [338.0, 138.0, 396.0, 212.0]);
    assert_from_silhouette(&r);
    let e = sorted_size(&r);
    // Measured: 7.5 x 7.4 x 6.4 cm.
    for (got, want) in e.iter().zip([0.084, 0.071, 0.071]) {
        assert!((got / want - 1.0).abs() < 0.2, "{e:?}");
    }
}

#[test]
fn among_small_objects_the_support_is_the_table_not_a_slice_through_their_tops() {
    // Frame 6: a toy brick between a plastic cup, a food container's lid and a mug. Around its
    // box the table shows only in fragments, and the plane chosen there was cut at a slant
    // through the cup's rim, the lid and the inside of the mug, with the table seen 4-9 cm
    // through it: 99% of the brick's depth lay "on or behind" it (depth_through_object).
    let tmp = crate::common::TempDir::new("clutter-slice-plane");
    let cap = tabletop(tmp.path(), 6);
    let r = replay(&cap, "toy brick", [396.0, 150.0, 443.0, 245.0]);
    let codes: Vec<WarningCode> = r.summary.warnings.iter().map(|w| w.code).collect();
    assert!(
        !codes.contains(&WarningCode::DepthThroughObject),
        "{codes:?}"
    );
    let plane = r.frames[0].detection.as_ref().unwrap().plane;
    // Bare table in the frame's foreground, read straight from the depth image (registered
    // to the colour image, millimetres) with the folder's intrinsics.
    let depth =
        image::open(crate::common::fixtures().join("rgbd_frames/uoc_tabletop/000006-depth.png"))
            .unwrap()
            .into_luma16();
    for (u, v) in [(200u32, 300u32), (260, 325), (350, 400), (440, 425)] {
        let z = depth.get_pixel(u, v).0[0] as f64 / 1000.0;
        assert!(z > 0.0, "no depth at ({u}, {v})");
        let p = nalgebra::Vector3::new(
            (u as f64 - 322.549) / 612.937 * z,
            (v as f64 - 248.158) / 613.173 * z,
            z,
        );
        let h = plane.distance(&p);
        // Before: 7.4 to 9.6 cm below the plane.
        assert!(
            h.abs() < 0.015,
            "table at ({u}, {v}) is {h:.3} m off the plane"
        );
    }
}

#[test]
fn a_translucent_cup_whose_depth_falls_short_of_its_rim_is_measured_from_its_silhouette() {
    // Frame 6's second pink cup, in the foreground: its depth is a smear short of its top
    // (its top rows read under half the height its silhouette gives), and few of its points
    // lie on or behind the plane, so nothing flagged it: fitted to the smear it was
    // 10.4 x 7.2 x 7.0 cm. The same cup seen on its surface in frames 4 and 8: 8.3-8.6 x 7.1.
    let tmp = crate::common::TempDir::new("clutter-short-cup");
    let cap = tabletop(tmp.path(), 6);
    let r = replay(&cap, "plastic cup", [487.0, 330.0, 572.0, 428.0]);
    assert_from_silhouette(&r);
    let e = sorted_size(&r);
    // Measured: 8.6 x 7.7 x 6.2 cm.
    assert!(e[0] < 0.095 && e[0] > 0.07, "{e:?}");
}

#[test]
fn a_neighbours_handle_in_front_of_the_target_is_the_neighbours() {
    // Frame 8's orange mug, prompted: the sage-green mug beside it holds its handle out in
    // front of the orange mug's, inside the box, as a surface patch of its own that touches
    // the orange mug; taken as the target's, it made the mug 19.2 x 10.5 x 9.8 cm (its
    // points spanning 18 cm along the line of sight). The handle has the colour of the
    // neighbour it meets, not of the target.
    let tmp = crate::common::TempDir::new("clutter-handle");
    let cap = tabletop(tmp.path(), 8);
    let r = replay(&cap, "mug", [336.0, 186.0, 428.0, 272.0]);
    let det = r.frames[0].detection.as_ref().expect("a detection");
    let mask = det.mask_color.full();
    // The sage handle's pixels (color image, looked at).
    let (mut on, mut all) = (0, 0);
    for y in 240..256 {
        for x in 340..356 {
            all += 1;
            on += usize::from(mask.get(x, y));
        }
    }
    assert!(on * 5 < all, "{on} of {all} handle pixels in the mask");
    let e = sorted_size(&r);
    // Measured: 11.3 x 10.2 x 9.9 cm (a mug with its handle).
    assert!(e[0] < 0.13, "{e:?}");
}

#[test]
fn a_clear_bottle_whose_depth_runs_on_to_the_wall_behind_is_measured_from_its_silhouette() {
    // The TUM desk's clear water bottle on the table, before the partition: the Kinect reads
    // its label at 2.56-2.60 m and, through the clear part above, the partition behind at
    // 2.64-2.79 m. Fitted to those points it was 25.1 x 23.5 x 7.2 cm, 2.95 L (2.7 kg), 24 cm
    // along the line of sight in a prompt 21 px (10 cm at that range) wide. Its silhouette
    // on the plane: 25.1 x 9.2 x 9.2 cm, a 1.5 L bottle's.
    let tmp = crate::common::TempDir::new("clutter-clear-bottle");
    let cap = tum_desk(tmp.path());
    let r = replay(&cap, "water bottle", [335.0, 117.0, 356.0, 190.0]);
    assert_from_silhouette(&r);
    let e = sorted_size(&r);
    assert!(e[0] > 0.2 && e[0] < 0.32 && e[1] < 0.12, "{e:?}");
    // An opaque mug on the same desk, and a mug seen from above with its handle toward the
    // camera (real tabletop frame 8: its handle and inner wall spread 9.5 cm along the line of
    // sight for its 7.8 cm width), keep their surfaces.
    let mug = replay(&cap, "blue mug", [530.0, 198.0, 556.0, 228.0]);
    let cap8 = tabletop(tmp.path(), 8);
    let handle = replay(&cap8, "mug", [308.0, 206.0, 366.0, 295.0]);
    for m in [&mug, &handle] {
        assert_ne!(
            m.fused.as_ref().expect("a shape").method,
            physquant::contracts::FuseMethod::SilhouetteOnPlane,
            "{:?}",
            m.summary.size_m
        );
    }
}

#[test]
fn a_flat_thing_within_the_planes_noise_is_as_thin_as_its_points_allow() {
    // The TUM desk's magazine at 2.3 m: its points lie within the Kinect's noise of the desk
    // (flagged as depth through the object) and its hull took the noise's top: 32.3 x 20.9 x
    // 4.9 cm, 2.2 kg (1.6-3.6) for a magazine of about 0.25 kg. Its thickness now lies
    // between a sheet's and where the noise carries its points, and the interval holds it.
    let tmp = crate::common::TempDir::new("clutter-flat-magazine");
    let cap = tum_desk(tmp.path());
    let r = replay(&cap, "magazine", [236.0, 203.0, 310.0, 247.0]);
    assert!(
        warned(&r, WarningCode::DepthThroughObject),
        "{:?}",
        r.summary.warnings
    );
    let e = sorted_size(&r);
    assert!(e[0] > 0.25 && e[1] > 0.17 && e[2] < 0.012, "{e:?}");
    let m = r.summary.mass_kg.expect("a mass");
    let [lo, hi] = r.summary.mass_interval_kg.expect("an interval");
    assert!((0.06..0.5).contains(&m), "{m}");
    assert!(lo < 0.25 && hi > 0.25, "{lo}..{hi}");
    // The primitive says how: the thickness used and the range it lies in.
    let p = r.summary.primitive.as_ref().expect("a primitive");
    let t = p.flat.expect("a flat thickness");
    assert!(t.low_m < t.thickness_m && t.thickness_m < t.high_m, "{t:?}");
    assert!((p.extents_m[2] - t.thickness_m).abs() < 1e-9, "{p:?}");
    // An opaque mug on the same desk stands out of the plane: no flat thickness.
    let mug = replay(&cap, "blue mug", [530.0, 198.0, 556.0, 228.0]);
    let p = mug.summary.primitive.as_ref().expect("a primitive");
    assert_eq!(p.flat, None, "{p:?}");
}

#[test]
fn a_cut_that_finds_a_small_part_of_its_box_says_so() {
    // The TUM desk's green bottle on the cabinet: its depth reads the partition behind it but
    // for a strip of its label, and the cut kept a 12 x 18 px blob of its 30 x 86 px prompt
    // (5.1 x 4.3 x 12.7 cm for a 1.5 L bottle) without a word.
    let tmp = crate::common::TempDir::new("clutter-small-part");
    let cap = tum_desk(tmp.path());
    let r = replay(&cap, "water bottle", [284.0, 22.0, 314.0, 108.0]);
    let w = r
        .summary
        .warnings
        .iter()
        .find(|w| w.code == WarningCode::CutImplausible)
        .expect("a cut_implausible warning");
    assert!(
        w.message.contains("only a part of the object"),
        "{}",
        w.message
    );
    // The clear bottle before it spans its box, and says nothing of the kind.
    let whole = replay(&cap, "water bottle", [335.0, 117.0, 356.0, 190.0]);
    assert!(
        !warned(&whole, WarningCode::CutImplausible),
        "{:?}",
        whole.summary.warnings
    );
}

#[test]
fn a_can_is_as_wide_as_the_rays_that_graze_its_sides() {
    // A circular thing's fit to its visible arc ran narrow, its flanks' depth thin at a
    // grazing angle: real tabletop frame 3's soup can (a 6.7 cm can) was 5.9 x 5.8 cm and
    // 0.29 kg, the development set's pepper shaker 3.8 x 3.5 cm (4.3 across). Each mask
    // row's outermost rays graze its sides, and pass its axis at its radius.
    let tmp = crate::common::TempDir::new("clutter-can-width");
    let cap = tabletop(tmp.path(), 3);
    let can = replay(&cap, "tomato soup can", [103.0, 130.0, 190.0, 232.0]);
    // Measured: 6.3 x 6.3 cm, from a fit 5.5 cm wide; the primitive says so.
    let e = sorted_size(&can);
    assert!(e[1] > 0.062 && e[2] > 0.062 && e[1] < 0.07, "{e:?}");
    let p = can.summary.primitive.as_ref().expect("a primitive");
    let w = p.widened.expect("widened to its silhouette");
    assert!(w.silhouette_m > w.fitted_m, "{w:?}");
    assert!((w.silhouette_m - p.extents_m[0]).abs() < 1e-9, "{w:?}");
    let real = crate::common::fixtures().join("real_dev");
    let pepper = replay(
        &real.join("pepper.mcap"),
        "pepper shaker",
        [403.0, 332.0, 461.0, 443.0],
    );
    // Measured: 4.0 x 4.0 cm.
    let e = sorted_size(&pepper);
    assert!(e[1] > 0.039 && e[2] > 0.039 && e[1] < 0.045, "{e:?}");
    // A mug's handle widens nothing (the narrower side's rays count): the red mug's body is
    // 9.9 cm across and it measured 10.0 before.
    let mug = replay(
        &real.join("red_mug.mcap"),
        "red mug",
        [242.0, 187.0, 411.0, 340.0],
    );
    let p = mug.summary.primitive.as_ref().expect("a primitive");
    let body = p.extents_m[0].min(p.extents_m[1]);
    assert!(body < 0.104, "{:?}", p.extents_m);
    assert_eq!(p.widened, None);
}
