//! Stage 2: object detection with the embedded depth detector.
//!
//! Fit the dominant support plane (RANSAC on the depth points), keep what stands on it,
//! split that into connected components on the depth grid (neighbours must be continuous in
//! depth), and choose the target: the component under `--roi`, the one under `--point`, or
//! else the one nearest the image centre. Everything is in the color camera's frame; masks
//! live on the depth grid and are mapped into color pixels when a stage needs them.

use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::geometry::raster::{components, dilate1};
use crate::geometry::{fit_plane_ransac, median, Intrinsics, Plane};
use crate::geometry::{DepthMap, Mask};

/// What the user said about the target.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TargetHint {
    /// Color pixels x0, y0, x1, y1.
    pub roi: Option<[f64; 4]>,
    /// Color pixel u, v.
    pub point: Option<[f64; 2]>,
}

/// The depth-side view of one frame that detection needs.
#[derive(Clone, Copy)]
pub struct DepthView<'a> {
    pub depth: &'a DepthMap,
    pub depth_k: &'a Intrinsics,
    pub color_k: &'a Intrinsics,
    /// Depth camera to color camera; identity when they share an optical centre.
    pub color_from_depth: &'a Isometry3<f64>,
}

impl DepthView<'_> {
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

/// Fits the support plane and finds the components standing on it.
pub fn segment(view: &DepthView<'_>, hint: &TargetHint, seed: u64) -> Option<Segmentation> {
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
    let (plane, _) = fit_plane_ransac(fit_on, 256, threshold, seed)?;
    let h_min = min_height(threshold);
    let h_max = 0.6;

    // Candidate pixels and their points.
    let n = w as usize * h as usize;
    let mut cand = vec![false; n];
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
                if d > h_min && d < h_max {
                    cand[i] = true;
                    point[i] = p;
                }
            }
        }
    }
    // Connected components (8-neighbours continuous in depth).
    let mut labels = vec![0u32; n];
    let mut components = Vec::new();
    let min_pixels = (n / 4000).max(12);
    let mut stack = Vec::new();
    for start in 0..n {
        if !cand[start] || labels[start] != 0 {
            continue;
        }
        let id = components.len() as u32;
        labels[start] = id + 1;
        stack.push(start);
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
                        labels[j] = id + 1;
                        stack.push(j);
                    }
                }
            }
        }
        let mut heights: Vec<f64> = members.iter().map(|&i| plane.distance(&point[i])).collect();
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
        let mut bbox = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        let mut centroid = Vector3::zeros();
        let mut border = false;
        for &i in &members {
            let p = point[i];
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
        components.push(Component {
            id,
            pixels: members.len(),
            bbox_px: bbox,
            centroid: [centroid.x, centroid.y, centroid.z],
            height_m: height,
            touches_border: border,
        });
    }
    for l in &mut labels {
        if *l == u32::MAX {
            *l = 0;
        }
    }
    Some(Segmentation {
        plane,
        plane_threshold_m: threshold,
        plane_inliers: inliers,
        components,
        labels,
        depth_width: w,
        depth_height: h,
    })
}

/// Picks the target component: under the ROI, under the point, or nearest the image centre.
/// `near` (a color pixel) overrides the centre when the target's position is already known
/// from other frames.
pub fn choose(
    seg: &Segmentation,
    hint: &TargetHint,
    color_k: &Intrinsics,
    near: Option<(f64, f64)>,
) -> Option<usize> {
    let comps = &seg.components;
    if comps.is_empty() {
        return None;
    }
    let overlap = |c: &Component, r: &[f64; 4]| {
        let ix = (c.bbox_px[2].min(r[2]) - c.bbox_px[0].max(r[0])).max(0.0);
        let iy = (c.bbox_px[3].min(r[3]) - c.bbox_px[1].max(r[1])).max(0.0);
        ix * iy
    };
    if let Some(r) = &hint.roi {
        return comps
            .iter()
            .enumerate()
            .filter(|(_, c)| overlap(c, r) > 0.0)
            .max_by(|a, b| overlap(a.1, r).total_cmp(&overlap(b.1, r)))
            .map(|(i, _)| i);
    }
    let centre = |c: &Component| {
        (
            (c.bbox_px[0] + c.bbox_px[2]) / 2.0,
            (c.bbox_px[1] + c.bbox_px[3]) / 2.0,
        )
    };
    let target = near
        .or(hint.point.map(|p| (p[0], p[1])))
        .unwrap_or((color_k.cx, color_k.cy));
    if let Some(p) = hint.point.filter(|_| near.is_none()) {
        // The component whose box holds the point, the smallest if several do.
        let holding = comps
            .iter()
            .enumerate()
            .filter(|(_, c)| {
                p[0] >= c.bbox_px[0]
                    && p[0] <= c.bbox_px[2]
                    && p[1] >= c.bbox_px[1]
                    && p[1] <= c.bbox_px[3]
            })
            .min_by_key(|(_, c)| c.pixels)
            .map(|(i, _)| i);
        if holding.is_some() {
            return holding;
        }
    }
    comps
        .iter()
        .enumerate()
        .min_by(|a, b| {
            let da = dist2(centre(a.1), target);
            let db = dist2(centre(b.1), target);
            da.total_cmp(&db)
        })
        .map(|(i, _)| i)
}

