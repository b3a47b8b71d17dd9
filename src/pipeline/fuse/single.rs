//! One view, without poses: the object's points in the support-plane frame give its
//! footprint and height, and a shape prior chosen from the footprint (box, cylinder or
//! rounded) gives the volume.

use nalgebra::Vector3;

use super::size::robust_size;
use super::FuseFrame;
use crate::contracts::{FuseMethod, Fused, ShapePrior};
use crate::geometry::{convex_hull, min_area_rect, polygon_area, OrientedRect, Plane, VoxelGrid};

/// Single view: footprint and height from the visible points, volume from a shape prior.
pub fn single_view(frames: &[FuseFrame<'_>]) -> Result<Fused, String> {
    let f = frames
        .iter()
        .filter(|f| !f.through_object)
        .max_by_key(|f| f.mask.count())
        .or_else(|| frames.iter().max_by_key(|f| f.mask.count()))
        .ok_or("no frame to measure")?;
    let plane = f.plane;
    let (u0, v0, n) = plane.basis();
    // The silhouette's outer pixel ring is where sensors mix foreground and background
    // ("flying pixels" that smear the footprint backwards): it is left out.
    let inner = f.mask.erode(1);
    let inner = if inner.count() >= 30 {
        inner
    } else {
        f.mask.clone()
    };
    let mut pts = Vec::new();
    for v in 0..inner.height {
        for u in 0..inner.width {
            if inner.get(u, v) {
                if let Some((p, _)) = f.view.point(u, v) {
                    pts.push(p);
                }
            }
        }
    }
    if pts.len() < 10 {
        return Err("too few object points with depth in any frame".into());
    }
    let origin = plane.project(&pts[0]);
    let ab: Vec<[f64; 2]> = pts
        .iter()
        .map(|p| [(p - origin).dot(&u0), (p - origin).dot(&v0)])
        .collect();
    let mut hs: Vec<f64> = pts.iter().map(|p| plane.distance(p)).collect();
    hs.sort_by(f64::total_cmp);
    let rect = min_area_rect(&ab).ok_or("no footprint")?;
    // Robust extents along the footprint's axes, as for fused views.
    let e1 = u0 * rect.axis[0] + v0 * rect.axis[1];
    let e2 = n.cross(&e1);
    let frame = VoxelGrid {
        origin: [origin.x, origin.y, origin.z],
        axes: [[e1.x, e1.y, e1.z], [e2.x, e2.y, e2.z], [n.x, n.y, n.z]],
        voxel_m: 1.0,
        dims: [0, 0, 0],
        occupied: Vec::new(),
    };
    let (length, width, height) =
        robust_size(&frame, &pts).unwrap_or((rect.length, rect.width, hs[(hs.len() * 98) / 100]));
    let rect = OrientedRect {
        length,
        width,
        ..rect
    };
    let hull = convex_hull(&ab);
    let fill = polygon_area(&hull) / (rect.length * rect.width).max(1e-12);
    let flat_top = hs.iter().filter(|h| **h > 0.9 * height).count() as f64 / hs.len() as f64;
    let (prior, volume) = if fill > 0.9 {
        (ShapePrior::Box, rect.length * rect.width * height)
    } else if flat_top > 0.12 {
        (
            ShapePrior::Cylinder,
            std::f64::consts::PI / 4.0 * rect.length * rect.width * height,
        )
    } else {
        (
            ShapePrior::Rounded,
            std::f64::consts::PI / 6.0 * rect.length * rect.width * height,
        )
    };
    let grid = prior_grid(prior, &plane, origin, &u0, &v0, &rect, height);
    Ok(Fused {
        method: FuseMethod::SingleView,
        shape_prior: Some(prior),
        volume_m3: volume,
        carved_volume_m3: None,
        length_m: rect.length,
        width_m: rect.width,
        height_m: height,
        voxel_m: None,
        views: 1,
        dropped_frames: Vec::new(),
        plane,
        points: pts
            .iter()
            .map(|p| [p.x as f32, p.y as f32, p.z as f32])
            .collect(),
        carved: Some(grid.clone()),
        grid: Some(grid),
    })
}

/// A voxel grid of the prior shape, for the cross-section images of a single view.
fn prior_grid(
    prior: ShapePrior,
    plane: &Plane,
    origin: Vector3<f64>,
    u0: &Vector3<f64>,
    v0: &Vector3<f64>,
    rect: &OrientedRect,
    height: f64,
) -> VoxelGrid {
    let n = plane.n();
    let e1 = u0 * rect.axis[0] + v0 * rect.axis[1];
    let e2 = n.cross(&e1);
    let voxel = (rect.length.max(height) / 48.0).max(1e-4);
    let dims = [
        (rect.length / voxel).ceil().max(1.0) as usize,
        (rect.width / voxel).ceil().max(1.0) as usize,
        (height / voxel).ceil().max(1.0) as usize,
    ];
    let centre = origin + u0 * rect.centre[0] + v0 * rect.centre[1];
    let corner = centre - e1 * (rect.length / 2.0) - e2 * (rect.width / 2.0);
    let mut occupied = Vec::with_capacity(dims[0] * dims[1] * dims[2]);
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let x = ((i as f64 + 0.5) / dims[0] as f64) * 2.0 - 1.0;
                let y = ((j as f64 + 0.5) / dims[1] as f64) * 2.0 - 1.0;
                let z = ((k as f64 + 0.5) / dims[2] as f64) * 2.0 - 1.0;
                occupied.push(match prior {
                    ShapePrior::Box => true,
                    ShapePrior::Cylinder => x * x + y * y <= 1.0,
                    ShapePrior::Rounded => x * x + y * y + z * z <= 1.0,
                });
            }
        }
    }
    VoxelGrid {
        origin: [corner.x, corner.y, corner.z],
        axes: [[e1.x, e1.y, e1.z], [e2.x, e2.y, e2.z], [n.x, n.y, n.z]],
        voxel_m: voxel,
        dims,
        occupied,
    }
}
