//! Object models for synthetic captures: analytic ray intersection and exact volumes.
//!
//! Every object stands on the table (z = 0, z up) centred on the origin, in its own frame.
//! Surfaces of revolution (cylinder, mug, glass, bottle) are stacks of frustums and annuli, so
//! that intersection stays a quadratic and the volume is a closed-form sum.

use std::f64::consts::PI;

use nalgebra::Vector3;

/// The shapes `physquant synth --shape` knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShapeKind {
    Box,
    Cylinder,
    Sphere,
    Mug,
    Bottle,
    Glass,
    /// An open bowl: a wide frustum narrowing to its foot, with its cavity.
    Bowl,
}

impl ShapeKind {
    pub const ALL: [ShapeKind; 7] = [
        ShapeKind::Box,
        ShapeKind::Cylinder,
        ShapeKind::Sphere,
        ShapeKind::Mug,
        ShapeKind::Bottle,
        ShapeKind::Glass,
        ShapeKind::Bowl,
    ];

    pub fn name(self) -> &'static str {
        match self {
            ShapeKind::Box => "box",
            ShapeKind::Cylinder => "cylinder",
            ShapeKind::Sphere => "sphere",
            ShapeKind::Mug => "mug",
            ShapeKind::Bottle => "bottle",
            ShapeKind::Glass => "glass",
            ShapeKind::Bowl => "bowl",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }

    /// How many numbers `--size-m` takes: W,D,H; D,H; or D.
    pub fn size_arity(self) -> usize {
        match self {
            ShapeKind::Box => 3,
            ShapeKind::Sphere => 1,
            _ => 2,
        }
    }

    pub fn default_size(self) -> Vec<f64> {
        match self {
            ShapeKind::Box => vec![0.10, 0.06, 0.05],
            ShapeKind::Cylinder => vec![0.07, 0.10],
            ShapeKind::Sphere => vec![0.07],
            ShapeKind::Mug => vec![0.082, 0.095],
            ShapeKind::Bottle => vec![0.065, 0.21],
            ShapeKind::Glass => vec![0.07, 0.10],
            ShapeKind::Bowl => vec![0.16, 0.06],
        }
    }
}

/// Which part of an object a ray hit (for colouring).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    Body,
    Inside,
    Rim,
    Handle,
    Cap,
}

#[derive(Debug, Clone, Copy)]
pub struct Hit {
    pub t: f64,
    /// Unit normal facing the ray's origin.
    pub normal: Vector3<f64>,
    pub part: Part,
}

/// A lateral surface r(z) = r0 + (z − z0)·(r1 − r0)/(z1 − z0), z0 ≤ z ≤ z1.
#[derive(Debug, Clone, Copy)]
struct Frustum {
    z0: f64,
    z1: f64,
    r0: f64,
    r1: f64,
    part: Part,
}

/// A flat ring at height z with radii [r_in, r_out].
#[derive(Debug, Clone, Copy)]
struct Annulus {
    z: f64,
    r_in: f64,
    r_out: f64,
    part: Part,
}

#[derive(Debug, Clone, Copy)]
struct Capsule {
    a: Vector3<f64>,
    b: Vector3<f64>,
    r: f64,
}

/// An object: a set of surfaces whose nearest hit is the visible one.
#[derive(Debug, Clone)]
pub struct Object {
    pub kind: ShapeKind,
    /// Sizes as given: W,D,H / D,H / D (metres).
    pub size_m: Vec<f64>,
    /// Material volume (shell only, for hollow and thin-walled objects).
    pub material_volume_m3: f64,
    /// Volume of the outer envelope (what a scan of the outside would enclose).
    pub outer_volume_m3: f64,
    pub height_m: f64,
    /// Radius of a vertical cylinder that contains the object (for culling).
    pub bound_r: f64,
    box_half: Option<Vector3<f64>>,
    sphere_r: Option<f64>,
    frustums: Vec<Frustum>,
    annuli: Vec<Annulus>,
    capsules: Vec<Capsule>,
}

