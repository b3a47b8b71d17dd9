//! Primitives fitted to one view's visible surface, with the support plane as a constraint:
//! an oriented box standing on the plane, an upright cylinder, a cylinder lying on the plane,
//! a sphere resting on it, and a free hull (the footprint's convex hull raised to the height).
//!
//! A single view sees the front of an object; a fitted primitive says what is behind it. A
//! cylinder's radius follows from the curvature of the visible arc, a sphere's from its cap,
//! a box's depth from its top face; the free hull takes only what is seen. The fits work in
//! the support plane's frame: `x`, `y` on the plane, `z` the height above it.
//!
//! Each fit's residual is the RMS distance of the points to its surface. The best fit is the
//! one with the smallest residual, a label that names a shape (a can, a ball, a box) lowering
//! the residual of that shape by a third; a fit that does not explain the points to within
//! [`ACCEPT_M`] or [`ACCEPT_REL`] of the object's size leaves the free hull.

use crate::contracts::PrimitiveKind;
use crate::geometry::{convex_hull, polygon_area, quantile};

mod round;
use round::*;

/// A fit explains the points when its residual is below this many metres …
pub const ACCEPT_M: f64 = 0.004;
/// … or below this share of the largest extent.
pub const ACCEPT_REL: f64 = 0.04;
/// Residual factor of the shape the label names.
const HINT_FACTOR: f64 = 2.0 / 3.0;
/// Points used for the fits (an even subsample of the visible ones).
const MAX_POINTS: usize = 6000;

/// One fit, in the support plane's frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Fit {
    pub kind: PrimitiveKind,
    /// RMS distance of the points to the surface, metres.
    pub residual_m: f64,
    /// Centre of the footprint on the plane (x, y).
    pub centre: [f64; 2],
    /// Direction of the first extent on the plane, radians from x.
    pub angle: f64,
    /// Extents along `angle`, across it, and up (metres): the full lengths.
    pub extents: [f64; 3],
    pub volume_m3: f64,
    pub surface_m2: f64,
    /// The free hull's footprint polygon (x, y), for the hull only.
    pub hull: Vec<[f64; 2]>,
}

impl Fit {
    /// Whether a point of the plane frame lies inside the primitive.
    pub fn contains(&self, p: [f64; 3]) -> bool {
        let [x, y, z] = self.local(p);
        let [l, w, h] = self.extents;
        if z < 0.0 || z > h {
            return false;
        }
        match self.kind {
            PrimitiveKind::Box => x.abs() <= l / 2.0 && y.abs() <= w / 2.0,
            PrimitiveKind::UprightCylinder => {
                (x / (l / 2.0)).powi(2) + (y / (w / 2.0)).powi(2) <= 1.0
            }
            PrimitiveKind::LyingCylinder => {
                x.abs() <= l / 2.0
                    && (y / (w / 2.0)).powi(2) + ((z - h / 2.0) / (h / 2.0)).powi(2) <= 1.0
            }
            PrimitiveKind::Sphere => {
                (x / (l / 2.0)).powi(2)
                    + (y / (w / 2.0)).powi(2)
                    + ((z - h / 2.0) / (h / 2.0)).powi(2)
                    <= 1.0
            }
            PrimitiveKind::Hull => inside_polygon(&self.hull, [p[0], p[1]]),
        }
    }

