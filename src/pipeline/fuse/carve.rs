//! Voxel carving of posed frames: a voxel is removed when a view sees it outside the object's
//! mask (silhouette) or enough views see it in front of the measured depth (free space); the
//! signed distance averaged over the views places the surfaces the sizes are read from.

use nalgebra::{Isometry3, Point3, Vector3};
use rayon::prelude::*;

use super::size::{grid_size, points_size};
use super::{FuseError, FuseFrame};
use crate::contracts::{FuseMethod, Fused};
use crate::geometry::{median, min_area_rect, DepthMap, Mask, Plane, VoxelGrid};

/// Voxel carving of three or more posed frames.
pub fn carve(frames: &[&FuseFrame<'_>]) -> Result<Fused, FuseError> {
    let world_planes: Vec<Plane> = frames
        .iter()
        .filter_map(|f| {
            // In the world, positive is still the camera's side.
            let wc = f.world_from_camera.as_ref()?;
            f.plane.in_frame(wc, &wc.translation.vector)
        })
        .collect();
    let plane = combine_planes(&world_planes).ok_or(FuseError::NoSupportPlane)?;
    let (solid, floor) = object_points(frames);
    let seeds = if solid.len() >= 30 { &solid } else { &floor };
    if seeds.len() < 10 {
        return Err(FuseError::TooFewPoints);
    }
    let silhouette_only = solid.len() < 30;
    let grid = initial_grid(&plane, seeds, &solid, silhouette_only)?;
    let projectors = projectors(frames);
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
    let (mut grid, projectors, dropped) = lenient_pass(grid, projectors, &strict);
    let voxel = grid.voxel_m;
    let dims = grid.dims;
    let nviews = projectors.len();
    let cells = carve_cells(&grid, &projectors, &strict, voxel);
    if cells.len() != dims[0] * dims[1] * dims[2] {
        return Err(FuseError::CarvingFailed);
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
        return Err(FuseError::NothingLeft);
    }
    let (length, width, height) = if silhouette_only {
        grid_size(&grid)
    } else {
        points_size(&carved_grid, &surface)
            .or_else(|| points_size(&carved_grid, &solid))
            .unwrap_or_else(|| grid_size(&grid))
    };
    Ok(Fused {
        volume_range_m3: None,
        method: if silhouette_only {
            FuseMethod::SilhouetteCarving
        } else {
            FuseMethod::VoxelCarving
        },
        primitive: None,
        surface_m2: super::envelope_area(length, width, height, volume),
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

/// Object points (world) from frames with usable depth, and ray–plane points of the mask
/// where depth passes through the object.
fn object_points(frames: &[&FuseFrame<'_>]) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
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
                        if let Some(p) = f.view.ray_on_plane(u, v, &f.plane) {
                            floor.push((wc * Point3::from(p)).coords);
                        }
                    }
                }
            }
        }
    }
    (solid, floor)
}

/// The first grid: aligned with the seeds' robust footprint on the plane, with a margin, up to
/// above the highest solid point (35 cm for silhouettes alone), 72 voxels along its longest
/// side.
fn initial_grid(
    plane: &Plane,
    seeds: &[Vector3<f64>],
    solid: &[Vector3<f64>],
    silhouette_only: bool,
) -> Result<VoxelGrid, FuseError> {
    let (u0, v0, n) = plane.basis();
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
    let rect = min_area_rect(&kept).ok_or(FuseError::NoFootprint)?;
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
    Ok(VoxelGrid {
        origin: [corner.x, corner.y, corner.z],
        axes: [[e1.x, e1.y, e1.z], [e2.x, e2.y, e2.z], [n.x, n.y, n.z]],
        voxel_m: voxel,
        dims,
        occupied: vec![true; dims[0] * dims[1] * dims[2]],
    })
}

/// What carving needs of each posed frame: its projection, its mask grown into the depth
/// holes at its silhouette, the farthest depth around each pixel ([`farthest_nearby`]), the
/// frame.
type View<'f, 'a> = (Projector, Mask, DepthMap, &'f FuseFrame<'a>);

