//! One view, without poses: the object's points in the support-plane frame, and the
//! primitive that best explains them (see [`super::primitive`]) for the hidden side and the
//! volume.

use nalgebra::Vector3;

use super::primitive::{choose, fit_all, hint_from_label, Fit};
use super::FuseFrame;
use crate::contracts::{FuseMethod, Fused, Primitive};
use crate::geometry::{quantile, VoxelGrid};

/// Single view: the fitted primitive's extents and volume.
pub fn single_view(frames: &[FuseFrame<'_>], label: Option<&str>) -> Result<Fused, String> {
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
    if pts.len() < 30 {
        return Err("too few object points with depth in any frame".into());
    }
    let origin = plane.project(&pts[0]);
    let to_plane = |p: &Vector3<f64>| {
        [
            (p - origin).dot(&u0),
            (p - origin).dot(&v0),
            plane.distance(p),
        ]
    };
    let local: Vec<[f64; 3]> = pts.iter().map(to_plane).collect();
    let camera = to_plane(&Vector3::zeros());
    let fits = fit_all(&local, camera);
    let fit =
        choose(&fits, label.and_then(hint_from_label)).ok_or("no primitive fits the points")?;
    let (c, s) = (fit.angle.cos(), fit.angle.sin());
    let e1 = u0 * c + v0 * s;
    let e2 = n.cross(&e1);
    let base = origin + u0 * fit.centre[0] + v0 * fit.centre[1];
    // The size is at least what is seen (a mug's handle, outside its cylinder), along the
    // primitive's own axes; the volume is the primitive's.
    let seen = |axis: &Vector3<f64>| {
        let mut t: Vec<f64> = pts.iter().map(|p| p.dot(axis)).collect();
        quantile(&mut t, 0.99) - quantile(&mut t, 0.01)
    };
    let [a, b, height] = fit.extents;
    let (a, b) = (a.max(seen(&e1)), b.max(seen(&e2)));
    let grid = primitive_grid(&fit, origin, &u0, &v0, &n);
    Ok(Fused {
        method: FuseMethod::SingleView,
        primitive: Some(Primitive {
            kind: fit.kind,
            residual_m: fit.residual_m,
            base_centre_m: [base.x, base.y, base.z],
            axes: [e1, e2, n].map(|v| [v.x, v.y, v.z]),
            extents_m: fit.extents,
        }),
        surface_m2: fit.surface_m2,
        volume_m3: fit.volume_m3,
        carved_volume_m3: None,
        length_m: a.max(b),
        width_m: a.min(b),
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

/// A voxel grid of the fitted primitive, for the cross-section images of a single view.
fn primitive_grid(
    fit: &Fit,
    origin: Vector3<f64>,
    u0: &Vector3<f64>,
    v0: &Vector3<f64>,
    n: &Vector3<f64>,
) -> VoxelGrid {
    let (c, s) = (fit.angle.cos(), fit.angle.sin());
    let e1 = u0 * c + v0 * s;
    let e2 = n.cross(&e1);
    let [l, w, h] = fit.extents;
    // The hull's footprint is not centred on the fit's axes: bound it.
    let (mut lo, mut hi) = ([-l / 2.0, -w / 2.0], [l / 2.0, w / 2.0]);
    for p in &fit.hull {
        let (dx, dy) = (p[0] - fit.centre[0], p[1] - fit.centre[1]);
        let q = [c * dx + s * dy, -s * dx + c * dy];
        for a in 0..2 {
            lo[a] = lo[a].min(q[a]);
            hi[a] = hi[a].max(q[a]);
        }
    }
    let span = [hi[0] - lo[0], hi[1] - lo[1]];
    let voxel = (span[0].max(span[1]).max(h) / 48.0).max(1e-4);
    let dims = [
        (span[0] / voxel).ceil().max(1.0) as usize,
        (span[1] / voxel).ceil().max(1.0) as usize,
        (h / voxel).ceil().max(1.0) as usize,
    ];
    let centre = origin + u0 * fit.centre[0] + v0 * fit.centre[1];
    let corner = centre + e1 * lo[0] + e2 * lo[1];
    let mut occupied = Vec::with_capacity(dims[0] * dims[1] * dims[2]);
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let p = corner
                    + e1 * ((i as f64 + 0.5) * voxel)
                    + e2 * ((j as f64 + 0.5) * voxel)
                    + n * ((k as f64 + 0.5) * voxel);
                let d = p - origin;
                occupied.push(fit.contains([d.dot(u0), d.dot(v0), d.dot(n)]));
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
