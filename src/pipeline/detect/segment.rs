//! Segmentation of one frame by depth: fit the dominant support plane (RANSAC on the depth
//! points, around the ROI when there is one), keep what stands on it, and split that into
//! connected components on the depth grid (neighbours must be continuous in depth).

use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::contracts::{RgbdFrame, TargetHint};
use crate::geometry::{fit_plane_ransac, median, DepthMap, Intrinsics, Plane};

/// The depth-side view of one frame that detection needs.
#[derive(Clone, Copy)]
pub struct DepthView<'a> {
    pub depth: &'a DepthMap,
    pub depth_k: &'a Intrinsics,
    pub color_k: &'a Intrinsics,
    /// Depth camera to color camera; identity when they share an optical centre.
    pub color_from_depth: Isometry3<f64>,
    /// Up (against gravity) in the color camera's frame, from the camera's pose in a z-up
    /// world, when the capture has poses.
    pub up: Option<Vector3<f64>>,
}

impl<'a> DepthView<'a> {
    pub fn of(frame: &'a RgbdFrame) -> Self {
        Self {
            depth: &frame.depth,
            depth_k: &frame.depth_k,
            color_k: &frame.color_k,
            color_from_depth: frame.color_from_depth.unwrap_or_else(Isometry3::identity),
            up: frame
                .world_from_camera
                .map(|pose| pose.rotation.inverse() * Vector3::z()),
        }
    }

    /// The depth and color cameras share their optical centre and axes (no extrinsic, or an
    /// identity one): a color pixel and the depth pixel on its ray see the same point.
    pub fn shares_centre_and_axes(&self) -> bool {
        self.color_from_depth.translation.vector.norm() < 1e-9
            && self.color_from_depth.rotation.angle() < 1e-9
    }

    /// The 3D point (color camera frame) and color pixel of depth pixel (u, v), if it has depth.
    #[inline]
    pub fn point(&self, u: u32, v: u32) -> Option<(Vector3<f64>, (f64, f64))> {
        let z = self.depth.get(u, v);
        if z <= 0.0 {
            return None;
        }
        let p = self.color_from_depth
            * Point3::from(self.depth_k.back_project(u as f64, v as f64, z as f64));
        let px = self.color_k.project(&p.coords)?;
        Some((p.coords, px))
    }
}

impl DepthView<'_> {
    /// The 3D point of depth pixel (u, v) of an object that rests on `plane`: the depth's,
    /// unless that lies on or below the plane (no more than [`STANDING_M`] above it), where
    /// the pixel's ray meets the plane. The object is not under what it rests on: such depth
    /// passes through it (clear or shiny plastic, glass) or sees the floor mirrored in it.
    /// None where the pixel has no depth.
    pub fn point_resting_on(&self, u: u32, v: u32, plane: &Plane) -> Option<Vector3<f64>> {
        let (p, _) = self.point(u, v)?;
        if plane.distance(&p) > STANDING_M {
            return Some(p);
        }
        self.ray_on_plane(u, v, plane).or(Some(p))
    }

    /// Where the ray of depth pixel (u, v) meets `plane` (color camera frame), in front of
    /// the depth camera: the point seen there when the depth is missing or looks through the
    /// object to what is behind it.
    pub fn ray_on_plane(&self, u: u32, v: u32, plane: &Plane) -> Option<Vector3<f64>> {
        let k = self.depth_k;
        let dir = self.color_from_depth.rotation
            * Vector3::new((u as f64 - k.cx) / k.fx, (v as f64 - k.cy) / k.fy, 1.0);
        plane.intersect_ray_from(&self.color_from_depth.translation.vector, &dir)
    }
}

/// One connected thing standing on the support plane.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Component {
    pub id: u32,
    pub pixels: usize,
    /// Color-pixel bounding box of its points.
    pub bbox_px: [f64; 4],
    /// Mean 3D point (color camera frame).
    pub centroid: [f64; 3],
    /// 95th percentile height above the plane.
    pub height_m: f64,
    pub touches_border: bool,
}

