//! Stage 4: one object estimate from the sampled frames.
//!
//! With camera poses, the frames are combined by voxel carving in a grid aligned with the
//! support plane and the object's footprint: a voxel is removed when, in at least two views
//! that see it, it falls outside the object's mask (silhouette) or in front of the measured
//! depth (free space). Depth carving is skipped in frames whose depth passes through the
//! object. The envelope is the carved volume with the holes of each horizontal slice filled
//! (the cavity of a cup counts, as it does for the density priors). When the posed views all
//! stand on one side of the object (the largest gap between their azimuths about the plane's
//! normal exceeds half a turn), no silhouette bounds its back: the single-view primitive of
//! the prompt view, fitted to the points of every view inside the carved hull and no larger
//! than the hull, is the estimate instead.
//!
//! Without poses, a single view is used: the object's points in the support-plane frame give
//! its footprint and height, and a shape prior chosen from the footprint (box, cylinder or
//! rounded) gives the volume. Where that view's depth passes through a round thing (a
//! glass, a clear cup), its silhouette on the plane gives it ([`silhouette`]).

pub mod carve;
pub mod primitive;
pub mod profile;
pub mod silhouette;
pub mod single;
pub mod size;

use nalgebra::Isometry3;
use rayon::prelude::*;

use super::detect::DepthView;
use crate::contracts::{
    FrameOutput, FuseMethod, Fused, RgbdFrame, WarningCode, WarningStage, Warnings,
};
use crate::geometry::{Mask, Plane};

/// One frame's contribution.
#[derive(Clone, Copy)]
pub struct FuseFrame<'a> {
    pub frame: usize,
    pub view: DepthView<'a>,
    /// The target mask on the depth grid.
    pub mask: &'a Mask,
    /// Support plane in this frame's color camera coordinates.
    pub plane: Plane,
    pub world_from_camera: Option<Isometry3<f64>>,
    /// Depth inside the mask reads the table behind the object.
    pub through_object: bool,
    /// The prompt box the target was cut in (color pixels), which bounds it.
    pub prompt_box: Option<[f64; 4]>,
    /// Height above the plane of what the target stands on, when the cut found it on
    /// another object.
    pub rests_on: Option<f64>,
    /// The user's prompt (given on the first frame) defined the target here.
    pub user_prompt: bool,
}

/// Why the frames give no shape (the text is the warning's, after "no volume: ").
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FuseError {
    #[error("no frame to measure")]
    NoFrame,
    #[error("no support plane")]
    NoSupportPlane,
    #[error("no footprint")]
    NoFootprint,
    #[error("too few object points to fuse")]
    TooFewPoints,
    #[error("too few object points with depth in any frame")]
    TooFewPointsWithDepth,
    #[error("too few object points above what it rests on")]
    TooFewPointsAboveSupport,
    #[error("no primitive fits the points")]
    NoPrimitive,
    #[error("voxel carving failed")]
    CarvingFailed,
    #[error("carving removed every voxel: the masks do not agree across views")]
    NothingLeft,
}

