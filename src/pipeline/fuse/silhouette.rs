//! One view whose depth passes through the object (clear plastic, glass, a shiny surface):
//! the depth inside the mask reads the table behind it, so no surface of the object is
//! measured, and a fit to those points measures the table. What the view still tells is the
//! silhouette and the plane the object stands on:
//! - the silhouette's lower edge is where the object meets the plane: each column's lowest
//!   mask pixel, its ray met with the plane, is a point of the object's foot, and the foot
//!   nearest the camera is the object's front;
//! - the foot's spread across the line of sight is the object's width;
//! - its depth along the line of sight is not seen: a round thing (the label's shape class:
//!   a glass, a cup, a bottle) is as deep as it is wide;
//! - the silhouette's upper edge is the far side of the object's top (the far rim of a
//!   cup): the height is where the rays of the silhouette reach at the object's far side.
//!
//! Only round things use it: a flat thing lying on the table, too low to stand out of the
//! plane's noise, is flagged as depth through it too, but the points inside its mask are its
//! footprint.

use nalgebra::Vector3;

use super::primitive::{elliptic_cylinder, Fit};
use super::FuseError;
use crate::contracts::stages::{HiddenExtent, HiddenFrom};
use crate::contracts::PrimitiveKind;
use crate::geometry::quantile;

/// The silhouette's rays in the support plane's frame (z up, the plane at z = 0).
pub struct Rays {
    /// The camera's centre.
    pub camera: [f64; 3],
    /// Per mask column, the direction of its lowest pixel's ray.
    pub lowest: Vec<Vector3<f64>>,
    /// The directions of the mask's pixels (a sample of them).
    pub all: Vec<Vector3<f64>>,
}

/// What the silhouette bounds.
pub struct RoundFit {
    /// The upright cylinder standing on the plane.
    pub fit: Fit,
    /// How deep it was taken, and why.
    pub hidden: HiddenExtent,
    /// The volumes it allows.
    pub range: [f64; 2],
    /// The foot points on its footprint (plane frame).
    pub feet: Vec<[f64; 3]>,
}