fn projectors<'f, 'a>(frames: &[&'f FuseFrame<'a>]) -> Vec<View<'f, 'a>> {
    frames
        .par_iter()
        .filter_map(|f| {
            let wc = f.world_from_camera?;
            let world_from_depth = wc * f.view.color_from_depth;
            Some((
                Projector {
                    depth_from_world: world_from_depth.inverse(),
                    k: *f.view.depth_k,
                },
                grow_into_holes(f.mask, f.view.depth),
                farthest_nearby(f.view.depth),
                *f,
            ))
        })
        .collect()
}

/// A first, lenient pass; a frame whose mask disagrees with the others (a wrong target, a
/// cue gone astray) is dropped before the strict pass. The lenient hull bounds the object:
/// the grid is refitted around it for finer voxels. Returns the grid, the views kept and the
/// frames dropped.
fn lenient_pass<'f, 'a>(
    grid: VoxelGrid,
    projectors: Vec<View<'f, 'a>>,
    strict: &Votes,
) -> (VoxelGrid, Vec<View<'f, 'a>>, Vec<usize>) {
    let nviews = projectors.len();
    let lenient = Votes {
        outside: (nviews / 4).max(strict.outside + 1),
        ..*strict
    };
    let mut dropped = Vec::new();
    let first = carve_cells(&grid, &projectors, &lenient, grid.voxel_m);
    let mut hull = grid.clone();
    hull.occupied = first.iter().map(|c| c.0).collect();
    keep_largest(&mut hull);
    let grid = refit(&hull).unwrap_or(grid);
    let projectors = if nviews >= 6 {
        // Each view's agreement on all cores (each paints the hull into a mask of its own).
        let agrees: Vec<bool> = projectors
            .par_iter()
            .map(|(p, mask, _, _)| agreement(&hull, p, mask) >= 0.6)
            .collect();
        let (mut kept, mut out) = (Vec::new(), Vec::new());
        for (view, agrees) in projectors.into_iter().zip(agrees) {
            if agrees {
                kept.push(view);
            } else {
                out.push(view);
            }
        }
        if kept.len() >= 4 {
            dropped = out.iter().map(|(_, _, _, f)| f.frame).collect();
            kept
        } else {
            kept.into_iter().chain(out).collect()
        }
    } else {
        projectors
    };
    (grid, projectors, dropped)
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
/// front of it). Slices run in parallel; the result is in the grid's order.
fn carve_cells(
    grid: &VoxelGrid,
    projectors: &[View<'_, '_>],
    votes: &Votes,
    voxel: f64,
) -> Vec<(bool, f32, u8)> {
    let dims = grid.dims;
    let trunc = voxel + 3.0 * depth_sigma(0.5);
    (0..dims[2])
        .into_par_iter()
        .flat_map_iter(|k| {
            (0..dims[1]).flat_map(move |j| {
                (0..dims[0]).map(move |i| {
                    carve_voxel(grid.centre(i, j, k), projectors, votes, voxel, trunc)
                })
            })
        })
        .collect()
}

fn carve_voxel(
    x: Vector3<f64>,
    projectors: &[View<'_, '_>],
    votes: &Votes,
    voxel: f64,
    trunc: f64,
) -> (bool, f32, u8) {
    let (mut seen, mut outside, mut free) = (0, 0, 0);
    let (mut sdf, mut weight) = (0.0f64, 0u8);
    for (p, mask, far, f) in projectors {
        let xd = p.depth_from_world * Point3::from(x);
        let Some((u, v)) = p.k.project(&xd.coords) else {
            continue;
        };
        let (Some(ui), Some(vi)) = (pixel_index(u), pixel_index(v)) else {
            continue;
        };
        if ui >= p.k.width || vi >= p.k.height {
            continue;
        }
        if !mask.get(ui, vi) {
            if hidden(far, ui, vi, xd.z, voxel) {
                // Another thing stands in front of the voxel there: the view cannot tell.
                continue;
            }
            seen += 1;
            outside += 1;
            if outside >= votes.outside {
                break;
            }
            continue;
        }
        seen += 1;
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

/// The pixel a coordinate rounds to (`x.round()`), None left of or above the image (x ≤ −0.5,
/// or NaN). Carving looks up millions of projections and `f64::round` is a library call on
/// baseline x86-64; `x + 0.5` truncated is the same index for every x > −0.5 (but a value one
/// unit in the last place below a half-integer, where the sum rounds up).
#[inline]
fn pixel_index(x: f64) -> Option<u32> {
    (x > -0.5).then_some((x + 0.5) as u32)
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

struct Projector {
    depth_from_world: Isometry3<f64>,
    k: crate::geometry::Intrinsics,
}

/// The support plane most views agree on (within 10° and 2 cm; a frame that took a wall or a
/// neighbour's face for its support disagrees with the others), averaged over those views.
fn combine_planes(planes: &[Plane]) -> Option<Plane> {
    let agree = |a: &Plane, b: &Plane| {
        let on_b = -b.n() * b.d;
        a.n().dot(&b.n()).abs() > 10f64.to_radians().cos() && a.distance(&on_b).abs() < 0.02
    };
    let best = (0..planes.len()).max_by_key(|&i| {
        (
            planes.iter().filter(|q| agree(&planes[i], q)).count(),
            usize::MAX - i,
        )
    })?;
    let agreeing: Vec<Plane> = planes
        .iter()
        .filter(|q| agree(&planes[best], q))
        .copied()
        .collect();
    average_planes(&agreeing)
}

fn average_planes(planes: &[Plane]) -> Option<Plane> {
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

/// Whether, at pixel (u, v), the view saw something well in front of a voxel at depth `z`:
/// every depth reading around the pixel ([`farthest_nearby`]) is nearer than the voxel by
/// more than two voxels, the depth noise and a centimetre. A silhouette miss there is an
/// occlusion (a book leaning over the target, a neighbour in front of it), not evidence
/// that the voxel is empty; a pixel with no depth around it is no evidence of occlusion.
fn hidden(far: &DepthMap, u: u32, v: u32, z: f64, voxel: f64) -> bool {
    let d = far.get(u, v) as f64;
    d > 0.0 && d < z - (2.0 * voxel + 3.0 * depth_sigma(z) + 0.01)
}

/// Per pixel, the farthest valid depth within two pixels (0 where there is none): the depth
/// an occlusion test may trust on a grid with holes, since an occluder's edge, a mixed
/// return or one near outlier cannot make a pixel look nearer than what lies around it.
fn farthest_nearby(depth: &DepthMap) -> DepthMap {
    // A 5 x 5 maximum, separable: along rows, then along columns (no depth reads 0, below
    // any reading, and so does a NaN).
    let (w, h) = (depth.width as usize, depth.height as usize);
    let value = |d: f32| if d.is_finite() && d > 0.0 { d } else { 0.0 };
    let mut rows = vec![0.0f32; w * h];
    for y in 0..h {
        let line = &depth.data[y * w..(y + 1) * w];
        for x in 0..w {
            let (a, b) = (x.saturating_sub(2), (x + 2).min(w - 1));
            rows[y * w + x] = line[a..=b].iter().copied().map(value).fold(0.0, f32::max);
        }
    }
    let mut out = DepthMap::new(depth.width, depth.height);
    for y in 0..h {
        let (a, b) = (y.saturating_sub(2), (y + 2).min(h - 1));
        for x in 0..w {
            out.data[y * w + x] = (a..=b).map(|r| rows[r * w + x]).fold(0.0, f32::max);
        }
    }
    out
}

/// Depth noise model (one sigma) used for the free-space tolerance.
fn depth_sigma(z: f64) -> f64 {
    0.001 + 0.0025 * z
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Intrinsics;
    use crate::pipeline::detect::DepthView;

    /// The separable maximum is the 5 x 5 one, holes (0) and NaN read as no depth.
    #[test]
    fn the_farthest_depth_nearby_is_the_largest_reading_within_two_pixels() {
        let (w, h) = (23u32, 17u32);
        let mut d = DepthMap::new(w, h);
        let mut x = 12345u32;
        for v in d.data.iter_mut() {
            x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
            *v = match (x >> 16) % 5 {
                0 => 0.0,
                1 => f32::NAN,
                r => 0.3 + r as f32 * 0.1 + ((x >> 8) % 100) as f32 * 1e-3,
            };
        }
        let far = farthest_nearby(&d);
        for y in 0..h as i64 {
            for u in 0..w as i64 {
                let mut want = 0.0f32;
                for yy in (y - 2).max(0)..=(y + 2).min(h as i64 - 1) {
                    for uu in (u - 2).max(0)..=(u + 2).min(w as i64 - 1) {
                        let v = d.get(uu as u32, yy as u32);
                        if v.is_finite() && v > want {
                            want = v;
                        }
                    }
                }
                assert_eq!(far.get(u as u32, y as u32), want, "({u}, {y})");
            }
        }
    }

    /// Four views of a voxel 60 cm away: three see it inside the target's mask; the fourth
    /// sees it outside, where its depth reads either a book leaning in front of it (40 cm) or
    /// the wall behind it (1 m). Only the wall is evidence that the voxel is empty: the
    /// voxel hidden by the book once was carved too, so a target partly behind a neighbour
    /// in some views lost the part those views could not see.
    #[test]
    fn a_silhouette_miss_behind_an_occluder_carves_nothing() {
        let k = Intrinsics::square(100, 100.0);
        let x = Vector3::new(-0.1, 0.0, 0.6);
        let (u, v) = k.project(&x).unwrap();
        let (u, v) = (u.round() as u32, v.round() as u32);
        let mut held = Mask::new(100, 100);
        for dv in 0..5 {
            for du in 0..5 {
                held.data[((v + dv - 2) * 100 + u + du - 2) as usize] = true;
            }
        }
        let empty = Mask::new(100, 100);
        let wall = DepthMap {
            width: 100,
            height: 100,
            data: vec![1.0; 100 * 100],
        };
        let mut book = wall.clone();
        for y in 0..100 {
            for x in 0..60 {
                book.data[y * 100 + x] = 0.4;
            }
        }
        let plane = Plane::from_normal_point(-Vector3::y(), Vector3::new(0.0, 0.2, 0.6)).unwrap();
        fn frame<'a>(
            i: usize,
            depth: &'a DepthMap,
            mask: &'a Mask,
            k: &'a Intrinsics,
            plane: Plane,
        ) -> FuseFrame<'a> {
            FuseFrame {
                frame: i,
                view: DepthView {
                    depth,
                    depth_k: k,
                    color_k: k,
                    color_from_depth: Isometry3::identity(),
                    up: None,
                },
                mask,
                plane,
                world_from_camera: Some(Isometry3::identity()),
                through_object: false,
                prompt_box: None,
                rests_on: None,
                user_prompt: i == 0,
            }
        }
        let votes = Votes {
            outside: 1,
            free: 2,
            use_depth: false,
        };
        let kept = |fourth: &DepthMap| {
            let frames = [
                frame(0, &wall, &held, &k, plane),
                frame(1, &wall, &held, &k, plane),
                frame(2, &wall, &held, &k, plane),
                frame(3, fourth, &empty, &k, plane),
            ];
            let refs: Vec<&FuseFrame<'_>> = frames.iter().collect();
            carve_voxel(x, &projectors(&refs), &votes, 0.005, 0.01).0
        };
        assert!(kept(&book), "hidden behind the book, the voxel was carved");
        assert!(!kept(&wall), "seen against the wall, the voxel was kept");
    }
}
