//! The top of an upright round thing, from one view: a bottle's shoulder, neck and cap are
//! narrower than its body, and an upright cylinder as wide as the body up to the cap's top
//! holds air the bottle does not. Lying on its side, the same bottle narrows at an end
//! ([`end_fill`]).
//!
//! A view sees the full width of an upright round thing at every height (its silhouette
//! spans it), so the widths its points span across the line of sight, height by height,
//! give the profile. Only the top narrows the volume: above the highest height at which the
//! points still span the body's width, each slice's area is the body's scaled by its width
//! squared (the cross-section keeps its shape, as a solid of revolution does). A slice with
//! too few points says nothing and keeps the body's area; narrowing lower down (a neighbour
//! in front of the base, a mask that misses a strip) never counts.

use super::primitive::Fit;
use crate::geometry::quantile;

/// Points a slice needs for its width to count.
const MIN_POINTS: usize = 8;
/// A slice at least this share of the body's width is the body.
const BODY: f64 = 0.9;

/// How much of its cylinder a round thing fills, slice by slice.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    /// The share of the cylinder's volume the thing fills; 1 where nothing narrows.
    pub fill: f64,
    /// Each slice's width as a share of the body's, from the base up (upright) or along the
    /// first axis (lying), 1 where it is the body; empty where nothing narrows.
    pub widths: Vec<f64>,
}

impl Profile {
    /// Nothing narrows.
    pub const FULL: Profile = Profile {
        fill: 1.0,
        widths: Vec::new(),
    };
}

/// The share of the upright cylinder `fit` that the thing fills, from the points `pts`
/// (plane frame: x, y on the plane, z up) seen from `camera`.
pub fn top_fill(fit: &Fit, pts: &[[f64; 3]], camera: [f64; 3]) -> Profile {
    let h = fit.extents[2];
    let (dx, dy) = (fit.centre[0] - camera[0], fit.centre[1] - camera[1]);
    let norm = dx.hypot(dy);
    if h <= 0.0 || norm < 1e-9 {
        return Profile::FULL;
    }
    // Across the line of sight, on the plane.
    let (tx, ty) = (-dy / norm, dx / norm);
    let slices = ((h / 0.01).round() as usize).clamp(8, 40);
    let mut across: Vec<Vec<f64>> = vec![Vec::new(); slices];
    for p in pts {
        if p[2] < 0.0 || p[2] >= h {
            continue;
        }
        let i = ((p[2] / h) * slices as f64) as usize;
        across[i.min(slices - 1)].push((p[0] - fit.centre[0]) * tx + (p[1] - fit.centre[1]) * ty);
    }
    let widths: Vec<Option<f64>> = across
        .iter_mut()
        .map(|a| (a.len() >= MIN_POINTS).then(|| quantile(a, 0.97) - quantile(a, 0.03)))
        .collect();
    // No wider than the fit across the line of sight (a handle is not the body).
    let phi = fit.angle - ty.atan2(tx);
    let across_fit =
        2.0 * (0.5 * fit.extents[0] * phi.cos()).hypot(0.5 * fit.extents[1] * phi.sin());
    narrowed(&widths, across_fit, false, |w, _| w)
}

/// The share of the lying cylinder `fit` that the thing fills, from the points `pts` (plane
/// frame): a bottle lying on its body has its neck on the body's axis, so where the points
/// of a slice along the axis reach the height `top`, the slice is `2 top - D` wide (`D` the
/// body's height); a neck and a cap at one end, a taper at either, narrow it.
pub fn end_fill(fit: &Fit, pts: &[[f64; 3]]) -> Profile {
    let [l, _, d] = fit.extents;
    if l <= 0.0 || d <= 0.0 {
        return Profile::FULL;
    }
    let (ex, ey) = (fit.angle.cos(), fit.angle.sin());
    let slices = ((l / 0.01).round() as usize).clamp(8, 40);
    let mut heights: Vec<Vec<f64>> = vec![Vec::new(); slices];
    for p in pts {
        let t = (p[0] - fit.centre[0]) * ex + (p[1] - fit.centre[1]) * ey + l / 2.0;
        if !(0.0..l).contains(&t) || p[2] < 0.0 {
            continue;
        }
        let i = ((t / l) * slices as f64) as usize;
        heights[i.min(slices - 1)].push(p[2]);
    }
    let tops: Vec<Option<f64>> = heights
        .iter_mut()
        .map(|h| (h.len() >= MIN_POINTS).then(|| quantile(h, 0.97)))
        .collect();
    narrowed(&tops, d, true, |top, body| (2.0 * top - body).max(0.0))
}

