//! The plane-parallax color cue, for what depth cannot see (a transparent glass whose depth
//! reads the table behind it): a pixel whose color disagrees with the same point of the
//! support plane seen from other views is not table.

use nalgebra::{Isometry3, Point3, Vector3};
use rayon::prelude::*;

use super::segment::Segmentation;
use crate::contracts::{ColorError, RgbdFrame, TargetHint, WarningCode, WarningStage, Warnings};
use crate::geometry::raster::{components, dilate1};
use crate::geometry::{median, DepthMap, Intrinsics, Mask, Plane};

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

/// The color cue of every frame that needs it: where segmentation found a plane but no target,
/// in posed frames whose depth shares the color camera's optical centre. Thumbnails at the
/// depth grid's size are made only when some frame needs the cue.
pub fn cues(
    frames: &[RgbdFrame],
    segs: &[Option<Segmentation>],
    picks: &[Option<usize>],
    hints: &[super::FrameHint],
    warnings: &mut Warnings,
) -> Vec<Option<Mask>> {
    let needed = picks
        .iter()
        .zip(segs)
        .any(|(c, s)| c.is_none() && s.is_some());
    if !needed {
        return vec![None; frames.len()];
    }
    // Thumbnails of the usable frames (posed, depth sharing the color camera's centre); a
    // frame whose colors cannot be decoded is warned about and left out.
    let thumbs: Vec<Option<Result<(image::RgbImage, Intrinsics), ColorError>>> = frames
        .par_iter()
        .map(|f| {
            let usable = f.world_from_camera.is_some() && f.color_from_depth.is_none();
            usable.then(|| {
                let color = f.color.pixels()?;
                let (w, h) = (f.depth.width, f.depth.height);
                let img =
                    image::imageops::resize(color, w, h, image::imageops::FilterType::Triangle);
                Ok((img, f.color_k.scaled_to(w, h)))
            })
        })
        .collect();
    let small: Vec<Option<(image::RgbImage, Intrinsics)>> = thumbs
        .into_iter()
        .zip(frames)
        .map(|(t, f)| match t? {
            Ok(t) => Some(t),
            Err(e) => {
                warnings.warn(
                    WarningStage::Decode,
                    WarningCode::FrameUnreadable,
                    format!("frame {}: {e}; the color cue leaves it out", f.index),
                );
                None
            }
        })
        .collect();
    (0..frames.len())
        .into_par_iter()
        .map(|i| {
            let f = &frames[i];
            let (Some(seg), None, Some((img, k)), Some(pose)) =
                (&segs[i], picks[i], &small[i], f.world_from_camera)
            else {
                return None;
            };
            let others: Vec<ParallaxView<'_>> = spread_views(i, &small)
                .into_iter()
                .filter_map(|j| {
                    let (img, k) = small[j].as_ref()?;
                    Some(ParallaxView {
                        color: img,
                        k: *k,
                        world_from_camera: frames[j].world_from_camera?,
                    })
                })
                .collect();
            let this = ParallaxView {
                color: img,
                k: *k,
                world_from_camera: pose,
            };
            let on_plane = OnPlane {
                depth: &f.depth,
                threshold_m: seg.plane_threshold_m,
            };
            parallax_mask(
                &this,
                &seg.plane,
                &on_plane,
                &others,
                &hints[i].hint,
                &f.color_k,
            )
        })
        .collect()
}

/// Up to four other usable views spread around the capture, so that the regions the object
/// hides from each of them (their "ghosts") do not line up.
fn spread_views<T>(i: usize, small: &[Option<T>]) -> Vec<usize> {
    let posed: Vec<usize> = (0..small.len())
        .filter(|&j| j != i && small[j].is_some())
        .collect();
    if posed.len() <= 4 {
        posed
    } else {
        (1..=4).map(|q| posed[(q * posed.len()) / 5]).collect()
    }
}
