//! Mesh geometry for the viewer: the wireframes of the fitted primitives.

/// The wireframe of a primitive: polylines in its plane's frame.
pub(super) fn primitive_strips(p: &crate::contracts::Primitive) -> Vec<Vec<[f32; 3]>> {
    use crate::contracts::PrimitiveKind;
    use nalgebra::Vector3;
    let [e1, e2, up] = p.axes.map(Vector3::from);
    let base = Vector3::from(p.base_centre_m);
    let [l, w, h] = p.extents_m;
    let at = |x: f64, y: f64, z: f64| {
        let v = base + e1 * x + e2 * y + up * z;
        [v.x as f32, v.y as f32, v.z as f32]
    };
    let ring = |f: &dyn Fn(f64) -> [f32; 3]| -> Vec<[f32; 3]> {
        (0..=48)
            .map(|i| f(i as f64 / 48.0 * std::f64::consts::TAU))
            .collect()
    };
    let (a, b) = (l / 2.0, w / 2.0);
    match p.kind {
        PrimitiveKind::Box | PrimitiveKind::Hull => {
            let corners = [(-a, -b), (a, -b), (a, b), (-a, b), (-a, -b)];
            let mut out = vec![
                corners.iter().map(|(x, y)| at(*x, *y, 0.0)).collect(),
                corners.iter().map(|(x, y)| at(*x, *y, h)).collect(),
            ];
            out.extend(
                corners[..4]
                    .iter()
                    .map(|(x, y)| vec![at(*x, *y, 0.0), at(*x, *y, h)]),
            );
            out
        }
        // Rings where the width steps (the base, a shoulder, a neck, the top) and four lines
        // along the side following the profile.
        PrimitiveKind::UprightCylinder => swept(&Profile::of(p), &|s, k, t| {
            at(k * a * t.cos(), k * b * t.sin(), s * h)
        }),
        // Along the first axis from -a to a; a neck stays on the body's axis.
        PrimitiveKind::LyingCylinder => {
            let r = h / 2.0;
            swept(&Profile::of(p), &|s, k, t| {
                at(-a + 2.0 * a * s, k * b * t.cos(), r + k * r * t.sin())
            })
        }
        PrimitiveKind::Sphere => {
            let r = h / 2.0;
            vec![
                ring(&|t| at(a * t.cos(), b * t.sin(), r)),
                ring(&|t| at(a * t.cos(), 0.0, r + r * t.sin())),
                ring(&|t| at(0.0, b * t.cos(), r + r * t.sin())),
            ]
        }
    }
}

/// The wireframe of a round thing swept along its profile: a ring at each of the profile's
/// rings and four lines along its outline; `surface(s, k, t)` is the point at place `s` along
/// the axis (0 to 1), width share `k` and angle `t` around it.
fn swept(profile: &Profile<'_>, surface: &dyn Fn(f64, f64, f64) -> [f32; 3]) -> Vec<Vec<[f32; 3]>> {
    let around = |s: f64, k: f64| -> Vec<[f32; 3]> {
        (0..=48)
            .map(|i| surface(s, k, i as f64 / 48.0 * std::f64::consts::TAU))
            .collect()
    };
    let mut out: Vec<Vec<[f32; 3]>> = profile
        .rings()
        .into_iter()
        .map(|(s, k)| around(s, k))
        .collect();
    out.extend((0..4).map(|i| {
        let t = i as f64 * std::f64::consts::FRAC_PI_2;
        profile
            .outline()
            .into_iter()
            .map(|(s, k)| surface(s, k, t))
            .collect()
    }));
    out
}

/// A cylinder's profile along its axis: each slice's width as a share of the body's
/// (`Primitive::profile_widths`; a plain cylinder is one slice of the body's width).
struct Profile<'a>(&'a [f64]);

impl<'a> Profile<'a> {
    fn of(p: &'a crate::contracts::Primitive) -> Self {
        match p.profile_widths.as_deref() {
            Some(w) if !w.is_empty() => Profile(w),
            _ => Profile(&[1.0]),
        }
    }

    /// (place along the axis from 0 to 1, width share) of the rings to draw: at either end,
    /// and at each step where the width changes by more than a twentieth of the body's.
    fn rings(&self) -> Vec<(f64, f64)> {
        let w = self.0;
        let n = w.len() as f64;
        let mut out = vec![(0.0, w[0])];
        for i in 1..w.len() {
            if (w[i] - w[i - 1]).abs() > 0.05 {
                out.push((i as f64 / n, w[i - 1]));
                out.push((i as f64 / n, w[i]));
            }
        }
        out.push((1.0, w[w.len() - 1]));
        out
    }

