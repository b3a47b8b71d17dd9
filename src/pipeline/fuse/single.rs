//! One view, without poses: the object's points in the support-plane frame, the primitive
//! that best explains them (see [`super::primitive`]), and the side the camera cannot see.
//!
//! A single view sees the front of an object, but the back is not unconstrained:
//! - **support**: the object rests on the plane, or on what it stands on (a can on a can is
//!   measured from the contact, not from the table: [`rest_height`]);
//! - **free space**: the object cannot occupy space along rays that reach the table or the
//!   background behind or beside it, nor lie outside the prompt box ([`Evidence`]): a fit
//!   that does is refused, and the hidden extent is bounded by where it would;
//! - **what is seen**: no axis of a fit may be thinner than the visible points span;
//! - **the label's shape class**: a round thing (a can, a bottle, a mug, a bowl) is as deep
//!   as it is wide; a box whose top face is visible is as deep as the top's far edge.
//!
//! Where nothing tells the hidden extent, the volume's range (and so the mass interval) runs
//! from what is seen to the free-space bound; the point estimate stays with the fit.

use nalgebra::{Isometry3, Point3, Vector3};

use super::primitive::{choose, fit_all, hint_from_label, thinner_than_seen, Fit, RECTANGULAR};
use super::{FuseError, FuseFrame};
use crate::contracts::stages::{FlatThickness, HiddenExtent, HiddenFrom, RefusedFit, Widened};
use crate::contracts::{FuseMethod, Fused, Primitive, PrimitiveKind};
use crate::geometry::{quantile, Plane, VoxelGrid};

/// Share of a fit's surface samples that may project outside the prompt box (grown by
/// [`BOX_MARGIN`]): more, and it is larger than the box allows.
const OUTSIDE_BOX: f64 = 0.03;
/// The prompt box's margin: its size × this, plus 4 px on each side.
pub const BOX_MARGIN: f64 = 0.08;
/// Added share of surface samples in seen free space that marks the hidden extent's bound.
const FREE_SPACE_STEP: f64 = 0.04;

/// Labels of things that are round about the vertical (as deep as they are wide).
const ROUND: &[&str] = &[
    "can", "tin", "jar", "mug", "cup", "glass", "tumbler", "canister", "shaker", "bottle", "jug",
    "vase", "bowl", "pot", "bucket", "thermos", "flask", "candle",
];

/// Labels of things made round about the vertical (their cross-section a circle, as a can's,
/// a mug's or a glass's is): [`ROUND`] but for bottles, jugs, vases, flasks and bowls, which
/// come oval or tapering.
const CIRCULAR: &[&str] = &[
    "can", "tin", "jar", "mug", "cup", "glass", "tumbler", "canister", "shaker", "candle",
];

fn circular_label(label: Option<&str>) -> bool {
    label.is_some_and(|l| {
        let words = crate::pipeline::words::words(l);
        words.iter().any(|w| CIRCULAR.contains(&w.as_str()))
            && !words.iter().any(|w| RECTANGULAR.contains(&w.as_str()))
            && round_label(Some(l))
    })
}

fn round_label(label: Option<&str>) -> bool {
    label.is_some_and(|l| {
        let words = crate::pipeline::words::words(l);
        words.iter().any(|w| ROUND.contains(&w.as_str()))
            && !words.iter().any(|w| RECTANGULAR.contains(&w.as_str()))
    })
}

/// The plane frame of a view: origin on the plane, two axes on it and the normal, lifted by
/// the height of what the object rests on.
#[derive(Clone, Copy)]
struct PlaneFrame {
    origin: Vector3<f64>,
    u: Vector3<f64>,
    v: Vector3<f64>,
    n: Vector3<f64>,
    base: f64,
}

impl PlaneFrame {
    fn local(&self, p: &Vector3<f64>) -> [f64; 3] {
        let d = p - self.origin;
        [d.dot(&self.u), d.dot(&self.v), d.dot(&self.n) - self.base]
    }

    fn camera(&self, q: [f64; 3]) -> Vector3<f64> {
        self.origin + self.u * q[0] + self.v * q[1] + self.n * (q[2] + self.base)
    }

    /// The centre of `f`'s depth camera, in this frame.
    fn depth_camera(&self, f: &FuseFrame<'_>) -> [f64; 3] {
        self.local(&f.view.color_from_depth.translation.vector)
    }

    /// The direction, in this frame, of `f`'s depth camera ray through depth pixel (x, y).
    fn depth_ray(&self, f: &FuseFrame<'_>, x: f64, y: f64) -> Vector3<f64> {
        let d = f.view.color_from_depth.rotation * f.view.depth_k.back_project(x, y, 1.0);
        Vector3::new(d.dot(&self.u), d.dot(&self.v), d.dot(&self.n))
    }
}

/// What the view says about where the object can be: the depth it measured (free space in
/// front of every measured surface) and the prompt box.
struct Evidence<'a> {
    frame: &'a FuseFrame<'a>,
    plane: PlaneFrame,
    depth_from_color: Isometry3<f64>,
}

