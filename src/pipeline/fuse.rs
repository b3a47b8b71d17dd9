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

use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use super::detect::DepthView;
use crate::geometry::{convex_hull, median, min_area_rect, polygon_area, OrientedRect, Plane};
use crate::geometry::{Mask, VoxelGrid};

/// One frame's contribution.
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

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fused {
    /// `voxel_carving`, `silhouette_carving` (depth unusable) or `single_view`.
    pub method: String,
    /// For single views: `box`, `cylinder` or `rounded`.
    pub shape_prior: Option<String>,
    /// Enclosed volume (cavities filled).
    pub volume_m3: f64,
    /// The carved volume before filling (multi-view only).
    pub carved_volume_m3: Option<f64>,
    pub length_m: f64,
    pub width_m: f64,
    pub height_m: f64,
    pub voxel_m: Option<f64>,
    pub views: usize,
    /// Frames left out because their mask disagreed with the other views.
    pub dropped_frames: Vec<usize>,
    /// Support plane in the world frame (multi-view) or the camera frame (single view).
    pub plane: Plane,
    #[serde(skip)]
    pub grid: Option<VoxelGrid>,
    /// The carved grid before slice filling (shows the cavities the views revealed).
    #[serde(skip)]
    pub carved: Option<VoxelGrid>,
    /// Surface points in the world (or camera) frame, for the viewer.
    #[serde(skip)]
    pub points: Vec<[f32; 3]>,
}

/// The frame's plane in world coordinates.
fn plane_to_world(plane: &Plane, world_from_camera: &Isometry3<f64>) -> Option<Plane> {
    let n = world_from_camera.rotation * plane.n();
    let p = world_from_camera * Point3::from(-plane.n() * plane.d);
    let camera = world_from_camera.translation.vector;
    let mut pl = Plane::from_normal_point(n, p.coords)?;
    // Keep "positive = the camera's side".
    if pl.distance(&camera) < 0.0 {
        pl = Plane {
            normal: [-pl.normal[0], -pl.normal[1], -pl.normal[2]],
            d: -pl.d,
        };
    }
    Some(pl)
}

fn combine_planes(planes: &[Plane]) -> Option<Plane> {
    let first = planes.first()?.n();
    let mut n = Vector3::zeros();
    for p in planes {
        let pn = p.n();
        n += if pn.dot(&first) < 0.0 { -pn } else { pn };
    }
    let n = n.try_normalize(1e-12)?;
    let mut ds: Vec<f64> = planes
        .iter()
        .map(|p| {
            let on = -p.n() * p.d;
            -n.dot(&on)
        })
        .collect();
    let d = median(&mut ds)?;
    Some(Plane {
        normal: [n.x, n.y, n.z],
        d,
    })
}

/// The mask grown by one pixel into depth holes only: depth sensors drop the pixels at a
/// silhouette (mixed returns), and those belong to the object; pixels that measured the
/// background stay outside.
fn grow_into_holes(mask: &Mask, depth: &crate::geometry::DepthMap) -> Mask {
    let (w, h) = (mask.width as i64, mask.height as i64);
    let mut out = mask.clone();
    for y in 0..h {
        for x in 0..w {
            if mask.get(x as u32, y as u32) || depth.get(x as u32, y as u32) > 0.0 {
                continue;
            }
            let near = (-1..=1).any(|dy| {
                (-1..=1).any(|dx| {
                    let (nx, ny) = (x + dx, y + dy);
                    nx >= 0 && ny >= 0 && nx < w && ny < h && mask.get(nx as u32, ny as u32)
                })
            });
            out.data[(y * w + x) as usize] = near;
        }
    }
    out
}

/// Depth noise model (one sigma) used for the free-space tolerance.
fn depth_sigma(z: f64) -> f64 {
    0.001 + 0.0025 * z
}