/// Volume of a frustum of revolution.
fn frustum_volume(h: f64, r0: f64, r1: f64) -> f64 {
    PI * h * (r0 * r0 + r0 * r1 + r1 * r1) / 3.0
}

/// Why a shape cannot be built from the sizes given (`--size-m`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SizeError {
    #[error("--size-m for a {shape} takes {arity} numbers ({names}), got {got}")]
    Count {
        shape: &'static str,
        arity: usize,
        names: &'static str,
        got: usize,
    },
    #[error("--size-m values must be between 0.005 and 1 m, got {0:?}")]
    OutOfRange(Vec<f64>),
}

impl Object {
    /// Builds the object; `wall_m` is the shell thickness of hollow shapes.
    pub fn new(kind: ShapeKind, size_m: &[f64], wall_m: f64) -> Result<Object, SizeError> {
        if size_m.len() != kind.size_arity() {
            return Err(SizeError::Count {
                shape: kind.name(),
                arity: kind.size_arity(),
                names: match kind.size_arity() {
                    3 => "W,D,H",
                    2 => "D,H",
                    _ => "D",
                },
                got: size_m.len(),
            });
        }
        if size_m
            .iter()
            .any(|s| !(s.is_finite() && *s >= 0.005 && *s <= 1.0))
        {
            return Err(SizeError::OutOfRange(size_m.to_vec()));
        }
        let mut o = Object {
            kind,
            size_m: size_m.to_vec(),
            material_volume_m3: 0.0,
            outer_volume_m3: 0.0,
            height_m: 0.0,
            bound_r: 0.0,
            box_half: None,
            sphere_r: None,
            frustums: Vec::new(),
            annuli: Vec::new(),
            capsules: Vec::new(),
        };
        match kind {
            ShapeKind::Box => {
                let (w, d, h) = (size_m[0], size_m[1], size_m[2]);
                o.box_half = Some(Vector3::new(w / 2.0, d / 2.0, h / 2.0));
                o.material_volume_m3 = w * d * h;
                o.outer_volume_m3 = w * d * h;
                o.height_m = h;
                o.bound_r = 0.5 * (w * w + d * d).sqrt();
            }
            ShapeKind::Sphere => {
                let r = size_m[0] / 2.0;
                o.sphere_r = Some(r);
                o.material_volume_m3 = 4.0 / 3.0 * PI * r.powi(3);
                o.outer_volume_m3 = o.material_volume_m3;
                o.height_m = 2.0 * r;
                o.bound_r = r;
            }
            ShapeKind::Cylinder => {
                let (r, h) = (size_m[0] / 2.0, size_m[1]);
                o.frustums.push(Frustum {
                    z0: 0.0,
                    z1: h,
                    r0: r,
                    r1: r,
                    part: Part::Body,
                });
                o.annuli.push(Annulus {
                    z: h,
                    r_in: 0.0,
                    r_out: r,
                    part: Part::Cap,
                });
                o.material_volume_m3 = PI * r * r * h;
                o.outer_volume_m3 = o.material_volume_m3;
                o.height_m = h;
                o.bound_r = r;
            }
            ShapeKind::Mug | ShapeKind::Glass | ShapeKind::Bowl => o.add_cup(kind, size_m, wall_m),
            ShapeKind::Bottle => o.add_bottle(size_m, wall_m),
        }
        Ok(o)
    }

