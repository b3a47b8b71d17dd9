//! A CPU ray caster for synthetic captures: one object on a wooden table, a floor beyond it,
//! one directional light with shadows. Color and depth are cast separately at their own
//! resolutions through the same camera pose, so they share an optical centre (as Record3D's
//! RGB and LiDAR depth do). Deterministic: every pixel's noise comes from a hash of
//! (seed, frame, pixel).

use image::RgbImage;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use super::materials::{Look, Material};
use super::shapes::{Hit, Object, Part, ShapeKind};
use crate::geometry::DepthMap;
use crate::geometry::{Intrinsics, Rng};

/// Half extents of the table top (metres); the floor lies 0.75 m below it.
const TABLE_HALF: (f64, f64) = (0.7, 0.45);
const FLOOR_Z: f64 = -0.75;
const MAX_RANGE_M: f64 = 5.0;

/// One object placed in the scene.
#[derive(Debug, Clone)]
pub struct Item {
    pub object: Object,
    pub material: Material,
    /// Where the object's own frame (standing on z = 0) is in the world.
    pub world_from_object: Isometry3<f64>,
    /// A second colour on the part of the object below a share of its height (in its own
    /// frame): a two-coloured object such as a tool with a dark grip.
    pub second: Option<SecondColour>,
    object_from_world: Isometry3<f64>,
    bound_centre: Vector3<f64>,
    bound_r2: f64,
}

/// The second colour of a two-coloured object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SecondColour {
    pub rgb: [f64; 3],
    /// The part below this share of the object's height (its own z) has the second colour.
    pub below: f64,
}