/// Combines the frames; `min_views` posed frames are needed for carving.
pub fn fuse(frames: &[FuseFrame<'_>]) -> Result<Fused, String> {
    let posed: Vec<&FuseFrame<'_>> = frames
        .iter()
        .filter(|f| f.world_from_camera.is_some())
        .collect();
    if posed.len() >= 3 {
        carve(&posed)
    } else {
        single_view(frames)
    }
}

struct Projector {
    depth_from_world: Isometry3<f64>,
    k: crate::geometry::Intrinsics,
}

fn carve(frames: &[&FuseFrame<'_>]) -> Result<Fused, String> {
    let world_planes: Vec<Plane> = frames
        .iter()
        .filter_map(|f| plane_to_world(&f.plane, f.world_from_camera.as_ref()?))
        .collect();
    let plane = combine_planes(&world_planes).ok_or("no support plane")?;
    let (u0, v0, n) = plane.basis();

    // Object points (world) from frames with usable depth; ray–plane points otherwise.
    let mut solid = Vec::new();
    let mut floor = Vec::new();
    for f in frames {
        let Some(wc) = f.world_from_camera else {
            continue;
        };
        let (w, h) = (f.mask.width, f.mask.height);
        let step = 1 + (w * h / 40_000);
        for v in (0..h).step_by(step as usize) {
            for u in (0..w).step_by(step as usize) {
                if !f.mask.get(u, v) {
                    continue;
                }
                match (f.through_object, f.view.point(u, v)) {
                    (false, Some((p, _))) => solid.push((wc * Point3::from(p)).coords),
                    _ => {
                        let dir = f.view.color_from_depth.rotation
                            * Vector3::new(
                                (u as f64 - f.view.depth_k.cx) / f.view.depth_k.fx,
                                (v as f64 - f.view.depth_k.cy) / f.view.depth_k.fy,
                                1.0,
                            );
                        if let Some(p) = f.plane.intersect_ray(&dir) {
                            floor.push((wc * Point3::from(p)).coords);
                        }
                    }
                }
            }
        }
    }
    let seeds = if solid.len() >= 30 { &solid } else { &floor };
    if seeds.len() < 10 {
        return Err("too few object points to fuse".into());
    }
    let silhouette_only = solid.len() < 30;
    // Plane coordinates around the seeds' median.
    let mut xs: Vec<f64> = seeds.iter().map(|p| p.x).collect();
    let mut ys: Vec<f64> = seeds.iter().map(|p| p.y).collect();
    let mut zs: Vec<f64> = seeds.iter().map(|p| p.z).collect();
    let centre = Vector3::new(
        median(&mut xs).unwrap_or(0.0),
        median(&mut ys).unwrap_or(0.0),
        median(&mut zs).unwrap_or(0.0),
    );
    let origin = plane.project(&centre);
    let ab: Vec<[f64; 2]> = seeds
        .iter()
        .map(|p| [(p - origin).dot(&u0), (p - origin).dot(&v0)])
        .collect();
    // Robust footprint: drop the 1% farthest points.
    let mut dists: Vec<f64> = ab.iter().map(|q| q[0].hypot(q[1])).collect();
    let cut = {
        let mut d = dists.clone();
        d.sort_by(f64::total_cmp);
        d[(d.len() * 99) / 100]
    };
    let kept: Vec<[f64; 2]> = ab
        .iter()
        .zip(dists.iter_mut())
        .filter(|(_, d)| **d <= cut)
        .map(|(q, _)| *q)
        .collect();
    let rect = min_area_rect(&kept).ok_or("no footprint")?;
    let e1 = u0 * rect.axis[0] + v0 * rect.axis[1];
    let e2 = n.cross(&e1);
    let mut heights: Vec<f64> = solid.iter().map(|p| plane.distance(p)).collect();
    heights.sort_by(f64::total_cmp);
    let top = if silhouette_only {
        0.35
    } else {
        heights[(heights.len() * 98) / 100] * 1.25 + 0.01
    };
    let margin = 0.25 * rect.length.max(0.02) + 0.01;
    let (len, wid) = (rect.length + 2.0 * margin, rect.width + 2.0 * margin);
    let voxel = (len.max(wid).max(top) / 72.0).clamp(0.0015, 0.01);
    let dims = [
        (len / voxel).ceil() as usize,
        (wid / voxel).ceil() as usize,
        (top / voxel).ceil() as usize,
    ];
    let centre2 = origin + u0 * rect.centre[0] + v0 * rect.centre[1];
    let corner = centre2 - e1 * (len / 2.0) - e2 * (wid / 2.0);
    let mut grid = VoxelGrid {
        origin: [corner.x, corner.y, corner.z],
        axes: [[e1.x, e1.y, e1.z], [e2.x, e2.y, e2.z], [n.x, n.y, n.z]],
        voxel_m: voxel,
        dims,
        occupied: vec![true; dims[0] * dims[1] * dims[2]],
    };
    let projectors: Vec<(Projector, Mask, &FuseFrame<'_>)> = frames
        .iter()
        .filter_map(|f| {
            let wc = f.world_from_camera?;
            let world_from_depth = wc * f.view.color_from_depth;
            Some((
                Projector {
                    depth_from_world: world_from_depth.inverse(),
                    k: *f.view.depth_k,
                },
                grow_into_holes(f.mask, f.view.depth),
                *f,
            ))
        })
        .collect();
    // One view seeing a voxel outside the silhouette removes it (the visual hull); free
    // space needs two views, since a single depth reading can be an outlier. Color-cue
    // silhouettes (depth unusable) are noisier than depth masks: two views must agree.
    let nviews = projectors.len();
    let use_depth = !silhouette_only;
    let strict = Votes {
        outside: if silhouette_only && nviews >= 6 { 2 } else { 1 },
        free: if nviews >= 4 { 2 } else { 1 },
        use_depth,
    };
    // A first, lenient pass; a frame whose mask disagrees with the others (a wrong target, a
    // cue gone astray) is dropped before the strict pass.
    let lenient = Votes {
        outside: (nviews / 4).max(strict.outside + 1),
        ..strict
    };
    let mut dropped = Vec::new();
    let first = carve_cells(&grid, &projectors, &lenient, voxel);
    let mut hull = grid.clone();
    hull.occupied = first.iter().map(|c| c.0).collect();
    keep_largest(&mut hull);
    // The lenient hull bounds the object: refit the grid around it for finer voxels.
    if let Some(tight) = refit(&hull) {
        grid = tight;
    }
    let voxel = grid.voxel_m;
    let dims = grid.dims;
    let projectors = if nviews >= 6 {
        let (kept, out): (Vec<_>, Vec<_>) = projectors
            .into_iter()
            .partition(|(p, mask, _)| agreement(&hull, p, mask) >= 0.6);
        if kept.len() >= 4 {
            dropped = out.iter().map(|(_, _, f)| f.frame).collect();
            kept
        } else {
            kept.into_iter().chain(out).collect()
        }
    } else {
        projectors
    };
    let nviews = projectors.len();
    let cells = carve_cells(&grid, &projectors, &strict, voxel);
    if cells.len() != dims[0] * dims[1] * dims[2] {
        return Err("voxel carving failed".into());
    }
    grid.occupied = cells.iter().map(|c| c.0).collect();
    let surface = zero_crossings(&grid, &cells);
    // Keep the largest connected blob (noise can leave specks).
    keep_largest(&mut grid);
    let carved = grid.count() as f64 * voxel.powi(3);
    let carved_grid = grid.clone();
    grid.fill_slices();
    let volume = grid.count() as f64 * voxel.powi(3);
    if grid.count() == 0 {
        return Err("carving removed every voxel: the masks do not agree across views".into());
    }
    let (length, width, height) = if silhouette_only {
        grid_size(&grid)
    } else {
        points_size(&carved_grid, &surface)
            .or_else(|| points_size(&carved_grid, &solid))
            .unwrap_or_else(|| grid_size(&grid))
    };
    Ok(Fused {
        method: if silhouette_only {
            "silhouette_carving"
        } else {
            "voxel_carving"
        }
        .into(),
        shape_prior: None,
        volume_m3: volume,
        carved_volume_m3: Some(carved),
        length_m: length,
        width_m: width,
        height_m: height,
        voxel_m: Some(voxel),
        views: nviews,
        dropped_frames: dropped,
        plane,
        points: grid.surface(),
        grid: Some(grid),
        carved: Some(carved_grid),
    })
}

/// A grid with the same axes around the occupied voxels of `hull` (two voxels of margin), with
/// voxels sized for 72 along its longest side.
fn refit(hull: &VoxelGrid) -> Option<VoxelGrid> {
    let [nx, ny, nz] = hull.dims;
    let (mut lo, mut hi) = ([usize::MAX; 3], [0usize; 3]);
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                if hull.get(i, j, k) {
                    for (a, v) in [i, j, k].into_iter().enumerate() {
                        lo[a] = lo[a].min(v);
                        hi[a] = hi[a].max(v + 1);
                    }
                }
            }
        }
    }
    if lo[0] == usize::MAX {
        return None;
    }
    let s = hull.voxel_m;
    let axes = hull.axes.map(Vector3::from);
    // Extents in metres with a margin; the bottom stays on the plane.
    let from = [(lo[0] as f64 - 2.0) * s, (lo[1] as f64 - 2.0) * s, 0.0];
    let to = [
        (hi[0] as f64 + 2.0) * s,
        (hi[1] as f64 + 2.0) * s,
        (hi[2] as f64 + 2.0) * s,
    ];
    let ext = [to[0] - from[0], to[1] - from[1], to[2] - from[2]];
    let voxel = (ext.iter().cloned().fold(0.0, f64::max) / 72.0).clamp(0.0012, 0.01);
    let dims = ext.map(|e| (e / voxel).ceil() as usize);
    let origin = Vector3::from(hull.origin) + axes[0] * from[0] + axes[1] * from[1];
    Some(VoxelGrid {
        origin: [origin.x, origin.y, origin.z],
        axes: hull.axes,
        voxel_m: voxel,
        dims,
        occupied: vec![true; dims[0] * dims[1] * dims[2]],
    })
}

