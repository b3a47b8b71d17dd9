//! A CPU ray caster for synthetic captures: one object on a wooden table, a floor beyond it,
//! one directional light with shadows. Color and depth are cast separately at their own
//! resolutions through the same camera pose, so they share an optical centre (as Record3D's
//! RGB and LiDAR depth do). Deterministic: every pixel's noise comes from a hash of
//! (seed, frame, pixel).

use image::RgbImage;
use nalgebra::{Isometry3, Rotation3, Vector3};

use super::materials::{Look, Material};
use super::shapes::{Hit, Object, Part, ShapeKind};
use crate::geometry::DepthMap;
use crate::geometry::{Intrinsics, Rng};

/// Half extents of the table top (metres); the floor lies 0.75 m below it.
const TABLE_HALF: (f64, f64) = (0.7, 0.45);
const FLOOR_Z: f64 = -0.75;
const MAX_RANGE_M: f64 = 5.0;

pub struct Scene {
    pub object: Object,
    pub material: Material,
    /// Rotation of the object about the vertical axis.
    pub yaw: f64,
    light: Vector3<f64>,
    world_from_object: Rotation3<f64>,
    object_from_world: Rotation3<f64>,
    bound_centre: Vector3<f64>,
    bound_r2: f64,
}

enum Surface {
    Object(Hit),
    Table,
    Floor,
    Sky,
}

impl Scene {
    pub fn new(object: Object, material: Material, yaw: f64) -> Self {
        let world_from_object = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
        let h = object.height_m;
        let bound_r2 = object.bound_r * object.bound_r + 0.25 * h * h;
        Self {
            light: Vector3::new(-0.35, -0.45, 1.0).normalize(),
            world_from_object,
            object_from_world: world_from_object.inverse(),
            bound_centre: Vector3::new(0.0, 0.0, 0.5 * h),
            bound_r2: bound_r2 * 1.0001,
            object,
            material,
            yaw,
        }
    }

    fn transparent(&self) -> bool {
        self.material.look == Look::Transparent
    }

    fn hits_bound(&self, o: &Vector3<f64>, d: &Vector3<f64>) -> bool {
        let oc = o - self.bound_centre;
        let b = oc.dot(d);
        let c = oc.dot(&oc) - self.bound_r2;
        b * b - c >= 0.0 && (c <= 0.0 || b < 0.0)
    }

    /// Object hit in world coordinates (normal rotated back), if any.
    fn object_hit(&self, o: &Vector3<f64>, d: &Vector3<f64>, t_max: f64) -> Option<Hit> {
        if !self.hits_bound(o, d) {
            return None;
        }
        let oo = self.object_from_world * o;
        let od = self.object_from_world * d;
        let mut h = self.object.intersect(&oo, &od, 1e-6, t_max)?;
        h.normal = self.world_from_object * h.normal;
        Some(h)
    }

    fn table_t(o: &Vector3<f64>, d: &Vector3<f64>) -> Option<f64> {
        if d.z >= -1e-9 {
            return None;
        }
        let t = -o.z / d.z;
        let p = o + d * t;
        (p.x.abs() <= TABLE_HALF.0 && p.y.abs() <= TABLE_HALF.1 && t > 0.0).then_some(t)
    }

    /// What a ray sees first; `see_object` false ignores the object (LiDAR through glass).
    fn trace(&self, o: &Vector3<f64>, d: &Vector3<f64>, see_object: bool) -> (f64, Surface) {
        let table = Self::table_t(o, d);
        let floor = (d.z < -1e-9)
            .then(|| (FLOOR_Z - o.z) / d.z)
            .filter(|t| *t > 0.0);
        let background = match (table, floor) {
            (Some(t), _) => (t, Surface::Table),
            (None, Some(t)) => (t, Surface::Floor),
            _ => (f64::INFINITY, Surface::Sky),
        };
        if see_object {
            if let Some(h) = self.object_hit(o, d, background.0) {
                return (h.t, Surface::Object(h));
            }
        }
        background
    }

    fn in_shadow(&self, p: &Vector3<f64>) -> Option<bool> {
        // Some(transparent) when the light is blocked.
        self.object_hit(p, &self.light, 10.0)
            .map(|_| self.transparent())
    }

    fn table_color(p: &Vector3<f64>) -> Vector3<f64> {
        // Wood: planks along x with grain rings and fine streaks.
        let plank = (p.y / 0.11).floor();
        let shade = 0.9 + 0.1 * ((plank * 12.9898).sin() * 43_758.547).fract().abs();
        let grain = (p.x * 38.0 + 6.0 * (p.y * 17.0 + plank).sin() + plank * 3.1).sin();
        let streak = (p.x * 210.0 + 20.0 * p.y).sin() * 0.03;
        let g = 0.86 + 0.1 * grain + streak;
        let seam = if (p.y / 0.11).fract().abs() < 0.012 {
            0.7
        } else {
            1.0
        };
        Vector3::new(0.62, 0.44, 0.28) * (g * shade * seam)
    }