/// The profile of a cylinder whose slices narrow below its body at its end (its top; with
/// `both_ends`, either end), scanning in from the end to the first slice as wide as the
/// body. Each slice has a reading (None: too few points to tell) and `width(reading, body)`
/// is its width; the body is the reading most slices reach (a cap and a shoulder are the
/// few), no more than `cap`, the fit's own, and as wide as itself. A slice of the narrowed
/// end holds the body's area times its width's share squared; one without a reading, and
/// every slice between the ends, holds the body's.
fn narrowed(
    readings: &[Option<f64>],
    cap: f64,
    both_ends: bool,
    width: impl Fn(f64, f64) -> f64,
) -> Profile {
    let mut measured: Vec<f64> = readings.iter().flatten().copied().collect();
    if measured.len() < 5 {
        return Profile::FULL;
    }
    let body = quantile(&mut measured, 0.75).min(cap);
    if body <= 0.0 {
        return Profile::FULL;
    }
    let widths: Vec<Option<f64>> = readings.iter().map(|r| r.map(|r| width(r, body))).collect();
    let full = |w: &Option<f64>| w.is_some_and(|w| w >= BODY * body);
    let Some(last) = widths.iter().rposition(full) else {
        return Profile::FULL;
    };
    let first = if both_ends {
        widths.iter().position(full).unwrap_or(last)
    } else {
        0
    };
    let shares: Vec<f64> = widths
        .iter()
        .enumerate()
        .map(|(i, w)| match w {
            Some(w) if i < first || i > last => (w / body).min(1.0),
            _ => 1.0,
        })
        .collect();
    if shares.iter().all(|s| *s >= 1.0) {
        return Profile::FULL;
    }
    let fill = shares.iter().map(|s| s * s).sum::<f64>() / shares.len() as f64;
    Profile {
        fill,
        widths: shares,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contracts::PrimitiveKind;

    fn cylinder(h: f64) -> Fit {
        Fit {
            kind: PrimitiveKind::UprightCylinder,
            residual_m: 0.0,
            centre: [0.0, 0.5],
            angle: 0.0,
            extents: [0.08, 0.08, h],
            volume_m3: 0.0,
            surface_m2: 0.0,
            hull: Vec::new(),
        }
    }

    /// A round thing's half-surface sampled every 2 mm along its axis over `len` and every 5
    /// degrees over half a turn: `point(s, r, t)` is the point at place `s`, radius
    /// `radius(s)` and angle `t`.
    fn half_rings(
        len: f64,
        radius: impl Fn(f64) -> f64,
        point: impl Fn(f64, f64, f64) -> [f64; 3],
    ) -> Vec<[f64; 3]> {
        let mut out = Vec::new();
        for k in 0..(len / 0.002) as usize {
            let s = k as f64 * 0.002;
            let r = radius(s);
            for a in 0..=36 {
                out.push(point(s, r, std::f64::consts::PI * a as f64 / 36.0));
            }
        }
        out
    }

    /// The front half of an upright round thing's surface seen from the origin, `radius(z)`
    /// at each height.
    fn seen(radius: impl Fn(f64) -> f64, h: f64) -> Vec<[f64; 3]> {
        half_rings(h, radius, |z, r, t| [r * t.cos(), 0.5 - r * t.sin(), z])
    }

    /// The upper half of a bottle lying along x on the plane, its neck on the body's axis:
    /// `radius(t)` at each place t along it.
    fn lying(radius: impl Fn(f64) -> f64, l: f64, body: f64) -> Vec<[f64; 3]> {
        half_rings(l, radius, |t, r, q| {
            [t - l / 2.0, r * q.cos(), body + r * q.sin()]
        })
    }

    #[test]
    fn a_lying_bottle_with_a_neck_fills_less_than_its_cylinder() {
        // 20 cm long: an 8 cm body for 14 cm, a 3 cm neck for 6 cm: 0.742 of the cylinder.
        let fit = Fit {
            kind: PrimitiveKind::LyingCylinder,
            centre: [0.0, 0.0],
            extents: [0.2, 0.08, 0.08],
            ..cylinder(0.08)
        };
        let bottle = lying(|t| if t < 0.14 { 0.04 } else { 0.015 }, 0.2, 0.04);
        let f = end_fill(&fit, &bottle).fill;
        assert!((f - 0.742).abs() < 0.03, "{f}");
        let tube = lying(|_| 0.04, 0.2, 0.04);
        assert_eq!(end_fill(&fit, &tube), Profile::FULL);
    }

    #[test]
    fn a_bottle_with_a_neck_fills_less_than_its_cylinder_and_a_can_all_of_it() {
        // A 20 cm bottle: an 8 cm body up to 14 cm, a 3 cm neck and cap above it. Its solid
        // of revolution fills 0.7 + 0.3 x (3/8)² = 0.742 of the cylinder.
        let h = 0.2;
        let bottle = seen(|z| if z < 0.14 { 0.04 } else { 0.015 }, h);
        let p = top_fill(&cylinder(h), &bottle, [0.0, 0.0, 0.3]);
        let f = p.fill;
        assert!((f - 0.742).abs() < 0.03, "{f}");
        // The profile is the body's width up to the shoulder and the neck's share above it.
        let n = p.widths.len();
        assert_eq!(n, 20);
        assert!(p.widths[..13].iter().all(|w| *w == 1.0), "{:?}", p.widths);
        assert!(
            p.widths[15..].iter().all(|w| (w - 0.375).abs() < 0.05),
            "{:?}",
            p.widths
        );
        let can = seen(|_| 0.04, h);
        assert_eq!(top_fill(&cylinder(h), &can, [0.0, 0.0, 0.3]), Profile::FULL);
        // A mug's handle, wider than the body halfway up, does not make its rim a neck.
        let mut mug = seen(|_| 0.04, h);
        mug.extend((0..40).map(|k| [0.055, 0.5, 0.06 + 0.002 * k as f64]));
        assert_eq!(top_fill(&cylinder(h), &mug, [0.0, 0.0, 0.3]), Profile::FULL);
        // A base hidden by a neighbour in front (nothing seen below 8 cm, then a strip
        // narrowed by it) takes nothing off.
        let hidden: Vec<[f64; 3]> = seen(|z| if z < 0.1 { 0.02 } else { 0.04 }, h);
        assert_eq!(
            top_fill(&cylinder(h), &hidden, [0.0, 0.0, 0.3]),
            Profile::FULL
        );
    }
}