/// The result of segmenting one frame.
#[derive(Debug, Clone)]
pub struct Segmentation {
    pub plane: Plane,
    pub plane_threshold_m: f64,
    /// The plane was found as a level surface with gravity from the pose.
    pub level_support: bool,
    pub plane_inliers: usize,
    pub components: Vec<Component>,
    /// Component id + 1 per depth pixel (0: none).
    pub labels: Vec<u32>,
    pub depth_width: u32,
    pub depth_height: u32,
}

/// Smallest height above the plane that counts as "standing on it".
pub fn min_height(threshold_m: f64) -> f64 {
    (2.0 * threshold_m).max(STANDING_M)
}

/// Smallest height above the plane that counts as standing on it, whatever the plane's noise.
pub const STANDING_M: f64 = 0.008;

/// Highest point above the plane that still belongs to something standing on it.
const MAX_HEIGHT_M: f64 = 0.6;

/// Fits the support plane and finds the components standing on it.
pub fn segment(view: &DepthView<'_>, hint: &TargetHint, seed: u64) -> Option<Segmentation> {
    let (plane, threshold, level) = support_plane(view, hint, seed)?;
    let mut seg = segment_on(view, plane, threshold);
    seg.level_support = level;
    Some(seg)
}

/// The components standing on a given support plane (inlier threshold `threshold`).
pub fn segment_on(view: &DepthView<'_>, plane: Plane, threshold: f64) -> Segmentation {
    let standing = standing_pixels(view, &plane, threshold);
    let (labels, components) = components(view, &plane, &standing);
    Segmentation {
        plane,
        plane_threshold_m: threshold,
        level_support: false,
        plane_inliers: standing.inliers,
        components,
        labels,
        depth_width: view.depth.width,
        depth_height: view.depth.height,
    }
}