    /// A mug or a glass: a frustum wall (a glass narrows to its heavy base) with its cavity,
    /// rim and bottom; a mug gets a handle.
    fn add_cup(&mut self, kind: ShapeKind, size_m: &[f64], wall_m: f64) {
        let o = self;
        let (r_top, h) = (size_m[0] / 2.0, size_m[1]);
        let r_bot = match kind {
            ShapeKind::Glass => 0.88 * r_top,
            ShapeKind::Bowl => 0.55 * r_top,
            _ => r_top,
        };
        let t = wall_m.clamp(0.0003, 0.4 * r_bot);
        // Glasses have a heavy base; a mug's bottom is a little thicker than its wall.
        let b = (if kind == ShapeKind::Glass { 2.5 } else { 1.4 } * t).clamp(0.002, 0.3 * h);
        o.frustums.push(Frustum {
            z0: 0.0,
            z1: h,
            r0: r_bot,
            r1: r_top,
            part: Part::Body,
        });
        // The inner wall, parallel to the outer one.
        let k = (r_top - r_bot) / h;
        let ri_b = r_bot + k * b - t;
        let ri_t = r_top - t;
        o.frustums.push(Frustum {
            z0: b,
            z1: h,
            r0: ri_b,
            r1: ri_t,
            part: Part::Inside,
        });
        o.annuli.push(Annulus {
            z: h,
            r_in: ri_t,
            r_out: r_top,
            part: Part::Rim,
        });
        o.annuli.push(Annulus {
            z: b,
            r_in: 0.0,
            r_out: ri_b,
            part: Part::Inside,
        });
        let outer = frustum_volume(h, r_bot, r_top);
        let cavity = frustum_volume(h - b, ri_b, ri_t);
        o.outer_volume_m3 = outer;
        o.material_volume_m3 = outer - cavity;
        o.height_m = h;
        o.bound_r = r_top;
        if kind == ShapeKind::Mug {
            o.add_handle(r_top, h, t);
        }
    }

    /// A mug's handle: half a torus of tube radius rt, as capsules along the arc.
    fn add_handle(&mut self, r_top: f64, h: f64, t: f64) {
        let o = self;
        // A handle: half a torus of tube radius rt, as capsules along the arc.
        let rh = 0.32 * h;
        let rt = (0.075 * h).max(t);
        let centre = Vector3::new(r_top, 0.0, 0.52 * h);
        let n = 8;
        let point = |i: usize| {
            let a = -PI / 2.0 + PI * i as f64 / n as f64;
            centre + Vector3::new(rh * a.cos(), 0.0, rh * a.sin())
        };
        for i in 0..n {
            o.capsules.push(Capsule {
                a: point(i),
                b: point(i + 1),
                r: rt,
            });
        }
        // Half a torus, less the part buried in the wall (about one tube radius
        // at each end).
        let handle = PI * rt * rt * (PI * rh - 2.0 * rt).max(0.0);
        o.material_volume_m3 += handle;
        o.outer_volume_m3 += handle;
        o.bound_r = r_top + rh + rt;
    }

    /// A bottle: body, shoulder and neck with a wall, and a solid cap.
    fn add_bottle(&mut self, size_m: &[f64], wall_m: f64) {
        let o = self;
        let (r, h) = (size_m[0] / 2.0, size_m[1]);
        let rn = 0.36 * r;
        let rc = 1.18 * rn;
        let t = wall_m.clamp(0.0002, 0.3 * rn);
        // Outer profile: body, shoulder, neck; then a solid cap.
        let profile = [(0.0, r), (0.62 * h, r), (0.80 * h, rn), (0.93 * h, rn)];
        let mut outer = 0.0;
        let mut inner = 0.0;
        for w in profile.windows(2) {
            let ((z0, r0), (z1, r1)) = (w[0], w[1]);
            o.frustums.push(Frustum {
                z0,
                z1,
                r0,
                r1,
                part: Part::Body,
            });
            outer += frustum_volume(z1 - z0, r0, r1);
            let z0i = if z0 == 0.0 { t } else { z0 };
            if z1 > z0i {
                inner += frustum_volume(z1 - z0i, (r0 - t).max(0.0), (r1 - t).max(0.0));
            }
        }
        let (zc0, zc1) = (0.93 * h, h);
        o.frustums.push(Frustum {
            z0: zc0,
            z1: zc1,
            r0: rc,
            r1: rc,
            part: Part::Cap,
        });
        o.annuli.push(Annulus {
            z: zc1,
            r_in: 0.0,
            r_out: rc,
            part: Part::Cap,
        });
        o.annuli.push(Annulus {
            z: zc0,
            r_in: rn,
            r_out: rc,
            part: Part::Cap,
        });
        let cap = PI * rc * rc * (zc1 - zc0);
        // The cap is plastic like the body; its volume counts as material.
        o.outer_volume_m3 = outer + cap;
        o.material_volume_m3 = outer - inner + cap;
        o.height_m = h;
        o.bound_r = r;
    }