impl Evidence<'_> {
    /// Share of `fit`'s surface samples lying in space the camera saw through (in front of
    /// the depth it measured there by more than the noise), of those it can judge.
    fn in_free_space(&self, fit: &Fit, band: Option<(f64, f64)>) -> f64 {
        self.free_space(fit, band).0
    }

    /// Share of the samples in free space, of those judged, and share of the samples that
    /// fall outside the image (where the view says nothing).
    fn free_space(&self, fit: &Fit, band: Option<(f64, f64)>) -> (f64, f64) {
        let view = &self.frame.view;
        let (mut bad, mut judged, mut outside, mut all) = (0usize, 0usize, 0usize, 0usize);
        for q in fit.surface_samples() {
            if band.is_some_and(|(lo, hi)| q[2] < lo || q[2] > hi) {
                continue;
            }
            all += 1;
            let p = self.depth_from_color * Point3::from(self.plane.camera(q));
            let Some((u, v)) = view.depth_k.project(&p.coords) else {
                outside += 1;
                continue;
            };
            let (u, v) = (u.round(), v.round());
            if u < 0.0 || v < 0.0 || u >= view.depth.width as f64 || v >= view.depth.height as f64 {
                outside += 1;
                continue;
            }
            let z = view.depth.get(u as u32, v as u32) as f64;
            if !(z > 0.0 && z.is_finite()) {
                continue;
            }
            judged += 1;
            if z > p.z + 0.01 + 0.02 * p.z {
                bad += 1;
            }
        }
        (
            bad as f64 / judged.max(1) as f64,
            outside as f64 / all.max(1) as f64,
        )
    }

    /// How far the top face reaches along the fit's `axis` from its front side, from the
    /// silhouette: where the camera sees the top, the silhouette's far boundary is the top's
    /// far edge, so the rays of the mask's boundary pixels meet the plane of the top there;
    /// the rays of the rest of the boundary (the sides, the foot) meet it nearer the camera.
    /// The far ones (99th percentile) give the reach; None when too few rays meet the plane.
    fn top_reach(&self, fit: &Fit, axis: usize, camera: [f64; 3]) -> Option<f64> {
        let dir = fit.away_along(axis, camera);
        let across = [-dir[1], dir[0]];
        let dot = |a: [f64; 2], b: [f64; 2]| a[0] * b[0] + a[1] * b[1];
        let front = dot(fit.centre, dir) - 0.5 * fit.extents[axis];
        let (mid, half) = (dot(fit.centre, across), 0.5 * fit.extents[1 - axis]);
        let top =
            Plane::from_normal_point(self.plane.n, self.plane.camera([0.0, 0.0, fit.extents[2]]))?;
        let m = self.frame.mask;
        let inside = |u: i64, v: i64| {
            u >= 0
                && v >= 0
                && u < m.width as i64
                && v < m.height as i64
                && m.get(u as u32, v as u32)
        };
        let mut reach = Vec::new();
        for v in 0..m.height {
            for u in 0..m.width {
                let (x, y) = (u as i64, v as i64);
                if !m.get(u, v)
                    || [(1, 0), (-1, 0), (0, 1), (0, -1)]
                        .iter()
                        .all(|(dx, dy)| inside(x + dx, y + dy))
                {
                    continue;
                }
                let Some(q) = self.frame.view.ray_on_plane(u, v, &top) else {
                    continue;
                };
                let l = self.plane.local(&q);
                // Beside the footprint: a ray grazing the top's plane far from the object.
                if (dot([l[0], l[1]], across) - mid).abs() > half + 0.01 {
                    continue;
                }
                reach.push(dot([l[0], l[1]], dir) - front);
            }
        }
        (reach.len() >= 10).then(|| quantile(&mut reach, 0.99))
    }

    /// Share of `fit`'s surface samples projecting outside the prompt box (grown by its
    /// margin); 0 without a box.
    fn outside_box(&self, fit: &Fit) -> f64 {
        let Some(r) = self.frame.prompt_box else {
            return 0.0;
        };
        let (mw, mh) = (
            BOX_MARGIN * (r[2] - r[0]) + 4.0,
            BOX_MARGIN * (r[3] - r[1]) + 4.0,
        );
        let g = [r[0] - mw, r[1] - mh, r[2] + mw, r[3] + mh];
        let samples = fit.surface_samples();
        let out = samples
            .iter()
            .filter(|q| {
                self.frame
                    .view
                    .color_k
                    .project(&self.plane.camera(**q))
                    .is_none_or(|(x, y)| x < g[0] || x > g[2] || y < g[1] || y > g[3])
            })
            .count();
        out as f64 / samples.len().max(1) as f64
    }
}

/// Whether the point of depth pixel (u, v) is a "flying pixel": a nearer neighbour lies almost
/// along the same ray (within [`JUMP_DEG`]), as where a sensor smooths a depth step into a
/// ramp between a foreground edge and the background behind it (the jump-edge filter of
/// depth cameras' drivers, keeping the foreground edge). Such points smear an object's
/// silhouette backwards.
fn flying(f: &FuseFrame<'_>, u: u32, v: u32, p: &Vector3<f64>) -> bool {
    let ray = p.normalize();
    let cos = JUMP_DEG.to_radians().cos();
    [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)]
        .iter()
        .any(|(du, dv)| {
            let (x, y) = (u as i64 + du, v as i64 + dv);
            if x < 0 || y < 0 || x >= f.mask.width as i64 || y >= f.mask.height as i64 {
                return false;
            }
            f.view.point(x as u32, y as u32).is_some_and(|(q, _)| {
                // A nearer neighbour along the ray: this point lies on the ramp behind a
                // foreground edge (the edge itself, with only farther ones, is kept).
                let d = q - p;
                let n = d.norm();
                n > 0.003 && q.z < p.z && (d.dot(&ray) / n).abs() > cos
            })
        })
}