/// One floor for every posed view. With poses the support is one plane of the world, so a
/// view that found no level support of its own (a floor seen at a grazing angle, or mirrored
/// in shiny metal, leaves too few level points, and the largest planes around the box are
/// walls or an object's top) is segmented again on the level support the other views found:
/// the one at the median world height among them. Views without a pose, and all views when
/// none found a level support, keep their own. The indices of the views given the floor.
pub fn share_the_floor(
    views: &[DepthView<'_>],
    poses: &[Option<Isometry3<f64>>],
    segs: &mut [Option<Segmentation>],
) -> Vec<usize> {
    let mut level: Vec<(f64, Plane)> = Vec::new();
    for ((view, pose), seg) in views.iter().zip(poses).zip(segs.iter()) {
        let (Some(_), Some(pose), Some(seg)) = (view.up, pose, seg) else {
            continue;
        };
        if seg.level_support {
            if let Some(world) = seg.plane.in_frame(pose, &pose.translation.vector) {
                let height = world.project(&pose.translation.vector).z;
                level.push((height, world));
            }
        }
    }
    if level.is_empty() {
        return Vec::new();
    }
    level.sort_by(|a, b| a.0.total_cmp(&b.0));
    let floor = level[level.len() / 2].1;
    let mut shared = Vec::new();
    for (i, ((view, pose), seg)) in views.iter().zip(poses).zip(segs.iter_mut()).enumerate() {
        let (Some(pose), Some(found)) = (pose, seg.as_ref()) else {
            continue;
        };
        if view.up.is_none() || found.level_support {
            continue;
        }
        if let Some(plane) = floor.in_frame(&pose.inverse(), &Vector3::zeros()) {
            *seg = Some(segment_on(view, plane, found.plane_threshold_m));
            shared.push(i);
        }
    }
    shared
}

/// The support plane and the inlier threshold used for it (1.2% of the median depth), and
/// whether it was found as a level plane with gravity.
fn support_plane(view: &DepthView<'_>, hint: &TargetHint, seed: u64) -> Option<(Plane, f64, bool)> {
    let (w, h) = (view.depth.width, view.depth.height);
    // Points for the plane fit: a subsampled grid; around the ROI when there is one.
    let step = ((w as usize * h as usize / 12_000) as f64)
        .sqrt()
        .ceil()
        .max(1.0) as u32;
    let ring = hint.roi.map(|r| {
        let (cw, ch) = ((r[2] - r[0]).abs(), (r[3] - r[1]).abs());
        [r[0] - cw, r[1] - ch, r[2] + cw, r[3] + ch]
    });
    let in_rect =
        |px: (f64, f64), r: &[f64; 4]| px.0 >= r[0] && px.0 < r[2] && px.1 >= r[1] && px.1 < r[3];
    let in_ring = |px: (f64, f64)| match (&ring, &hint.roi) {
        (Some(ring), Some(roi)) => in_rect(px, ring) && !in_rect(px, roi),
        _ => false,
    };
    let mut pts = Vec::new();
    let mut ring_pts = Vec::new();
    let mut zs = Vec::new();
    for v in (0..h).step_by(step as usize) {
        for u in (0..w).step_by(step as usize) {
            if let Some((p, px)) = view.point(u, v) {
                zs.push(p.z);
                if in_ring(px) {
                    ring_pts.push(p);
                }
                pts.push(p);
            }
        }
    }
    if pts.len() < 50 {
        return None;
    }
    let z_med = median(&mut zs)?;
    let threshold = (0.012 * z_med).clamp(0.004, 0.03);
    let fit_on = if ring_pts.len() >= 200 {
        &ring_pts
    } else {
        &pts
    };
    // The prompt's box and the points in its middle, found once for every support test.
    let prompt = hint.roi.map(|roi| PromptCore {
        roi,
        // Its inner half: its middle, where the object is.
        core: points_in(&pts, &crate::geometry::inner_half(&roi), view),
        boxed: points_in(&pts, &roi, view),
    });
    let prompt = prompt.as_ref();
    if let Some(up) = view.up {
        let level = level_points(view, step, &up, |px| ring_pts.len() < 200 || in_ring(px));
        let plane = level_support(&level, &up, prompt, view, threshold, seed).or_else(|| {
            let below = under_the_prompt(fit_on, &up, prompt, threshold);
            level_support(&below, &up, prompt, view, threshold, seed)
        });
        if let Some(plane) = plane {
            return Some((plane, threshold, true));
        }
    }
    let plane = choose_support(fit_on, prompt, threshold, seed)?;
    // Around a small prompt the ring may hold only fragments of the table between objects,
    // and the plane chosen there a slice through the objects' tops; the whole view then
    // shows the table.
    if fit_on.len() < pts.len() && seen_through(&plane, fit_on, threshold) {
        if let Some(wide) = choose_support(&pts, prompt, threshold, seed)
            .filter(|p| !seen_through(p, fit_on, threshold))
        {
            return Some((wide, threshold, false));
        }
    }
    Some((plane, threshold, false))
}

/// Points seen farther than this many inlier thresholds behind a plane (on its side away
/// from the camera) are seen through it, up to [`THROUGH_TO`] thresholds.
const THROUGH_FROM: f64 = 2.0;
/// Beyond this many thresholds behind a plane lies another surface seen past its edge (the
/// floor beyond a table's edge, half a metre down), which says nothing against it.
const THROUGH_TO: f64 = 12.0;

/// The camera sees more of `pts` a few centimetres through the plane than on it, so the plane
/// is no surface there. A surface hides what lies just behind it; a plane that sequential
/// RANSAC cut at a slant through the tops of several objects (a cup's rim, a lid, the inside
/// of a mug), with the table they stand on in view a few centimetres below it, holds as many
/// points as the table's fragments but has the table seen through it. (The free-space
/// argument of visibility-based surface reconstruction: a ray that reaches a point passes
/// through no surface before it.)
fn seen_through(plane: &Plane, pts: &[Vector3<f64>], threshold: f64) -> bool {
    let (mut on, mut through) = (0usize, 0usize);
    for p in pts {
        let d = plane.distance(p);
        if d.abs() < threshold {
            on += 1;
        } else if d < -THROUGH_FROM * threshold && d > -THROUGH_TO * threshold {
            through += 1;
        }
    }
    through > on
}

/// The points of `fit_on` no higher (along `up`) than the prompt's middle: what the target
/// can rest on lies under it. Where a floor is seen at too grazing an angle (or mirrored in
/// shiny metal) to give level normals, the level plane among these is the floor; walls and
/// the sides of boxes cut through at one height are no plane. All of `fit_on` without a
/// prompt or without depth in its middle.
fn under_the_prompt(
    fit_on: &[Vector3<f64>],
    up: &Vector3<f64>,
    prompt: Option<&PromptCore<'_>>,
    threshold: f64,
) -> Vec<Vector3<f64>> {
    let Some(prompt) = prompt else {
        return fit_on.to_vec();
    };
    let mut core: Vec<f64> = prompt.core.iter().map(|p| p.dot(up)).collect();
    let Some(middle) = median(&mut core) else {
        return fit_on.to_vec();
    };
    fit_on
        .iter()
        .filter(|p| p.dot(up) <= middle + threshold)
        .copied()
        .collect()
}

/// Largest angle between a surface's normal and up for it to count as level (a floor, a
/// table, a shelf board, seen through depth noise over a centimetre or two).
const LEVEL_DEG: f64 = 30.0;
/// Largest tilt from level of a support plane fitted with gravity known.
const SUPPORT_TILT_DEG: f64 = 15.0;

/// The points of the fit's grid (where `keep` holds for their color pixel) whose surface is level: the
/// normal from the nearest depth two to three grid steps to each side (a centimetre or two;
/// sparse registered depth has holes in a regular pattern) within [`LEVEL_DEG`] of up.
/// Walls, a book's face, the sides of boxes drop out.
fn level_points(
    view: &DepthView<'_>,
    step: u32,
    up: &Vector3<f64>,
    keep: impl Fn((f64, f64)) -> bool,
) -> Vec<Vector3<f64>> {
    let (w, h) = (view.depth.width as i64, view.depth.height as i64);
    let min_cos = LEVEL_DEG.to_radians().cos();
    let (near, far) = (2 * step as i64, 3 * step as i64);
    // The first point with depth from `near` to `far` pixels away along (dx, dy).
    let along = |u: i64, v: i64, dx: i64, dy: i64, z: f64| {
        (near..=far).find_map(|o| {
            let (x, y) = (u + o * dx, v + o * dy);
            if x < 0 || y < 0 || x >= w || y >= h {
                return None;
            }
            // Across a depth step lies another surface; a floor seen at a grazing angle
            // (up to about 80 degrees from face-on) is still one.
            let lateral = o as f64 * z / view.depth_k.fx;
            view.point(x as u32, y as u32)
                .map(|(q, _)| q)
                .filter(|q| (q.z - z).abs() < super::surfaces::STEEP * lateral)
        })
    };
    let mut out = Vec::new();
    for v in (0..h).step_by(step as usize) {
        for u in (0..w).step_by(step as usize) {
            let Some((p, px)) = view.point(u as u32, v as u32) else {
                continue;
            };
            if !keep(px) {
                continue;
            }
            let (Some(l), Some(r), Some(t), Some(b)) = (
                along(u, v, -1, 0, p.z),
                along(u, v, 1, 0, p.z),
                along(u, v, 0, -1, p.z),
                along(u, v, 0, 1, p.z),
            ) else {
                continue;
            };
            if let Some(n) = (r - l).cross(&(b - t)).try_normalize(1e-12) {
                if n.dot(up).abs() >= min_cos {
                    out.push(p);
                }
            }
        }
    }
    out
}

/// Up to three planes in turn, each fitted (by `fit`, with its own seed) to the points the
/// previous ones left, while at least `min_points` remain and a plane holds 30 of them.
fn sequential_planes(
    points: &[Vector3<f64>],
    min_points: usize,
    threshold: f64,
    seed: u64,
    fit: impl Fn(&[Vector3<f64>], u64) -> Option<(Plane, usize)>,
) -> Vec<(Plane, usize)> {
    let mut remaining: Vec<Vector3<f64>> = points.to_vec();
    let mut planes = Vec::new();
    for k in 0..3u64 {
        if remaining.len() < min_points {
            break;
        }
        let Some((plane, count)) = fit(&remaining, seed ^ (k * 0x9E37)) else {
            break;
        };
        if count < 30 {
            break;
        }
        planes.push((plane, count));
        remaining.retain(|p| plane.distance(p).abs() >= threshold);
    }
    planes
}

/// The plane the object rests on when gravity is known: among the few largest level planes
/// around it ([`fit_level_plane_ransac`] on the level points, up to three in turn), the
/// largest that lies under the prompt's middle at a height something standing on it can
/// have, and that reaches beyond the prompt: a plane whose inliers stay within the prompt
/// box grown by half is the top face of the object itself (a pack lying flat, a box seen
/// from above), not what it stands on. None when no level plane qualifies; the caller then
/// chooses without gravity.
fn level_support(
    level: &[Vector3<f64>],
    up: &Vector3<f64>,
    prompt: Option<&PromptCore<'_>>,
    view: &DepthView<'_>,
    threshold: f64,
    seed: u64,
) -> Option<Plane> {
    let candidates = sequential_planes(level, 30, threshold, seed, |pts, seed| {
        crate::geometry::fit_level_plane_ransac(pts, up, SUPPORT_TILT_DEG, 64, threshold, seed)
    });
    let Some(PromptCore { roi, core, .. }) = prompt else {
        return candidates.first().map(|c| c.0);
    };
    let grown = {
        let (gw, gh) = (0.25 * (roi[2] - roi[0]), 0.25 * (roi[3] - roi[1]));
        [roi[0] - gw, roi[1] - gh, roi[2] + gw, roi[3] + gh]
    };
    let reaches_beyond = |plane: &Plane| {
        let (mut inside, mut outside) = (0usize, 0usize);
        for p in level.iter().filter(|p| plane.distance(p).abs() < threshold) {
            match view.color_k.project(p) {
                Some((u, v)) if u >= grown[0] && u < grown[2] && v >= grown[1] && v < grown[3] => {
                    inside += 1
                }
                _ => outside += 1,
            }
        }
        outside >= 30 && 2 * outside >= inside
    };
    let qualifying: Vec<&(Plane, usize)> = candidates
        .iter()
        .filter(|(plane, _)| holds(plane, core, threshold) && reaches_beyond(plane))
        .collect();
    let largest = qualifying.iter().max_by_key(|c| c.1)?;
    Some(resting_on(&qualifying, largest, prompt?, threshold))
}

/// Largest angle between two planes' normals for them to be parallel (a table's top and the
/// floor under it, a shelf's boards).
const PARALLEL_DEG: f64 = 10.0;

/// The plane the object rests on: `best`, unless almost nothing in the prompt box touches it
/// (under a tenth of the box's points within 2 cm above it); then the parallel candidate
/// that most of them touch, of an extent like `best`'s (at least half its inliers). A table
/// and the floor under it both lie below the prompt's middle, but the box sees the table
/// around the object's foot, half a metre above the floor. (A plane the box does see, such
/// as a bowl's floor under a ball, and a small one such as a tin's top under a can, stay
/// contacts for the cut to find, not the support.)
fn resting_on(
    candidates: &[&(Plane, usize)],
    best: &(Plane, usize),
    prompt: &PromptCore<'_>,
    threshold: f64,
) -> Plane {
    if prompt.boxed.len() < 20 {
        return best.0;
    }
    let touch = |plane: &Plane| {
        prompt
            .boxed
            .iter()
            .filter(|p| (-threshold..=TOUCH_M).contains(&plane.distance(p)))
            .count()
    };
    if 10 * touch(&best.0) >= prompt.boxed.len() {
        return best.0;
    }
    let parallel = PARALLEL_DEG.to_radians().cos();
    candidates
        .iter()
        .filter(|c| c.0.n().dot(&best.0.n()) >= parallel && 2 * c.1 >= best.1)
        .max_by_key(|c| touch(&c.0))
        .map(|c| c.0)
        .unwrap_or(best.0)
}

/// How far above a plane the points that touch it may lie (an object's foot, depth noise).
const TOUCH_M: f64 = 0.02;

/// The prompt box, the points that project into its middle and those that project into it.
struct PromptCore<'p> {
    roi: [f64; 4],
    core: Vec<&'p Vector3<f64>>,
    boxed: Vec<&'p Vector3<f64>>,
}

