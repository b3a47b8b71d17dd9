//! 2D hulls and rectangles: footprints on the support plane, silhouettes.

use serde::{Deserialize, Serialize};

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

/// Point in a counter-clockwise convex polygon (boundary included).
pub fn inside_convex(poly: &[[f64; 2]], x: f64, y: f64) -> bool {
    if poly.len() < 3 {
        return false;
    }
    (0..poly.len()).all(|i| {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        (b[0] - a[0]) * (y - a[1]) - (b[1] - a[1]) * (x - a[0]) >= -1e-9
    })
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
