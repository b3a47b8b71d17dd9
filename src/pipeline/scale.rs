//! Stage 3: metric scale, PhysQuantAgent's method.
//!
//! Erode the target mask by 5 px, take its four extreme points (min-x, max-x, min-y, max-y),
//! read each point's depth as the median of the non-zero depths in the 5x5 patch around it,
//! back-project with the pinhole model X = (u − cx)·Z/fx, Y = (v − cy)·Z/fy, and measure the
//! X and Y extents between the back-projected pairs.
//!
//! Two corrections, both reported next to the literal values:
//! - oblique length: an extent is the 3D distance between its two points, not its projection
//!   on the image plane, so a pair at different depths is not shortened;
//! - erosion: the eroded mask is 2·5 px narrower than the object, so each extent gets that
//!   width (and the half pixel at each end between a pixel centre and its edge) back at the
//!   pair's depth.
//!
//! When the depth inside the mask is missing or reads the support plane behind the object
//! (glass, reflective surfaces), the result is flagged `through_object` and the extents fall
//! back to the mask's footprint on the plane: every point takes the depth at which the mask's
//! lowest pixel (where the object meets the table) meets the plane. Depth near the plane
//! inside a rim that stands above it is an open vessel's floor (a bowl, a plate), not depth
//! through the object: through a glass, the rim reads the table behind it too.

use nalgebra::Vector3;
use rayon::prelude::*;

use super::detect::min_height;
use crate::contracts::units::length_text;
use crate::contracts::{
    DepthSource, Detection, ExtremePoint, FrameOutput, Fused, RgbdFrame, ScaleMethod, ScaleResult,
    Warning, WarningCode, WarningStage, Warnings,
};
use crate::geometry::raster::{register_depth_in, PlacedMask};
use crate::geometry::{median, DepthMap, Intrinsics, Mask, Plane};

pub const EROSION_PX: u32 = 5;
/// Width of the mask's rim that tells an open vessel's floor from depth through the object.
const RIM_PX: u32 = 3;
/// Half-size of the depth patch (5x5).
pub const PATCH_HALF: i64 = 2;
/// How far beyond the mask's box [`measure`] reads depth: the erosion and the widest patch.
const READ_MARGIN: u32 = EROSION_PX + 2 * PATCH_HALF as u32 + 2;

/// Depth at a color pixel: median of the non-zero values in a (2h+1)² patch.
fn patch_depth(depth: &DepthMap, u: f64, v: f64, half: i64) -> Option<f64> {
    let (cu, cv) = (u.round() as i64, v.round() as i64);
    let mut vals = Vec::with_capacity(((2 * half + 1) * (2 * half + 1)) as usize);
    for y in cv - half..=cv + half {
        for x in cu - half..=cu + half {
            if x >= 0 && y >= 0 && (x as u32) < depth.width && (y as u32) < depth.height {
                let z = depth.get(x as u32, y as u32);
                if z > 0.0 {
                    vals.push(z as f64);
                }
            }
        }
    }
    median(&mut vals)
}

/// The four extreme points of a mask; each is the middle of the pixels on its extreme row or
/// column.
fn extremes(mask: &Mask) -> Option<[[f64; 2]; 4]> {
    let bb = mask.bbox()?;
    let (x0, y0, x1, y1) = (bb[0], bb[1], bb[2] - 1, bb[3] - 1);
    let mid_of = |coords: Vec<u32>| -> f64 {
        let n = coords.len();
        if n == 0 {
            return 0.0;
        }
        coords[n / 2] as f64
    };
    let col = |x: u32| mid_of((y0..=y1).filter(|&y| mask.get(x, y)).collect());
    let row = |y: u32| mid_of((x0..=x1).filter(|&x| mask.get(x, y)).collect());
    Some([
        [x0 as f64, col(x0)],
        [x1 as f64, col(x1)],
        [row(y0), y0 as f64],
        [row(y1), y1 as f64],
    ])
}

