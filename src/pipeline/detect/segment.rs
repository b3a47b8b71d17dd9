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
}

impl<'a> DepthView<'a> {
    pub fn of(frame: &'a RgbdFrame) -> Self {
        Self {
            depth: &frame.depth,
            depth_k: &frame.depth_k,
            color_k: &frame.color_k,
            color_from_depth: frame.color_from_depth.unwrap_or_else(Isometry3::identity),
        }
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
    pub plane_inliers: usize,
    pub components: Vec<Component>,
    /// Component id + 1 per depth pixel (0: none).
    pub labels: Vec<u32>,
    pub depth_width: u32,
    pub depth_height: u32,
}

/// Smallest height above the plane that counts as "standing on it".
pub fn min_height(threshold_m: f64) -> f64 {
    (2.0 * threshold_m).max(0.008)
}

/// Highest point above the plane that still belongs to something standing on it.
const MAX_HEIGHT_M: f64 = 0.6;

/// Fits the support plane and finds the components standing on it.
pub fn segment(view: &DepthView<'_>, hint: &TargetHint, seed: u64) -> Option<Segmentation> {
    let (plane, threshold) = support_plane(view, hint, seed)?;
    let standing = standing_pixels(view, &plane, threshold);
    let (labels, components) = components(view, &plane, &standing);
    Some(Segmentation {
        plane,
        plane_threshold_m: threshold,
        plane_inliers: standing.inliers,
        components,
        labels,
        depth_width: view.depth.width,
        depth_height: view.depth.height,
    })
}

/// The support plane and the inlier threshold used for it (1.2% of the median depth).
fn support_plane(view: &DepthView<'_>, hint: &TargetHint, seed: u64) -> Option<(Plane, f64)> {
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
    let mut pts = Vec::new();
    let mut ring_pts = Vec::new();
    let mut zs = Vec::new();
    for v in (0..h).step_by(step as usize) {
        for u in (0..w).step_by(step as usize) {
            if let Some((p, px)) = view.point(u, v) {
                zs.push(p.z);
                if let (Some(ring), Some(roi)) = (&ring, &hint.roi) {
                    if in_rect(px, ring) && !in_rect(px, roi) {
                        ring_pts.push(p);
                    }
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
    let plane = choose_support(fit_on, &pts, hint, view, threshold, seed)?;
    Some((plane, threshold))
}

/// The plane the object rests on, among the few largest planes around it (a shelf's board
/// and its back wall, a book face, a box's side): sequential RANSAC finds up to three; those
/// with at least a third of the largest one's inliers are candidates; of those the one whose
/// normal points most up the image (against gravity for a camera held upright or looking
/// down at a table) wins, so long as the prompt's middle lies on its camera side at a height
/// something standing on it can have. Without a prompt, or with one plane only, the largest.
fn choose_support(
    fit_on: &[Vector3<f64>],
    all: &[Vector3<f64>],
    hint: &TargetHint,
    view: &DepthView<'_>,
    threshold: f64,
    seed: u64,
) -> Option<Plane> {
    let mut remaining: Vec<Vector3<f64>> = fit_on.to_vec();
    let mut candidates: Vec<(Plane, usize)> = Vec::new();
    for k in 0..3u64 {
        if remaining.len() < 50 {
            break;
        }
        let Some((plane, count)) =
            fit_plane_ransac(&remaining, 256, threshold, seed ^ (k * 0x9E37))
        else {
            break;
        };
        if count < 30 {
            break;
        }
        candidates.push((plane, count));
        remaining.retain(|p| plane.distance(p).abs() >= threshold);
    }
    let largest = candidates.first()?.1;
    let Some(roi) = hint.roi else {
        return candidates.first().map(|c| c.0);
    };
    // The prompt's middle: the points that project into its inner half.
    let inner = crate::geometry::inner_half(&roi);
    let core: Vec<&Vector3<f64>> = all
        .iter()
        .filter(|p| {
            view.color_k.project(p).is_some_and(|(u, v)| {
                u >= inner[0] && u < inner[2] && v >= inner[1] && v < inner[3]
            })
        })
        .collect();
    let holds = |plane: &Plane| {
        if core.is_empty() {
            return true;
        }
        let mut h: Vec<f64> = core.iter().map(|p| plane.distance(p)).collect();
        let m = median(&mut h).unwrap_or(0.0);
        m > -threshold && m < MAX_HEIGHT_M
    };
    candidates
        .iter()
        .filter(|(plane, count)| 3 * count >= largest && holds(plane))
        .max_by(|a, b| (-a.0.n().y).total_cmp(&(-b.0.n().y)))
        .or(candidates.first())
        .map(|c| c.0)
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