    /// Makes a solid box, cylinder or sphere a closed thin-walled shell of thickness `t` (a
    /// ping-pong ball, an empty carton): only the material volume changes.
    pub fn make_shell(&mut self, t: f64) {
        let s = &self.size_m;
        let inner = match self.kind {
            ShapeKind::Box => {
                (s[0] - 2.0 * t).max(0.0) * (s[1] - 2.0 * t).max(0.0) * (s[2] - 2.0 * t).max(0.0)
            }
            ShapeKind::Sphere => 4.0 / 3.0 * PI * (s[0] / 2.0 - t).max(0.0).powi(3),
            ShapeKind::Cylinder => {
                PI * (s[0] / 2.0 - t).max(0.0).powi(2) * (s[1] - 2.0 * t).max(0.0)
            }
            // Mugs, glasses and bottles are hollow already.
            _ => return,
        };
        self.material_volume_m3 = self.outer_volume_m3 - inner;
    }

    /// Nearest intersection with t in (t_min, t_max), in the object's frame.
    pub fn intersect(
        &self,
        o: &Vector3<f64>,
        d: &Vector3<f64>,
        t_min: f64,
        t_max: f64,
    ) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        let mut consider = |h: Option<Hit>| {
            if let Some(h) = h {
                if h.t > t_min && h.t < t_max && best.as_ref().is_none_or(|b| h.t < b.t) {
                    best = Some(h);
                }
            }
        };
        if let Some(half) = self.box_half {
            consider(ray_box(o, d, &half));
        }
        if let Some(r) = self.sphere_r {
            consider(ray_sphere(o, d, &Vector3::new(0.0, 0.0, r), r, t_min));
        }
        for f in &self.frustums {
            consider(ray_frustum(o, d, f, t_min));
        }
        for a in &self.annuli {
            consider(ray_annulus(o, d, a));
        }
        for c in &self.capsules {
            consider(ray_capsule(o, d, c, t_min));
        }
        let mut h = best?;
        if h.normal.dot(d) > 0.0 {
            h.normal = -h.normal;
        }
        Some(h)
    }
}

fn ray_box(o: &Vector3<f64>, d: &Vector3<f64>, half: &Vector3<f64>) -> Option<Hit> {
    // Box from z = 0 to 2·half.z, centred in x and y.
    let lo = Vector3::new(-half.x, -half.y, 0.0);
    let hi = Vector3::new(half.x, half.y, 2.0 * half.z);
    let mut t0 = f64::NEG_INFINITY;
    let mut t1 = f64::INFINITY;
    let mut axis = 0;
    for i in 0..3 {
        if d[i].abs() < 1e-12 {
            if o[i] < lo[i] || o[i] > hi[i] {
                return None;
            }
            continue;
        }
        let (mut a, mut b) = ((lo[i] - o[i]) / d[i], (hi[i] - o[i]) / d[i]);
        if a > b {
            std::mem::swap(&mut a, &mut b);
        }
        if a > t0 {
            t0 = a;
            axis = i;
        }
        t1 = t1.min(b);
    }
    if t0 > t1 || t1 <= 0.0 {
        return None;
    }
    let mut n = Vector3::zeros();
    n[axis] = 1.0;
    Some(Hit {
        t: t0,
        normal: n,
        part: if axis == 2 { Part::Cap } else { Part::Body },
    })
}

