//! The round fits: an upright (elliptic) cylinder from the visible arc, a cylinder lying on
//! the plane and a sphere resting on it, by Levenberg–Marquardt from circle starts (Kåsa's
//! algebraic fit).

use super::*;

/// Least squares by Levenberg–Marquardt with a numeric Jacobian: the parameters minimising
/// the sum of squared `residual(params, point)`, or None when no finite solution is found.
pub(super) fn levenberg_marquardt<const N: usize, P>(
    start: [f64; N],
    points: &[P],
    residual: impl Fn(&[f64; N], &P) -> f64,
) -> Option<[f64; N]> {
    let cost = |q: &[f64; N]| points.iter().map(|p| residual(q, p).powi(2)).sum::<f64>();
    let (mut q, mut lambda) = (start, 1e-3);
    let mut current = cost(&q);
    for _ in 0..60 {
        let mut jtj = nalgebra::DMatrix::<f64>::zeros(N, N);
        let mut jtr = nalgebra::DVector::<f64>::zeros(N);
        let steps: [f64; N] = std::array::from_fn(|i| 1e-7 * q[i].abs().max(1e-3));
        for p in points {
            let r0 = residual(&q, p);
            let mut j = nalgebra::DVector::<f64>::zeros(N);
            for i in 0..N {
                let mut qi = q;
                qi[i] += steps[i];
                j[i] = (residual(&qi, p) - r0) / steps[i];
            }
            jtj += &j * j.transpose();
            jtr += &j * r0;
        }
        let mut improved = false;
        while lambda < 1e9 {
            let mut a = jtj.clone();
            for i in 0..N {
                a[(i, i)] *= 1.0 + lambda;
            }
            let Some(step) = a.lu().solve(&jtr) else {
                lambda *= 10.0;
                continue;
            };
            let trial: [f64; N] = std::array::from_fn(|i| q[i] - step[i]);
            let c = cost(&trial);
            if c.is_finite() && c < current {
                let small = step
                    .iter()
                    .zip(&q)
                    .all(|(d, v)| d.abs() < 1e-9 * v.abs().max(1e-3));
                q = trial;
                current = c;
                lambda = (lambda / 10.0).max(1e-9);
                improved = !small;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    q.iter().all(|v| v.is_finite()).then_some(q)
}

pub(super) fn kasa(xy: &[[f64; 2]]) -> Option<([f64; 2], f64)> {
    // x² + y² + D x + E y + F = 0 in least squares.
    let (mut m, mut v) = ([[0.0; 3]; 3], [0.0; 3]);
    for p in xy {
        let row = [p[0], p[1], 1.0];
        let rhs = -(p[0] * p[0] + p[1] * p[1]);
        for a in 0..3 {
            v[a] += row[a] * rhs;
            for b in 0..3 {
                m[a][b] += row[a] * row[b];
            }
        }
    }
    let [d, e, f] = solve3(m, v)?;
    let c = [-d / 2.0, -e / 2.0];
    let r2 = c[0] * c[0] + c[1] * c[1] - f;
    (r2 > 0.0).then(|| (c, r2.sqrt()))
}

pub(super) fn solve3(m: [[f64; 3]; 3], v: [f64; 3]) -> Option<[f64; 3]> {
    let m = nalgebra::Matrix3::from_fn(|i, j| m[i][j]);
    let x = m.lu().solve(&nalgebra::Vector3::from(v))?;
    x.iter().all(|v| v.is_finite()).then(|| [x[0], x[1], x[2]])
}

/// A fitted round shape is plausible only when the camera sees its outside: the centre lies
/// beyond the visible points, seen from the camera.
pub(super) fn seen_from_outside(centre: [f64; 2], xy: &[[f64; 2]], camera: [f64; 2]) -> bool {
    let dist = |p: [f64; 2]| ((p[0] - camera[0]).powi(2) + (p[1] - camera[1]).powi(2)).sqrt();
    let mut d: Vec<f64> = xy.iter().map(|p| dist(*p)).collect();
    dist(centre) > quantile(&mut d, 0.5)
}

/// An upright cylinder, elliptic in general, with its axes along and across the line of
/// sight: a round can gives two equal axes, an oval bottle two different ones. The ellipse
/// is fitted to the side's footprint (the top's points stay out of it); a single view sees
/// the front half, and the fit continues the visible arc behind it.
pub(super) fn fit_upright_cylinder(pts: &[[f64; 3]], camera: [f64; 3], bx: &Fit) -> Vec<Fit> {
    let h = bx.extents[2];
    let side: Vec<[f64; 2]> = pts
        .iter()
        .filter(|p| p[2] > 0.1 * h && p[2] < 0.85 * h)
        .map(|p| [p[0], p[1]])
        .collect();
    if side.len() < 20 {
        return Vec::new();
    }
    let n = side.len() as f64;
    let mean = [
        side.iter().map(|p| p[0]).sum::<f64>() / n,
        side.iter().map(|p| p[1]).sum::<f64>() / n,
    ];
    let (dx, dy) = (mean[0] - camera[0], mean[1] - camera[1]);
    let norm = (dx * dx + dy * dy).sqrt();
    if norm < 1e-6 {
        // Seen from straight above: no side to mirror.
        return Vec::new();
    }
    // `along` points away from the camera, `across` to its side.
    let along = [dx / norm, dy / norm];
    let across = [-along[1], along[0]];
    let st: Vec<[f64; 2]> = side
        .iter()
        .map(|p| {
            let q = [p[0] - camera[0], p[1] - camera[1]];
            [
                q[0] * along[0] + q[1] * along[1],
                q[0] * across[0] + q[1] * across[1],
            ]
        })
        .collect();
    let mut t: Vec<f64> = st.iter().map(|p| p[1]).collect();
    let (t_lo, t_hi) = even_span(&mut t, 0.01);
    let width = t_hi - t_lo;
    if width <= 0.0 {
        return Vec::new();
    }
    let frame = ViewFrame {
        camera: [camera[0], camera[1]],
        along,
        across,
        h,
    };
    let mut fits = Vec::new();
    // The fitted ellipse: the circle through the side (Kåsa's algebraic fit) as the start,
    // refined by Levenberg–Marquardt on the Sampson distances. A cylinder's silhouette is
    // its width across the view: a fit much wider than the silhouette contradicts it.
    if let Some((c0, r0)) = kasa(&st) {
        if let Some(q) = levenberg_marquardt([c0[1], c0[0], r0, r0], &st, sampson) {
            let largest = bx.extents[0].max(bx.extents[1]);
            if q[2] > 0.0
                && q[3] > 0.0
                && q[2].max(q[3]) < largest
                && 2.0 * q[2] <= SILHOUETTE_TOLERANCE * width
            {
                fits.push(frame.fit(q, pts));
            }
        }
    }
    // The mirrored ellipse: the silhouette's width across, and the hidden half the mirror of
    // the visible one about the silhouette's contour (the back-most visible points).
    let mut s: Vec<f64> = st.iter().map(|p| p[0]).collect();
    let (front, contour) = (quantile(&mut s, 0.01), quantile(&mut s, 0.99));
    if contour - front > 0.05 * width {
        let q = [(t_lo + t_hi) / 2.0, contour, width / 2.0, contour - front];
        fits.push(frame.fit(q, pts));
    }
    // The circle of the silhouette: as deep as it is wide, its front where the visible front
    // is. Its diameter is the middle 90% of the width: a mug's handle stays out, and where
    // the arc does not tell the depth the circle errs thin rather than deep.
    let (w_lo, w_hi) = (quantile(&mut t, 0.05), quantile(&mut t, 0.95));
    let r = 0.5 * (w_hi - w_lo);
    if r > 0.0 {
        fits.push(frame.fit([(w_lo + w_hi) / 2.0, front + r, r, r], pts));
    }
    fits
}

/// The edges of a quantity sampled evenly over its span, from its `q` and `1 - q` quantiles
/// (robust to a few stray samples beyond them). The columns of a silhouette sample its
/// width evenly, so the points of an upright cylinder's side spread evenly across the line
/// of sight: their 1–99% quantiles span 98% of the diameter, not all of it.
pub(super) fn even_span(t: &mut [f64], q: f64) -> (f64, f64) {
    let (lo, hi) = (quantile(t, q), quantile(t, 1.0 - q));
    let half = 0.5 * (hi - lo) / (1.0 - 2.0 * q);
    let mid = 0.5 * (lo + hi);
    (mid - half, mid + half)
}

/// A cylinder's silhouette is its diameter; the eroded rim and the noise of the depth let a
/// fitted diameter exceed the measured silhouette by this factor at most.
pub(super) const SILHOUETTE_TOLERANCE: f64 = 1.25;

/// The Sampson distance of a point (s along the view, t across) to the ellipse
/// q = (t_c, s_c, a, b): the ellipse's equation over its gradient, the distance to first
/// order (negative inside).
pub(super) fn sampson(q: &[f64; 4], p: &[f64; 2]) -> f64 {
    let (x, y) = ((p[1] - q[0]) / q[2], (p[0] - q[1]) / q[3]);
    let f = x * x + y * y - 1.0;
    let g = 2.0 * ((x / q[2]).powi(2) + (y / q[3]).powi(2)).sqrt();
    f / g.max(1e-9)
}

/// The plane coordinates of the line of sight for an upright cylinder's fit.
pub(super) struct ViewFrame {
    camera: [f64; 2],
    along: [f64; 2],
    across: [f64; 2],
    h: f64,
}

impl ViewFrame {
    fn fit(&self, q: [f64; 4], pts: &[[f64; 3]]) -> Fit {
        let [t_c, s_c, a, b] = q;
        let (cam, along, across, h) = (self.camera, self.along, self.across, self.h);
        let residual = rms(pts, |p| {
            let v = [p[0] - cam[0], p[1] - cam[1]];
            let sv = [
                v[0] * along[0] + v[1] * along[1],
                v[0] * across[0] + v[1] * across[1],
            ];
            let d = sampson(&q, &sv);
            if d <= 0.0 {
                (-d).min((p[2] - h).abs())
            } else {
                d.max(p[2] - h)
            }
        });
        let (volume_m3, surface_m2) = elliptic_cylinder(a, b, h);
        Fit {
            kind: PrimitiveKind::UprightCylinder,
            residual_m: residual,
            centre: [
                cam[0] + along[0] * s_c + across[0] * t_c,
                cam[1] + along[1] * s_c + across[1] * t_c,
            ],
            angle: across[1].atan2(across[0]),
            extents: [2.0 * a, 2.0 * b, h],
            volume_m3,
            surface_m2,
            hull: Vec::new(),
        }
    }
}

/// A cylinder lying on the plane along the box's long axis: a circle through the points'
/// cross-section that touches the plane.
pub(super) fn fit_lying_cylinder(pts: &[[f64; 3]], camera: [f64; 3], bx: &Fit) -> Option<Fit> {
    let along = if bx.extents[0] >= bx.extents[1] {
        bx.angle
    } else {
        bx.angle + std::f64::consts::FRAC_PI_2
    };
    let (c, s) = (along.cos(), along.sin());
    let across = |p: &[f64; 3]| -s * p[0] + c * p[1];
    let section: Vec<[f64; 2]> = pts.iter().map(|p| [across(p), p[2]]).collect();
    // Two parameters (offset t0 and radius r, the centre at height r): Gauss–Newton.
    let mut t0 = section.iter().map(|p| p[0]).sum::<f64>() / section.len() as f64;
    let mut r = bx.extents[2] / 2.0;
    for _ in 0..40 {
        let (mut a, mut b, mut d, mut g0, mut g1) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for p in &section {
            let (dt, dz) = (p[0] - t0, p[1] - r);
            let dist = (dt * dt + dz * dz).sqrt().max(1e-9);
            let res = dist - r;
            let j = [-dt / dist, -dz / dist - 1.0];
            a += j[0] * j[0];
            b += j[0] * j[1];
            d += j[1] * j[1];
            g0 += j[0] * res;
            g1 += j[1] * res;
        }
        let det = a * d - b * b;
        if det.abs() < 1e-18 {
            return None;
        }
        let (s0, s1) = ((d * g0 - b * g1) / det, (a * g1 - b * g0) / det);
        t0 -= s0;
        r -= s1;
        if s0.abs().max(s1.abs()) < 1e-7 {
            break;
        }
    }
    if !(r.is_finite() && r > 0.0) || 2.0 * r > bx.extents[0].max(bx.extents[1]) * 1.5 {
        return None;
    }
    let cam = [across(&camera), camera[2]];
    let centre_dist = ((cam[0] - t0).powi(2) + (cam[1] - r).powi(2)).sqrt();
    if centre_dist <= r {
        return None;
    }
    let mut along_v: Vec<f64> = pts.iter().map(|p| c * p[0] + s * p[1]).collect();
    let (lo, hi) = (quantile(&mut along_v, 0.01), quantile(&mut along_v, 0.99));
    let length = hi - lo;
    let mid = (lo + hi) / 2.0;
    let residual = rms(&section, |p| {
        (((p[0] - t0).powi(2) + (p[1] - r).powi(2)).sqrt() - r).abs()
    });
    Some(Fit {
        kind: PrimitiveKind::LyingCylinder,
        residual_m: residual,
        centre: [c * mid - s * t0, s * mid + c * t0],
        angle: along,
        extents: [length, 2.0 * r, 2.0 * r],
        volume_m3: std::f64::consts::PI * r * r * length,
        surface_m2: 2.0 * std::f64::consts::PI * r * (r + length),
        hull: Vec::new(),
    })
}

/// A sphere resting on the plane (centre at height r): Gauss–Newton on (x, y, r).
pub(super) fn fit_sphere(pts: &[[f64; 3]], camera: [f64; 3], bx: &Fit) -> Option<Fit> {
    let mut c = bx.centre;
    let mut r = bx.extents[2] / 2.0;
    for _ in 0..40 {
        let (mut jtj, mut jtr) = ([[0.0; 3]; 3], [0.0; 3]);
        for p in pts {
            let d = [p[0] - c[0], p[1] - c[1], p[2] - r];
            let dist = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-9);
            let j = [-d[0] / dist, -d[1] / dist, -d[2] / dist - 1.0];
            let res = dist - r;
            for a in 0..3 {
                jtr[a] += j[a] * res;
                for b in 0..3 {
                    jtj[a][b] += j[a] * j[b];
                }
            }
        }
        let step = solve3(jtj, jtr)?;
        c = [c[0] - step[0], c[1] - step[1]];
        r -= step[2];
        if step.iter().map(|v| v.abs()).fold(0.0, f64::max) < 1e-7 {
            break;
        }
    }
    let largest = bx.extents[0].max(bx.extents[1]);
    if !(r.is_finite() && r > 0.0) || 2.0 * r > 1.5 * largest {
        return None;
    }
    let cam_d =
        ((camera[0] - c[0]).powi(2) + (camera[1] - c[1]).powi(2) + (camera[2] - r).powi(2)).sqrt();
    let xy: Vec<[f64; 2]> = pts.iter().map(|p| [p[0], p[1]]).collect();
    if cam_d <= r || !seen_from_outside(c, &xy, [camera[0], camera[1]]) {
        return None;
    }
    let residual = rms(pts, |p| {
        (((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - r).powi(2)).sqrt() - r).abs()
    });
    Some(Fit {
        kind: PrimitiveKind::Sphere,
        residual_m: residual,
        centre: c,
        angle: bx.angle,
        extents: [2.0 * r; 3],
        volume_m3: 4.0 / 3.0 * std::f64::consts::PI * r.powi(3),
        surface_m2: 4.0 * std::f64::consts::PI * r * r,
        hull: Vec::new(),
    })
}
