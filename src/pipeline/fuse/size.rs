//! Sizes from measured surface points: robust extents along the footprint's axes and the
//! height of the top, each from the density edge of the points (a face's cluster, a
//! tangent's pile-up, or half the level of a sphere's uniform projection).

use nalgebra::Vector3;

use crate::geometry::{min_area_rect, quantile, OrientedRect, VoxelGrid};

/// Size from the measured surface points that lie in the carved hull: robust extents along
/// the grid's axes (the footprint's length and width) and the height of the top. More precise
/// than counting voxels, and flying pixels outside the hull do not count.
pub fn points_size(grid: &VoxelGrid, points: &[Vector3<f64>]) -> Option<(f64, f64, f64)> {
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
pub fn robust_size(grid: &VoxelGrid, points: &[Vector3<f64>]) -> Option<(f64, f64, f64)> {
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
    let q = quantile;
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
pub fn edge(values: &[f64], upper: bool) -> Option<f64> {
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
pub fn grid_size(grid: &VoxelGrid) -> (f64, f64, f64) {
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