/// How many views must say so before a voxel is removed.
#[derive(Debug, Clone, Copy)]
struct Votes {
    outside: usize,
    free: usize,
    use_depth: bool,
}

/// One carving pass over the grid: per voxel, kept or not, and the truncated signed distance to
/// the measured surface averaged over the views that see it near the surface (positive in
/// front of it).
fn carve_cells(
    grid: &VoxelGrid,
    projectors: &[(Projector, Mask, &FuseFrame<'_>)],
    votes: &Votes,
    voxel: f64,
) -> Vec<(bool, f32, u8)> {
    let dims = grid.dims;
    let trunc = voxel + 3.0 * depth_sigma(0.5);
    let slices: Vec<usize> = (0..dims[2]).collect();
    let threads = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let per = dims[2].div_ceil(threads).max(1);
    let results: Vec<Vec<(bool, f32, u8)>> = std::thread::scope(|s| {
        let handles: Vec<_> = slices
            .chunks(per)
            .map(|ks| {
                s.spawn(move || {
                    let mut out = Vec::with_capacity(ks.len() * dims[0] * dims[1]);
                    for &k in ks {
                        for j in 0..dims[1] {
                            for i in 0..dims[0] {
                                out.push(carve_voxel(
                                    grid.centre(i, j, k),
                                    projectors,
                                    votes,
                                    voxel,
                                    trunc,
                                ));
                            }
                        }
                    }
                    out
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_default())
            .collect()
    });
    results.concat()
}

fn carve_voxel(
    x: Vector3<f64>,
    projectors: &[(Projector, Mask, &FuseFrame<'_>)],
    votes: &Votes,
    voxel: f64,
    trunc: f64,
) -> (bool, f32, u8) {
    let (mut seen, mut outside, mut free) = (0, 0, 0);
    let (mut sdf, mut weight) = (0.0f64, 0u8);
    for (p, mask, f) in projectors {
        let xd = p.depth_from_world * Point3::from(x);
        let Some((u, v)) = p.k.project(&xd.coords) else {
            continue;
        };
        let (ui, vi) = (u.round(), v.round());
        if ui < 0.0 || vi < 0.0 || ui >= p.k.width as f64 || vi >= p.k.height as f64 {
            continue;
        }
        seen += 1;
        let (ui, vi) = (ui as u32, vi as u32);
        if !mask.get(ui, vi) {
            outside += 1;
            if outside >= votes.outside {
                break;
            }
            continue;
        }
        if votes.use_depth && !f.through_object {
            let z = f.view.depth.get(ui, vi) as f64;
            if z > 0.0 {
                let d = z - xd.z;
                if d > 0.5 * voxel + 2.5 * depth_sigma(xd.z) {
                    free += 1;
                }
                if d > -trunc {
                    sdf += d.min(trunc);
                    weight = weight.saturating_add(1);
                }
            }
        }
    }
    let kept = seen >= 3 && outside < votes.outside && free < votes.free;
    let mean = if weight > 0 {
        (sdf / weight as f64) as f32
    } else {
        0.0
    };
    (kept, mean, weight)
}

/// Intersection over union of a frame's mask and the hull's projection into that frame.
fn agreement(hull: &VoxelGrid, p: &Projector, mask: &Mask) -> f64 {
    let mut proj = Mask::new(mask.width, mask.height);
    let [nx, ny, nz] = hull.dims;
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                if !hull.get(i, j, k) {
                    continue;
                }
                let xd = p.depth_from_world * Point3::from(hull.centre(i, j, k));
                let Some((u, v)) = p.k.project(&xd.coords) else {
                    continue;
                };
                let r = ((hull.voxel_m * p.k.fx / xd.z.max(1e-3)) / 2.0).ceil() as i64;
                for dv in -r..=r {
                    for du in -r..=r {
                        let (x, y) = (u.round() as i64 + du, v.round() as i64 + dv);
                        if x >= 0 && y >= 0 && (x as u32) < mask.width && (y as u32) < mask.height {
                            proj.data[y as usize * mask.width as usize + x as usize] = true;
                        }
                    }
                }
            }
        }
    }
    let (mut inter, mut union) = (0usize, 0usize);
    for (a, b) in proj.data.iter().zip(&mask.data) {
        inter += usize::from(*a && *b);
        union += usize::from(*a || *b);
    }
    if union == 0 {
        0.0
    } else {
        inter as f64 / union as f64
    }
}

fn keep_largest(grid: &mut VoxelGrid) {
    let [nx, ny, nz] = grid.dims;
    let mut label = vec![0u32; grid.occupied.len()];
    let mut best = (0u32, 0usize);
    let mut next = 0u32;
    let mut stack = Vec::new();
    for start in 0..grid.occupied.len() {
        if !grid.occupied[start] || label[start] != 0 {
            continue;
        }
        next += 1;
        label[start] = next;
        stack.push(start);
        let mut size = 0;
        while let Some(idx) = stack.pop() {
            size += 1;
            let i = idx % nx;
            let j = (idx / nx) % ny;
            let k = idx / (nx * ny);
            let mut push = |a: usize, b: usize, c: usize| {
                let t = grid.index(a, b, c);
                if grid.occupied[t] && label[t] == 0 {
                    label[t] = next;
                    stack.push(t);
                }
            };
            if i > 0 {
                push(i - 1, j, k);
            }
            if i + 1 < nx {
                push(i + 1, j, k);
            }
            if j > 0 {
                push(i, j - 1, k);
            }
            if j + 1 < ny {
                push(i, j + 1, k);
            }
            if k > 0 {
                push(i, j, k - 1);
            }
            if k + 1 < nz {
                push(i, j, k + 1);
            }
        }
        if size > best.1 {
            best = (next, size);
        }
    }
    for (o, l) in grid.occupied.iter_mut().zip(&label) {
        *o = *o && *l == best.0;
    }
}

/// Where the averaged signed distance changes sign between neighbouring voxels (both seen
/// near the surface): surface points with the noise of several views averaged out.
fn zero_crossings(grid: &VoxelGrid, cells: &[(bool, f32, u8)]) -> Vec<Vector3<f64>> {
    let [nx, ny, nz] = grid.dims;
    let axes = grid.axes.map(Vector3::from);
    let mut out = Vec::new();
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let a = cells[grid.index(i, j, k)];
                if a.2 < 2 {
                    continue;
                }
                let c = grid.centre(i, j, k);
                for (axis, (ii, jj, kk)) in
                    [(0, (i + 1, j, k)), (1, (i, j + 1, k)), (2, (i, j, k + 1))]
                {
                    if ii >= nx || jj >= ny || kk >= nz {
                        continue;
                    }
                    let b = cells[grid.index(ii, jj, kk)];
                    if b.2 < 2 || (a.1 > 0.0) == (b.1 > 0.0) {
                        continue;
                    }
                    let t = (a.1 / (a.1 - b.1)) as f64;
                    out.push(c + axes[axis] * (t * grid.voxel_m));
                }
            }
        }
    }
    out
}

/// Size from the measured surface points that lie in the carved hull: robust extents along
/// the grid's axes (the footprint's length and width) and the height of the top. More precise
/// than counting voxels, and flying pixels outside the hull do not count.
fn points_size(grid: &VoxelGrid, points: &[Vector3<f64>]) -> Option<(f64, f64, f64)> {
    let o = Vector3::from(grid.origin);
    let axes = grid.axes.map(Vector3::from);
    let inside: Vec<Vector3<f64>> = points
        .iter()
        .filter(|p| {
            let d = *p - o;
            let c = [d.dot(&axes[0]), d.dot(&axes[1]), d.dot(&axes[2])];
            let idx: Option<Vec<usize>> = (0..3)
                .map(|a| {
                    let i = (c[a] / grid.voxel_m).floor();
                    (i >= 0.0 && (i as usize) < grid.dims[a]).then_some(i as usize)
                })
                .collect();
            idx.is_some_and(|idx| grid.get(idx[0], idx[1], idx[2]))
        })
        .copied()
        .collect();
    robust_size(grid, &inside)
}

/// Length ≥ width and height of points in the frame of `grid`'s axes (the third up from the
/// support plane through `grid.origin`): the footprint's orientation refined on the points,
/// each extent from [`edge`].
fn robust_size(grid: &VoxelGrid, points: &[Vector3<f64>]) -> Option<(f64, f64, f64)> {
    let o = Vector3::from(grid.origin);
    let axes = grid.axes.map(Vector3::from);
    let mut coords: [Vec<f64>; 3] = [Vec::new(), Vec::new(), Vec::new()];
    for p in points {
        let d = p - o;
        for (a, c) in coords.iter_mut().enumerate() {
            c.push(d.dot(&axes[a]));
        }
    }
    if coords[0].len() < 50 {
        return None;
    }
    let q = |v: &mut [f64], f: f64| -> f64 {
        let n = ((v.len() - 1) as f64 * f).round() as usize;
        *v.select_nth_unstable_by(n, f64::total_cmp).1
    };
    let (lo, hi) = (0.003, 0.997);
    // The footprint's orientation, refined on the surface points: the angle whose robust
    // extents enclose the smallest area (coarse 3° steps, then 0.1°).
    let (xs, ys) = (&coords[0], &coords[1]);
    let mut buf = vec![0.0; xs.len()];
    let extents = |angle: f64, buf: &mut Vec<f64>| -> (f64, f64) {
        let (c, s) = (angle.cos(), angle.sin());
        for (b, (x, y)) in buf.iter_mut().zip(xs.iter().zip(ys)) {
            *b = c * x + s * y;
        }
        let e0 = q(buf, hi) - q(buf, lo);
        for (b, (x, y)) in buf.iter_mut().zip(xs.iter().zip(ys)) {
            *b = -s * x + c * y;
        }
        let e1 = q(buf, hi) - q(buf, lo);
        (e0, e1)
    };
    let area = |e: (f64, f64)| e.0 * e.1;
    let mut best = (0.0, extents(0.0, &mut buf));
    for step in 1..60 {
        let a = (step as f64 * 3.0).to_radians();
        let e = extents(a, &mut buf);
        if area(e) < area(best.1) {
            best = (a, e);
        }
    }
    let centre = best.0;
    for step in -30..=30 {
        let a = centre + (step as f64 * 0.1).to_radians();
        let e = extents(a, &mut buf);
        if area(e) < area(best.1) {
            best = (a, e);
        }
    }
    // The extents along the chosen axes, from the density peak at each end.
    let (c, sn) = (best.0.cos(), best.0.sin());
    let u: Vec<f64> = xs.iter().zip(ys).map(|(x, y)| c * x + sn * y).collect();
    let v: Vec<f64> = xs.iter().zip(ys).map(|(x, y)| -sn * x + c * y).collect();
    let e0 = edge(&u, true)? - edge(&u, false)?;
    let e1 = edge(&v, true)? - edge(&v, false)?;
    let height = edge(&coords[2], true)?;
    // A round footprint has no orientation, and the least-area angle only picks the
    // direction whose noise happens to be smallest: measure it in every direction instead.
    let widths: Vec<f64> = (0..18)
        .filter_map(|i| {
            let a = (i as f64 * 10.0).to_radians();
            let (c, s) = (a.cos(), a.sin());
            let w: Vec<f64> = xs.iter().zip(ys).map(|(x, y)| c * x + s * y).collect();
            Some(edge(&w, true)? - edge(&w, false)?)
        })
        .collect();
    let (wmin, wmax) = widths
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), w| (a.min(*w), b.max(*w)));
    // Any rectangle's extents vary with angle by far more (a square's by 41%).
    if widths.len() == 18 && wmax < 1.12 * wmin {
        let d = widths.iter().sum::<f64>() / widths.len() as f64;
        return Some((d, d, height));
    }
    let (l, w) = if e0 >= e1 { (e0, e1) } else { (e1, e0) };
    Some((l, w, height))
}