fn dist2(a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)
}

/// The chosen component's mask on the depth grid.
pub fn component_mask(seg: &Segmentation, index: usize) -> Mask {
    let id = index as u32 + 1;
    Mask {
        width: seg.depth_width,
        height: seg.depth_height,
        data: seg.labels.iter().map(|l| *l == id).collect(),
    }
}

/// Maps a depth-grid mask into color pixels. Without an extrinsic each color pixel takes the
/// depth pixel on its ray; with one, the mask's points are splatted and the gaps closed.
pub fn mask_to_color(mask: &Mask, view: &DepthView<'_>) -> Mask {
    let (cw, ch) = (view.color_k.width, view.color_k.height);
    let mut out = Mask::new(cw, ch);
    if view.color_from_depth.translation.vector.norm() < 1e-9
        && view.color_from_depth.rotation.angle() < 1e-9
    {
        let col: Vec<Option<u32>> = (0..cw)
            .map(|u| {
                let x = (u as f64 - view.color_k.cx) / view.color_k.fx;
                let du = (view.depth_k.fx * x + view.depth_k.cx).round();
                (du >= 0.0 && du < mask.width as f64).then_some(du as u32)
            })
            .collect();
        for v in 0..ch {
            let y = (v as f64 - view.color_k.cy) / view.color_k.fy;
            let dv = (view.depth_k.fy * y + view.depth_k.cy).round();
            if dv < 0.0 || dv >= mask.height as f64 {
                continue;
            }
            let row = dv as u32;
            for (u, du) in col.iter().enumerate() {
                if let Some(du) = du {
                    out.data[v as usize * cw as usize + u] = mask.get(*du, row);
                }
            }
        }
        return out;
    }
    let r = ((view.color_k.fx / view.depth_k.fx).ceil() as i64).clamp(1, 16);
    for v in 0..mask.height {
        for u in 0..mask.width {
            if !mask.get(u, v) {
                continue;
            }
            if let Some((_, (x, y))) = view.point(u, v) {
                for dy in -r..=r {
                    for dx in -r..=r {
                        let (px, py) = (x.round() as i64 + dx, y.round() as i64 + dy);
                        if px >= 0 && py >= 0 && px < cw as i64 && py < ch as i64 {
                            out.data[py as usize * cw as usize + px as usize] = true;
                        }
                    }
                }
            }
        }
    }
    // The splat radius already closes small gaps; shrink back by it.
    out.erode((r / 2) as u32)
}

/// One view for the plane-parallax cue: its color image at the working grid's size, that
/// grid's intrinsics and the camera pose.
pub struct ParallaxView<'a> {
    pub color: &'a image::RgbImage,
    pub k: Intrinsics,
    pub world_from_camera: Isometry3<f64>,
}

/// The depth check of the cue: a pixel qualifies only if its depth lies on the support plane
/// (what LiDAR reports through a transparent object) or is missing.
pub struct OnPlane<'a> {
    pub depth: &'a DepthMap,
    pub threshold_m: f64,
}

/// Bilinear color at a (sub)pixel, or None outside the image.
fn sample(img: &image::RgbImage, x: f64, y: f64) -> Option<[f64; 3]> {
    let (w, h) = (img.width() as f64, img.height() as f64);
    if x < 0.0 || y < 0.0 || x > w - 1.0 || y > h - 1.0 {
        return None;
    }
    let (x0, y0) = (x.floor() as u32, y.floor() as u32);
    let (x1, y1) = (
        (x0 + 1).min(img.width() - 1),
        (y0 + 1).min(img.height() - 1),
    );
    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
    let p = |x, y| img.get_pixel(x, y).0.map(f64::from);
    let (a, b, c, d) = (p(x0, y0), p(x1, y0), p(x0, y1), p(x1, y1));
    Some(std::array::from_fn(|i| {
        (a[i] * (1.0 - fx) + b[i] * fx) * (1.0 - fy) + (c[i] * (1.0 - fx) + d[i] * fx) * fy
    }))
}

/// Threshold on the relative color difference between a pixel and the same table point in
/// other views (vignetting and JPEG noise stay below about 0.08).
pub const PARALLAX_THRESHOLD: f64 = 0.12;