    fn floor_color(p: &Vector3<f64>) -> Vector3<f64> {
        let check = ((p.x * 3.0).floor() + (p.y * 3.0).floor()) as i64 % 2 == 0;
        if check {
            Vector3::new(0.42, 0.43, 0.45)
        } else {
            Vector3::new(0.36, 0.37, 0.40)
        }
    }

    /// Base color of the object at a world point.
    fn object_color(&self, p_world: &Vector3<f64>, part: Part) -> Vector3<f64> {
        let m = &self.material;
        let base = Vector3::new(m.rgb[0], m.rgb[1], m.rgb[2]);
        let p = self.object_from_world * p_world;
        let h = self.object.height_m;
        let zf = p.z / h;
        let band = |lo: f64, hi: f64| zf >= lo && zf <= hi;
        match (self.object.kind, part) {
            (_, Part::Inside) => base * 0.7,
            (ShapeKind::Mug, Part::Body) if band(0.55, 0.68) => Vector3::new(0.15, 0.32, 0.70),
            (ShapeKind::Bottle, Part::Body) if band(0.2, 0.5) => Vector3::new(0.16, 0.55, 0.35),
            (ShapeKind::Bottle, Part::Cap) => Vector3::new(0.10, 0.30, 0.75),
            (ShapeKind::Cylinder, Part::Body) if m.name == "canned_food" && band(0.1, 0.9) => {
                Vector3::new(0.80, 0.18, 0.15)
            }
            (ShapeKind::Box, _) if m.name == "packaged_food" => {
                // A printed carton: a stripe and a panel.
                if band(0.4, 0.6) {
                    Vector3::new(0.85, 0.15, 0.12)
                } else {
                    base
                }
            }
            (ShapeKind::Box, Part::Cap) if m.name == "cardboard" && p.x.abs() < 0.012 => {
                Vector3::new(0.82, 0.76, 0.60)
            }
            (ShapeKind::Box | ShapeKind::Cylinder, _)
                if matches!(m.name, "pine" | "oak" | "beech") =>
            {
                let grain = (p.x * 70.0 + 5.0 * (p.z * 40.0).sin()).sin();
                base * (0.9 + 0.1 * grain)
            }
            _ => base,
        }
    }

    fn shade(
        &self,
        n: &Vector3<f64>,
        d: &Vector3<f64>,
        base: Vector3<f64>,
        look: Look,
    ) -> Vector3<f64> {
        let l = self.light;
        let diffuse = n.dot(&l).max(0.0);
        let half = (l - d).normalize();
        let (ks, shininess, ambient) = match look {
            Look::Matte => (0.05, 8.0, 0.38),
            Look::Glossy => (0.35, 60.0, 0.35),
            Look::Metal => (0.6, 25.0, 0.45),
            Look::Transparent => (0.8, 120.0, 0.35),
        };
        let spec = ks * n.dot(&half).max(0.0).powf(shininess);
        base * (ambient + (1.0 - ambient) * diffuse) + Vector3::repeat(spec)
    }

    fn background_color(
        &self,
        o: &Vector3<f64>,
        d: &Vector3<f64>,
        t: f64,
        s: &Surface,
    ) -> Vector3<f64> {
        match s {
            Surface::Table => {
                let p = o + d * t;
                let base = Self::table_color(&p);
                let lit = match self.in_shadow(&(p + Vector3::z() * 1e-5)) {
                    None => 1.0,
                    Some(true) => 0.85,
                    Some(false) => 0.55,
                };
                self.shade(&Vector3::z(), d, base, Look::Matte) * lit
            }
            Surface::Floor => {
                let p = o + d * t;
                Self::floor_color(&p) * 0.8
            }
            _ => Vector3::new(0.78, 0.80, 0.83),
        }
    }

    /// Color seen along a world ray.
    fn color(&self, o: &Vector3<f64>, d: &Vector3<f64>) -> Vector3<f64> {
        let (t, s) = self.trace(o, d, true);
        match s {
            Surface::Object(h) => {
                let p = o + d * t;
                let base = self.object_color(&p, h.part);
                if self.transparent() {
                    // What lies behind, bent a little by refraction, tinted, plus a Fresnel
                    // reflection that brightens the grazing edges.
                    let cos = h.normal.dot(d).abs();
                    let bent = (d - h.normal * (0.12 * (1.0 - cos))).normalize();
                    let (tb, sb) = self.trace(&p, &bent, false);
                    let behind = self.background_color(&p, &bent, tb, &sb);
                    let fresnel = 0.05 + 0.95 * (1.0 - cos).powi(5);
                    let tint = base.component_mul(&behind) * (0.9 - 0.35 * (1.0 - cos).powi(2));
                    let spec = self.shade(&h.normal, d, Vector3::zeros(), Look::Transparent);
                    tint * (1.0 - fresnel) + Vector3::repeat(0.95 * fresnel) + spec
                } else {
                    let look = if h.part == Part::Inside {
                        Look::Matte
                    } else {
                        self.material.look
                    };
                    self.shade(&h.normal, d, base, look)
                }
            }
            other => self.background_color(o, d, t, &other),
        }
    }