/// Where the surface ends along one axis, from the density of points in the outermost
/// centimetre. A flat face is a dense cluster at its position, with noise and corner
/// artefacts beyond it, and a cylinder piles up at its tangent: there the edge is the peak.
/// A sphere projects uniformly onto any axis (Archimedes) and has no peak: there the edge is
/// where the density falls to half the rim's inner level. The last point, or an outer
/// percentile, would be biased outward by the noise in every case.
fn edge(values: &[f64], upper: bool) -> Option<f64> {
    const RIM_M: f64 = 0.012;
    const BIN_M: f64 = 0.0005;
    if values.len() < 20 {
        return None;
    }
    let mut v: Vec<f64> = values.to_vec();
    let n = v.len() - 1;
    let k = if upper {
        (n as f64 * 0.998) as usize
    } else {
        (n as f64 * 0.002) as usize
    };
    let extreme = *v.select_nth_unstable_by(k, f64::total_cmp).1;
    // Bins run from the inside of the rim outwards.
    let sign = if upper { 1.0 } else { -1.0 };
    let start = extreme - sign * RIM_M;
    let bins = ((RIM_M + 0.003) / BIN_M).ceil() as usize;
    let mut hist = vec![0f64; bins];
    for x in values {
        let t = (x - start) * sign;
        if t >= 0.0 {
            let i = (t / BIN_M) as usize;
            if i < bins {
                hist[i] += 1.0;
            }
        }
    }
    let smooth: Vec<f64> = (0..bins)
        .map(|i| {
            let a = i.saturating_sub(2);
            let b = (i + 2).min(bins - 1);
            hist[a..=b].iter().sum::<f64>() / (b - a + 1) as f64
        })
        .collect();
    let inner = bins * 2 / 5;
    let mut plateau: Vec<f64> = smooth[..inner.max(1)].to_vec();
    let level = crate::geometry::median(&mut plateau).unwrap_or(0.0);
    if level <= 0.0 {
        return Some(extreme);
    }
    let (peak_i, peak) = smooth
        .iter()
        .enumerate()
        .skip(inner)
        .fold(
            (0, 0.0),
            |best, (i, v)| if *v > best.1 { (i, *v) } else { best },
        );
    let i = if peak >= 2.0 * level {
        // A face or a tangent: the outermost bin of the peak.
        (peak_i..bins)
            .take_while(|&i| smooth[i] >= 0.9 * peak)
            .last()
            .unwrap_or(peak_i)
    } else {
        (0..bins).rev().find(|&i| smooth[i] >= 0.5 * level)?
    };
    Some(start + sign * (i as f64 + 0.5) * BIN_M)
}