/// What the plane-induced parallax says: pixels whose color disagrees with the same point of
/// the support plane seen from the other views are not on the plane.
///
/// The table is a plane, so a pixel that shows the table maps to the same table point in every
/// other view; texture and shadows (fixed in the world) agree. A pixel that shows an object,
/// opaque or transparent (a glass bends and tints what is behind it), does not. The median
/// over several views removes the "ghost" each other view adds where the object hides the
/// table from it. Returns the component nearest the image centre (or the ROI), holes filled.
pub fn parallax_mask(
    this: &ParallaxView<'_>,
    plane: &Plane,
    on_plane: &OnPlane<'_>,
    others: &[ParallaxView<'_>],
    hint: &TargetHint,
    color_k: &Intrinsics,
) -> Option<Mask> {
    if others.len() < 2 {
        return None;
    }
    let (w, h) = (this.color.width(), this.color.height());
    let mut diff = vec![0f64; w as usize * h as usize];
    let mut valid = vec![false; diff.len()];
    // Per-view gain (exposure) from the median luma ratio, then the relative difference.
    let mut samples: Vec<Vec<Option<[f64; 3]>>> = Vec::with_capacity(others.len());
    for o in others {
        let cam_from_world = o.world_from_camera.inverse();
        let mut col = vec![None; diff.len()];
        for v in 0..h {
            for u in 0..w {
                let dir = Vector3::new(
                    (u as f64 - this.k.cx) / this.k.fx,
                    (v as f64 - this.k.cy) / this.k.fy,
                    1.0,
                );
                let Some(x) = plane.intersect_ray(&dir) else {
                    continue;
                };
                let xw = this.world_from_camera * Point3::from(x);
                let xo = cam_from_world * xw;
                if let Some((px, py)) = o.k.project(&xo.coords) {
                    col[(v * w + u) as usize] = sample(o.color, px, py);
                }
            }
        }
        samples.push(col);
    }
    let luma = |c: &[f64; 3]| 0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2] + 1.0;
    let gains: Vec<f64> = samples
        .iter()
        .map(|col| {
            let mut r: Vec<f64> = col
                .iter()
                .enumerate()
                .filter_map(|(i, c)| {
                    let c = c.as_ref()?;
                    let p = this
                        .color
                        .get_pixel(i as u32 % w, i as u32 / w)
                        .0
                        .map(f64::from);
                    Some(luma(&p) / luma(c))
                })
                .collect();
            median(&mut r).unwrap_or(1.0)
        })
        .collect();
    let mut per_pixel = Vec::with_capacity(others.len());
    for i in 0..diff.len() {
        let p = this
            .color
            .get_pixel(i as u32 % w, i as u32 / w)
            .0
            .map(f64::from);
        per_pixel.clear();
        for (col, g) in samples.iter().zip(&gains) {
            if let Some(c) = &col[i] {
                let num: f64 = (0..3).map(|k| (p[k] - g * c[k]).abs()).sum();
                let den: f64 = (0..3).map(|k| p[k] + g * c[k]).sum::<f64>() + 30.0;
                per_pixel.push(num / den * 2.0);
            }
        }
        if per_pixel.len() >= 2 {
            valid[i] = true;
            diff[i] = median(&mut per_pixel).unwrap_or(0.0);
        }
    }
    let plane_depth = |i: usize| {
        let (u, v) = ((i as u32 % w) as f64, (i as u32 / w) as f64);
        let z = on_plane.depth.data.get(i).copied().unwrap_or(0.0) as f64;
        z <= 0.0 || plane.distance(&this.k.back_project(u, v, z)).abs() < 2.0 * on_plane.threshold_m
    };
    let raw = Mask {
        width: w,
        height: h,
        data: (0..diff.len())
            .map(|i| valid[i] && diff[i] > PARALLAX_THRESHOLD && plane_depth(i))
            .collect(),
    };
    // Close (join the rims and the top of a clear object, which is where its evidence is),
    // then the component nearest the target.
    let opened = dilate1(&dilate1(&raw)).erode(2);
    let comps = components(&opened);
    let sx = color_k.width as f64 / w as f64;
    let sy = color_k.height as f64 / h as f64;
    let target = hint
        .point
        .map(|p| (p[0] / sx, p[1] / sy))
        .or(hint
            .roi
            .map(|r| ((r[0] + r[2]) / (2.0 * sx), (r[1] + r[3]) / (2.0 * sy))))
        .unwrap_or((w as f64 / 2.0, h as f64 / 2.0));
    let min_pixels = (w as usize * h as usize / 2000).max(12);
    let best = comps
        .iter()
        .filter(|c| c.len() >= min_pixels)
        .filter(|c| !touches_border_px(c, w, h))
        .min_by(|a, b| dist_to(a, w, target).total_cmp(&dist_to(b, w, target)))?;
    // Refraction makes the evidence patchy inside a clear object, strongest at its rims: the
    // silhouette is the convex hull of the evidence.
    let pts: Vec<[f64; 2]> = best
        .iter()
        .map(|&i| [(i as u32 % w) as f64, (i as u32 / w) as f64])
        .collect();
    let hull = crate::geometry::convex_hull(&pts);
    let mut mask = Mask::new(w, h);
    for &i in best {
        mask.data[i] = true;
    }
    for y in 0..h {
        for x in 0..w {
            if crate::geometry::inside_convex(&hull, x as f64, y as f64) {
                mask.data[(y * w + x) as usize] = true;
            }
        }
    }
    Some(mask)
}

