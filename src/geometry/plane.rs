//! Planes: the support plane of a scene, fitted by RANSAC and refined by least squares.

use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use super::Rng;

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

    /// The same plane in another frame (`new_from_old` maps points of this plane's frame
    /// into it), oriented so that `positive_side` (a point of the new frame) is on its
    /// positive side: the camera's position for a camera's plane taken into the world, the
    /// origin for a world plane taken into a camera.
    pub fn in_frame(
        &self,
        new_from_old: &Isometry3<f64>,
        positive_side: &Vector3<f64>,
    ) -> Option<Plane> {
        let n = new_from_old.rotation * self.n();
        let on = new_from_old * Point3::from(self.project(&Vector3::zeros()));
        let pl = Plane::from_normal_point(n, on.coords)?;
        Some(if pl.distance(positive_side) < 0.0 {
            Plane {
                normal: [-pl.normal[0], -pl.normal[1], -pl.normal[2]],
                d: -pl.d,
            }
        } else {
            pl
        })
    }

    /// Where a camera ray through `dir` meets the plane.
    pub fn intersect_ray(&self, dir: &Vector3<f64>) -> Option<Vector3<f64>> {
        self.intersect_ray_from(&Vector3::zeros(), dir)
    }

    /// Where the ray from `origin` along `dir` meets the plane, in front of `origin`.
    pub fn intersect_ray_from(
        &self,
        origin: &Vector3<f64>,
        dir: &Vector3<f64>,
    ) -> Option<Vector3<f64>> {
        let denom = self.n().dot(dir);
        if denom.abs() < 1e-9 {
            return None;
        }
        let t = -self.distance(origin) / denom;
        (t > 0.0).then(|| origin + dir * t)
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

/// RANSAC for a level plane when the direction of gravity is known (a capture with poses in
/// a z-up world). Each hypothesis is the plane through one sampled point with `up` as its
/// normal; the points within twice the threshold of it (a slice of the surface when the pose
/// is a few degrees off) are fitted by least squares, and that plane is scored by its inliers
/// within the threshold. A fit tilted more than `max_tilt_deg` from level is not a level
/// surface (a wall, a book's face, a sloped lid) and does not count. One-point hypotheses find
/// a floor that holds a tenth of the points in a few dozen draws, where three-point ones on
/// the same data seldom draw three floor points together. None when nothing level is found.
pub fn fit_level_plane_ransac(
    points: &[Vector3<f64>],
    up: &Vector3<f64>,
    max_tilt_deg: f64,
    iterations: usize,
    threshold_m: f64,
    seed: u64,
) -> Option<(Plane, usize)> {
    let up = up.try_normalize(1e-12)?;
    if points.len() < 3 {
        return None;
    }
    let min_cos = max_tilt_deg.to_radians().cos();
    let mut rng = Rng::new(seed);
    let mut best: Option<(Plane, usize)> = None;
    for _ in 0..iterations {
        let Some(level) = Plane::from_normal_point(up, points[rng.below(points.len())]) else {
            continue;
        };
        let slice: Vec<Vector3<f64>> = points
            .iter()
            .filter(|p| level.distance(p).abs() < 2.0 * threshold_m)
            .copied()
            .collect();
        let Some(fit) = fit_plane_lsq(&slice).filter(|p| p.n().dot(&up).abs() >= min_cos) else {
            continue;
        };
        let count = points
            .iter()
            .filter(|p| fit.distance(p).abs() < threshold_m)
            .count();
        if best.as_ref().is_none_or(|(_, n)| count > *n) {
            best = Some((fit, count));
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_level_fit_finds_the_floor_under_a_box_and_scatter_with_a_pose_off_by_degrees() {
        // Camera frame (y down, up is -y): a floor at y = 0.12 (30% of the points), a box's
        // top at y = 0.07 (20%) and points scattered through the volume (50%).
        let mut rng = Rng::new(7);
        let mut pts = Vec::new();
        for i in 0..3000 {
            let (a, b, c) = (rng.f64() - 0.5, rng.f64() - 0.5, rng.f64() - 0.5);
            pts.push(match i % 10 {
                0..=2 => Vector3::new(0.4 * a, 0.12 + 0.001 * c, 0.45 + 0.3 * b),
                3 | 4 => Vector3::new(0.1 * a, 0.07, 0.5 + 0.1 * b),
                _ => Vector3::new(0.4 * a, 0.12 * c, 0.45 + 0.3 * b),
            });
        }
        let up = Vector3::new(0.0, -1.0, 0.0);
        let on_floor = Vector3::new(0.0, 0.12, 0.5);
        for off_deg in [0.0, 3.0, 6.0] {
            let axis = Vector3::z_axis();
            let seen = nalgebra::Rotation3::from_axis_angle(&axis, f64::to_radians(off_deg)) * up;
            let (level, count) = fit_level_plane_ransac(&pts, &seen, 15.0, 64, 0.005, 3).unwrap();
            assert!(level.n().dot(&up).abs() > 0.999, "{off_deg}°: {level:?}");
            assert!(
                level.distance(&on_floor).abs() < 0.002,
                "{off_deg}°: {level:?}"
            );
            assert!((900..=1050).contains(&count), "{off_deg}°: {count}");
        }
        // A ramp at 45 degrees, sampled every 3 mm: nothing level is there, and the fit says so.
        let tilted: Vec<Vector3<f64>> = (0..4000)
            .map(|i| {
                let (a, b) = (f64::from(i % 100) / 100.0, f64::from(i / 100) / 40.0);
                Vector3::new(0.3 * a, 0.12 - 0.3 * a, 0.4 + 0.3 * b)
            })
            .collect();
        assert!(fit_level_plane_ransac(&tilted, &up, 15.0, 64, 0.005, 3).is_none());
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