/// The part of the color grid [`measure`] reads, [x0, y0, x1, y1): the mask's box grown by
/// [`READ_MARGIN`] (None for an empty mask).
fn read_window(mask: &PlacedMask) -> Option<[u32; 4]> {
    let bb = mask.bbox()?;
    Some([
        bb[0].saturating_sub(READ_MARGIN),
        bb[1].saturating_sub(READ_MARGIN),
        (bb[2] + READ_MARGIN).min(mask.width),
        (bb[3] + READ_MARGIN).min(mask.height),
    ])
}

/// Why a frame cannot be measured.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ScaleError {
    #[error("the mask is empty")]
    EmptyMask,
}

/// Measures one frame. `mask` and `depth` are on the color pixel grid.
pub fn measure(
    frame: usize,
    mask: &PlacedMask,
    depth: &DepthMap,
    k: &Intrinsics,
    plane: &Plane,
    plane_threshold_m: f64,
) -> Result<ScaleResult, ScaleError> {
    // Work on the mask's bounding box (plus the patch margin): a small part of a large frame.
    let Some([x0, y0, x1, y1]) = read_window(mask) else {
        return Err(ScaleError::EmptyMask);
    };
    let crop = mask.window(x0, y0, x1, y1);
    let total = crop.count();
    // Depth validity inside the (uneroded) mask.
    let h_min = min_height(plane_threshold_m);
    // The mask's rim (its outer RIM_PX pixels): an opaque open vessel (a bowl, a plate) shows
    // its floor near the plane inside a rim that stands above it; through a glass, the rim
    // reads the table or the wall behind as well.
    let core = crop.erode(RIM_PX);
    let (mut valid, mut behind, mut rim, mut rim_behind) = (0usize, 0usize, 0usize, 0usize);
    for (i, m) in crop.data.iter().enumerate() {
        if !*m {
            continue;
        }
        let (u, v) = (x0 + i as u32 % crop.width, y0 + i as u32 / crop.width);
        let z = depth.get(u, v);
        if z > 0.0 {
            valid += 1;
            let low = plane.distance(&k.back_project(u as f64, v as f64, z as f64)) < h_min;
            behind += low as usize;
            if !core.data[i] {
                rim += 1;
                rim_behind += low as usize;
            }
        }
    }
    let valid_fraction = valid as f64 / total as f64;
    let share = |n: usize, of: usize| if of > 0 { n as f64 / of as f64 } else { 1.0 };
    let behind_fraction = share(behind, valid);
    let through = valid_fraction < 0.25 || (behind_fraction > 0.5 && share(rim_behind, rim) > 0.5);

    let eroded = crop.erode(EROSION_PX);
    let eroded = if eroded.count() >= 4 {
        eroded
    } else {
        crop.clone()
    };
    let ex = extremes(&eroded)
        .ok_or(ScaleError::EmptyMask)?
        .map(|p| [p[0] + x0 as f64, p[1] + y0 as f64]);
    let erosion = if eroded.count() == crop.count() {
        0.0
    } else {
        EROSION_PX as f64
    };

    // Depth per extreme point.
    let contact = {
        let bottom = ex[3];
        let dir = Vector3::new(
            (bottom[0] - k.cx) / k.fx,
            (bottom[1] + erosion - k.cy) / k.fy,
            1.0,
        );
        plane.intersect_ray(&dir).map(|p| p.z)
    };
    let point = |px: [f64; 2]| -> ExtremePoint {
        let (z, src) = if through {
            (contact, contact.map(|_| DepthSource::Plane))
        } else if let Some(z) = patch_depth(depth, px[0], px[1], PATCH_HALF) {
            (Some(z), Some(DepthSource::Patch5))
        } else if let Some(z) = patch_depth(depth, px[0], px[1], 2 * PATCH_HALF + 1) {
            (Some(z), Some(DepthSource::Patch11))
        } else {
            (None, None)
        };
        ExtremePoint {
            px,
            depth_m: z,
            depth_source: src,
            point_m: z.map(|z| {
                let p = k.back_project(px[0], px[1], z);
                [p.x, p.y, p.z]
            }),
        }
    };
    let [a, b, c, d] = ex.map(point);
    let lengths =
        |p: &ExtremePoint, q: &ExtremePoint, f: f64, axis: usize| -> (Option<f64>, Option<f64>) {
            let (Some(pp), Some(qq), Some(zp), Some(zq)) =
                (p.point_m, q.point_m, p.depth_m, q.depth_m)
            else {
                return (None, None);
            };
            let (pv, qv) = (Vector3::from(pp), Vector3::from(qq));
            let z = 0.5 * (zp + zq);
            let literal = (pv[axis] - qv[axis]).abs();
            // Mask pixels cover [u − ½, u + ½]: the extreme pixel centres sit half a pixel inside
            // the silhouette, so one pixel is added besides the eroded width.
            let corrected = (pv - qv).norm() + (2.0 * erosion + 1.0) * z / f;
            (Some(corrected), Some(literal))
        };
    let (x, lx) = lengths(&b, &a, k.fx, 0);
    let (y, ly) = lengths(&d, &c, k.fy, 1);
    Ok(ScaleResult {
        frame,
        min_x: a,
        max_x: b,
        min_y: c,
        max_y: d,
        extent_x_m: x,
        extent_y_m: y,
        literal_x_m: lx,
        literal_y_m: ly,
        depth_valid_fraction: valid_fraction,
        depth_behind_fraction: behind_fraction,
        through_object: through,
        method: if through {
            ScaleMethod::PlaneFootprint
        } else {
            ScaleMethod::Depth
        },
    })
}

