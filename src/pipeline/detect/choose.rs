//! Which component is the target: the one under the box, under the point, nearest the image
//! centre; and, with camera poses, the same object in every view (cross-view consensus).

use nalgebra::{Point3, Vector3};

use super::segment::{Component, Segmentation};
use crate::contracts::{RgbdFrame, TargetHint};
use crate::geometry::{median, Intrinsics};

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

/// Across frames with poses, the target is the same object: when no frame has a box, picks
/// that lie away from the median world position of all picks are re-chosen near it.
pub fn agree_across_views(
    frames: &[RgbdFrame],
    segs: &[Option<Segmentation>],
    hints: &[super::FrameHint],
    picks: &mut [Option<usize>],
) {
    if !(hints.iter().all(|h| h.hint.roi.is_none())
        && frames.iter().all(|f| f.world_from_camera.is_some()))
    {
        return;
    }
    let world: Vec<Vector3<f64>> = frames
        .iter()
        .zip(segs)
        .zip(picks.iter())
        .filter_map(|((f, s), c)| {
            let c = &s.as_ref()?.components[(*c)?];
            Some((f.world_from_camera? * Point3::from(Vector3::from(c.centroid))).coords)
        })
        .collect();
    if world.len() < 3 {
        return;
    }
    let med = |k: usize| {
        let mut v: Vec<f64> = world.iter().map(|p| p[k]).collect();
        median(&mut v).unwrap_or(0.0)
    };
    let m = Vector3::new(med(0), med(1), med(2));
    for (((f, s), c), h) in frames.iter().zip(segs).zip(picks.iter_mut()).zip(hints) {
        let (Some(s), Some(pose)) = (s, f.world_from_camera) else {
            continue;
        };
        let pc = pose.inverse() * Point3::from(m);
        if let Some(px) = f.color_k.project(&pc.coords) {
            let again = choose(s, &h.hint, &f.color_k, Some(px));
            if again.is_some() && again != *c {
                tracing::info!(
                    "frame {}: target re-chosen to match the other views",
                    f.index
                );
                *c = again;
            }
        }
    }
}