    /// Points spread over the primitive's surface (its bottom left out), plane frame.
    pub fn surface_samples(&self) -> Vec<[f64; 3]> {
        let [l, w, h] = self.extents;
        let (c, s) = (self.angle.cos(), self.angle.sin());
        let world = |x: f64, y: f64, z: f64| {
            [
                self.centre[0] + c * x - s * y,
                self.centre[1] + s * x + c * y,
                z,
            ]
        };
        let mut out = Vec::with_capacity(800);
        let n = 16;
        let f = |i: usize| (i as f64 + 0.5) / n as f64;
        match self.kind {
            PrimitiveKind::Box | PrimitiveKind::Hull => {
                let (a, b) = (l / 2.0, w / 2.0);
                for i in 0..n {
                    for k in 0..n {
                        let (t, z) = (f(i), f(k) * h);
                        out.push(world(-a + t * l, -b, z));
                        out.push(world(-a + t * l, b, z));
                        out.push(world(-a, -b + t * w, z));
                        out.push(world(a, -b + t * w, z));
                        out.push(world(-a + t * l, -b + f(k) * w, h));
                    }
                }
                if self.kind == PrimitiveKind::Hull && self.hull.len() >= 3 {
                    // The hull's own prism: its outline at every height and its top.
                    out.clear();
                    let m = self.hull.len();
                    for e in 0..m {
                        let (p, q) = (self.hull[e], self.hull[(e + 1) % m]);
                        for i in 0..6 {
                            let t = (i as f64 + 0.5) / 6.0;
                            let (x, y) = (p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1]));
                            for k in 0..n {
                                out.push([x, y, f(k) * h]);
                            }
                            out.push([x, y, h]);
                        }
                    }
                }
            }
            PrimitiveKind::UprightCylinder => {
                let (a, b) = (l / 2.0, w / 2.0);
                for i in 0..48 {
                    let t = i as f64 / 48.0 * std::f64::consts::TAU;
                    for k in 0..n {
                        out.push(world(a * t.cos(), b * t.sin(), f(k) * h));
                        let r = f(k);
                        out.push(world(r * a * t.cos(), r * b * t.sin(), h));
                    }
                }
            }
            PrimitiveKind::LyingCylinder => {
                let r = h / 2.0;
                for i in 0..48 {
                    let t = i as f64 / 48.0 * std::f64::consts::TAU;
                    for k in 0..n {
                        out.push(world(
                            -l / 2.0 + f(k) * l,
                            (w / 2.0) * t.cos(),
                            r + r * t.sin(),
                        ));
                    }
                }
            }
            PrimitiveKind::Sphere => {
                let r = h / 2.0;
                for i in 0..32 {
                    for j in 0..16 {
                        let (az, el) = (
                            i as f64 / 32.0 * std::f64::consts::TAU,
                            (f(j) - 0.5) * std::f64::consts::PI,
                        );
                        out.push(world(
                            (l / 2.0) * el.cos() * az.cos(),
                            (w / 2.0) * el.cos() * az.sin(),
                            r + r * el.sin(),
                        ));
                    }
                }
            }
        }
        out
    }

    /// The same primitive with the extent along `axis` (0 or 1) set to `d`, its side nearest
    /// `camera` (plane frame) kept in place: how deep the unseen back reaches.
    pub fn with_depth(&self, axis: usize, d: f64, camera: [f64; 3]) -> Fit {
        let mut f = self.clone();
        let dir = self.away_along(axis, camera);
        let old = self.extents[axis];
        let shift = 0.5 * (d - old);
        f.centre = [
            self.centre[0] + dir[0] * shift,
            self.centre[1] + dir[1] * shift,
        ];
        f.extents[axis] = d;
        let ratio = d / old.max(1e-9);
        match f.kind {
            PrimitiveKind::Hull => {
                // Stretch the polygon away from its front line.
                let front = self
                    .hull
                    .iter()
                    .map(|p| p[0] * dir[0] + p[1] * dir[1])
                    .fold(f64::INFINITY, f64::min);
                for p in &mut f.hull {
                    let along = p[0] * dir[0] + p[1] * dir[1];
                    let extra = (along - front) * (ratio - 1.0);
                    p[0] += dir[0] * extra;
                    p[1] += dir[1] * extra;
                }
                f.volume_m3 = self.volume_m3 * ratio;
                f.surface_m2 = self.surface_m2 * (1.0 + ratio) / 2.0;
            }
            PrimitiveKind::Box => {
                let [l, w, h] = f.extents;
                f.volume_m3 = l * w * h;
                f.surface_m2 = 2.0 * (l * w + l * h + w * h);
            }
            PrimitiveKind::UprightCylinder => {
                let [l, w, h] = f.extents;
                (f.volume_m3, f.surface_m2) = elliptic_cylinder(l / 2.0, w / 2.0, h);
            }
            PrimitiveKind::LyingCylinder | PrimitiveKind::Sphere => {
                f.volume_m3 = self.volume_m3 * ratio;
                f.surface_m2 = self.surface_m2 * ratio.sqrt();
            }
        }
        f
    }

    /// The upright elliptic cylinder inscribed in this fit's footprint (its extents, centre
    /// and axes).
    pub fn as_upright_cylinder(&self) -> Fit {
        let [l, w, h] = self.extents;
        let (volume_m3, surface_m2) = elliptic_cylinder(l / 2.0, w / 2.0, h);
        Fit {
            kind: PrimitiveKind::UprightCylinder,
            volume_m3,
            surface_m2,
            hull: Vec::new(),
            ..self.clone()
        }
    }

    /// The unit direction of `axis` (0 or 1, plane frame) that points away from `camera`:
    /// the way the unseen back lies.
    pub fn away_along(&self, axis: usize, camera: [f64; 3]) -> [f64; 2] {
        let (c, s) = (self.angle.cos(), self.angle.sin());
        let dir = if axis == 0 { [c, s] } else { [-s, c] };
        let to_obj = [self.centre[0] - camera[0], self.centre[1] - camera[1]];
        if to_obj[0] * dir[0] + to_obj[1] * dir[1] >= 0.0 {
            dir
        } else {
            [-dir[0], -dir[1]]
        }
    }

    /// A point in the fit's own frame: centred on the footprint, x along `angle`.
    fn local(&self, p: [f64; 3]) -> [f64; 3] {
        let (c, s) = (self.angle.cos(), self.angle.sin());
        let (dx, dy) = (p[0] - self.centre[0], p[1] - self.centre[1]);
        [c * dx + s * dy, -s * dx + c * dy, p[2]]
    }
}