    /// Camera-frame depth along z of what LiDAR sees (through transparent objects), or 0.
    fn depth(&self, o: &Vector3<f64>, d: &Vector3<f64>, forward: &Vector3<f64>) -> f64 {
        let (t, s) = self.trace(o, d, !self.transparent());
        if matches!(s, Surface::Sky) || !t.is_finite() {
            return 0.0;
        }
        let z = t * d.dot(forward);
        if z > MAX_RANGE_M {
            0.0
        } else {
            z
        }
    }
}

/// Camera rays: world origin and direction of pixel (u, v).
fn ray(cam: &Isometry3<f64>, k: &Intrinsics, u: f64, v: f64) -> (Vector3<f64>, Vector3<f64>) {
    let dir_cam = Vector3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0).normalize();
    (cam.translation.vector, cam.rotation * dir_cam)
}

/// Runs `f(row, out_row)` over rows on all cores.
fn par_rows<T: Send>(rows: &mut [T], row_len: usize, f: impl Fn(usize, &mut [T]) + Sync) {
    let threads = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let height = rows.len() / row_len.max(1);
    let per = height.div_ceil(threads).max(1);
    std::thread::scope(|s| {
        for (i, block) in rows.chunks_mut(per * row_len).enumerate() {
            let f = &f;
            s.spawn(move || {
                for (j, row) in block.chunks_mut(row_len).enumerate() {
                    f(i * per + j, row);
                }
            });
        }
    });
}

fn pixel_seed(seed: u64, frame: usize, row: usize) -> u64 {
    seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (frame as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (row as u64).wrapping_mul(0x1656_67B1_9E37_79F9)
}

/// Renders the color image; `shake_px` > 0 adds horizontal motion blur.
pub fn render_color(
    scene: &Scene,
    cam: &Isometry3<f64>,
    k: &Intrinsics,
    seed: u64,
    frame: usize,
    shake_px: usize,
) -> RgbImage {
    let (w, h) = (k.width as usize, k.height as usize);
    let mut buf = vec![0u8; w * h * 3];
    par_rows(&mut buf, w * 3, |v, row| {
        let mut rng = Rng::new(pixel_seed(seed, frame, v));
        for u in 0..w {
            let (o, d) = ray(cam, k, u as f64, v as f64);
            let mut c = scene.color(&o, &d);
            // Vignetting and sensor noise.
            let (nx, ny) = (u as f64 / w as f64 - 0.5, v as f64 / h as f64 - 0.5);
            c *= 1.0 - 0.25 * (nx * nx + ny * ny);
            for ch in 0..3 {
                let val = c[ch] * 255.0 + 1.8 * rng.normal();
                row[u * 3 + ch] = val.round().clamp(0.0, 255.0) as u8;
            }
        }
    });
    let mut img = RgbImage::from_raw(w as u32, h as u32, buf).unwrap_or_default();
    if shake_px > 0 {
        img = box_blur_x(&img, shake_px);
    }
    img
}

fn box_blur_x(img: &RgbImage, radius: usize) -> RgbImage {
    let (w, h) = img.dimensions();
    let mut out = RgbImage::new(w, h);
    for y in 0..h {
        for x in 0..w {
            let mut acc = [0u32; 3];
            let mut n = 0;
            let x0 = x.saturating_sub(radius as u32);
            let x1 = (x + radius as u32).min(w - 1);
            for xx in x0..=x1 {
                let p = img.get_pixel(xx, y).0;
                for c in 0..3 {
                    acc[c] += p[c] as u32;
                }
                n += 1;
            }
            out.put_pixel(x, y, image::Rgb(acc.map(|a| (a / n) as u8)));
        }
    }
    out
}

/// Renders LiDAR-like depth in metres: noise growing with range, holes at depth edges and a
/// few random dropouts; transparent objects are not seen.
pub fn render_depth(
    scene: &Scene,
    cam: &Isometry3<f64>,
    k: &Intrinsics,
    seed: u64,
    frame: usize,
) -> DepthMap {
    let (w, h) = (k.width as usize, k.height as usize);
    let forward = cam.rotation * Vector3::z();
    let mut clean = vec![0f32; w * h];
    par_rows(&mut clean, w, |v, row| {
        for (u, out) in row.iter_mut().enumerate() {
            let (o, d) = ray(cam, k, u as f64, v as f64);
            *out = scene.depth(&o, &d, &forward) as f32;
        }
    });
    let mut rng = Rng::new(pixel_seed(seed, frame, usize::MAX));
    let mut depth = DepthMap::new(w as u32, h as u32);
    for v in 0..h {
        for u in 0..w {
            let z = clean[v * w + u];
            if z <= 0.0 {
                continue;
            }
            let mut edge = false;
            for (du, dv) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
                let (x, y) = (u as i64 + du, v as i64 + dv);
                if x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h {
                    let n = clean[y as usize * w + x as usize];
                    if (n - z).abs() > 0.02 {
                        edge = true;
                    }
                }
            }
            let r = rng.f64();
            if (edge && r < 0.5) || r > 0.996 {
                continue;
            }
            let sigma = 0.0008 + 0.002 * z as f64;
            let noisy = z as f64 + sigma * rng.normal();
            depth.data[v * w + u] = noisy.max(0.0) as f32;
        }
    }
    depth
}