/// Combines the frames; `min_views` posed frames are needed for carving.
pub fn fuse(frames: &[FuseFrame<'_>], label: Option<&str>) -> Result<Fused, FuseError> {
    let posed: Vec<&FuseFrame<'_>> = frames
        .iter()
        .filter(|f| f.world_from_camera.is_some())
        .collect();
    if posed.len() >= 3 {
        let carved = carve::carve(&posed)?;
        let depth_seen = posed.iter().any(|f| !f.through_object);
        if depth_seen && largest_view_gap(&carved, &posed).is_some_and(|g| g > std::f64::consts::PI)
        {
            // Every view faces one side: no silhouette bounds the back, and the carved hull
            // runs back to the grid's edge. The prompt view's primitive completes the back
            // (the label's shape, the free space it sees), fitted to what every view sees
            // inside the carved hull. (Where depth passes through the object in every view,
            // the silhouettes alone are what there is.)
            if let Some(Ok(single)) = carved
                .grid
                .as_ref()
                .map(|hull| single::within_hull(frames, label, hull))
            {
                return Ok(within_carve(single, &carved));
            }
        }
        Ok(carved)
    } else {
        single::single_view(frames, label)
    }
}

/// The largest angle about the support plane's normal between the directions from the
/// object to consecutive cameras (radians): 2π for one view, below π when the views stand
/// on every side of it. None without points.
fn largest_view_gap(carved: &Fused, posed: &[&FuseFrame<'_>]) -> Option<f64> {
    if carved.points.is_empty() {
        return None;
    }
    let n = carved.points.len() as f64;
    let centre = carved
        .points
        .iter()
        .fold(nalgebra::Vector3::zeros(), |a, p| {
            a + nalgebra::Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64) / n
        });
    let (u, v, _) = carved.plane.basis();
    largest_gap(
        posed
            .iter()
            .filter_map(|f| f.world_from_camera.as_ref())
            .map(|wc| {
                let d = wc.translation.vector - centre;
                d.dot(&v).atan2(d.dot(&u))
            })
            .collect(),
    )
}

/// The largest angle between consecutive azimuths (radians) around the circle; None for
/// none.
fn largest_gap(mut az: Vec<f64>) -> Option<f64> {
    az.sort_by(f64::total_cmp);
    let wrap = az.first()? + std::f64::consts::TAU - az.last()?;
    Some(az.windows(2).map(|w| w[1] - w[0]).fold(wrap, f64::max))
}

/// A single view's estimate held inside the carved hull of all views: its volume no more
/// than the hull's enclosed volume (every view's silhouette and free space bound the object).
fn within_carve(mut single: Fused, carved: &Fused) -> Fused {
    let hull = carved.volume_m3;
    if single.volume_m3 > hull {
        let k = hull / single.volume_m3;
        single.volume_m3 = hull;
        single.surface_m2 *= k.powf(2.0 / 3.0);
    }
    if let Some(r) = single.volume_range_m3.as_mut() {
        r[1] = r[1].min(hull).max(single.volume_m3);
        r[0] = r[0].min(single.volume_m3);
    }
    single.method = FuseMethod::PrimitiveInHull;
    single.carved_volume_m3 = carved.carved_volume_m3;
    single.views = carved.views;
    single.dropped_frames = carved.dropped_frames.clone();
    single
}

/// What each frame with a detection contributes.
pub fn contributions<'a>(
    frames: &'a [RgbdFrame],
    outputs: &'a [FrameOutput],
) -> Vec<FuseFrame<'a>> {
    frames
        .iter()
        .zip(outputs)
        .filter_map(|(f, o)| {
            let d = o.detection.as_ref()?;
            Some(FuseFrame {
                frame: f.index,
                view: DepthView::of(f),
                mask: &d.mask,
                plane: d.plane,
                world_from_camera: f.world_from_camera,
                through_object: o.scale.as_ref().is_some_and(|s| s.through_object),
                prompt_box: d.prompt_box_px,
                rests_on: d.separation.as_ref().and_then(|s| s.rests_on_m),
                user_prompt: matches!(
                    d.target_from,
                    crate::contracts::stages::TargetFrom::UserRoi
                        | crate::contracts::stages::TargetFrom::UserPoint
                ),
            })
        })
        .collect()
}