fn ray_sphere(
    o: &Vector3<f64>,
    d: &Vector3<f64>,
    c: &Vector3<f64>,
    r: f64,
    t_min: f64,
) -> Option<Hit> {
    let oc = o - c;
    let b = oc.dot(d);
    let cc = oc.dot(&oc) - r * r;
    let disc = b * b - cc;
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    let t = if -b - s > t_min { -b - s } else { -b + s };
    let p = o + d * t;
    Some(Hit {
        t,
        normal: (p - c) / r,
        part: Part::Body,
    })
}

fn ray_frustum(o: &Vector3<f64>, d: &Vector3<f64>, f: &Frustum, t_min: f64) -> Option<Hit> {
    let k = (f.r1 - f.r0) / (f.z1 - f.z0);
    let a0 = f.r0 - k * f.z0; // r(z) = a0 + k z
    let rz = a0 + k * o.z;
    let a = d.x * d.x + d.y * d.y - k * k * d.z * d.z;
    let b = 2.0 * (o.x * d.x + o.y * d.y - k * d.z * rz);
    let c = o.x * o.x + o.y * o.y - rz * rz;
    if a.abs() < 1e-12 {
        return None;
    }
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    let (mut ta, mut tb) = ((-b - s) / (2.0 * a), (-b + s) / (2.0 * a));
    if ta > tb {
        std::mem::swap(&mut ta, &mut tb);
    }
    for t in [ta, tb] {
        if t <= t_min {
            continue;
        }
        let p = o + d * t;
        if p.z < f.z0 || p.z > f.z1 {
            continue;
        }
        let r = a0 + k * p.z;
        if r <= 0.0 {
            continue;
        }
        let rho = (p.x * p.x + p.y * p.y).sqrt().max(1e-12);
        let n = Vector3::new(p.x / rho, p.y / rho, -k).normalize();
        return Some(Hit {
            t,
            normal: n,
            part: f.part,
        });
    }
    None
}

fn ray_annulus(o: &Vector3<f64>, d: &Vector3<f64>, a: &Annulus) -> Option<Hit> {
    if d.z.abs() < 1e-12 {
        return None;
    }
    let t = (a.z - o.z) / d.z;
    let p = o + d * t;
    let r2 = p.x * p.x + p.y * p.y;
    if r2 < a.r_in * a.r_in || r2 > a.r_out * a.r_out {
        return None;
    }
    Some(Hit {
        t,
        normal: Vector3::z(),
        part: a.part,
    })
}