/// The points that project into the rectangle `r` (color pixels).
fn points_in<'p>(
    all: &'p [Vector3<f64>],
    r: &[f64; 4],
    view: &DepthView<'_>,
) -> Vec<&'p Vector3<f64>> {
    all.iter()
        .filter(|p| {
            view.color_k
                .project(p)
                .is_some_and(|(u, v)| u >= r[0] && u < r[2] && v >= r[1] && v < r[3])
        })
        .collect()
}

/// The prompt's middle lies on the plane's camera side, at a height something standing on
/// it can have (or there is no depth there to say otherwise).
fn holds(plane: &Plane, core: &[&Vector3<f64>], threshold: f64) -> bool {
    if core.is_empty() {
        return true;
    }
    let mut h: Vec<f64> = core.iter().map(|p| plane.distance(p)).collect();
    let m = median(&mut h).unwrap_or(0.0);
    m > -threshold && m < MAX_HEIGHT_M
}

/// The plane the object rests on, among the few largest planes around it (a shelf's board
/// and its back wall, a book face, a box's side): sequential RANSAC finds up to three; those
/// with at least a third of the largest one's inliers are candidates; of those the one whose
/// normal points most up the image (against gravity for a camera held upright or looking
/// down at a table) wins, so long as the prompt's middle lies on its camera side at a height
/// something standing on it can have. Without a prompt, or with one plane only, the largest.
fn choose_support(
    fit_on: &[Vector3<f64>],
    prompt: Option<&PromptCore<'_>>,
    threshold: f64,
    seed: u64,
) -> Option<Plane> {
    let candidates = sequential_planes(fit_on, 50, threshold, seed, |pts, seed| {
        fit_plane_ransac(pts, 256, threshold, seed)
    });
    let largest = candidates.first()?.1;
    let Some(prompt) = prompt else {
        return candidates.first().map(|c| c.0);
    };
    let qualifying: Vec<&(Plane, usize)> = candidates
        .iter()
        .filter(|(plane, count)| 3 * count >= largest && holds(plane, &prompt.core, threshold))
        .collect();
    let Some(best) = qualifying
        .iter()
        .max_by(|a, b| (-a.0.n().y).total_cmp(&(-b.0.n().y)))
    else {
        return candidates.first().map(|c| c.0);
    };
    Some(resting_on(&qualifying, best, prompt, threshold))
}