/// Footprint length ≥ width and height of the occupied voxels.
fn grid_size(grid: &VoxelGrid) -> (f64, f64, f64) {
    let [nx, ny, nz] = grid.dims;
    let mut cols = Vec::new();
    let mut top = 0;
    for j in 0..ny {
        for i in 0..nx {
            let mut any = false;
            for k in 0..nz {
                if grid.get(i, j, k) {
                    any = true;
                    top = top.max(k + 1);
                }
            }
            if any {
                let s = grid.voxel_m;
                // The four corners of the column, so that the rectangle covers whole cells.
                for (di, dj) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
                    cols.push([(i as f64 + di) * s, (j as f64 + dj) * s]);
                }
            }
        }
    }
    let r = min_area_rect(&cols).unwrap_or(OrientedRect {
        centre: [0.0, 0.0],
        axis: [1.0, 0.0],
        length: 0.0,
        width: 0.0,
    });
    (r.length, r.width, top as f64 * grid.voxel_m)
}

/// Single view: footprint and height from the visible points, volume from a shape prior.
fn single_view(frames: &[FuseFrame<'_>]) -> Result<Fused, String> {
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
        ("box", rect.length * rect.width * height)
    } else if flat_top > 0.12 {
        (
            "cylinder",
            std::f64::consts::PI / 4.0 * rect.length * rect.width * height,
        )
    } else {
        (
            "rounded",
            std::f64::consts::PI / 6.0 * rect.length * rect.width * height,
        )
    };
    let grid = prior_grid(prior, &plane, origin, &u0, &v0, &rect, height);
    Ok(Fused {
        method: "single_view".into(),
        shape_prior: Some(prior.into()),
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
    prior: &str,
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
                    "box" => true,
                    "cylinder" => x * x + y * y <= 1.0,
                    _ => x * x + y * y + z * z <= 1.0,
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

#[cfg(test)]
mod tests {
    use super::*;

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
        let (l, w, h) = grid_size(&g);
        assert!((l - 0.05).abs() < 1e-9 && (w - 0.05).abs() < 1e-9 && (h - 0.04).abs() < 1e-9);
    }
}