/// A neighbour this close to the line of sight makes a point a flying pixel.
const JUMP_DEG: f64 = 12.0;

/// Single view: the fitted primitive's extents and volume, its hidden extent bounded by what
/// the camera sees.
pub fn single_view(frames: &[FuseFrame<'_>], label: Option<&str>) -> Result<Fused, FuseError> {
    measure(frames, label, Grid::Voxels)
}

/// Whether a single-view shape carries the voxel grid of its primitive (for the
/// cross-section images and the viewer), or only its size and volume.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Grid {
    Voxels,
    None,
}

/// The single-view shape ([`single_view`]), with the primitive's voxel grid or without it.
pub fn measure(
    frames: &[FuseFrame<'_>],
    label: Option<&str>,
    grid: Grid,
) -> Result<Fused, FuseError> {
    measure_in(frames, label, grid, None)
}

/// The single-view shape of the prompt view, fitted to the points of every posed view that
/// fall inside `hull` (the carved hull of all views, world frame): what the other views see
/// of the object's sides widens what the prompt view's fit must hold.
pub fn within_hull(
    frames: &[FuseFrame<'_>],
    label: Option<&str>,
    hull: &VoxelGrid,
) -> Result<Fused, FuseError> {
    measure_in(frames, label, Grid::Voxels, Some(hull))
}

/// The object's points of one view (camera frame): the mask's inner pixels with depth, its
/// outer ring and flying pixels left out.
fn view_points(f: &FuseFrame<'_>) -> Vec<Vector3<f64>> {
    // The silhouette's outer pixel ring is where sensors mix foreground and background
    // ("flying pixels" that smear the footprint backwards): it is left out.
    let inner = f.mask.erode(1);
    let inner = if inner.count() >= 30 {
        inner
    } else {
        f.mask.clone()
    };
    let mut pts = Vec::new();
    for v in 0..inner.height {
        for u in 0..inner.width {
            if inner.get(u, v) {
                if let Some((p, _)) = f.view.point(u, v) {
                    if !flying(f, u, v, &p) {
                        pts.push(p);
                    }
                }
            }
        }
    }
    pts
}

/// The points of the other posed views that lie inside `hull`, in `f`'s camera frame.
fn other_views_points(
    frames: &[FuseFrame<'_>],
    f: &FuseFrame<'_>,
    hull: &VoxelGrid,
) -> Vec<Vector3<f64>> {
    let Some(camera_from_world) = f.world_from_camera.map(|w| w.inverse()) else {
        return Vec::new();
    };
    frames
        .iter()
        .filter(|g| g.frame != f.frame && !g.through_object)
        .filter_map(|g| Some((g, g.world_from_camera?)))
        .flat_map(|(g, wc)| {
            view_points(g)
                .into_iter()
                .map(move |p| wc * Point3::from(p))
                .filter(|p| hull.holds(&p.coords, 1))
                .map(|p| (camera_from_world * p).coords)
        })
        .collect()
}

fn measure_in(
    frames: &[FuseFrame<'_>],
    label: Option<&str>,
    grid: Grid,
    hull: Option<&VoxelGrid>,
) -> Result<Fused, FuseError> {
    // The frame the user's prompt was drawn on (the first) when there is one: in other
    // frames of an unposed capture the same box may hold something else. Else the frame that
    // sees most of the object.
    let usable = || frames.iter().filter(|f| !f.through_object);
    let f = usable()
        .find(|f| f.user_prompt && f.mask.count() >= 30)
        .or_else(|| usable().max_by_key(|f| f.mask.count()))
        .or_else(|| frames.iter().max_by_key(|f| f.mask.count()))
        .ok_or(FuseError::NoFrame)?;
    // A round thing standing up whose depth passes through it (a glass, a clear cup): its
    // silhouette on the plane. (A flat thing too low to stand out of the plane's noise is
    // flagged the same way, but the points on the plane inside its mask are its footprint.
    // A silhouette cut by the image's edge does not show its foot.)
    let mut pts = view_points(f);
    if hull.is_none() && round_label(label) && !f.mask.touches_border() {
        if f.through_object {
            return from_silhouette(f, silhouette(f)?, grid);
        }
        // So is one whose depth reaches only part of the way to its top (a translucent cup
        // seen partly through, its points a smear between its front wall and the table
        // behind), or runs on behind it (a clear bottle before a wall).
        if let Some(s) = silhouette(f)
            .ok()
            .filter(|s| depth_falls_short(f, &s.1) || depth_runs_deep(f, s, &pts))
        {
            return from_silhouette(f, s, grid);
        }
    }
    let plane = f.plane;
    let (u0, v0, n) = plane.basis();
    if let Some(hull) = hull {
        pts.extend(other_views_points(frames, f, hull));
    }
    if pts.len() < 30 {
        return Err(FuseError::TooFewPointsWithDepth);
    }
    // What it stands on, when the cut found it on another object; an object resting on
    // another rises well above the contact (a contact near its top is a misreading: the
    // lower edge of what is seen, not what it stands on).
    let top = {
        let mut h: Vec<f64> = pts.iter().map(|p| plane.distance(p)).collect();
        quantile(&mut h, 0.98)
    };
    let base = f.rests_on.filter(|b| *b < 0.7 * top).unwrap_or(0.0);
    let frame = PlaneFrame {
        origin: plane.project(&pts[0]),
        u: u0,
        v: v0,
        n,
        base,
    };
    // What it rests on is not part of it: points below its base are left out.
    let local: Vec<[f64; 3]> = pts
        .iter()
        .map(|p| frame.local(p))
        .filter(|q| q[2] > -0.005)
        .collect();
    if local.len() < 30 {
        return Err(FuseError::TooFewPointsAboveSupport);
    }
    // A thing flagged through the object that is not round is flat, too low to stand out of
    // the plane's noise (a magazine, a sheet): its points are its top, their heights spread
    // by the sensor's noise about its thickness.
    let flat =
        (hull.is_none() && f.through_object && !round_label(label)).then(|| flat_thickness(&local));
    let local: Vec<[f64; 3]> = match flat {
        Some(t) => local
            .iter()
            .map(|q| [q[0], q[1], q[2].min(t.thickness_m)])
            .collect(),
        None => local,
    };
    let camera = frame.local(&Vector3::zeros());
    let evidence = Evidence {
        frame: f,
        plane: frame,
        depth_from_color: f.view.color_from_depth.inverse(),
    };
    let mut refused = Vec::new();
    let mut valid = Vec::new();
    for fit in fit_all(&local, camera) {
        let reason = if fit.kind == PrimitiveKind::Hull {
            None
        } else if let Some(r) = thinner_than_seen(&fit, &local) {
            Some(r)
        } else {
            let out = evidence.outside_box(&fit);
            (out > OUTSIDE_BOX).then(|| {
                format!(
                    "{:.0}% of it projects outside the prompt box: larger than the box allows",
                    100.0 * out
                )
            })
        };
        match reason {
            Some(reason) => refused.push(RefusedFit {
                kind: fit.kind,
                reason,
            }),
            None => valid.push(fit),
        }
    }
    let fit = choose(&valid, label.and_then(hint_from_label)).ok_or(FuseError::NoPrimitive)?;
    let (fit, widened) = as_wide_as_its_silhouette(fit, &evidence, camera, label);
    let (mut fit, hidden, mut range) = hidden_extent(&fit, &local, camera, &evidence, label);
    // A bottle's neck and cap do not fill the cylinder up to the cap's top, nor, lying, to
    // its end. (An open vessel is widest at its rim, and keeps its cylinder.)
    let profile = match fit.kind {
        PrimitiveKind::UprightCylinder => Some(super::profile::top_fill(&fit, &local, camera)),
        PrimitiveKind::LyingCylinder => Some(super::profile::end_fill(&fit, &local)),
        _ => None,
    };
    if let Some(share) = profile.as_ref().map(|p| p.fill) {
        fit.volume_m3 *= share;
        range = range.map(|r| r.map(|v| v * share));
    }
    // A flat thing's record holds the thickness its fit took; its volume spans the range.
    let flat = flat.map(|t| FlatThickness {
        thickness_m: fit.extents[2],
        ..t
    });
    if let Some(t) = flat {
        let r = range.unwrap_or([fit.volume_m3; 2]);
        let h = t.thickness_m.max(1e-6);
        range = Some([r[0] * t.low_m / h, r[1] * t.high_m / h]);
    }
    let shape = Shape {
        fit,
        hidden,
        range,
        refused,
        profile,
        widened,
        flat,
        method: FuseMethod::SingleView,
    };
    Ok(shaped(shape, &frame, plane, &pts, grid))
}

/// A flat thing's thickness. Its points are its top, their heights spread by the noise: at
/// least their median (none when the plane was fitted through the thing itself, so at least
/// a sheet of card), at most as high as the noise carries them (their 90th percentile). A
/// scale known only within bounds is taken at their geometric middle (log-uniform between
/// them): a magazine at 2.3 m from a Kinect, its points within the noise of the desk, is
/// 2.6 mm, between 1 mm and the 6.7 mm the noise reaches (its hull's top was 49 mm).
/// `local`: the points in the plane frame.
fn flat_thickness(local: &[[f64; 3]]) -> FlatThickness {
    let mut h: Vec<f64> = local.iter().map(|q| q[2]).collect();
    let low = quantile(&mut h, 0.5).max(FLAT_MIN_M);
    let high = quantile(&mut h, 0.9).max(low);
    FlatThickness {
        thickness_m: (low * high).sqrt(),
        low_m: low,
        high_m: high,
    }
}

/// The thinnest flat thing: a sheet of card.
const FLAT_MIN_M: f64 = 0.001;

/// A single view's fit with what was decided about it.
struct Shape {
    fit: Fit,
    hidden: Option<HiddenExtent>,
    range: Option<[f64; 2]>,
    refused: Vec<RefusedFit>,
    /// How much of a cylinder its profile fills ([`super::profile`]).
    profile: Option<super::profile::Profile>,
    /// The width before and after [`as_wide_as_its_silhouette`] widened it.
    widened: Option<Widened>,
    /// A flat thing's thickness within the plane's noise ([`flat_thickness`]).
    flat: Option<FlatThickness>,
    method: FuseMethod,
}

/// The fused shape of a fit in the plane frame `frame`, at least as large as the points
/// `pts` (camera frame) span along its axes.
fn shaped(
    shape: Shape,
    frame: &PlaneFrame,
    plane: Plane,
    pts: &[Vector3<f64>],
    grid: Grid,
) -> Fused {
    let Shape {
        fit,
        hidden,
        range,
        refused,
        profile,
        widened,
        flat,
        method,
    } = shape;
    let (u0, v0, n) = (frame.u, frame.v, frame.n);
    let base = frame.base;
    let (c, s) = (fit.angle.cos(), fit.angle.sin());
    let e1 = u0 * c + v0 * s;
    let e2 = n.cross(&e1);
    let base_centre = frame.camera([fit.centre[0], fit.centre[1], 0.0]);
    // The size is at least what is seen (a mug's handle, outside its cylinder), along the
    // primitive's own axes; the volume is the primitive's.
    let seen = |axis: &Vector3<f64>| {
        let mut t: Vec<f64> = pts.iter().map(|p| p.dot(axis)).collect();
        quantile(&mut t, 0.99) - quantile(&mut t, 0.01)
    };
    let [a, b, height] = fit.extents;
    let (a, b) = (a.max(seen(&e1)), b.max(seen(&e2)));
    let grid = (grid == Grid::Voxels).then(|| primitive_grid(&fit, frame));
    Fused {
        method,
        primitive: Some(Primitive {
            kind: fit.kind,
            residual_m: fit.residual_m,
            base_centre_m: [base_centre.x, base_centre.y, base_centre.z],
            axes: [e1, e2, n].map(|v| [v.x, v.y, v.z]),
            extents_m: fit.extents,
            base_height_m: base,
            hidden,
            refused,
            profile_fill: profile.as_ref().map(|p| p.fill),
            profile_widths: profile.map(|p| p.widths).filter(|w| !w.is_empty()),
            widened,
            flat,
        }),
        surface_m2: fit.surface_m2,
        volume_m3: fit.volume_m3,
        volume_range_m3: range,
        carved_volume_m3: None,
        length_m: a.max(b),
        width_m: a.min(b),
        height_m: height,
        voxel_m: None,
        views: 1,
        dropped_frames: Vec::new(),
        plane,
        points: pts
            .iter()
            .map(|p| [p.x as f32, p.y as f32, p.z as f32])
            .collect(),
        carved: grid.clone(),
        grid,
    }
}

/// A view whose depth passes through the object: the primitive its silhouette bounds on the
/// plane ([`super::silhouette`], found by [`silhouette`]), the only frame there is.
fn from_silhouette(
    f: &FuseFrame<'_>,
    (frame, round): (PlaneFrame, super::silhouette::RoundFit),
    grid: Grid,
) -> Result<Fused, FuseError> {
    let feet: Vec<Vector3<f64>> = round.feet.iter().map(|q| frame.camera(*q)).collect();
    let shape = Shape {
        fit: round.fit,
        hidden: Some(round.hidden),
        range: Some(round.range),
        refused: Vec::new(),
        profile: None,
        widened: None,
        flat: None,
        method: FuseMethod::SilhouetteOnPlane,
    };
    Ok(shaped(shape, &frame, f.plane, &feet, grid))
}

/// The upright cylinder on the plane that the mask's silhouette bounds, in the plane frame
/// under the camera.
fn silhouette(f: &FuseFrame<'_>) -> Result<(PlaneFrame, super::silhouette::RoundFit), FuseError> {
    let plane = f.plane;
    let (u, v, n) = plane.basis();
    let centre = f.view.color_from_depth.translation.vector;
    let frame = PlaneFrame {
        origin: plane.project(&centre),
        u,
        v,
        n,
        base: 0.0,
    };
    let local = |x: u32, y: u32| frame.depth_ray(f, x as f64, y as f64);
    let m = f.mask;
    let step = ((m.count() / 4000) as f64).sqrt().ceil().max(1.0) as usize;
    let mut rays = super::silhouette::Rays {
        camera: frame.depth_camera(f),
        lowest: Vec::new(),
        all: Vec::new(),
    };
    for x in 0..m.width {
        if let Some(y) = (0..m.height).rev().find(|&y| m.get(x, y)) {
            rays.lowest.push(local(x, y));
        }
    }
    for y in (0..m.height).step_by(step) {
        for x in (0..m.width).step_by(step) {
            if m.get(x, y) {
                rays.all.push(local(x, y));
            }
        }
    }
    Ok((frame, super::silhouette::round_fit(&rays)?))
}

/// Whether the depth of a round thing falls short of its top: the points of the mask's top
/// sixth of rows (its far rim, a lid's far edge, a cap) lie, at their median, lower above
/// the plane than [`SHORT_OF_TOP`] of the height its silhouette gives. On the real tabletop
/// frames opaque cans, canisters, bottles, mugs and cups read 1.02-1.55 of it, and a
/// translucent plastic cup, whose depth lies between its front wall, its inside and the
/// table behind, 0.46-0.61. `round` is the view's silhouette fit.
fn depth_falls_short(f: &FuseFrame<'_>, round: &super::silhouette::RoundFit) -> bool {
    let tall = round.fit.extents[2];
    let m = f.mask;
    let Some([x0, top, x1, end]) = m.bbox() else {
        return false;
    };
    let rows = top..=top + (end - 1 - top) / 6;
    let mut h: Vec<f64> = rows
        .flat_map(|y| (x0..x1).map(move |x| (x, y)))
        .filter(|&(x, y)| m.get(x, y))
        .filter_map(|(x, y)| f.view.point(x, y))
        .map(|(p, _)| f.plane.distance(&p))
        .collect();
    if h.len() < 10 {
        return false;
    }
    let rim = quantile(&mut h, 0.5);
    rim < SHORT_OF_TOP * tall
}

/// See [`depth_falls_short`].
const SHORT_OF_TOP: f64 = 0.75;

/// An upright cylinder of a circular thing ([`CIRCULAR`]) as wide as its silhouette says:
/// the fit to the visible arc runs narrow where the depth of its flanks, seen at a grazing
/// angle, is thin or smoothed, while the silhouette's edges are where the view's rays graze
/// the sides ([`silhouette_radius`]). Kept as fitted (and None) when the silhouette says it
/// is no wider, the view is cut by the image edge, or the wider cylinder leaves the prompt
/// box; else the widths before and after.
fn as_wide_as_its_silhouette(
    fit: Fit,
    ev: &Evidence<'_>,
    camera: [f64; 3],
    label: Option<&str>,
) -> (Fit, Option<Widened>) {
    if fit.kind != PrimitiveKind::UprightCylinder
        || !circular_label(label)
        || ev.frame.mask.touches_border()
    {
        return (fit, None);
    }
    let Some(r) = silhouette_radius(ev.frame, &ev.plane, fit.centre) else {
        return (fit, None);
    };
    if 2.0 * r <= fit.extents[0] {
        return (fit, None);
    }
    let mut wide = fit.clone();
    wide.extents[0] = 2.0 * r;
    // The volume and surface follow (the depth kept, its near side in place).
    let wide = wide.with_depth(1, fit.extents[1], camera);
    if ev.outside_box(&wide) > OUTSIDE_BOX {
        return (fit, None);
    }
    let widened = Widened {
        fitted_m: fit.extents[0],
        silhouette_m: 2.0 * r,
    };
    (wide, Some(widened))
}

/// The radius of an upright round thing about its axis at `centre` (plane frame), from its
/// silhouette: each mask row's outermost pixels see past its sides along rays that graze
/// it, and a ray grazing an upright cylinder lies in a vertical plane tangent to it, so on
/// the plane the ray passes the axis at the radius. The median over the rows of each side
/// (the outer edges of its pixels), the narrower side's: a mug's handle widens nothing.
/// None with fewer than ten rows.
fn silhouette_radius(f: &FuseFrame<'_>, frame: &PlaneFrame, centre: [f64; 2]) -> Option<f64> {
    let m = f.mask;
    let cam = frame.depth_camera(f);
    let to_axis = [centre[0] - cam[0], centre[1] - cam[1]];
    // The distance on the plane between the axis and the ray through pixel (x, y).
    let passes = |x: f64, y: f64| {
        let d = frame.depth_ray(f, x, y);
        let (dx, dy) = (d.x, d.y);
        let n = dx.hypot(dy);
        (n > 1e-9).then(|| (dx * to_axis[1] - dy * to_axis[0]).abs() / n)
    };
    let (mut left, mut right) = (Vec::new(), Vec::new());
    for y in 0..m.height {
        let Some(x0) = (0..m.width).find(|&x| m.get(x, y)) else {
            continue;
        };
        let x1 = (x0..m.width).rev().find(|&x| m.get(x, y)).unwrap_or(x0);
        left.extend(passes(x0 as f64 - 0.5, y as f64));
        right.extend(passes(x1 as f64 + 0.5, y as f64));
    }
    if left.len() < 10 || right.len() < 10 {
        return None;
    }
    Some(quantile(&mut left, 0.5).min(quantile(&mut right, 0.5)))
}

/// Whether the depth of a round thing runs deeper along the line of sight than a round
/// thing's surface can: its points span along the line of sight (on the plane) no more than
/// its depth, as deep as it is wide, and a handle reaching out toward the camera, up to half
/// its width ([`ROUND_SPAN`] in all), yet these spread further than that and the sensor's
/// noise allow. Its depth reads through it: a clear bottle of water before a wall, its label
/// read at the bottle and the rest at the wall. `s` is the view's silhouette fit, `pts` its points.
fn depth_runs_deep(
    f: &FuseFrame<'_>,
    s: &(PlaneFrame, super::silhouette::RoundFit),
    pts: &[Vector3<f64>],
) -> bool {
    let (frame, round) = s;
    let camera = frame.depth_camera(f);
    if pts.len() < 30 {
        return false;
    }
    let mut along: Vec<f64> = pts
        .iter()
        .map(|p| {
            let q = frame.local(p);
            (q[0] - camera[0]).hypot(q[1] - camera[1])
        })
        .collect();
    let mut range: Vec<f64> = pts.iter().map(|p| p.z).collect();
    let range = quantile(&mut range, 0.5);
    let spread = quantile(&mut along, 0.98) - quantile(&mut along, 0.02);
    spread > ROUND_SPAN * round.fit.extents[0] + depth_noise(range)
}

/// See [`depth_runs_deep`].
const ROUND_SPAN: f64 = 1.5;

/// A depth camera's noise allowance at range `z` (metres): twice the quantisation step of a
/// structured-light sensor, 2.85e-3 z² (Khoshelham and Elberink 2012, for the Kinect; RealSense
/// stereo cameras do better), and a centimetre.
fn depth_noise(z: f64) -> f64 {
    0.01 + 2.0 * 2.85e-3 * z * z
}

/// The fit's extent along the line of sight: at least what is seen, at most what free space
/// and the prompt box allow, and from the label's shape or the visible top where they tell.
/// Returns the fit with that extent, the record, and the volume range it leaves.
fn hidden_extent(
    fit: &Fit,
    pts: &[[f64; 3]],
    camera: [f64; 3],
    ev: &Evidence<'_>,
    label: Option<&str>,
) -> (Fit, Option<HiddenExtent>, Option<[f64; 2]>) {
    if matches!(
        fit.kind,
        PrimitiveKind::LyingCylinder | PrimitiveKind::Sphere
    ) {
        // A round cross-section: the fit's circle says how deep it is.
        let d = fit.extents[1];
        let record = HiddenExtent {
            axis: 1,
            seen_m: d,
            bound_m: None,
            chosen_m: d,
            from: HiddenFrom::Fit,
        };
        let range = [fit.volume_m3 / 1.15, fit.volume_m3 * 1.15];
        return (fit.clone(), Some(record), Some(range));
    }
    // The axis most along the line of sight (for an upright cylinder: its second axis).
    let (c, s) = (fit.angle.cos(), fit.angle.sin());
    let view = [fit.centre[0] - camera[0], fit.centre[1] - camera[1]];
    let axis = if fit.kind == PrimitiveKind::UprightCylinder
        || (c * view[0] + s * view[1]).abs() < (-s * view[0] + c * view[1]).abs()
    {
        1
    } else {
        0
    };
    let dir = if axis == 0 { [c, s] } else { [-s, c] };
    let mut t: Vec<f64> = pts.iter().map(|p| dir[0] * p[0] + dir[1] * p[1]).collect();
    let seen = (quantile(&mut t, 0.98) - quantile(&mut t, 0.02)).max(0.002);
    let across = fit.extents[1 - axis];
    // The bound: grow the hidden extent until the primitive enters seen free space or
    // leaves the prompt box.
    let start = seen.min(fit.extents[axis]).max(0.002);
    // Free space is judged where the object is as wide as it gets, highest up: a box's or a
    // can's top, a bowl's rim, a bottle's shoulder. Its far edge there is the silhouette's
    // (a tapering top such as a bottle's neck says nothing about the body's depth).
    let band = full_width_band(pts, fit.angle, axis, fit.extents[2]);
    // An object cut by the image edge: its far edge may be outside the view and its prompt
    // box clipped by the edge, so neither bounds it.
    let partial = ev.frame.mask.touches_border();
    // A round thing's back is rounded: a box's back corners would enter the free space
    // beside it, so its bound is probed with the elliptic footprint inside the fit's.
    let round = round_label(label);
    let probe = if round && fit.kind != PrimitiveKind::UprightCylinder {
        fit.as_upright_cylinder()
    } else {
        fit.clone()
    };
    let base_free = ev.in_free_space(&probe.with_depth(axis, start, camera), Some(band));
    let limit = 4.0 * across.max(seen).max(fit.extents[2]);
    // Whether the fit at depth `d` enters seen free space or leaves the prompt box; None
    // when its far edge leaves the image (the view cannot bound it).
    let refuted = |d: f64| -> Option<bool> {
        let trial = probe.with_depth(axis, d, camera);
        let (free, out_of_view) = ev.free_space(&trial, Some(band));
        (out_of_view <= 0.1)
            .then(|| free > base_free + FREE_SPACE_STEP || ev.outside_box(&trial) > OUTSIDE_BOX)
    };
    let mut bound = None;
    let mut d = start;
    while d < limit && !partial {
        let next = d * 1.05 + 0.001;
        match refuted(next) {
            None => break,
            Some(true) => {
                // The bound lies between the last depth allowed and the first refuted:
                // halve the step down to a millimetre, so that a pixel more or less of the
                // mask moves the bound by as much and not by a whole step.
                let (mut ok, mut bad) = (d, next);
                while bad - ok > 0.001 {
                    let mid = 0.5 * (ok + bad);
                    if refuted(mid) == Some(false) {
                        ok = mid;
                    } else {
                        bad = mid;
                    }
                }
                bound = Some(ok);
                break;
            }
            Some(false) => d = next,
        }
    }
    let top_seen = camera[2] > fit.extents[2] + 0.02;
    // The object is as wide as it gets up to its top (a box's lid, not a bottle's cap): the
    // top's far edge is the far side's.
    let flat_top = band.1 > 0.95 * fit.extents[2];
    let (chosen, from) = if round {
        (across, HiddenFrom::LabelShape)
    } else if fit.kind == PrimitiveKind::UprightCylinder {
        // The ellipse's own depth, from the curvature of the visible arc.
        (fit.extents[axis], HiddenFrom::Fit)
    } else if let Some(reach) = (top_seen && flat_top && fit.kind == PrimitiveKind::Box)
        .then(|| ev.top_reach(fit, axis, camera))
        .flatten()
    {
        (reach, HiddenFrom::Silhouette)
    } else if let (true, Some(b), PrimitiveKind::Box) = (top_seen, bound, fit.kind) {
        // A top narrower than the body: the free space beside and behind the body's widest
        // part bounds it.
        (b, HiddenFrom::Silhouette)
    } else {
        (fit.extents[axis], HiddenFrom::Unknown)
    };
    let hi = bound.unwrap_or(f64::INFINITY);
    let chosen = chosen.clamp(seen, hi.max(seen));
    let out = probe.with_depth(axis, chosen, camera);
    let volume_at = |d: f64| probe.with_depth(axis, d.max(0.002), camera).volume_m3;
    let range = match from {
        HiddenFrom::Silhouette => [volume_at(0.85 * chosen), volume_at(chosen * 1.05)],
        HiddenFrom::LabelShape => [
            volume_at((0.6 * chosen).max(seen)),
            volume_at((1.4 * chosen).min(hi)),
        ],
        HiddenFrom::Fit => [
            volume_at((0.75 * chosen).max(seen)),
            volume_at((1.3 * chosen).min(hi)),
        ],
        HiddenFrom::Unknown => [
            volume_at(seen),
            volume_at(bound.unwrap_or(3.0 * chosen.max(across))),
        ],
    };
    let record = HiddenExtent {
        axis,
        seen_m: seen,
        bound_m: bound,
        chosen_m: chosen,
        from,
    };
    let v = out.volume_m3;
    (out, Some(record), Some([range[0].min(v), range[1].max(v)]))
}

/// The band of heights (plane frame) at the top of where the object is as wide across the
/// line of sight as it gets (at least 85% of its widest), a tenth of its height thick.
fn full_width_band(pts: &[[f64; 3]], angle: f64, axis: usize, height: f64) -> (f64, f64) {
    let (c, s) = (angle.cos(), angle.sin());
    let across = |p: &[f64; 3]| {
        if axis == 1 {
            c * p[0] + s * p[1]
        } else {
            -s * p[0] + c * p[1]
        }
    };
    let bands = 10usize;
    let step = (height / bands as f64).max(1e-4);
    let mut widths = vec![0.0; bands];
    let mut buf = Vec::new();
    for (b, w) in widths.iter_mut().enumerate() {
        let (lo, hi) = (b as f64 * step, (b + 1) as f64 * step);
        buf.clear();
        buf.extend(pts.iter().filter(|p| p[2] >= lo && p[2] < hi).map(across));
        if buf.len() >= 8 {
            *w = quantile(&mut buf, 0.95) - quantile(&mut buf, 0.05);
        }
    }
    let widest = widths.iter().copied().fold(0.0, f64::max);
    let top = (0..bands)
        .rev()
        .find(|&b| widths[b] >= 0.85 * widest)
        .unwrap_or(bands - 1);
    let hi = (top + 1) as f64 * step;
    (hi - step - 0.002, hi + 0.002)
}

/// A voxel grid of the fitted primitive, for the cross-section images of a single view.
fn primitive_grid(fit: &Fit, frame: &PlaneFrame) -> VoxelGrid {
    let (u0, v0, n) = (&frame.u, &frame.v, &frame.n);
    let (c, s) = (fit.angle.cos(), fit.angle.sin());
    let e1 = u0 * c + v0 * s;
    let e2 = n.cross(&e1);
    let [l, w, h] = fit.extents;
    // The hull's footprint is not centred on the fit's axes: bound it.
    let (mut lo, mut hi) = ([-l / 2.0, -w / 2.0], [l / 2.0, w / 2.0]);
    for p in &fit.hull {
        let (dx, dy) = (p[0] - fit.centre[0], p[1] - fit.centre[1]);
        let q = [c * dx + s * dy, -s * dx + c * dy];
        for a in 0..2 {
            lo[a] = lo[a].min(q[a]);
            hi[a] = hi[a].max(q[a]);
        }
    }
    let span = [hi[0] - lo[0], hi[1] - lo[1]];
    let voxel = (span[0].max(span[1]).max(h) / 48.0).max(1e-4);
    let dims = [
        (span[0] / voxel).ceil().max(1.0) as usize,
        (span[1] / voxel).ceil().max(1.0) as usize,
        (h / voxel).ceil().max(1.0) as usize,
    ];
    let centre = frame.camera([fit.centre[0], fit.centre[1], 0.0]);
    let corner = centre + e1 * lo[0] + e2 * lo[1];
    let mut occupied = Vec::with_capacity(dims[0] * dims[1] * dims[2]);
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let p = corner
                    + e1 * ((i as f64 + 0.5) * voxel)
                    + e2 * ((j as f64 + 0.5) * voxel)
                    + n * ((k as f64 + 0.5) * voxel);
                occupied.push(fit.contains(frame.local(&p)));
            }
        }
    }
    VoxelGrid {
        origin: [corner.x, corner.y, corner.z],
        axes: [[e1.x, e1.y, e1.z], [e2.x, e2.y, e2.z], [n.x, n.y, n.z]],
        voxel_m: voxel,
        dims,
        occupied,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_labels_are_round() {
        assert!(round_label(Some("soup can")));
        assert!(round_label(Some("mustard bottle")));
        assert!(round_label(Some("plastic bowl")));
        assert!(!round_label(Some("box of crackers")));
        assert!(!round_label(Some("power drill")));
        assert!(!round_label(None));
        // Plurals read in the singular, as the priors read them ("glasses" is not "glasse").
        for l in ["two mugs", "drinking glasses", "Coffee-Cups", "jars"] {
            assert!(round_label(Some(l)), "{l}");
        }
        for l in [
            "boxes",
            "bus",
            "canvas",
            "potted meat can",
            "tin of sardines",
        ] {
            assert!(!round_label(Some(l)), "{l}");
        }
    }
}