/// The stage: every detected frame measured on its depth in color pixels, with warnings for
/// depth that passes through the object, holes at the extreme points, and failures.
/// The factor by which the scale tool's lengths may differ from the 3D size.
pub const PLAUSIBLE_FACTOR: f64 = 1.5;

/// A disagreement between a frame's image-plane extents and the fused size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Doubt {
    /// The scale tool's two extents, larger first.
    pub image_m: [f64; 2],
    /// The fused shape's sides, largest first.
    pub size_m: [f64; 3],
    pub factor: f64,
}

impl Doubt {
    pub fn message(&self) -> String {
        format!(
            "the scale tool's lengths ({} and {}) disagree with the 3D size ({}) by a factor \
             of {:.1}",
            length_text(self.image_m[0]),
            length_text(self.image_m[1]),
            self.sides(),
            self.factor
        )
    }

    fn sides(&self) -> String {
        self.size_m.map(length_text).join(" x ")
    }

    /// For the image: what the 3D stage measured.
    pub fn short(&self) -> String {
        format!("3D size {}", self.sides())
    }
}

/// When a frame's image-plane extents disagree with the fused size. The scale tool's
/// lengths join two points of the object, so neither can exceed the shape's diagonal; and
/// any view of a box shows at least its middle side, so the larger of them cannot fall
/// short of it. Beyond [`PLAUSIBLE_FACTOR`] either way, the lengths are in doubt.
pub fn implausible(scale: &ScaleResult, fused: &Fused) -> Option<Doubt> {
    let (x, y) = (scale.extent_x_m?, scale.extent_y_m?);
    let mut sides = [fused.length_m, fused.width_m, fused.height_m];
    sides.sort_by(|a, b| b.total_cmp(a));
    let diagonal = sides.iter().map(|v| v * v).sum::<f64>().sqrt();
    let image = [x.max(y), x.min(y)];
    let factor = (image[0] / diagonal.max(1e-9))
        .max(sides[1] / image[0].max(1e-9))
        .max(1.0);
    (factor > PLAUSIBLE_FACTOR).then_some(Doubt {
        image_m: image,
        size_m: sides,
        factor,
    })
}

/// The doubt on the frame whose scale image a model is shown, when its lengths are
/// implausible, with its warning.
pub fn check_plausible(
    outputs: &[FrameOutput],
    reference: Option<usize>,
    fused: Option<&Fused>,
    warnings: &mut Warnings,
) -> Option<Doubt> {
    let (o, f) = reference.map(|r| &outputs[r]).zip(fused)?;
    let doubt = implausible(o.scale.as_ref()?, f)?;
    warnings.push(
        Warning::new(
            WarningStage::Scale,
            WarningCode::ScaleImplausible,
            doubt.message(),
        )
        .at_frame(o.index),
    );
    Some(doubt)
}