/// The depth pixels that stand on the plane, with their points, and the plane's inlier count.
struct Standing {
    candidate: Vec<bool>,
    point: Vec<Vector3<f64>>,
    inliers: usize,
}

fn standing_pixels(view: &DepthView<'_>, plane: &Plane, threshold: f64) -> Standing {
    let (w, h) = (view.depth.width, view.depth.height);
    let h_min = min_height(threshold);
    let n = w as usize * h as usize;
    let mut candidate = vec![false; n];
    let mut point = vec![Vector3::zeros(); n];
    let mut inliers = 0;
    for v in 0..h {
        for u in 0..w {
            if let Some((p, _)) = view.point(u, v) {
                let i = v as usize * w as usize + u as usize;
                let d = plane.distance(&p);
                if d.abs() < threshold {
                    inliers += 1;
                }
                if d > h_min && d < MAX_HEIGHT_M {
                    candidate[i] = true;
                    point[i] = p;
                }
            }
        }
    }
    Standing {
        candidate,
        point,
        inliers,
    }
}

/// Connected components of the standing pixels (8-neighbours continuous in depth) that stand
/// on the plane and are large enough; the per-pixel labels (component id + 1, 0 for none).
fn components(
    view: &DepthView<'_>,
    plane: &Plane,
    standing: &Standing,
) -> (Vec<u32>, Vec<Component>) {
    let (w, h) = (view.depth.width, view.depth.height);
    let n = w as usize * h as usize;
    let mut labels = vec![0u32; n];
    let mut components = Vec::new();
    let min_pixels = (n / 4000).max(12);
    for start in 0..n {
        if !standing.candidate[start] || labels[start] != 0 {
            continue;
        }
        let id = components.len() as u32;
        let members = grow(view, standing, &mut labels, start, id + 1);
        let mut heights: Vec<f64> = members
            .iter()
            .map(|&i| plane.distance(&standing.point[i]))
            .collect();
        let low = {
            heights.sort_by(f64::total_cmp);
            heights[heights.len() / 20]
        };
        let height = heights[(heights.len() * 19) / 20];
        // Must stand on the plane: its lowest points are near it.
        let stands = low < (0.3 * height).max(0.03);
        if members.len() < min_pixels || !stands {
            for &i in &members {
                labels[i] = u32::MAX; // visited, not a component
            }
            continue;
        }
        components.push(describe(view, standing, &members, id, height, (w, h)));
    }
    for l in &mut labels {
        if *l == u32::MAX {
            *l = 0;
        }
    }
    (labels, components)
}