    /// The side's outline: each slice's width from its start to its end, stepping between.
    fn outline(&self) -> Vec<(f64, f64)> {
        let n = self.0.len() as f64;
        self.0
            .iter()
            .enumerate()
            .flat_map(|(i, k)| [(i as f64 / n, *k), ((i + 1) as f64 / n, *k)])
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contracts::{Primitive, PrimitiveKind};
    use nalgebra::Vector3;

    /// A primitive standing at (1, 2, 0.5), turned 30° about its up axis (world z).
    fn primitive(kind: PrimitiveKind, extents_m: [f64; 3]) -> Primitive {
        let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        Primitive {
            kind,
            residual_m: 0.0,
            base_centre_m: [1.0, 2.0, 0.5],
            axes: [[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]],
            extents_m,
            base_height_m: 0.0,
            hidden: None,
            refused: Vec::new(),
            profile_fill: None,
            profile_widths: None,
            widened: None,
            flat: None,
        }
    }

    /// A point in the primitive's own frame (along its length, across, up from the base).
    fn local(p: &Primitive, q: [f32; 3]) -> [f64; 3] {
        let d =
            Vector3::new(q[0] as f64, q[1] as f64, q[2] as f64) - Vector3::from(p.base_centre_m);
        p.axes.map(|a| d.dot(&Vector3::from(a)))
    }

    #[test]
    fn a_box_is_its_two_rectangles_and_four_edges_at_its_extents() {
        let p = primitive(PrimitiveKind::Box, [0.2, 0.1, 0.05]);
        let strips = primitive_strips(&p);
        assert_eq!(
            strips.iter().map(Vec::len).collect::<Vec<_>>(),
            [5, 5, 2, 2, 2, 2]
        );
        for (k, z) in [(0, 0.0), (1, 0.05)] {
            let pts: Vec<[f64; 3]> = strips[k].iter().map(|q| local(&p, *q)).collect();
            assert_eq!(pts[0], pts[4], "a closed rectangle");
            for q in &pts {
                assert!((q[0].abs() - 0.1).abs() < 1e-6, "{q:?}");
                assert!((q[1].abs() - 0.05).abs() < 1e-6, "{q:?}");
                assert!((q[2] - z).abs() < 1e-6, "{q:?}");
            }
        }
        // Each edge joins a bottom corner to the top corner above it.
        for e in &strips[2..] {
            let (a, b) = (local(&p, e[0]), local(&p, e[1]));
            assert!((a[0] - b[0]).abs() < 1e-6 && (a[1] - b[1]).abs() < 1e-6);
            assert!((b[2] - a[2] - 0.05).abs() < 1e-6);
        }
    }

    #[test]
    fn cylinders_and_spheres_lie_on_their_surfaces() {
        // An upright elliptic cylinder: both rims on the ellipse of its two widths.
        let p = primitive(PrimitiveKind::UprightCylinder, [0.08, 0.06, 0.1]);
        let strips = primitive_strips(&p);
        assert_eq!(strips.len(), 6);
        for (k, z) in [(0, 0.0), (1, 0.1)] {
            assert_eq!(strips[k].len(), 49);
            for q in strips[k].iter().map(|q| local(&p, *q)) {
                let r = (q[0] / 0.04).powi(2) + (q[1] / 0.03).powi(2);
                assert!((r - 1.0).abs() < 1e-5 && (q[2] - z).abs() < 1e-6, "{q:?}");
            }
        }
        // A lying cylinder: its end rings at ±length/2, round in width and height.
        let p = primitive(PrimitiveKind::LyingCylinder, [0.2, 0.06, 0.06]);
        let strips = primitive_strips(&p);
        for (k, x) in [(0, -0.1), (1, 0.1)] {
            for q in strips[k].iter().map(|q| local(&p, *q)) {
                let r = (q[1] / 0.03).powi(2) + ((q[2] - 0.03) / 0.03).powi(2);
                assert!((r - 1.0).abs() < 1e-5 && (q[0] - x).abs() < 1e-6, "{q:?}");
            }
        }
        // A sphere: three great circles around its centre, a radius above the base.
        let p = primitive(PrimitiveKind::Sphere, [0.1, 0.1, 0.1]);
        let strips = primitive_strips(&p);
        assert_eq!(strips.len(), 3);
        for q in strips.iter().flatten().map(|q| local(&p, *q)) {
            let r = (q[0].powi(2) + q[1].powi(2) + (q[2] - 0.05).powi(2)).sqrt();
            assert!((r - 0.05).abs() < 1e-6, "{q:?}");
        }
    }

    #[test]
    fn a_narrowing_cylinder_is_drawn_with_its_shoulder_and_neck() {
        // A bottle: the body's width for three fifths of its height, a neck of 40% above.
        let mut p = primitive(PrimitiveKind::UprightCylinder, [0.08, 0.08, 0.2]);
        p.profile_widths = Some(vec![1.0, 1.0, 1.0, 0.4, 0.4]);
        let strips = primitive_strips(&p);
        // Rings at the base, both sides of the shoulder and the top; four side lines.
        assert_eq!(strips.len(), 8);
        let radius = |q: [f64; 3]| q[0].hypot(q[1]);
        for (k, z, r) in [
            (0, 0.0, 0.04),
            (1, 0.12, 0.04),
            (2, 0.12, 0.016),
            (3, 0.2, 0.016),
        ] {
            for q in strips[k].iter().map(|q| local(&p, *q)) {
                assert!(
                    (radius(q) - r).abs() < 1e-6 && (q[2] - z).abs() < 1e-6,
                    "{k}: {q:?}"
                );
            }
        }
        // A side line runs up the body and in at the shoulder to the neck.
        let side: Vec<[f64; 3]> = strips[4].iter().map(|q| local(&p, *q)).collect();
        assert!((radius(side[0]) - 0.04).abs() < 1e-6);
        assert!((radius(*side.last().unwrap()) - 0.016).abs() < 1e-6);
        assert!((side.last().unwrap()[2] - 0.2).abs() < 1e-6);
        // Lying, the neck stays on the body's axis at the end.
        let mut p = primitive(PrimitiveKind::LyingCylinder, [0.2, 0.08, 0.08]);
        p.profile_widths = Some(vec![1.0, 1.0, 1.0, 0.4, 0.4]);
        let end = primitive_strips(&p)[3].clone();
        for q in end.iter().map(|q| local(&p, *q)) {
            let r = q[1].hypot(q[2] - 0.04);
            assert!(
                (r - 0.016).abs() < 1e-6 && (q[0] - 0.1).abs() < 1e-6,
                "{q:?}"
            );
        }
    }
}