fn touches_border_px(c: &[usize], w: u32, h: u32) -> bool {
    c.iter().any(|&i| {
        let (x, y) = (i as u32 % w, i as u32 / w);
        x == 0 || y == 0 || x + 1 == w || y + 1 == h
    })
}

fn dist_to(c: &[usize], w: u32, t: (f64, f64)) -> f64 {
    let n = c.len().max(1) as f64;
    let (sx, sy) = c.iter().fold((0.0, 0.0), |(a, b), &i| {
        (a + (i as u32 % w) as f64, b + (i as u32 / w) as f64)
    });
    (sx / n - t.0).powi(2) + (sy / n - t.1).powi(2)
}

/// Keeps only the depth pixels whose color projection falls inside `r` grown by `margin` of
/// its size on each side.
pub fn clip_to_rect(mask: &mut Mask, view: &DepthView<'_>, r: &[f64; 4], margin: f64) {
    let (mw, mh) = ((r[2] - r[0]) * margin, (r[3] - r[1]) * margin);
    let g = [r[0] - mw, r[1] - mh, r[2] + mw, r[3] + mh];
    let w = mask.width;
    for i in 0..mask.data.len() {
        if !mask.data[i] {
            continue;
        }
        let (u, v) = (i as u32 % w, i as u32 / w);
        let inside = view
            .point(u, v)
            .is_some_and(|(_, (x, y))| x >= g[0] && x < g[2] && y >= g[1] && y < g[3]);
        mask.data[i] = inside;
    }
}

/// Color-pixel bounding box of a depth-grid mask's points.
pub fn mask_bbox_px(mask: &Mask, view: &DepthView<'_>) -> Option<[f64; 4]> {
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for (i, m) in mask.data.iter().enumerate() {
        if !*m {
            continue;
        }
        let (u, v) = (i as u32 % mask.width, i as u32 / mask.width);
        if let Some((_, (x, y))) = view.point(u, v) {
            b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
        }
    }
    b[0].is_finite().then_some(b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_box_on_a_table_is_one_component_nearest_the_centre() {
        use crate::synth::{self, render, ShapeKind, SynthSpec};
        // A 10 x 6 x 5 cm box rendered on the table, seen from the orbit's first pose.
        let spec = SynthSpec {
            frames: 4,
            ..SynthSpec::new(ShapeKind::Box)
        };
        let (object, mat) = synth::build_object(&spec).unwrap();
        let pose = synth::orbit(&spec, &object)[0];
        let scene = render::Scene::new(object, *mat, 0.3);
        let color_k = synth::color_intrinsics(320, 240, 62.0);
        let depth_k = color_k.scaled_to(160, 120);
        let depth = render::render_depth(&scene, &pose, &depth_k, 1, 0);
        let id = Isometry3::identity();
        let view = DepthView {
            depth: &depth,
            depth_k: &depth_k,
            color_k: &color_k,
            color_from_depth: &id,
        };
        let seg = segment(&view, &TargetHint::default(), 3).unwrap();
        assert_eq!(seg.components.len(), 1, "{:?}", seg.components);
        let i = choose(&seg, &TargetHint::default(), &color_k, None).unwrap();
        let c = &seg.components[i];
        assert!((c.height_m - 0.05).abs() < 0.006, "{c:?}");
        assert!(!c.touches_border);
        // Its box holds the image centre, and an ROI elsewhere finds nothing.
        assert!(c.bbox_px[0] < 160.0 && c.bbox_px[2] > 160.0, "{c:?}");
        let far = TargetHint {
            roi: Some([0.0, 0.0, 20.0, 20.0]),
            point: None,
        };
        assert_eq!(choose(&seg, &far, &color_k, None), None);
        let mask = component_mask(&seg, i);
        assert_eq!(mask.count(), c.pixels);
        // In color pixels the mask is four times as many pixels (twice the resolution).
        let in_color = mask_to_color(&mask, &view).count() as f64;
        assert!(
            (in_color / (4.0 * c.pixels as f64) - 1.0).abs() < 0.1,
            "{in_color}"
        );
    }
}