/// Flood fill from `start`, labelling with `label`: the pixels of one component.
fn grow(
    view: &DepthView<'_>,
    standing: &Standing,
    labels: &mut [u32],
    start: usize,
    label: u32,
) -> Vec<usize> {
    let (w, h) = (view.depth.width, view.depth.height);
    let (cand, point) = (&standing.candidate, &standing.point);
    let mut stack = vec![start];
    labels[start] = label;
    let mut members = Vec::new();
    while let Some(i) = stack.pop() {
        members.push(i);
        let (x, y) = ((i % w as usize) as i64, (i / w as usize) as i64);
        let zi = point[i].z;
        // Neighbours within two pixels: a one-pixel line of dropped depth (a crease, a
        // face seen edge-on) does not split an object. The depth step allowed grows with
        // distance, so steep faces stay whole while objects well in front of another
        // stay apart.
        for dy in -2i64..=2 {
            for dx in -2i64..=2 {
                if dx == 0 && dy == 0 {
                    continue;
                }
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                    continue;
                }
                let j = ny as usize * w as usize + nx as usize;
                if !cand[j] || labels[j] != 0 {
                    continue;
                }
                let far = dx.abs() == 2 || dy.abs() == 2;
                if far {
                    // Only across a hole: the pixel between them has no depth.
                    let (mx, my) = (x + dx / 2, y + dy / 2);
                    let m = my as usize * w as usize + mx as usize;
                    if view.depth.data[m] > 0.0 {
                        continue;
                    }
                }
                let step = (dx.abs().max(dy.abs())) as f64;
                if (point[j].z - zi).abs() < step * (0.06 * zi).max(0.025) {
                    labels[j] = label;
                    stack.push(j);
                }
            }
        }
    }
    members
}

/// A component's box in color pixels, centroid, height and whether it reaches the border.
fn describe(
    view: &DepthView<'_>,
    standing: &Standing,
    members: &[usize],
    id: u32,
    height: f64,
    (w, h): (u32, u32),
) -> Component {
    let mut bbox = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    let mut centroid = Vector3::zeros();
    let mut border = false;
    for &i in members {
        let p = standing.point[i];
        centroid += p;
        if let Some((u, v)) = view.color_k.project(&p) {
            bbox[0] = bbox[0].min(u);
            bbox[1] = bbox[1].min(v);
            bbox[2] = bbox[2].max(u);
            bbox[3] = bbox[3].max(v);
        }
        let (x, y) = (i % w as usize, i / w as usize);
        border |= x <= 1 || y <= 1 || x + 2 >= w as usize || y + 2 >= h as usize;
    }
    centroid /= members.len() as f64;
    Component {
        id,
        pixels: members.len(),
        bbox_px: bbox,
        centroid: [centroid.x, centroid.y, centroid.z],
        height_m: height,
        touches_border: border,
    }
}