/// The upright cylinder standing on the plane that the silhouette's rays bound.
pub fn round_fit(rays: &Rays) -> Result<RoundFit, FuseError> {
    let c = Vector3::from(rays.camera);
    if c.z <= 0.0 {
        return Err(FuseError::NoSupportPlane);
    }
    // Where each lowest ray meets the plane (it must point down to).
    let feet: Vec<Vector3<f64>> = rays
        .lowest
        .iter()
        .filter(|d| d.z < -1e-6)
        .map(|d| c + d * (-c.z / d.z))
        .collect();
    if feet.len() < 5 {
        return Err(FuseError::NoFootprint);
    }
    let n = feet.len() as f64;
    let mean = feet.iter().fold(Vector3::zeros(), |a, p| a + p / n);
    let forward = Vector3::new(mean.x - c.x, mean.y - c.y, 0.0);
    if forward.norm() < 1e-6 {
        // Looking straight down: no side of the object is in front.
        return Err(FuseError::NoFootprint);
    }
    let forward = forward.normalize();
    let across = Vector3::new(-forward.y, forward.x, 0.0);
    let mut along: Vec<f64> = feet.iter().map(|p| (p - c).dot(&forward)).collect();
    let mut side: Vec<f64> = feet.iter().map(|p| (p - c).dot(&across)).collect();
    let front = quantile(&mut along, 0.05);
    // The width: the silhouette's spread across the line of sight where the object's middle
    // stands (a cup wider at its rim than at its foot is as wide as its rim), half its width
    // behind the front.
    let feet_width = quantile(&mut side, 0.98) - quantile(&mut side, 0.02);
    let middle = front + 0.5 * feet_width.max(0.005);
    // Each ray that goes forward, per metre forward: how far it goes across and up. At the
    // forward distance t it stands at t × these.
    let per_forward: Vec<(f64, f64)> = rays
        .all
        .iter()
        .filter_map(|d| {
            let f = d.dot(&forward);
            (f > 1e-6).then(|| (d.dot(&across) / f, d.z / f))
        })
        .collect();
    if per_forward.len() < 5 {
        return Err(FuseError::NoFootprint);
    }
    let mut spread: Vec<f64> = per_forward.iter().map(|(a, _)| a * middle).collect();
    let (left, right) = (quantile(&mut spread, 0.01), quantile(&mut spread, 0.99));
    let width = (right - left).max(0.005);
    let depth = width;
    // The height: where the silhouette's rays stand at the far side, front + depth.
    let far = front + depth;
    let mut heights: Vec<f64> = per_forward.iter().map(|(_, up)| c.z + up * far).collect();
    let height = quantile(&mut heights, 0.99).max(0.005);
    let centre = c + forward * (front + 0.5 * depth) + across * (0.5 * (left + right));
    let angle = across.y.atan2(across.x);
    let (volume_m3, surface_m2) = elliptic_cylinder(0.5 * width, 0.5 * depth, height);
    let fit = Fit {
        kind: PrimitiveKind::UprightCylinder,
        residual_m: 0.0,
        centre: [centre.x, centre.y],
        angle,
        extents: [width, depth, height],
        volume_m3,
        surface_m2,
        hull: Vec::new(),
    };
    let hidden = HiddenExtent {
        axis: 1,
        seen_m: 0.0,
        bound_m: None,
        chosen_m: depth,
        from: HiddenFrom::LabelShape,
    };
    // A round thing's depth is its width, give or take its ellipse's tilt in the image.
    let range = [volume_m3 / 1.3, volume_m3 * 1.3];
    // The feet on the footprint (a side column's lowest pixel, on the wall of a cup wider at
    // its rim, meets the plane behind the object).
    let feet = feet
        .iter()
        .filter(|p| (*p - c).dot(&forward) <= far)
        .map(|p| [p.x, p.y, 0.0])
        .collect();
    Ok(RoundFit {
        fit,
        hidden,
        range,
        feet,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whether the ray from `c` along `d` meets the closed upright cylinder of radius `r`
    /// and height `h` standing at `(x0, y0)` on the plane z = 0.
    fn hits(c: &Vector3<f64>, d: &Vector3<f64>, (x0, y0, r, h): (f64, f64, f64, f64)) -> bool {
        let (ox, oy) = (c.x - x0, c.y - y0);
        let a = d.x * d.x + d.y * d.y;
        let b = 2.0 * (ox * d.x + oy * d.y);
        let q = ox * ox + oy * oy - r * r;
        let disc = b * b - 4.0 * a * q;
        if disc >= 0.0 {
            let t = (-b - disc.sqrt()) / (2.0 * a);
            let z = c.z + t * d.z;
            if t > 0.0 && (0.0..=h).contains(&z) {
                return true;
            }
        }
        // The top disk.
        let t = (h - c.z) / d.z;
        let (x, y) = (c.x + t * d.x - x0, c.y + t * d.y - y0);
        t > 0.0 && x * x + y * y <= r * r
    }

    #[test]
    fn a_clear_cup_is_measured_from_its_silhouette_on_the_plane() {
        // A camera 45 cm above the table, looking 35° down at a cylinder 8 cm across and
        // 10 cm tall standing 70 cm ahead: its silhouette alone gives its size.
        let c = Vector3::new(0.0, 0.0, 0.45);
        let tilt = 35f64.to_radians();
        let forward = Vector3::new(0.0, tilt.cos(), -tilt.sin());
        let down = Vector3::new(0.0, -tilt.sin(), -tilt.cos());
        let right = Vector3::new(1.0, 0.0, 0.0);
        let cup = (0.02, 0.70, 0.04, 0.10);
        let (f, n) = (500.0, 320u32);
        let mut rays = Rays {
            camera: [c.x, c.y, c.z],
            lowest: Vec::new(),
            all: Vec::new(),
        };
        for u in 0..n {
            let ray = |v: u32| {
                let (x, y) = ((u as f64 - 160.0) / f, (v as f64 - 160.0) / f);
                forward + right * x + down * y
            };
            let column: Vec<Vector3<f64>> = (0..n).map(ray).filter(|d| hits(&c, d, cup)).collect();
            if let Some(low) = (0..n).rev().map(ray).find(|d| hits(&c, d, cup)) {
                rays.lowest.push(low);
            }
            rays.all.extend(column);
        }
        let RoundFit {
            fit,
            hidden,
            range,
            feet,
        } = round_fit(&rays).unwrap();
        let [w, d, h] = fit.extents;
        assert!((w / 0.08 - 1.0).abs() < 0.05, "{:?}", fit.extents);
        assert!((d / 0.08 - 1.0).abs() < 0.05, "{:?}", fit.extents);
        assert!((h / 0.10 - 1.0).abs() < 0.05, "{:?}", fit.extents);
        assert!((fit.centre[0] - 0.02).abs() < 0.005 && (fit.centre[1] - 0.70).abs() < 0.005);
        assert_eq!(hidden.from, HiddenFrom::LabelShape);
        assert!(range[0] < fit.volume_m3 && range[1] > fit.volume_m3);
        assert!(!feet.is_empty());
        // Looking straight down there is no front to stand on.
        let above = Rays {
            camera: [0.0, 0.7, 0.45],
            lowest: vec![Vector3::new(0.0, 0.0, -1.0); 8],
            all: vec![Vector3::new(0.0, 0.0, -1.0); 8],
        };
        assert!(matches!(round_fit(&above), Err(FuseError::NoFootprint)));
    }
}