fn ray_capsule(o: &Vector3<f64>, d: &Vector3<f64>, c: &Capsule, t_min: f64) -> Option<Hit> {
    let ba = c.b - c.a;
    let oa = o - c.a;
    let baba = ba.dot(&ba);
    let bard = ba.dot(d);
    let baoa = ba.dot(&oa);
    let rdoa = d.dot(&oa);
    let oaoa = oa.dot(&oa);
    let qa = baba - bard * bard;
    let qb = baba * rdoa - baoa * bard;
    let qc = baba * oaoa - baoa * baoa - c.r * c.r * baba;
    let h = qb * qb - qa * qc;
    if h < 0.0 || qa.abs() < 1e-15 {
        return None;
    }
    let t = (-qb - h.sqrt()) / qa;
    let y = baoa + t * bard;
    let hit_at = |t: f64| {
        let p = o + d * t;
        let s = ((p - c.a).dot(&ba) / baba).clamp(0.0, 1.0);
        let n = (p - (c.a + ba * s)) / c.r;
        Hit {
            t,
            normal: n,
            part: Part::Handle,
        }
    };
    if y > 0.0 && y < baba && t > t_min {
        return Some(hit_at(t));
    }
    let oc = if y <= 0.0 { oa } else { o - c.b };
    let b = d.dot(&oc);
    let cc = oc.dot(&oc) - c.r * c.r;
    let h = b * b - cc;
    if h > 0.0 {
        let t = -b - h.sqrt();
        if t > t_min {
            return Some(hit_at(t));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn down(x: f64, y: f64) -> (Vector3<f64>, Vector3<f64>) {
        (Vector3::new(x, y, 1.0), Vector3::new(0.0, 0.0, -1.0))
    }

    #[test]
    fn volumes_are_exact_for_solids() {
        let b = Object::new(ShapeKind::Box, &[0.1, 0.06, 0.05], 0.0).unwrap();
        assert!((b.material_volume_m3 - 0.0003).abs() < 1e-12);
        let c = Object::new(ShapeKind::Cylinder, &[0.07, 0.1], 0.0).unwrap();
        assert!((c.material_volume_m3 - PI * 0.035 * 0.035 * 0.1).abs() < 1e-12);
        let s = Object::new(ShapeKind::Sphere, &[0.06], 0.0).unwrap();
        assert!((s.material_volume_m3 - 4.0 / 3.0 * PI * 0.03f64.powi(3)).abs() < 1e-12);
    }

    #[test]
    fn mug_shell_is_a_fraction_of_its_envelope() {
        let m = Object::new(ShapeKind::Mug, &[0.082, 0.095], 0.005).unwrap();
        let ratio = m.material_volume_m3 / m.outer_volume_m3;
        assert!((0.2..0.45).contains(&ratio), "{ratio}");
    }

    #[test]
    fn rays_from_above_hit_tops_and_floors() {
        let c = Object::new(ShapeKind::Cylinder, &[0.07, 0.1], 0.0).unwrap();
        let (o, d) = down(0.0, 0.0);
        let h = c.intersect(&o, &d, 0.0, 10.0).unwrap();
        assert!((h.t - 0.9).abs() < 1e-9);
        assert_eq!(h.normal, Vector3::z());
        // Into a glass: the inner floor, not the table.
        let g = Object::new(ShapeKind::Glass, &[0.07, 0.1], 0.003).unwrap();
        let h = g.intersect(&o, &d, 0.0, 10.0).unwrap();
        assert_eq!(h.part, Part::Inside);
        assert!(h.t > 0.98 && h.t < 1.0);
        // Beside the cylinder: nothing.
        let (o, d) = down(0.05, 0.0);
        assert!(c.intersect(&o, &d, 0.0, 10.0).is_none());
    }

    #[test]
    fn side_ray_hits_box_and_sphere_at_their_extent() {
        let o = Vector3::new(-1.0, 0.0, 0.02);
        let d = Vector3::new(1.0, 0.0, 0.0);
        let b = Object::new(ShapeKind::Box, &[0.1, 0.06, 0.05], 0.0).unwrap();
        assert!((b.intersect(&o, &d, 0.0, 10.0).unwrap().t - 0.95).abs() < 1e-9);
        let s = Object::new(ShapeKind::Sphere, &[0.06], 0.0).unwrap();
        let o = Vector3::new(-1.0, 0.0, 0.03);
        assert!((s.intersect(&o, &d, 0.0, 10.0).unwrap().t - 0.97).abs() < 1e-9);
    }

    #[test]
    fn mug_handle_is_hit_from_the_side() {
        let m = Object::new(ShapeKind::Mug, &[0.082, 0.095], 0.005).unwrap();
        // Looking along -y at the handle's outermost point.
        let x = 0.041 + 0.32 * 0.095;
        let o = Vector3::new(x, 1.0, 0.52 * 0.095);
        let h = m
            .intersect(&o, &Vector3::new(0.0, -1.0, 0.0), 0.0, 10.0)
            .unwrap();
        assert_eq!(h.part, Part::Handle);
    }

    #[test]
    fn sizes_are_validated() {
        assert!(Object::new(ShapeKind::Box, &[0.1, 0.1], 0.0).is_err());
        assert!(Object::new(ShapeKind::Sphere, &[3.0], 0.0).is_err());
    }
}