/// Volume and surface (top and bottom included) of an upright elliptic cylinder of
/// semi-axes `a`, `b` and height `h`, with Ramanujan's perimeter of the ellipse.
pub(super) fn elliptic_cylinder(a: f64, b: f64, h: f64) -> (f64, f64) {
    let hh = ((a - b) / (a + b)).powi(2);
    let perimeter =
        std::f64::consts::PI * (a + b) * (1.0 + 3.0 * hh / (10.0 + (4.0 - 3.0 * hh).sqrt()));
    (
        std::f64::consts::PI * a * b * h,
        2.0 * std::f64::consts::PI * a * b + perimeter * h,
    )
}

/// All fits to `points` (plane frame, z up) seen from `camera` (plane frame), best first.
/// Empty when there are too few points.
pub fn fit_all(points: &[[f64; 3]], camera: [f64; 3]) -> Vec<Fit> {
    let step = points.len().div_ceil(MAX_POINTS).max(1);
    let pts: Vec<[f64; 3]> = points.iter().step_by(step).copied().collect();
    if pts.len() < 30 {
        return Vec::new();
    }
    let bx = fit_box(&pts);
    let mut fits = vec![bx.clone(), fit_hull(&pts, &bx)];
    fits.extend(fit_upright_cylinder(&pts, camera, &bx));
    fits.extend(fit_lying_cylinder(&pts, camera, &bx));
    fits.extend(fit_sphere(&pts, camera, &bx));
    fits.retain(|f| f.residual_m.is_finite() && f.volume_m3 > 0.0);
    fits.sort_by(|a, b| a.residual_m.total_cmp(&b.residual_m));
    fits
}

/// Words of things sold in rectangular tins, whatever the container's word says ("potted
/// meat can", "tin of sardines"): luncheon meat, corned beef and sardines come in rounded
/// rectangular tins.
pub const RECTANGULAR: &[&str] = &["meat", "spam", "sardine", "corned"];

/// The shape a label names, if any ("soup can" → upright cylinder, "ball" → sphere).
pub fn hint_from_label(label: &str) -> Option<PrimitiveKind> {
    let words = crate::pipeline::words::words(label);
    let has = |keys: &[&str]| words.iter().any(|w| keys.contains(&w.as_str()));
    if has(&[
        "ball",
        "sphere",
        "orange",
        "apple",
        "globe",
        "melon",
        "grapefruit",
    ]) {
        Some(PrimitiveKind::Sphere)
    } else if has(RECTANGULAR) {
        Some(PrimitiveKind::Box)
    } else if has(&[
        "can", "tin", "jar", "mug", "cup", "glass", "tumbler", "canister", "shaker", "bottle",
        "jug", "vase",
    ]) {
        Some(PrimitiveKind::UprightCylinder)
    } else if has(&[
        "box", "carton", "book", "brick", "block", "cube", "package", "case",
    ]) {
        Some(PrimitiveKind::Box)
    } else {
        None
    }
}

