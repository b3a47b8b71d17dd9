//! Camera geometry: intrinsics, the pinhole model, registration of depth into color pixels,
//! support-plane fitting. Camera frames follow the OpenCV convention (x right, y down, z
//! forward); pixel centres are at integer coordinates.

use nalgebra::{Isometry3, Matrix3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::capture::decode::{DepthMap, TransformMsg};

/// Pinhole intrinsics at a given image size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Intrinsics {
    /// The paper's back-projection: X = (u − cx)·Z/fx, Y = (v − cy)·Z/fy.
    #[inline]
    pub fn back_project(&self, u: f64, v: f64, z: f64) -> Vector3<f64> {
        Vector3::new((u - self.cx) * z / self.fx, (v - self.cy) * z / self.fy, z)
    }

    /// Pixel coordinates of a camera-frame point in front of the camera.
    #[inline]
    pub fn project(&self, p: &Vector3<f64>) -> Option<(f64, f64)> {
        if p.z <= 1e-9 {
            return None;
        }
        Some((self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }

    /// The same camera seen at another resolution (same optical centre and field of view).
    pub fn scaled_to(&self, width: u32, height: u32) -> Intrinsics {
        let sx = width as f64 / self.width as f64;
        let sy = height as f64 / self.height as f64;
        Intrinsics {
            width,
            height,
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: (self.cx + 0.5) * sx - 0.5,
            cy: (self.cy + 0.5) * sy - 0.5,
        }
    }

    pub fn contains(&self, u: f64, v: f64) -> bool {
        u >= -0.5 && v >= -0.5 && u < self.width as f64 - 0.5 && v < self.height as f64 - 0.5
    }
}

/// `parent_from_child` as an isometry.
pub fn isometry(translation: [f64; 3], rotation_xyzw: [f64; 4]) -> Isometry3<f64> {
    let [x, y, z, w] = rotation_xyzw;
    Isometry3::from_parts(
        Translation3::new(translation[0], translation[1], translation[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
    )
}

pub fn transform_isometry(t: &TransformMsg) -> Isometry3<f64> {
    isometry(t.translation, t.rotation_xyzw)
}

/// Translation and scalar-last quaternion of an isometry.
pub fn isometry_parts(iso: &Isometry3<f64>) -> ([f64; 3], [f64; 4]) {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    ([t.x, t.y, t.z], [q.i, q.j, q.k, q.w])
}

/// Depth re-sampled onto the color camera's pixel grid.
///
/// Without an extrinsic the two cameras are taken to share their optical centre and
/// orientation (Record3D; depth registered to color), so each color pixel looks up the depth
/// pixel on the same ray. With `color_from_depth` every depth pixel is back-projected, moved
/// into the color frame and splatted with a z-buffer; the result holds the depth along the
/// color camera's z axis.
pub fn register_depth(
    depth: &DepthMap,
    depth_k: &Intrinsics,
    color_k: &Intrinsics,
    color_from_depth: Option<&Isometry3<f64>>,
) -> DepthMap {
    let (w, h) = (color_k.width, color_k.height);
    let mut out = DepthMap::new(w, h);
    match color_from_depth {
        None => {
            let col: Vec<Option<u32>> = (0..w)
                .map(|u| {
                    let x = (u as f64 - color_k.cx) / color_k.fx;
                    let du = (depth_k.fx * x + depth_k.cx).round();
                    (du >= 0.0 && du < depth.width as f64).then_some(du as u32)
                })
                .collect();
            let row: Vec<Option<u32>> = (0..h)
                .map(|v| {
                    let y = (v as f64 - color_k.cy) / color_k.fy;
                    let dv = (depth_k.fy * y + depth_k.cy).round();
                    (dv >= 0.0 && dv < depth.height as f64).then_some(dv as u32)
                })
                .collect();
            let dw = depth.width as usize;
            for (v, dv) in row.iter().enumerate() {
                let Some(dv) = dv else { continue };
                let src = &depth.data[*dv as usize * dw..(*dv as usize + 1) * dw];
                let dst = &mut out.data[v * w as usize..(v + 1) * w as usize];
                for (d, du) in dst.iter_mut().zip(&col) {
                    if let Some(du) = du {
                        *d = src[*du as usize];
                    }
                }
            }
        }
        Some(t) => {
            let footprint = ((color_k.fx / depth_k.fx).max(color_k.fy / depth_k.fy))
                .ceil()
                .clamp(1.0, 16.0) as i64;
            let half = footprint / 2;
            for dv in 0..depth.height {
                for du in 0..depth.width {
                    let z = depth.get(du, dv);
                    if z <= 0.0 {
                        continue;
                    }
                    let p = t * Point3::from(depth_k.back_project(du as f64, dv as f64, z as f64));
                    let Some((u, v)) = color_k.project(&p.coords) else {
                        continue;
                    };
                    let (u0, v0) = (u.round() as i64 - half, v.round() as i64 - half);
                    let zc = p.z as f32;
                    for y in v0..v0 + footprint {
                        for x in u0..u0 + footprint {
                            if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
                                continue;
                            }
                            let cur = out.get(x as u32, y as u32);
                            if cur == 0.0 || zc < cur {
                                out.set(x as u32, y as u32, zc);
                            }
                        }
                    }
                }
            }
        }
    }
    out
}

/// A plane n·p + d = 0 with unit normal, oriented so that the camera origin is on the positive
/// side (for a table seen from above: positive is "above the table").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Plane {
    pub normal: [f64; 3],
    pub d: f64,
}

impl Plane {
    pub fn from_normal_point(normal: Vector3<f64>, point: Vector3<f64>) -> Option<Plane> {
        let n = normal.try_normalize(1e-12)?;
        let mut d = -n.dot(&point);
        let mut n = n;
        if d < 0.0 {
            n = -n;
            d = -d;
        }
        Some(Plane {
            normal: [n.x, n.y, n.z],
            d,
        })
    }

    pub fn n(&self) -> Vector3<f64> {
        Vector3::new(self.normal[0], self.normal[1], self.normal[2])
    }

    /// Signed distance, positive on the camera's side.
    #[inline]
    pub fn distance(&self, p: &Vector3<f64>) -> f64 {
        self.normal[0] * p.x + self.normal[1] * p.y + self.normal[2] * p.z + self.d
    }

    /// Orthogonal projection of a point onto the plane.
    pub fn project(&self, p: &Vector3<f64>) -> Vector3<f64> {
        p - self.n() * self.distance(p)
    }

    /// Where a camera ray through `dir` meets the plane.
    pub fn intersect_ray(&self, dir: &Vector3<f64>) -> Option<Vector3<f64>> {
        let denom = self.n().dot(dir);
        if denom.abs() < 1e-9 {
            return None;
        }
        let t = -self.d / denom;
        (t > 0.0).then(|| dir * t)
    }

    /// A right-handed frame on the plane: (u, v) in-plane axes, n the normal.
    pub fn basis(&self) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        let n = self.n();
        let helper = if n.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let u = n.cross(&helper).normalize();
        let v = n.cross(&u);
        (u, v, n)
    }
}

/// A small deterministic generator (SplitMix64) for RANSAC and the renderer's noise.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed ^ 0x9E37_79B9_7F4A_7C15)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.f64().max(1e-12);
        let u2 = self.f64();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// Least-squares plane through points (smallest eigenvector of the covariance).
pub fn fit_plane_lsq(points: &[Vector3<f64>]) -> Option<Plane> {
    if points.len() < 3 {
        return None;
    }
    let mean = points.iter().sum::<Vector3<f64>>() / points.len() as f64;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p - mean;
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let (i, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    Plane::from_normal_point(eig.eigenvectors.column(i).into_owned(), mean)
}

/// RANSAC plane fit: the plane with the most points within `threshold_m`, refined by least
/// squares on its inliers. Deterministic for a given seed.
pub fn fit_plane_ransac(
    points: &[Vector3<f64>],
    iterations: usize,
    threshold_m: f64,
    seed: u64,
) -> Option<(Plane, usize)> {
    if points.len() < 3 {
        return None;
    }
    let mut rng = Rng::new(seed);
    let mut best: Option<(Plane, usize)> = None;
    for _ in 0..iterations {
        let a = points[rng.below(points.len())];
        let b = points[rng.below(points.len())];
        let c = points[rng.below(points.len())];
        let Some(plane) = Plane::from_normal_point((b - a).cross(&(c - a)), a) else {
            continue;
        };
        let count = points
            .iter()
            .filter(|p| plane.distance(p).abs() < threshold_m)
            .count();
        if best.as_ref().is_none_or(|(_, n)| count > *n) {
            best = Some((plane, count));
        }
    }
    let (plane, _) = best?;
    let inliers: Vec<Vector3<f64>> = points
        .iter()
        .filter(|p| plane.distance(p).abs() < threshold_m)
        .copied()
        .collect();
    let refined = fit_plane_lsq(&inliers).unwrap_or(plane);
    let count = points
        .iter()
        .filter(|p| refined.distance(p).abs() < threshold_m)
        .count();
    Some((refined, count))
}

/// Convex hull of 2D points (Andrew's monotone chain), counter-clockwise.
pub fn convex_hull(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut p: Vec<[f64; 2]> = points.to_vec();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// An oriented rectangle in 2D: centre, unit direction of its length, length ≥ width.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OrientedRect {
    pub centre: [f64; 2],
    pub axis: [f64; 2],
    pub length: f64,
    pub width: f64,
}

/// The minimum-area rectangle holding the points (rotating the hull's edges).
pub fn min_area_rect(points: &[[f64; 2]]) -> Option<OrientedRect> {
    let hull = convex_hull(points);
    if hull.is_empty() {
        return None;
    }
    if hull.len() < 3 {
        let (a, b) = (hull[0], *hull.last()?);
        let d = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let axis = if d > 0.0 {
            [(b[0] - a[0]) / d, (b[1] - a[1]) / d]
        } else {
            [1.0, 0.0]
        };
        return Some(OrientedRect {
            centre: [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0],
            axis,
            length: d,
            width: 0.0,
        });
    }
    let mut best: Option<(f64, OrientedRect)> = None;
    for i in 0..hull.len() {
        let (a, b) = (hull[i], hull[(i + 1) % hull.len()]);
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        if len < 1e-12 {
            continue;
        }
        let e = [(b[0] - a[0]) / len, (b[1] - a[1]) / len];
        let n = [-e[1], e[0]];
        let (mut lo_e, mut hi_e, mut lo_n, mut hi_n) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in &hull {
            let (pe, pn) = (p[0] * e[0] + p[1] * e[1], p[0] * n[0] + p[1] * n[1]);
            lo_e = lo_e.min(pe);
            hi_e = hi_e.max(pe);
            lo_n = lo_n.min(pn);
            hi_n = hi_n.max(pn);
        }
        let (de, dn) = (hi_e - lo_e, hi_n - lo_n);
        let area = de * dn;
        if best.as_ref().is_none_or(|(a, _)| area < *a) {
            let (ce, cn) = ((lo_e + hi_e) / 2.0, (lo_n + hi_n) / 2.0);
            let centre = [ce * e[0] + cn * n[0], ce * e[1] + cn * n[1]];
            let (axis, length, width) = if de >= dn { (e, de, dn) } else { (n, dn, de) };
            best = Some((
                area,
                OrientedRect {
                    centre,
                    axis,
                    length,
                    width,
                },
            ));
        }
    }
    best.map(|(_, r)| r)
}

/// Area of a simple polygon.
pub fn polygon_area(poly: &[[f64; 2]]) -> f64 {
    let n = poly.len();
    if n < 3 {
        return 0.0;
    }
    let mut a = 0.0;
    for i in 0..n {
        let (p, q) = (poly[i], poly[(i + 1) % n]);
        a += p[0] * q[1] - q[0] * p[1];
    }
    a.abs() / 2.0
}

/// Median of a slice (sorts it); None when empty.
pub fn median(values: &mut [f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    Some(if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn k() -> Intrinsics {
        Intrinsics {
            width: 640,
            height: 480,
            fx: 500.0,
            fy: 500.0,
            cx: 319.5,
            cy: 239.5,
        }
    }

    #[test]
    fn back_projection_inverts_projection() {
        let p = k().back_project(100.0, 50.0, 0.7);
        let (u, v) = k().project(&p).unwrap();
        assert!((u - 100.0).abs() < 1e-9 && (v - 50.0).abs() < 1e-9);
    }

    #[test]
    fn scaling_keeps_rays() {
        let small = k().scaled_to(320, 240);
        // The ray through the centre of color pixel (10, 20) passes through the centre of the
        // corresponding half-resolution pixel (4.75, 9.75).
        let a = k().back_project(10.0, 20.0, 1.0);
        let b = small.back_project(4.75, 9.75, 1.0);
        assert!((a - b).norm() < 1e-9);
    }

    #[test]
    fn registration_without_extrinsic_upsamples() {
        let depth_k = k().scaled_to(64, 48);
        let mut depth = DepthMap::new(64, 48);
        depth.set(32, 24, 1.5);
        let reg = register_depth(&depth, &depth_k, &k(), None);
        assert_eq!(reg.get(325, 245), 1.5);
        assert_eq!(reg.get(0, 0), 0.0);
    }

    #[test]
    fn registration_with_extrinsic_shifts_by_parallax() {
        // Depth camera 5 cm to the left of the color camera: a point at 1 m appears 25 px
        // further left in color than in depth.
        let mut depth = DepthMap::new(640, 480);
        depth.set(320, 240, 1.0);
        let t = Isometry3::translation(-0.05, 0.0, 0.0);
        let reg = register_depth(&depth, &k(), &k(), Some(&t));
        assert!((reg.get(295, 240) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn min_area_rect_of_a_rotated_rectangle() {
        let (c, s) = (0.6f64.cos(), 0.6f64.sin());
        let mut pts = Vec::new();
        for i in 0..=20 {
            for j in 0..=10 {
                let (x, y) = (i as f64 * 0.01 - 0.1, j as f64 * 0.006 - 0.03);
                pts.push([c * x - s * y + 1.0, s * x + c * y]);
            }
        }
        let r = min_area_rect(&pts).unwrap();
        assert!(
            (r.length - 0.2).abs() < 1e-9 && (r.width - 0.06).abs() < 1e-9,
            "{r:?}"
        );
        assert!((r.centre[0] - 1.0).abs() < 1e-9);
        let hull = convex_hull(&pts);
        assert!((polygon_area(&hull) - 0.012).abs() < 1e-9);
    }

    #[test]
    fn ransac_finds_the_table_despite_an_object() {
        let mut rng = Rng::new(1);
        let mut pts = Vec::new();
        for _ in 0..2000 {
            let (x, y) = (rng.f64() - 0.5, rng.f64() - 0.5);
            pts.push(Vector3::new(x, 0.3 + 0.001 * rng.normal(), 0.8 + y));
        }
        for _ in 0..500 {
            pts.push(Vector3::new(0.05 * rng.f64(), 0.3 - 0.1 * rng.f64(), 0.8));
        }
        let (plane, inliers) = fit_plane_ransac(&pts, 200, 0.005, 7).unwrap();
        assert!(inliers >= 1900);
        assert!(plane.n().y.abs() > 0.999);
        // The camera is above the table: a point above it has positive distance.
        assert!(plane.distance(&Vector3::new(0.0, 0.2, 0.8)) > 0.09);
    }
}