/// The stage: all contributions combined, with a warning for each frame left out and for a
/// fusion that gives no volume.
pub fn fuse_stage(
    contributions: &[FuseFrame<'_>],
    label: Option<&str>,
    warnings: &mut Warnings,
) -> Option<Fused> {
    match fuse(contributions, label) {
        Ok(mut f) => {
            bound_by_prompts(&mut f, contributions, warnings);
            if f.method == FuseMethod::SilhouetteOnPlane
                && !contributions.iter().any(|c| c.through_object)
            {
                warnings.warn(
                    WarningStage::Fuse,
                    WarningCode::DepthThroughObject,
                    "the depth passes partly through the object (clear or translucent?): on its \
                     top it reads well below the height its silhouette gives, or it runs deeper \
                     along the line of sight than a round thing of its width can; it is \
                     measured from its silhouette on the plane"
                        .to_owned(),
                );
            }
            for d in &f.dropped_frames {
                warnings.push(
                    crate::contracts::Warning::new(
                        WarningStage::Fuse,
                        WarningCode::MaskInconsistent,
                        format!(
                            "frame {d}: its mask disagrees with the other views and was left \
                             out of the fusion"
                        ),
                    )
                    .at_frame(*d),
                );
            }
            Some(f)
        }
        Err(e) => {
            warnings.warn(
                WarningStage::Fuse,
                WarningCode::FusionFailed,
                format!("no volume: {e}"),
            );
            None
        }
    }
}

/// The largest extent a prompt box allows: the longest segment inside the box's frustum
/// between the object's near and far depths (2nd and 98th percentiles of its mask's depths),
/// plus 10% and a centimetre. Every point of the object projects into its silhouette, which
/// lies in the box, and lies between those depths, so no extent can be longer; an object
/// that recedes from the camera (a pack lying along the line of sight) may be longer than the
/// box is wide. The mask's points are taken as resting on the plane
/// ([`DepthView::point_resting_on`]).
pub fn prompt_bound(frame: &FuseFrame<'_>) -> Option<f64> {
    let r = frame.prompt_box?;
    let mut zs = Vec::new();
    for v in 0..frame.mask.height {
        for u in 0..frame.mask.width {
            if frame.mask.get(u, v) {
                if let Some(p) = frame.view.point_resting_on(u, v, &frame.plane) {
                    zs.push(p.z);
                }
            }
        }
    }
    if zs.is_empty() {
        return None;
    }
    let near = crate::geometry::quantile(&mut zs, 0.02).max(1e-3);
    let far = crate::geometry::quantile(&mut zs, 0.98).max(near);
    let k = frame.view.color_k;
    let corners = [(r[0], r[1]), (r[2], r[1]), (r[0], r[3]), (r[2], r[3])]
        .map(|(u, v)| ((u - k.cx) / k.fx, (v - k.cy) / k.fy));
    let mut vertices = Vec::with_capacity(8);
    for z in [near, far] {
        vertices.extend(
            corners
                .iter()
                .map(|(a, b)| nalgebra::Vector3::new(a * z, b * z, z)),
        );
    }
    let longest = vertices
        .iter()
        .flat_map(|a| vertices.iter().map(move |b| (a - b).norm()))
        .fold(0.0, f64::max);
    Some(longest * 1.1 + 0.01)
}

/// Holds the fused size to what the prompt boxes allow ([`prompt_bound`]), scaling the volume
/// with it, and warns when it had to.
fn bound_by_prompts(f: &mut Fused, contributions: &[FuseFrame<'_>], warnings: &mut Warnings) {
    let Some(bound) = contributions
        .iter()
        .filter_map(prompt_bound)
        .min_by(f64::total_cmp)
    else {
        return;
    };
    let before = (f.length_m, f.width_m, f.height_m);
    let mut ratio = 1.0;
    for e in [&mut f.length_m, &mut f.width_m, &mut f.height_m] {
        if *e > bound {
            ratio *= bound / *e;
            *e = bound;
        }
    }
    if ratio < 1.0 {
        f.volume_m3 *= ratio;
        f.surface_m2 *= ratio.powf(2.0 / 3.0);
        if let Some(r) = &mut f.volume_range_m3 {
            r[0] = r[0].min(f.volume_m3);
            r[1] = (r[1] * ratio).max(f.volume_m3);
        }
        warnings.warn(
            WarningStage::Fuse,
            WarningCode::SizeBounded,
            format!(
                "the fused size {:.1} x {:.1} x {:.1} cm is larger than the prompt box allows at \
                 the object's depth ({:.1} cm a side at most): held to it",
                before.0 * 100.0,
                before.1 * 100.0,
                before.2 * 100.0,
                bound * 100.0
            ),
        );
    }
}

/// Outer surface of an envelope of these extents and volume: a box's, scaled by the volume's
/// share of the box to the power 2/3 (exact for boxes, within 5% for cylinders and spheres).
pub fn envelope_area(length: f64, width: f64, height: f64, volume: f64) -> f64 {
    let v_box = (length * width * height).max(1e-12);
    2.0 * (length * width + length * height + width * height)
        * (volume / v_box).min(1.0).powf(2.0 / 3.0)
}

/// Each frame alone, through the single-view fusion (frames whose depth passes through the
/// object are left out): its frame number and shape.
pub fn single_view_shapes(
    contributions: &[FuseFrame<'_>],
    label: Option<&str>,
) -> Vec<(usize, Fused)> {
    contributions
        .par_iter()
        .filter(|fr| !fr.through_object)
        .filter_map(|fr| {
            let one = FuseFrame {
                world_from_camera: None,
                ..*fr
            };
            // Only the size and volume are used: no voxel grid.
            let single =
                single::measure(std::slice::from_ref(&one), label, single::Grid::None).ok()?;
            Some((fr.frame, single))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::VoxelGrid;

    #[test]
    fn views_on_one_side_leave_more_than_half_the_turn_unseen() {
        use std::f64::consts::{PI, TAU};
        let deg = |d: &[f64]| d.iter().map(|a| a.to_radians()).collect::<Vec<_>>();
        // A wrist camera's 30 degree pass: the rest of the turn is one gap.
        let pass = largest_gap(deg(&[-105.0, -100.0, -90.0, -75.0])).unwrap();
        assert!((pass - (TAU - 30f64.to_radians())).abs() < 1e-9, "{pass}");
        assert!(pass > PI);
        // An orbit, also across the branch cut of atan2 at +-180 degrees.
        let orbit = largest_gap(deg(&[170.0, -170.0, -90.0, 0.0, 90.0])).unwrap();
        assert!((orbit - 90f64.to_radians()).abs() < 1e-9, "{orbit}");
        // One view sees one side; none, nothing.
        assert_eq!(largest_gap(vec![0.3]), Some(TAU));
        assert_eq!(largest_gap(Vec::new()), None);
    }

    #[test]
    fn slice_filling_closes_a_cup() {
        let dims = [9, 9, 4];
        let mut g = VoxelGrid {
            origin: [0.0; 3],
            axes: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            voxel_m: 0.01,
            dims,
            occupied: vec![false; 9 * 9 * 4],
        };
        for k in 0..4 {
            for j in 2..7 {
                for i in 2..7 {
                    let wall = i == 2 || i == 6 || j == 2 || j == 6 || k == 0;
                    let idx = g.index(i, j, k);
                    g.occupied[idx] = wall;
                }
            }
        }
        let shell = g.count();
        g.fill_slices();
        assert_eq!(shell, 25 + 3 * 16);
        assert_eq!(g.count(), 4 * 25);
        let (l, w, h) = size::grid_size(&g);
        assert!((l - 0.05).abs() < 1e-9 && (w - 0.05).abs() < 1e-9 && (h - 0.04).abs() < 1e-9);
    }

    /// A 30 cm stick lying on the floor along the line of sight, 10 cm under a level camera,
    /// in a 10 x 15 pixel box (f = 100 px): its silhouette is small, but it recedes from 0.4 to
    /// 0.7 m. The bound once was the box's diagonal at the far depth (15 cm), which would have
    /// held the stick to half its length.
    #[test]
    fn the_prompt_bound_allows_an_object_that_recedes_along_the_line_of_sight() {
        use crate::geometry::{DepthMap, Intrinsics};
        use nalgebra::Vector3;
        let k = Intrinsics::square(100, 100.0);
        let mut depth = DepthMap::new(100, 100);
        let mut mask = Mask::new(100, 100);
        // The stick's top, 9 cm under the camera: row v sees it at z = 100 * 0.09 / (v - 50).
        for v in 63..73u32 {
            let z = 100.0 * 0.09 / (v as f64 - 50.0);
            for u in 48..53u32 {
                depth.set(u, v, z as f32);
                mask.data[(v * 100 + u) as usize] = true;
            }
        }
        let floor = Plane::from_normal_point(-Vector3::y(), Vector3::new(0.0, 0.1, 0.5)).unwrap();
        let frame = FuseFrame {
            frame: 0,
            view: DepthView {
                depth: &depth,
                depth_k: &k,
                color_k: &k,
                color_from_depth: Isometry3::identity(),
                up: None,
            },
            mask: &mask,
            plane: floor,
            world_from_camera: None,
            through_object: false,
            prompt_box: Some([45.0, 60.0, 55.0, 75.0]),
            rests_on: None,
            user_prompt: true,
        };
        let bound = prompt_bound(&frame).unwrap();
        // The stick's points span z 0.41-0.69 m here: the frustum between them is 30 cm deep.
        assert!(bound >= 0.29, "{bound}");
        assert!(bound < 0.45, "{bound}");
    }
}