pub fn measure_frames(
    frames: &[RgbdFrame],
    detections: &[Option<Detection>],
    warnings: &mut Warnings,
) -> Vec<Option<ScaleResult>> {
    let measured: Vec<(Option<ScaleResult>, Option<Warning>)> = frames
        .par_iter()
        .zip(detections)
        .map(|(f, d)| match d {
            Some(det) => measure_frame(f, det),
            None => (None, None),
        })
        .collect();
    measured
        .into_iter()
        .map(|(s, w)| {
            warnings.extend(w);
            s
        })
        .collect()
}

fn measure_frame(f: &RgbdFrame, det: &Detection) -> (Option<ScaleResult>, Option<Warning>) {
    // Depth in color pixels where `measure` reads it.
    let window = read_window(&det.mask_color).unwrap_or_default();
    let depth_color = register_depth_in(
        &f.depth,
        &f.depth_k,
        &f.color_k,
        f.color_from_depth.as_ref(),
        window,
    );
    let warn = |code, message: String| {
        Some(Warning::new(WarningStage::Scale, code, message).at_frame(f.index))
    };
    match measure(
        f.index,
        &det.mask_color,
        &depth_color,
        &f.color_k,
        &det.plane,
        det.plane_threshold_m,
    ) {
        Ok(s) => {
            let w = if s.through_object {
                let why = if s.depth_valid_fraction < 0.25 {
                    format!(
                        "only {:.0}% of the mask has depth",
                        100.0 * s.depth_valid_fraction
                    )
                } else {
                    format!(
                        "{:.0}% of the depth inside the mask lies on or behind the support plane",
                        100.0 * s.depth_behind_fraction
                    )
                };
                warn(
                    WarningCode::DepthThroughObject,
                    format!(
                        "frame {}: {why}: the depth passes through the object (transparent or \
                         reflective?); the extents use the mask's footprint on the plane",
                        f.index
                    ),
                )
            } else if [&s.min_x, &s.max_x, &s.min_y, &s.max_y]
                .iter()
                .any(|p| p.depth_source != Some(DepthSource::Patch5))
            {
                warn(
                    WarningCode::DepthHoles,
                    format!(
                        "frame {}: an extreme point has no depth in its 5x5 patch; a wider patch \
                         was used or the extent is unknown",
                        f.index
                    ),
                )
            } else {
                None
            };
            (Some(s), w)
        }
        Err(e) => (
            None,
            warn(WarningCode::ScaleFailed, format!("frame {}: {e}", f.index)),
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sized(l: f64, w: f64, h: f64) -> Fused {
        Fused {
            volume_range_m3: None,
            method: crate::contracts::FuseMethod::SingleView,
            primitive: None,
            surface_m2: 0.0,
            volume_m3: l * w * h,
            carved_volume_m3: None,
            length_m: l,
            width_m: w,
            height_m: h,
            voxel_m: None,
            views: 1,
            dropped_frames: Vec::new(),
            plane: Plane {
                normal: [0.0, 0.0, 1.0],
                d: 0.0,
            },
            grid: None,
            carved: None,
            points: Vec::new(),
        }
    }

    fn extents(x: f64, y: f64) -> ScaleResult {
        let p = ExtremePoint {
            px: [0.0, 0.0],
            depth_m: None,
            depth_source: None,
            point_m: None,
        };
        ScaleResult {
            frame: 0,
            min_x: p.clone(),
            max_x: p.clone(),
            min_y: p.clone(),
            max_y: p,
            extent_x_m: Some(x),
            extent_y_m: Some(y),
            literal_x_m: Some(x),
            literal_y_m: Some(y),
            depth_valid_fraction: 1.0,
            depth_behind_fraction: 0.0,
            through_object: false,
            method: ScaleMethod::Depth,
        }
    }

    #[test]
    fn scale_lengths_are_doubted_only_beyond_what_a_view_of_the_shape_allows() {
        let cracker_box = sized(0.16, 0.06, 0.21);
        // Seen obliquely: the diagonal across the image, the height and the top's depth.
        assert_eq!(implausible(&extents(0.2, 0.24), &cracker_box), None);
        // Face on, or end on.
        assert_eq!(implausible(&extents(0.16, 0.21), &cracker_box), None);
        assert_eq!(implausible(&extents(0.06, 0.21), &cracker_box), None);
        // Longer than the box's diagonal (27 cm) by more than 1.5.
        let long = implausible(&extents(0.45, 0.2), &cracker_box).unwrap();
        assert!((long.factor - 0.45 / 0.2707).abs() < 0.01, "{long:?}");
        // Shorter than its middle side by more than 1.5.
        let short = implausible(&extents(0.09, 0.05), &cracker_box).unwrap();
        assert!((short.factor - 0.16 / 0.09).abs() < 0.01, "{short:?}");
        assert!(
            short.message().contains("21 cm x 16 cm x 6.0 cm"),
            "{}",
            short.message()
        );
        // An unknown extent is no evidence either way.
        let mut half = extents(0.45, 0.2);
        half.extent_y_m = None;
        assert_eq!(implausible(&half, &cracker_box), None);
    }

    fn k() -> Intrinsics {
        Intrinsics {
            width: 200,
            height: 200,
            fx: 200.0,
            fy: 200.0,
            cx: 99.5,
            cy: 99.5,
        }
    }

    /// A fronto-parallel plate 40 px wide at 0.5 m in front of a wall at 1 m.
    fn scene(plate_depth: f32) -> (PlacedMask, DepthMap, Plane) {
        let mut mask = Mask::new(200, 200);
        let mut depth = DepthMap::new(200, 200);
        for y in 0..200 {
            for x in 0..200 {
                let inside = (80..120).contains(&x) && (60..140).contains(&y);
                mask.data[y * 200 + x] = inside;
                depth.set(x as u32, y as u32, if inside { plate_depth } else { 1.0 });
            }
        }
        let plane = Plane::from_normal_point(Vector3::z(), Vector3::new(0.0, 0.0, 1.0)).unwrap();
        (PlacedMask::from_mask(&mask), depth, plane)
    }

    #[test]
    fn extents_add_back_the_erosion() {
        let (mask, depth, plane) = scene(0.5);
        let r = measure(0, &mask, &depth, &k(), &plane, 0.005).unwrap();
        // 40 px at 0.5 m and f = 200: 0.1 m; 80 px: 0.2 m.
        let x = r.extent_x_m.unwrap();
        let y = r.extent_y_m.unwrap();
        assert!((x - 0.1).abs() < 0.003, "{x}");
        assert!((y - 0.2).abs() < 0.003, "{y}");
        // The literal value is 10 px short (and one more: extreme pixel centres).
        assert!((r.literal_x_m.unwrap() - 0.0725).abs() < 0.003);
        assert!(!r.through_object);
        assert_eq!(r.min_x.depth_source, Some(DepthSource::Patch5));
    }

    #[test]
    fn an_open_vessels_floor_on_the_plane_is_not_depth_through_it() {
        // A bowl seen from above: its floor reads the plane's depth, its rim (the outer 6 px)
        // stands 4 cm in front of it.
        let (mask, mut depth, plane) = scene(1.0);
        for y in 60..140u32 {
            for x in 80..120u32 {
                if !(86..114).contains(&x) || !(66..134).contains(&y) {
                    depth.set(x, y, 0.96);
                }
            }
        }
        let r = measure(0, &mask, &depth, &k(), &plane, 0.005).unwrap();
        assert!(r.depth_behind_fraction > 0.5, "{}", r.depth_behind_fraction);
        assert!(!r.through_object);
        assert_eq!(r.method, ScaleMethod::Depth);
    }

    #[test]
    fn depth_through_the_object_is_flagged_and_falls_back_to_the_plane() {
        let (mask, depth, plane) = scene(1.0);
        let r = measure(0, &mask, &depth, &k(), &plane, 0.005).unwrap();
        assert!(r.through_object);
        assert_eq!(r.method, ScaleMethod::PlaneFootprint);
        assert_eq!(r.min_x.depth_source, Some(DepthSource::Plane));
        assert!(r.depth_behind_fraction > 0.99);
    }
}
