//! Geometry at the bottom of the house: intrinsics and the pinhole model, rigid transforms,
//! support planes, 2D hulls and rectangles, depth maps and masks on pixel grids, voxel grids.
//! Camera frames follow the OpenCV convention (x right, y down, z forward); pixel centres are
//! at integer coordinates. nalgebra lives here; nothing here does I/O.

pub mod hull;
pub mod maxflow;
pub mod plane;
pub mod raster;
pub mod voxel;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

pub use hull::{convex_hull, inside_convex, min_area_rect, polygon_area, OrientedRect};
pub use plane::{fit_level_plane_ransac, fit_plane_lsq, fit_plane_ransac, Plane};
pub use raster::{register_depth, DepthMap, Mask, PlacedMask};
pub use voxel::VoxelGrid;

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
    /// A square image `size` pixels across, focal length `f` pixels, the principal point at
    /// `size / 2`: the camera of the tests' hand-made scenes.
    #[cfg(test)]
    pub(crate) fn square(size: u32, f: f64) -> Self {
        Self {
            width: size,
            height: size,
            fx: f,
            fy: f,
            cx: size as f64 / 2.0,
            cy: size as f64 / 2.0,
        }
    }

    /// PhysQuantAgent's back-projection: X = (u − cx)·Z/fx, Y = (v − cy)·Z/fy.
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

    /// Where this camera's pixels land in `other`'s, for two cameras that share their optical
    /// centre and axes: `u' = sx·u + tx`, `v' = sy·v + ty` (pixel centres at integers), as
    /// `[sx, sy, tx, ty]`.
    pub fn pixels_in(&self, other: &Intrinsics) -> [f64; 4] {
        let (sx, sy) = (other.fx / self.fx, other.fy / self.fy);
        [sx, sy, other.cx - sx * self.cx, other.cy - sy * self.cy]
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

/// Translation and scalar-last quaternion of an isometry.
pub fn isometry_parts(iso: &Isometry3<f64>) -> ([f64; 3], [f64; 4]) {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    ([t.x, t.y, t.z], [q.i, q.j, q.k, q.w])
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

/// The value at quantile `q` (0..=1) of a non-empty slice: the element at rank
/// round((n - 1) q) (reorders the slice, in linear time).
pub fn quantile(values: &mut [f64], q: f64) -> f64 {
    let n = ((values.len() - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize;
    *values.select_nth_unstable_by(n, f64::total_cmp).1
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

/// Intersection over union of two boxes [x0, y0, x1, y1].
pub fn box_iou(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let ix = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let iy = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = ix * iy;
    let area = |r: &[f64; 4]| (r[2] - r[0]).max(0.0) * (r[3] - r[1]).max(0.0);
    let union = area(a) + area(b) - inter;
    if union <= 0.0 {
        0.0
    } else {
        inter / union
    }
}

/// The middle of a box [x0, y0, x1, y1]: a quarter of its width and height in from each side.
pub fn inner_half(b: &[f64; 4]) -> [f64; 4] {
    let (w, h) = (b[2] - b[0], b[3] - b[1]);
    [
        b[0] + 0.25 * w,
        b[1] + 0.25 * h,
        b[2] - 0.25 * w,
        b[3] - 0.25 * h,
    ]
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
    fn a_scaled_camera_maps_its_pixels_back_by_the_scale_alone() {
        let color = Intrinsics {
            width: 1920,
            height: 1440,
            fx: 1400.0,
            fy: 1390.0,
            cx: 955.0,
            cy: 722.0,
        };
        let depth = color.scaled_to(256, 192);
        let [sx, sy, tx, ty] = depth.pixels_in(&color);
        assert!((sx - 7.5).abs() < 1e-12 && (sy - 7.5).abs() < 1e-12);
        // Pixel centres: the depth pixel's centre lies at the centre of its 7.5 x 7.5 block.
        assert!(
            (tx - 3.25).abs() < 1e-9 && (ty - 3.25).abs() < 1e-9,
            "{tx} {ty}"
        );
        // A ray through a depth pixel meets the color image where the map puts it.
        let p = depth.back_project(100.0, 50.0, 0.8);
        let (u, v) = color.project(&p).unwrap();
        assert!((u - (sx * 100.0 + tx)).abs() < 1e-9 && (v - (sy * 50.0 + ty)).abs() < 1e-9);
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
}