/// Why a fit cannot be the object: an axis shorter than what the visible points span along
/// it (a fit may not be thinner than what is seen), or a height below the visible top.
pub fn thinner_than_seen(fit: &Fit, points: &[[f64; 3]]) -> Option<String> {
    let (c, s) = (fit.angle.cos(), fit.angle.sin());
    let mut buf = Vec::with_capacity(points.len());
    let mut seen = |f: &dyn Fn(&[f64; 3]) -> f64| {
        buf.clear();
        buf.extend(points.iter().map(f));
        quantile(&mut buf, 0.95) - quantile(&mut buf, 0.05)
    };
    let along = seen(&|p| c * p[0] + s * p[1]);
    let across = seen(&|p| -s * p[0] + c * p[1]);
    let mut zs: Vec<f64> = points.iter().map(|p| p[2]).collect();
    let top = quantile(&mut zs, 0.95);
    // The 5–95% span leaves a mug's handle out; it may exceed a true extent by the noise.
    let slack = |v: f64| 0.9 * v - 0.003;
    let mm = |v: f64| v * 1000.0;
    for (name, got, want) in [
        ("first axis", fit.extents[0], along),
        ("second axis", fit.extents[1], across),
        ("height", fit.extents[2], top),
    ] {
        if got < slack(want) {
            return Some(format!(
                "its {name} is {:.0} mm, thinner than the {:.0} mm the visible points span",
                mm(got),
                mm(want)
            ));
        }
    }
    None
}

/// The fit to use: the smallest residual after the label's hint, the free hull when none
/// explains the points.
pub fn choose(fits: &[Fit], hint: Option<PrimitiveKind>) -> Option<Fit> {
    let score = |f: &Fit| {
        if Some(f.kind) == hint {
            f.residual_m * HINT_FACTOR
        } else {
            f.residual_m
        }
    };
    let hull = || fits.iter().find(|f| f.kind == PrimitiveKind::Hull).cloned();
    let Some(best) = fits
        .iter()
        .filter(|f| f.kind != PrimitiveKind::Hull)
        .min_by(|a, b| score(a).total_cmp(&score(b)))
    else {
        return hull();
    };
    let size = best.extents.iter().fold(0.0f64, |a, b| a.max(*b));
    if score(best) <= ACCEPT_M.max(ACCEPT_REL * size) {
        Some(best.clone())
    } else {
        hull()
    }
}

/// Robust extents of the points along `angle` and across it: (lo, hi) of each.
fn extents_at(pts: &[[f64; 3]], angle: f64, buf: &mut Vec<f64>) -> [[f64; 2]; 2] {
    let (c, s) = (angle.cos(), angle.sin());
    let mut out = [[0.0; 2]; 2];
    for (axis, o) in out.iter_mut().enumerate() {
        buf.clear();
        buf.extend(pts.iter().map(|p| {
            if axis == 0 {
                c * p[0] + s * p[1]
            } else {
                -s * p[0] + c * p[1]
            }
        }));
        *o = [quantile(buf, 0.01), quantile(buf, 0.99)];
    }
    out
}

/// An oriented box standing on the plane: the orientation of least footprint area, the
/// robust extents along it, the height of the top.
fn fit_box(pts: &[[f64; 3]]) -> Fit {
    let mut buf = Vec::with_capacity(pts.len());
    let area = |e: [[f64; 2]; 2]| (e[0][1] - e[0][0]) * (e[1][1] - e[1][0]);
    let mut best = (0.0, extents_at(pts, 0.0, &mut buf));
    for step in 1..30 {
        let a = (step as f64 * 3.0).to_radians();
        let e = extents_at(pts, a, &mut buf);
        if area(e) < area(best.1) {
            best = (a, e);
        }
    }
    let coarse = best.0;
    for step in -15..=15 {
        let a = coarse + (step as f64 * 0.2).to_radians();
        let e = extents_at(pts, a, &mut buf);
        if area(e) < area(best.1) {
            best = (a, e);
        }
    }
    let (angle, e) = best;
    let mut zs: Vec<f64> = pts.iter().map(|p| p[2]).collect();
    let h = quantile(&mut zs, 0.99).max(1e-4);
    let (l, w) = (e[0][1] - e[0][0], e[1][1] - e[1][0]);
    let (mx, my) = ((e[0][0] + e[0][1]) / 2.0, (e[1][0] + e[1][1]) / 2.0);
    let (c, s) = (angle.cos(), angle.sin());
    let mut fit = Fit {
        kind: PrimitiveKind::Box,
        residual_m: 0.0,
        centre: [c * mx - s * my, s * mx + c * my],
        angle,
        extents: [l, w, h],
        volume_m3: l * w * h,
        surface_m2: 2.0 * (l * w + l * h + w * h),
        hull: Vec::new(),
    };
    fit.residual_m = rms(pts, |p| {
        let [x, y, z] = fit.local(p);
        let d = [x.abs() - l / 2.0, y.abs() - w / 2.0, z - h];
        let outside = d.iter().map(|v| v.max(0.0).powi(2)).sum::<f64>().sqrt();
        if outside > 0.0 {
            outside
        } else {
            -d[0].max(d[1]).max(d[2])
        }
    });
    fit
}