impl Item {
    pub fn new(object: Object, material: Material, world_from_object: Isometry3<f64>) -> Self {
        let h = object.height_m;
        let r2 = object.bound_r * object.bound_r + 0.25 * h * h;
        Self {
            bound_centre: (world_from_object * Point3::new(0.0, 0.0, 0.5 * h)).coords,
            bound_r2: r2 * 1.0001,
            object_from_world: world_from_object.inverse(),
            world_from_object,
            object,
            material,
            second: None,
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

    /// Hit in world coordinates (normal rotated back), if any.
    fn hit(&self, o: &Vector3<f64>, d: &Vector3<f64>, t_max: f64) -> Option<Hit> {
        if !self.hits_bound(o, d) {
            return None;
        }
        let oo = (self.object_from_world * Point3::from(*o)).coords;
        let od = self.object_from_world.rotation * d;
        let mut h = self.object.intersect(&oo, &od, 1e-6, t_max)?;
        h.normal = self.world_from_object.rotation * h.normal;
        Some(h)
    }

    /// Base color of the object at a world point.
    fn color_at(&self, p_world: &Vector3<f64>, part: Part) -> Vector3<f64> {
        let m = &self.material;
        let base = Vector3::new(m.rgb[0], m.rgb[1], m.rgb[2]);
        let p = (self.object_from_world * Point3::from(*p_world)).coords;
        let h = self.object.height_m;
        let zf = p.z / h;
        if let Some(s) = self.second {
            if zf < s.below && part != Part::Inside {
                return Vector3::new(s.rgb[0], s.rgb[1], s.rgb[2]);
            }
        }
        let band = |lo: f64, hi: f64| zf >= lo && zf <= hi;
        match (self.object.kind, part) {
            (_, Part::Inside) => base * 0.7,
            (ShapeKind::Mug, Part::Body) if band(0.55, 0.68) => Vector3::new(0.15, 0.32, 0.70),
            (ShapeKind::Bottle, Part::Body) if band(0.2, 0.5) => Vector3::new(0.16, 0.55, 0.35),
            (ShapeKind::Bottle, Part::Cap) => Vector3::new(0.10, 0.30, 0.75),
            (ShapeKind::Cylinder, Part::Body) if m.name == "canned_food" && band(0.1, 0.9) => {
                if m.rgb == super::materials::material("canned_food").map_or([0.0; 3], |c| c.rgb) {
                    Vector3::new(0.80, 0.18, 0.15)
                } else {
                    base * 1.15
                }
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
}

/// How the depth sensor is modelled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DepthModel {
    /// A phone's LiDAR: noise growing with range, holes at depth edges, a few dropouts.
    Lidar,
    /// An active stereo camera (RealSense-like): the same noise, edges smoothed into ramps
    /// by its spatial filter, and no depth on dark, infrared-absorbing surfaces.
    Stereo,
}

pub struct Scene {
    pub items: Vec<Item>,
    pub depth_model: DepthModel,
    light: Vector3<f64>,
}

enum Surface {
    Object(usize, Hit),
    Table,
    Floor,
    Sky,
}

impl Scene {
    /// One object standing at the origin, turned by `yaw` about the vertical.
    pub fn new(object: Object, material: Material, yaw: f64) -> Self {
        let pose = Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        );
        Self::of(vec![Item::new(object, material, pose)], DepthModel::Lidar)
    }

    pub fn of(items: Vec<Item>, depth_model: DepthModel) -> Self {
        Self {
            items,
            depth_model,
            light: Vector3::new(-0.35, -0.45, 1.0).normalize(),
        }
    }

    /// The nearest object hit before `t_max`; `transparent` false skips clear objects.
    fn object_hit(
        &self,
        o: &Vector3<f64>,
        d: &Vector3<f64>,
        t_max: f64,
        transparent: bool,
    ) -> Option<(usize, Hit)> {
        let mut best: Option<(usize, Hit)> = None;
        for (i, item) in self.items.iter().enumerate() {
            if !transparent && item.transparent() {
                continue;
            }
            let limit = best.as_ref().map_or(t_max, |b| b.1.t);
            if let Some(h) = item.hit(o, d, limit) {
                best = Some((i, h));
            }
        }
        best
    }

    fn table_t(o: &Vector3<f64>, d: &Vector3<f64>) -> Option<f64> {
        if d.z >= -1e-9 {
            return None;
        }
        let t = -o.z / d.z;
        let p = o + d * t;
        (p.x.abs() <= TABLE_HALF.0 && p.y.abs() <= TABLE_HALF.1 && t > 0.0).then_some(t)
    }

    /// What a ray sees first; `transparent` false looks through clear objects (LiDAR
    /// through glass).
    fn trace(&self, o: &Vector3<f64>, d: &Vector3<f64>, transparent: bool) -> (f64, Surface) {
        let table = Self::table_t(o, d);
        let floor = (d.z < -1e-9)
            .then(|| (FLOOR_Z - o.z) / d.z)
            .filter(|t| *t > 0.0);
        let background = match (table, floor) {
            (Some(t), _) => (t, Surface::Table),
            (None, Some(t)) => (t, Surface::Floor),
            _ => (f64::INFINITY, Surface::Sky),
        };
        if let Some((i, h)) = self.object_hit(o, d, background.0, transparent) {
            return (h.t, Surface::Object(i, h));
        }
        background
    }

    fn in_shadow(&self, p: &Vector3<f64>) -> Option<bool> {
        // Some(transparent) when the light is blocked.
        self.object_hit(p, &self.light, 10.0, true)
            .map(|(i, _)| self.items[i].transparent())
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
            Surface::Object(i, h) => {
                let item = &self.items[i];
                let p = o + d * t;
                let base = item.color_at(&p, h.part);
                if item.transparent() {
                    // What lies behind, bent a little by refraction, tinted, plus a Fresnel
                    // reflection that brightens the grazing edges.
                    let cos = h.normal.dot(d).abs();
                    let bent = (d - h.normal * (0.12 * (1.0 - cos))).normalize();
                    let (tb, sb) = self.trace(&p, &bent, false);
                    let behind = match sb {
                        Surface::Object(j, hb) => {
                            let q = p + bent * tb;
                            let b = self.items[j].color_at(&q, hb.part);
                            self.shade(&hb.normal, &bent, b, self.items[j].material.look)
                        }
                        other => self.background_color(&p, &bent, tb, &other),
                    };
                    let fresnel = 0.05 + 0.95 * (1.0 - cos).powi(5);
                    let tint = base.component_mul(&behind) * (0.9 - 0.35 * (1.0 - cos).powi(2));
                    let spec = self.shade(&h.normal, d, Vector3::zeros(), Look::Transparent);
                    tint * (1.0 - fresnel) + Vector3::repeat(0.95 * fresnel) + spec
                } else {
                    let look = if h.part == Part::Inside {
                        Look::Matte
                    } else {
                        item.material.look
                    };
                    // Objects shade one another in a scene of several.
                    let shadowed = self.items.len() > 1
                        && self.in_shadow(&(p + h.normal * 1e-4)) == Some(false);
                    let lit = if shadowed { 0.75 } else { 1.0 };
                    self.shade(&h.normal, d, base, look) * lit
                }
            }
            other => self.background_color(o, d, t, &other),
        }
    }

    /// Camera-frame depth along z of what the sensor sees (through transparent objects), or
    /// 0, and whether the surface is dark enough to absorb an active sensor's pattern.
    fn depth(&self, o: &Vector3<f64>, d: &Vector3<f64>, forward: &Vector3<f64>) -> (f64, bool) {
        let (t, s) = self.trace(o, d, false);
        if matches!(s, Surface::Sky) || !t.is_finite() {
            return (0.0, false);
        }
        let dark = match &s {
            Surface::Object(i, h) => {
                let c = self.items[*i].color_at(&(o + d * t), h.part);
                (c.x + c.y + c.z) / 3.0 < 0.16
            }
            _ => false,
        };
        let z = t * d.dot(forward);
        if z > MAX_RANGE_M {
            (0.0, false)
        } else {
            (z, dark)
        }
    }

    /// Which item a ray sees first (clear objects included), or None.
    fn item_at(&self, o: &Vector3<f64>, d: &Vector3<f64>) -> Option<usize> {
        match self.trace(o, d, true).1 {
            Surface::Object(i, _) => Some(i),
            _ => None,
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

/// Renders depth in metres as the scene's sensor sees it (see [`DepthModel`]): noise
/// growing with range and holes at depth edges; a stereo sensor also smooths edges into ramps
/// and sees nothing on dark surfaces; transparent objects are not seen.
pub fn render_depth(
    scene: &Scene,
    cam: &Isometry3<f64>,
    k: &Intrinsics,
    seed: u64,
    frame: usize,
) -> DepthMap {
    let (w, h) = (k.width as usize, k.height as usize);
    let forward = cam.rotation * Vector3::z();
    let mut clean = vec![(0f32, false); w * h];
    par_rows(&mut clean, w, |v, row| {
        for (u, out) in row.iter_mut().enumerate() {
            let (o, d) = ray(cam, k, u as f64, v as f64);
            let (z, dark) = scene.depth(&o, &d, &forward);
            *out = (z as f32, dark);
        }
    });
    let stereo = scene.depth_model == DepthModel::Stereo;
    let mut rng = Rng::new(pixel_seed(seed, frame, usize::MAX));
    let mut depth = DepthMap::new(w as u32, h as u32);
    for v in 0..h {
        for u in 0..w {
            let (z, dark) = clean[v * w + u];
            if z <= 0.0 {
                continue;
            }
            let mut edge = false;
            for (du, dv) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
                let (x, y) = (u as i64 + du, v as i64 + dv);
                if x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h {
                    let n = clean[y as usize * w + x as usize].0;
                    if (n - z).abs() > 0.02 {
                        edge = true;
                    }
                }
            }
            let r = rng.f64();
            let edge_holes = if stereo { 0.2 } else { 0.5 };
            if (edge && r < edge_holes) || r > 0.996 || (stereo && dark && r < 0.7) {
                continue;
            }
            let sigma = 0.0008 + 0.002 * z as f64;
            let noisy = z as f64 + sigma * rng.normal();
            depth.data[v * w + u] = noisy.max(0.0) as f32;
        }
    }
    if stereo {
        // The spatial filter: a 3x3 mean of the valid neighbours, twice, which turns depth
        // steps into ramps a few pixels wide ("flying pixels") as active stereo cameras do.
        for _ in 0..2 {
            depth = smooth3(&depth);
        }
    }
    depth
}

/// The mean of each valid pixel's valid 3x3 neighbours.
fn smooth3(depth: &DepthMap) -> DepthMap {
    let (w, h) = (depth.width as usize, depth.height as usize);
    let mut out = DepthMap::new(depth.width, depth.height);
    for v in 0..h {
        for u in 0..w {
            if depth.data[v * w + u] <= 0.0 {
                continue;
            }
            let (mut sum, mut n) = (0.0f32, 0.0f32);
            for y in v.saturating_sub(1)..(v + 2).min(h) {
                for x in u.saturating_sub(1)..(u + 2).min(w) {
                    let z = depth.data[y * w + x];
                    if z > 0.0 {
                        sum += z;
                        n += 1.0;
                    }
                }
            }
            out.data[v * w + u] = sum / n;
        }
    }
    out
}

/// The item each color pixel sees first (its index + 1; 0 for table, floor and sky): the
/// ground-truth instance masks of a scene.
pub fn render_instances(scene: &Scene, cam: &Isometry3<f64>, k: &Intrinsics) -> Vec<u8> {
    let (w, h) = (k.width as usize, k.height as usize);
    let mut ids = vec![0u8; w * h];
    par_rows(&mut ids, w, |v, row| {
        for (u, out) in row.iter_mut().enumerate() {
            let (o, d) = ray(cam, k, u as f64, v as f64);
            *out = scene.item_at(&o, &d).map_or(0, |i| (i + 1).min(255) as u8);
        }
    });
    ids
}
