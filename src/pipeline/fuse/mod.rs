//! Stage 4: one object estimate from the sampled frames.
//!
//! With camera poses, the frames are combined by voxel carving in a grid aligned with the
//! support plane and the object's footprint: a voxel is removed when, in at least two views
//! that see it, it falls outside the object's mask (silhouette) or in front of the measured
//! depth (free space). Depth carving is skipped in frames whose depth passes through the
//! object. The envelope is the carved volume with the holes of each horizontal slice filled
//! (the cavity of a cup counts, as it does for the density priors).
//!
//! Without poses, a single view is used: the object's points in the support-plane frame give
//! its footprint and height, and a shape prior chosen from the footprint (box, cylinder or
//! rounded) gives the volume.

pub mod carve;
pub mod primitive;
pub mod single;
pub mod size;

use nalgebra::Isometry3;
use rayon::prelude::*;

use super::detect::DepthView;
use crate::contracts::{FrameOutput, Fused, RgbdFrame, WarningCode, WarningStage, Warnings};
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
}

/// Combines the frames; `min_views` posed frames are needed for carving.
pub fn fuse(frames: &[FuseFrame<'_>], label: Option<&str>) -> Result<Fused, String> {
    let posed: Vec<&FuseFrame<'_>> = frames
        .iter()
        .filter(|f| f.world_from_camera.is_some())
        .collect();
    if posed.len() >= 3 {
        carve::carve(&posed)
    } else {
        single::single_view(frames, label)
    }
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
        Ok(f) => {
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
            let single = fuse(std::slice::from_ref(&one), label).ok()?;
            Some((fr.frame, single))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::VoxelGrid;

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
}