/// The footprint's convex hull raised to the box's height: what is seen, nothing more.
fn fit_hull(pts: &[[f64; 3]], bx: &Fit) -> Fit {
    let xy: Vec<[f64; 2]> = pts.iter().map(|p| [p[0], p[1]]).collect();
    let hull = convex_hull(&xy);
    let h = bx.extents[2];
    let area = polygon_area(&hull);
    let perimeter: f64 = (0..hull.len())
        .map(|i| {
            let (a, b) = (hull[i], hull[(i + 1) % hull.len()]);
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
        })
        .sum();
    let mut fit = Fit {
        kind: PrimitiveKind::Hull,
        volume_m3: area * h,
        surface_m2: 2.0 * area + perimeter * h,
        hull,
        ..bx.clone()
    };
    fit.residual_m = rms(pts, |p| {
        let d_edge = polygon_edge_distance(&fit.hull, [p[0], p[1]]);
        let top = (p[2] - h).abs();
        if inside_polygon(&fit.hull, [p[0], p[1]]) {
            d_edge.min(top)
        } else {
            d_edge
        }
    });
    fit
}

fn rms<T: Copy>(pts: &[T], dist: impl Fn(T) -> f64) -> f64 {
    let s: f64 = pts.iter().map(|p| dist(*p).powi(2)).sum();
    (s / pts.len().max(1) as f64).sqrt()
}

fn inside_polygon(poly: &[[f64; 2]], p: [f64; 2]) -> bool {
    let mut inside = false;
    let n = poly.len();
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + n - 1) % n]);
        if (a[1] > p[1]) != (b[1] > p[1])
            && p[0] < (b[0] - a[0]) * (p[1] - a[1]) / (b[1] - a[1]) + a[0]
        {
            inside = !inside;
        }
    }
    inside
}

fn polygon_edge_distance(poly: &[[f64; 2]], p: [f64; 2]) -> f64 {
    let n = poly.len();
    (0..n)
        .map(|i| {
            let (a, b) = (poly[i], poly[(i + 1) % n]);
            let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
            let len2 = (ex * ex + ey * ey).max(1e-18);
            let t = (((p[0] - a[0]) * ex + (p[1] - a[1]) * ey) / len2).clamp(0.0, 1.0);
            ((p[0] - a[0] - t * ex).powi(2) + (p[1] - a[1] - t * ey).powi(2)).sqrt()
        })
        .fold(f64::INFINITY, f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points on the part of a surface a camera at `cam` sees: samples of the surface whose
    /// outward normal faces the camera.
    fn visible(surface: &[([f64; 3], [f64; 3])], cam: [f64; 3]) -> Vec<[f64; 3]> {
        surface
            .iter()
            .filter(|(p, n)| {
                let v = [cam[0] - p[0], cam[1] - p[1], cam[2] - p[2]];
                v[0] * n[0] + v[1] * n[1] + v[2] * n[2] > 0.0
            })
            .map(|(p, _)| *p)
            .collect()
    }

    fn cylinder(r: f64, h: f64, c: [f64; 2]) -> Vec<([f64; 3], [f64; 3])> {
        let mut s = Vec::new();
        for i in 0..180 {
            let a = i as f64 * std::f64::consts::TAU / 180.0;
            for k in 0..60 {
                let z = h * (k as f64 + 0.5) / 60.0;
                s.push((
                    [c[0] + r * a.cos(), c[1] + r * a.sin(), z],
                    [a.cos(), a.sin(), 0.0],
                ));
            }
            for k in 0..10 {
                let rr = r * (k as f64 + 0.5) / 10.0;
                s.push((
                    [c[0] + rr * a.cos(), c[1] + rr * a.sin(), h],
                    [0.0, 0.0, 1.0],
                ));
            }
        }
        s
    }

    fn cuboid(l: f64, w: f64, h: f64, angle: f64) -> Vec<([f64; 3], [f64; 3])> {
        let (c, s) = (angle.cos(), angle.sin());
        let rot = |x: f64, y: f64| [c * x - s * y, s * x + c * y];
        let mut out = Vec::new();
        let n = 40;
        for i in 0..n {
            for j in 0..n {
                let (a, b) = (
                    (i as f64 + 0.5) / n as f64 - 0.5,
                    (j as f64 + 0.5) / n as f64,
                );
                for (sx, nx) in [(-0.5, -1.0), (0.5, 1.0)] {
                    let p = rot(sx * l, a * w);
                    out.push(([p[0], p[1], b * h], [c * nx, s * nx, 0.0]));
                }
                for (sy, ny) in [(-0.5, -1.0), (0.5, 1.0)] {
                    let p = rot(a * l, sy * w);
                    out.push(([p[0], p[1], b * h], [-s * ny, c * ny, 0.0]));
                }
                let p = rot(a * l, (b - 0.5) * w);
                out.push(([p[0], p[1], h], [0.0, 0.0, 1.0]));
            }
        }
        out
    }

    #[test]
    fn a_fit_thinner_than_the_visible_points_is_refused_and_one_as_wide_is_not() {
        // A mustard bottle's visible surface: 5.0 x 4.8 x 18 cm seen from a metre away. The
        // upright elliptic fit of the real-scenes issue had an 8 mm second axis.
        let cam = [0.0, -1.0, 0.3];
        let pts = visible(&cuboid(0.05, 0.048, 0.18, 0.0), cam);
        let fit = |second: f64| Fit {
            kind: PrimitiveKind::UprightCylinder,
            residual_m: 0.001,
            centre: [0.0, 0.0],
            angle: 0.0,
            extents: [0.05, second, 0.18],
            volume_m3: 0.0,
            surface_m2: 0.0,
            hull: Vec::new(),
        };
        let reason = thinner_than_seen(&fit(0.008), &pts).expect("refused");
        assert!(
            reason.contains("second axis is 8 mm, thinner than"),
            "{reason}"
        );
        assert_eq!(thinner_than_seen(&fit(0.048), &pts), None);
    }

    #[test]
    fn a_half_seen_can_gives_its_full_diameter() {
        // Level with the can: its top is not seen, only the front half of its side.
        let cam = [0.0, -0.5, 0.08];
        let pts = visible(&cylinder(0.033, 0.12, [0.0, 0.0]), cam);
        let fits = fit_all(&pts, cam);
        let best = choose(&fits, None).unwrap();
        assert_eq!(best.kind, PrimitiveKind::UprightCylinder, "{fits:?}");
        assert!(
            (best.extents[0] - 0.066).abs() < 0.001,
            "{:?}",
            best.extents
        );
        assert!((best.extents[2] - 0.12).abs() < 0.002);
        // The box of what is seen is half as deep.
        let bx = fits.iter().find(|f| f.kind == PrimitiveKind::Box).unwrap();
        assert!(bx.extents[0].min(bx.extents[1]) < 0.045, "{:?}", bx.extents);
    }

    #[test]
    fn the_span_of_evenly_sampled_points_is_their_whole_width() {
        // A silhouette's columns sample its width evenly: 201 points over 6.6 cm and two
        // strays beyond. Their 1-99% quantiles span 98% of the width; the even span all
        // of it, and the strays do not move it.
        let mut t: Vec<f64> = (0..=200)
            .map(|i| -0.033 + 0.066 * i as f64 / 200.0)
            .collect();
        t.extend([0.09, -0.08]);
        let (lo, hi) = round::even_span(&mut t, 0.01);
        assert!((hi - lo - 0.066).abs() < 0.001, "{lo} {hi}");
        assert!(
            (lo + 0.033).abs() < 0.001 && (hi - 0.033).abs() < 0.001,
            "{lo} {hi}"
        );
    }

    #[test]
    fn a_box_seen_from_above_a_corner_is_a_box_of_its_size() {
        let cam = [0.4, -0.5, 0.45];
        let pts = visible(&cuboid(0.16, 0.06, 0.21, 0.3), cam);
        let best = choose(&fit_all(&pts, cam), None).unwrap();
        assert_eq!(best.kind, PrimitiveKind::Box);
        let mut e = best.extents;
        e.sort_by(|a, b| b.total_cmp(a));
        for (got, want) in e.iter().zip([0.21, 0.16, 0.06]) {
            assert!((got / want - 1.0).abs() < 0.03, "{e:?}");
        }
    }

    #[test]
    fn a_resting_ball_is_a_sphere() {
        let (r, cam) = (0.035, [0.0, -0.4, 0.3]);
        let mut s = Vec::new();
        for i in 0..90 {
            for j in 1..45 {
                let (az, el) = (
                    i as f64 * 4f64.to_radians(),
                    (j as f64 * 4.0 - 90.0).to_radians(),
                );
                let n = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
                s.push(([r * n[0], r * n[1], r + r * n[2]], n));
            }
        }
        let best = choose(&fit_all(&visible(&s, cam), cam), None).unwrap();
        assert_eq!(best.kind, PrimitiveKind::Sphere);
        assert!((best.extents[0] - 0.07).abs() < 0.001, "{:?}", best.extents);
    }

    #[test]
    fn a_lying_can_is_a_lying_cylinder() {
        let (r, len, cam) = (0.03, 0.15, [0.1, -0.4, 0.3]);
        let mut s = Vec::new();
        for i in 0..120 {
            let a = i as f64 * std::f64::consts::TAU / 120.0;
            for k in 0..50 {
                let x = len * ((k as f64 + 0.5) / 50.0 - 0.5);
                s.push(([x, r * a.cos(), r + r * a.sin()], [0.0, a.cos(), a.sin()]));
            }
        }
        let best = choose(&fit_all(&visible(&s, cam), cam), None).unwrap();
        assert_eq!(best.kind, PrimitiveKind::LyingCylinder);
        assert!((best.extents[1] - 0.06).abs() < 0.001, "{:?}", best.extents);
        assert!((best.extents[0] - 0.15).abs() < 0.005, "{:?}", best.extents);
    }

    #[test]
    fn the_free_hull_takes_the_footprint_as_seen() {
        // An L-shaped block's top: the hull is the L's convex hull, not its bounding box.
        let mut pts = Vec::new();
        for i in 0..60 {
            for j in 0..60 {
                let (x, y) = (i as f64 * 0.002, j as f64 * 0.002);
                if x < 0.04 || y < 0.04 {
                    pts.push([x, y, 0.03]);
                }
            }
        }
        let hull_fit = fit_hull(&pts, &fit_box(&pts));
        assert!(hull_fit.volume_m3 < 0.12 * 0.12 * 0.03);
        assert!(inside_polygon(&hull_fit.hull, [0.01, 0.01]));
        assert!(!inside_polygon(&hull_fit.hull, [0.2, 0.2]));
    }

    #[test]
    fn labels_name_shapes() {
        assert_eq!(
            hint_from_label("soup can"),
            Some(PrimitiveKind::UprightCylinder)
        );
        assert_eq!(hint_from_label("tennis balls"), Some(PrimitiveKind::Sphere));
        assert_eq!(hint_from_label("sugar box"), Some(PrimitiveKind::Box));
        assert_eq!(
            hint_from_label("mustard bottle"),
            Some(PrimitiveKind::UprightCylinder)
        );
        assert_eq!(hint_from_label("banana"), None);
        // Plurals read through the one reading of words ("glasses" is not "glasse").
        assert_eq!(
            hint_from_label("drinking glasses"),
            Some(PrimitiveKind::UprightCylinder)
        );
        // Luncheon meat and sardines come in rectangular tins.
        assert_eq!(hint_from_label("potted meat can"), Some(PrimitiveKind::Box));
        assert_eq!(hint_from_label("tin of sardines"), Some(PrimitiveKind::Box));
    }
}
