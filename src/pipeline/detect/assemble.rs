//! One frame's detection from what segmentation, the target choice and the color cue found:
//! the target's mask on the depth grid and in color pixels, its box, and what went wrong.

use nalgebra::Vector3;

use super::grabcut::{self, Prompt, Support};
use super::segment::{min_height, DepthView, Segmentation};
use super::FrameHint;
use crate::contracts::stages::{Separation, TargetFrom};
use crate::contracts::{
    Detection, DetectionSource, RgbdFrame, TargetHint, Warning, WarningCode, WarningStage,
};
use crate::geometry::raster::{rays_into, rect_mask};
use crate::geometry::{Mask, PlacedMask};

/// The chosen component's mask on the depth grid.
pub fn component_mask(seg: &Segmentation, index: usize) -> Mask {
    let id = index as u32 + 1;
    Mask {
        width: seg.depth_width,
        height: seg.depth_height,
        data: seg.labels.iter().map(|l| *l == id).collect(),
    }
}

/// [`mask_to_color`] kept as its bounding box. Without an extrinsic only the color pixels
/// whose rays meet the mask's box are visited (a small part of a large frame).
pub fn mask_to_color_placed(mask: &Mask, view: &DepthView<'_>) -> PlacedMask {
    let (cw, ch) = (view.color_k.width, view.color_k.height);
    if !view.shares_centre_and_axes() {
        return PlacedMask::from_mask(&mask_to_color(mask, view));
    }
    let empty = PlacedMask {
        width: cw,
        height: ch,
        ..PlacedMask::default()
    };
    let Some([bx0, by0, bx1, by1]) = mask.bbox() else {
        return empty;
    };
    let dims = (mask.width, mask.height);
    let (col, row) = rays_into(view.color_k, view.depth_k, dims, 0..cw, 0..ch);
    // The map is monotone, so the columns (rows) reading inside the box are one run.
    let run = |t: &[Option<u32>], lo: u32, hi: u32| {
        let inside = |d: &Option<u32>| d.is_some_and(|d| d >= lo && d < hi);
        let first = t.iter().position(inside)?;
        let last = t.iter().rposition(inside)?;
        Some((first as u32, last as u32 + 1))
    };
    let (Some((x0, x1)), Some((y0, y1))) = (run(&col, bx0, bx1), run(&row, by0, by1)) else {
        return empty;
    };
    let mut window = Mask::new(x1 - x0, y1 - y0);
    for v in y0..y1 {
        let Some(dv) = row[v as usize] else { continue };
        for u in x0..x1 {
            if let Some(du) = col[u as usize] {
                window.data[((v - y0) * window.width + (u - x0)) as usize] = mask.get(du, dv);
            }
        }
    }
    PlacedMask::from_window(&window, x0, y0, cw, ch)
}

/// Maps a depth-grid mask into color pixels. Without an extrinsic each color pixel takes the
/// depth pixel on its ray; with one, the mask's points are splatted and the gaps closed.
pub fn mask_to_color(mask: &Mask, view: &DepthView<'_>) -> Mask {
    let (cw, ch) = (view.color_k.width, view.color_k.height);
    let mut out = Mask::new(cw, ch);
    if view.shares_centre_and_axes() {
        let dims = (mask.width, mask.height);
        let (col, row) = rays_into(view.color_k, view.depth_k, dims, 0..cw, 0..ch);
        for (v, dv) in row.iter().enumerate() {
            let Some(dv) = dv else { continue };
            for (u, du) in col.iter().enumerate() {
                if let Some(du) = du {
                    out.data[v * cw as usize + u] = mask.get(*du, *dv);
                }
            }
        }
        return out;
    }
    let r = ((view.color_k.fx / view.depth_k.fx).ceil() as i64).clamp(1, 16);
    for v in 0..mask.height {
        for u in 0..mask.width {
            if !mask.get(u, v) {
                continue;
            }
            if let Some((_, (x, y))) = view.point(u, v) {
                for dy in -r..=r {
                    for dx in -r..=r {
                        let (px, py) = (x.round() as i64 + dx, y.round() as i64 + dy);
                        if px >= 0 && py >= 0 && px < cw as i64 && py < ch as i64 {
                            out.data[py as usize * cw as usize + px as usize] = true;
                        }
                    }
                }
            }
        }
    }
    // The splat radius already closes small gaps; shrink back by it.
    out.erode((r / 2) as u32)
}

/// Keeps only the depth pixels whose color projection falls inside `r` grown by `margin` of
/// its size on each side.
pub fn clip_to_rect(mask: &mut Mask, view: &DepthView<'_>, r: &[f64; 4], margin: f64) {
    let (mw, mh) = ((r[2] - r[0]) * margin, (r[3] - r[1]) * margin);
    let g = [r[0] - mw, r[1] - mh, r[2] + mw, r[3] + mh];
    let w = mask.width;
    for i in 0..mask.data.len() {
        if !mask.data[i] {
            continue;
        }
        let (u, v) = (i as u32 % w, i as u32 / w);
        let inside = view
            .point(u, v)
            .is_some_and(|(_, (x, y))| x >= g[0] && x < g[2] && y >= g[1] && y < g[3]);
        mask.data[i] = inside;
    }
}

/// Color-pixel bounding box of a depth-grid mask's points.
pub fn mask_bbox_px(mask: &Mask, view: &DepthView<'_>) -> Option<[f64; 4]> {
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for (i, m) in mask.data.iter().enumerate() {
        if !*m {
            continue;
        }
        let (u, v) = (i as u32 % mask.width, i as u32 / mask.width);
        if let Some((_, (x, y))) = view.point(u, v) {
            b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
        }
    }
    b[0].is_finite().then_some(b)
}

/// Depth-grid pixels whose rays fall inside a color-pixel rectangle.
pub fn rect_on_depth_grid(view: &DepthView<'_>, r: &[f64; 4]) -> Mask {
    let (w, h) = (view.depth.width, view.depth.height);
    let mut m = Mask::new(w, h);
    for v in 0..h {
        for u in 0..w {
            let dir = view.color_from_depth.rotation
                * Vector3::new(
                    (u as f64 - view.depth_k.cx) / view.depth_k.fx,
                    (v as f64 - view.depth_k.cy) / view.depth_k.fy,
                    1.0,
                );
            if let Some((x, y)) = view.color_k.project(&dir) {
                if x >= r[0] && x < r[2] && y >= r[1] && y < r[3] {
                    m.data[v as usize * w as usize + u as usize] = true;
                }
            }
        }
    }
    m
}

/// One frame's detection and the warnings it raised, in the order raised.
pub struct Found {
    pub detection: Option<Detection>,
    pub warnings: Vec<Warning>,
}

/// Builds a frame's detection from its segmentation, the chosen component, the color cue and
/// the hint: with a box or a point, the graph cut of color and depth there ([`grabcut`]);
/// else a component, the cue's silhouette, the box itself when nothing can be cut out of it,
/// or nothing.
pub fn assemble(
    f: &RgbdFrame,
    seg: Option<&Segmentation>,
    pick: Option<usize>,
    cue: Option<Mask>,
    h: &FrameHint,
) -> Found {
    let view = DepthView::of(f);
    let hint = &h.hint;
    let mut warnings = Vec::new();
    let cut = seg.and_then(|s| cut_detection(f, s, &prompt(s, pick, h, f)?, h.box_from, &view));
    let component = match (&cut, seg, pick) {
        (None, Some(s), Some(i)) => stand_in(s, i, &view, h),
        _ => None,
    };
    let det = match (seg, component) {
        _ if cut.is_some() => cut,
        (_, Some(d)) => Some(d),
        (Some(s), None) if cue.is_some() => {
            let mut mask = cue.unwrap_or_default();
            // The prompt box bounds the object: what the colour cue finds beyond it is not it.
            if let Some(r) = &hint.roi {
                let (mw, mh) = (0.1 * (r[2] - r[0]), 0.1 * (r[3] - r[1]));
                let rect = rect_on_depth_grid(&view, &[r[0] - mw, r[1] - mh, r[2] + mw, r[3] + mh]);
                for (m, inside) in mask.data.iter_mut().zip(&rect.data) {
                    *m &= *inside;
                }
            }
            let sx = f.color_k.width as f64 / mask.width as f64;
            let sy = f.color_k.height as f64 / mask.height as f64;
            let b = mask.bbox().unwrap_or([0, 0, 0, 0]);
            Some(Detection {
                bbox_px: [
                    b[0] as f64 * sx,
                    b[1] as f64 * sy,
                    b[2] as f64 * sx,
                    b[3] as f64 * sy,
                ],
                score: 1.0,
                source: DetectionSource::ColorParallax,
                partial: mask.touches_border(),
                plane: s.plane,
                plane_threshold_m: s.plane_threshold_m,
                components: s.components.len(),
                separation: None,
                model_box_px: None,
                prompt_box_px: None,
                target_from: TargetFrom::Detector,
                mask,
                mask_color: PlacedMask::default(),
            })
        }
        (Some(s), None) if hint.roi.is_some() => {
            let r = hint.roi.unwrap_or_default();
            let mask = fallback_mask(s, &view, &r);
            warnings.push(
                Warning::new(
                    WarningStage::Detect,
                    WarningCode::RoiFallback,
                    format!(
                        "frame {}: the cut found no object in the {} box and nothing stands out \
                         of the support plane in its middle; the box is used as the object's \
                         mask, with only the depth at the object's own distance ({} depth pixels): \
                         its size is bounded by the box",
                        f.index,
                        if h.box_from.is_some() {
                            "model's"
                        } else {
                            "--roi"
                        },
                        mask.count()
                    ),
                )
                .at_frame(f.index),
            );
            Some(Detection {
                bbox_px: r,
                score: 0.0,
                source: DetectionSource::Roi,
                partial: false,
                plane: s.plane,
                plane_threshold_m: s.plane_threshold_m,
                components: s.components.len(),
                separation: None,
                model_box_px: None,
                prompt_box_px: None,
                target_from: TargetFrom::Detector,
                mask,
                mask_color: PlacedMask::default(),
            })
        }
        (seg, _) => {
            let why = if seg.is_none() {
                "too little depth to find a support plane"
            } else {
                "nothing stands out of the support plane"
            };
            warnings.push(
                Warning::new(
                    WarningStage::Detect,
                    WarningCode::NoObject,
                    format!("frame {}: no object found ({why})", f.index),
                )
                .at_frame(f.index),
            );
            None
        }
    };
    if let (Some(d), Some(r)) = (&det, hint.roi) {
        warnings.extend(implausible_cut(d, &r).map(|why| {
            Warning::new(
                WarningStage::Detect,
                WarningCode::CutImplausible,
                format!("frame {}: {why}", f.index),
            )
            .at_frame(f.index)
        }));
    }
    let detection = det.map(|mut d| {
        d.model_box_px = h.model_box;
        d.prompt_box_px = hint.roi;
        d.target_from = target_from(h);
        if d.mask_color.width == 0 {
            d.mask_color = if d.source == DetectionSource::Roi {
                PlacedMask::from_mask(&rect_mask(f.color_k.width, f.color_k.height, &d.bbox_px))
            } else {
                mask_to_color_placed(&d.mask, &view)
            };
        }
        if d.partial {
            warnings.push(
                Warning::new(
                    WarningStage::Detect,
                    WarningCode::ObjectPartiallyOutside,
                    format!(
                        "frame {}: the object touches the image border and may be cut off",
                        f.index
                    ),
                )
                .at_frame(f.index),
            );
        }
        d
    });
    Found {
        detection,
        warnings,
    }
}

/// Which prompt defined a frame's target.
fn target_from(h: &FrameHint) -> TargetFrom {
    match (h.box_from, h.hint.roi, h.hint.point) {
        (Some(_), _, _) => TargetFrom::Model,
        (None, Some(_), _) => TargetFrom::UserRoi,
        (None, None, Some(_)) => TargetFrom::UserPoint,
        (None, None, None) => TargetFrom::Detector,
    }
}

/// Why a cut's mask is not to be trusted: it fills its prompt box wall to wall (the cut found
/// no boundary: the box's contents, not an object), its box reaches well beyond the
/// prompt's, or it spans under [`SPANS_LITTLE`] of the prompt box both across and down (a
/// prompt is drawn about the object, so the cut found a part of it: a clear bottle whose
/// depth reads the wall behind it, all but its label).
fn implausible_cut(d: &Detection, r: &[f64; 4]) -> Option<String> {
    if d.source == DetectionSource::Roi {
        return None;
    }
    let area = |b: &[f64; 4]| (b[2] - b[0]).max(0.0) * (b[3] - b[1]).max(0.0);
    let filled = d.mask_color.crop.count() as f64 / area(r).max(1.0);
    let b = d.bbox_px;
    let (mw, mh) = (0.15 * (r[2] - r[0]) + 4.0, 0.15 * (r[3] - r[1]) + 4.0);
    let spills = b[0] < r[0] - mw || b[1] < r[1] - mh || b[2] > r[2] + mw || b[3] > r[3] + mh;
    // The shares of the prompt box the mask's box spans.
    let across = (b[2] - b[0]) / (r[2] - r[0]).max(1.0);
    let down = (b[3] - b[1]) / (r[3] - r[1]).max(1.0);
    if filled > 0.97 {
        Some(format!(
            "the mask fills {:.0}% of the prompt box: the cut found no boundary in it, so the box's \
             contents, not an object, may have been measured",
            100.0 * filled
        ))
    } else if spills {
        Some(format!(
            "the mask's box [{:.0}, {:.0}, {:.0}, {:.0}] reaches well beyond the prompt box \
             [{:.0}, {:.0}, {:.0}, {:.0}]",
            b[0], b[1], b[2], b[3], r[0], r[1], r[2], r[3]
        ))
    } else if across < SPANS_LITTLE && down < SPANS_LITTLE {
        Some(format!(
            "the mask spans {:.0}% of the prompt box across and {:.0}% down: the cut may have \
             found only a part of the object",
            100.0 * across,
            100.0 * down
        ))
    } else {
        None
    }
}

/// See [`implausible_cut`].
const SPANS_LITTLE: f64 = 0.5;

/// The chosen component as the target when the cut found none; with a box, only one that
/// reaches its middle (what the box's margin clips of a neighbour beside it is not the
/// target).
fn stand_in(s: &Segmentation, i: usize, view: &DepthView<'_>, h: &FrameHint) -> Option<Detection> {
    let d = from_component(s, i, view, &h.hint, h.box_from);
    h.hint
        .roi
        .is_none_or(|r| reaches_middle(&d.mask, view, &r))
        .then_some(d)
}

/// At least a tenth of the mask's depth pixels fall in the inner half of the box `r`.
fn reaches_middle(mask: &Mask, view: &DepthView<'_>, r: &[f64; 4]) -> bool {
    let inner = crate::geometry::inner_half(r);
    let (mut all, mut middle) = (0usize, 0usize);
    for (i, _) in mask.data.iter().enumerate().filter(|(_, m)| **m) {
        let (u, v) = (i as u32 % mask.width, i as u32 / mask.width);
        if let Some((_, (x, y))) = view.point(u, v) {
            all += 1;
            middle += usize::from(x >= inner[0] && x < inner[2] && y >= inner[1] && y < inner[3]);
        }
    }
    all > 0 && 10 * middle >= all
}

/// The chosen component as a detection; a box (the user's or a model's) bounds the object:
/// what lies outside it is something else that touches it (a chair, the wall behind).
fn from_component(
    s: &Segmentation,
    i: usize,
    view: &DepthView<'_>,
    hint: &TargetHint,
    box_from: Option<DetectionSource>,
) -> Detection {
    let mut mask = component_mask(s, i);
    if let Some(r) = &hint.roi {
        clip_to_rect(&mut mask, view, r, 0.1);
    }
    let c = &s.components[i];
    let total: usize = s.components.iter().map(|c| c.pixels).sum();
    let bbox_px = if hint.roi.is_some() {
        mask_bbox_px(&mask, view).unwrap_or(c.bbox_px)
    } else {
        c.bbox_px
    };
    let partial = if hint.roi.is_some() {
        mask.touches_border()
    } else {
        c.touches_border
    };
    Detection {
        bbox_px,
        score: c.pixels as f64 / total.max(1) as f64,
        source: box_from.unwrap_or(DetectionSource::DepthComponent),
        partial,
        plane: s.plane,
        plane_threshold_m: s.plane_threshold_m,
        components: s.components.len(),
        separation: None,
        model_box_px: None,
        prompt_box_px: None,
        target_from: TargetFrom::Detector,
        mask,
        mask_color: PlacedMask::default(),
    }
}

/// What the graph cut is asked: the box (and, with a point, the point as a seed inside the
/// box of the component under it, or a box a fifth of the image wide around it).
fn prompt(s: &Segmentation, pick: Option<usize>, h: &FrameHint, f: &RgbdFrame) -> Option<Prompt> {
    let hint = &h.hint;
    if let Some(r) = hint.roi {
        return Some(Prompt {
            roi: r,
            seeds: hint.point.map(|p| vec![(p[0], p[1])]).unwrap_or_default(),
            colour_alone: h.colour_alone,
        });
    }
    let p = hint.point?;
    let (iw, ih) = (f.color_k.width as f64, f.color_k.height as f64);
    let holds = |b: &[f64; 4]| p[0] >= b[0] && p[0] <= b[2] && p[1] >= b[1] && p[1] <= b[3];
    let roi = match pick.map(|i| s.components[i].bbox_px).filter(holds) {
        Some(b) => {
            let (mw, mh) = (0.2 * (b[2] - b[0]) + 4.0, 0.2 * (b[3] - b[1]) + 4.0);
            [b[0] - mw, b[1] - mh, b[2] + mw, b[3] + mh]
        }
        None => {
            let half = 0.1 * iw.max(ih);
            [p[0] - half, p[1] - half, p[0] + half, p[1] + half]
        }
    };
    Some(Prompt {
        roi: [
            roi[0].max(0.0),
            roi[1].max(0.0),
            roi[2].min(iw),
            roi[3].min(ih),
        ],
        seeds: vec![(p[0], p[1])],
        colour_alone: h.colour_alone,
    })
}

/// The graph cut's object as a detection: its color mask, the depth pixels that fall in it,
/// its box. None when the cut finds nothing.
fn cut_detection(
    f: &RgbdFrame,
    s: &Segmentation,
    prompt: &Prompt,
    box_from: Option<DetectionSource>,
    view: &DepthView<'_>,
) -> Option<Detection> {
    let support = Support {
        plane: s.plane,
        threshold_m: s.plane_threshold_m,
        min_height_m: min_height(s.plane_threshold_m),
    };
    let out = grabcut::cut(f, &support, prompt)?;
    let colour = out.mask;
    let mask = color_to_depth_grid(&colour, view);
    let b = colour.bbox()?;
    let standing = s.labels.iter().filter(|l| **l != 0).count();
    let ours = s
        .labels
        .iter()
        .zip(&mask.data)
        .filter(|(l, m)| **l != 0 && **m)
        .count();
    Some(Detection {
        bbox_px: [b[0] as f64, b[1] as f64, b[2] as f64, b[3] as f64],
        score: if standing == 0 {
            1.0
        } else {
            ours as f64 / standing as f64
        },
        source: box_from.unwrap_or(DetectionSource::BoxCut),
        partial: colour.touches_border(),
        plane: s.plane,
        plane_threshold_m: s.plane_threshold_m,
        components: s.components.len(),
        separation: Some(Separation {
            target_patches: out.target_patches,
            neighbour_patches: out.other_patches,
            crease_share: out.crease_share,
            rests_on_m: out.rests_on_m,
        }),
        model_box_px: None,
        prompt_box_px: None,
        target_from: TargetFrom::Detector,
        mask,
        mask_color: PlacedMask::from_mask(&colour),
    })
}

/// The mask of a box in which the cut found nothing: the depth pixels in the box that lie at
/// the object's own distance, not the whole frustum. What stands on the plane in the box, if
/// anything; else the points on or above the plane within the box's size (back-projected
/// where its bottom edge meets the plane) of that spot, so that the table far behind, the
/// floor or a wall seen through the box are not the object.
fn fallback_mask(s: &Segmentation, view: &DepthView<'_>, r: &[f64; 4]) -> Mask {
    let rect = rect_on_depth_grid(view, r);
    let standing: Vec<bool> = rect
        .data
        .iter()
        .zip(&s.labels)
        .map(|(m, l)| *m && *l != 0)
        .collect();
    let n_standing = standing.iter().filter(|b| **b).count();
    if n_standing >= 12 {
        return Mask {
            width: rect.width,
            height: rect.height,
            data: standing,
        };
    }
    // Where the box's bottom centre meets the support plane: the object's foot.
    let k = view.color_k;
    let ray = nalgebra::Vector3::new(
        (0.5 * (r[0] + r[2]) - k.cx) / k.fx,
        (r[3] - k.cy) / k.fy,
        1.0,
    );
    let foot = s.plane.intersect_ray(&ray);
    let size = |z: f64| ((r[2] - r[0]) / k.fx).hypot((r[3] - r[1]) / k.fy) * z;
    let mut m = rect;
    for i in 0..m.data.len() {
        if !m.data[i] {
            continue;
        }
        let (u, v) = (i as u32 % m.width, i as u32 / m.width);
        let keep = view.point(u, v).is_some_and(|(p, _)| {
            let h = s.plane.distance(&p);
            let near = foot.is_none_or(|f| (p - f).norm() <= 1.2 * size(f.z) + 0.01);
            h > -s.plane_threshold_m && near
        });
        m.data[i] = keep;
    }
    m
}

/// The depth pixels whose color pixel (through their 3D point, or their ray when they have no
/// depth and the cameras share an optical centre) lies in a color mask.
pub fn color_to_depth_grid(colour: &Mask, view: &DepthView<'_>) -> Mask {
    let (w, h) = (view.depth.width, view.depth.height);
    let shared_centre = view.color_from_depth.translation.vector.norm() < 1e-9;
    let mut m = Mask::new(w, h);
    for v in 0..h {
        for u in 0..w {
            let px = match view.point(u, v) {
                Some((_, px)) => Some(px),
                None if shared_centre => {
                    let dir = view.color_from_depth.rotation
                        * Vector3::new(
                            (u as f64 - view.depth_k.cx) / view.depth_k.fx,
                            (v as f64 - view.depth_k.cy) / view.depth_k.fy,
                            1.0,
                        );
                    view.color_k.project(&dir)
                }
                None => None,
            };
            if let Some((x, y)) = px {
                let (x, y) = (x.round(), y.round());
                if x >= 0.0 && y >= 0.0 && x < colour.width as f64 && y < colour.height as f64 {
                    m.data[v as usize * w as usize + u as usize] = colour.get(x as u32, y as u32);
                }
            }
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{DepthMap, Intrinsics, Rng};

    #[test]
    fn the_placed_color_mask_is_the_full_one_cropped() {
        let color_k = Intrinsics {
            width: 1920,
            height: 1440,
            fx: 1400.0,
            fy: 1395.0,
            cx: 957.0,
            cy: 721.0,
        };
        // Depth at its own resolution with the same centre, and one whose centre is off.
        let scaled = color_k.scaled_to(256, 192);
        let off = Intrinsics {
            cx: scaled.cx + 3.0,
            fy: scaled.fy * 1.02,
            ..scaled
        };
        let depth = DepthMap::new(256, 192);
        let mut rng = Rng::new(11);
        for depth_k in [scaled, off] {
            let view = DepthView {
                depth: &depth,
                depth_k: &depth_k,
                color_k: &color_k,
                color_from_depth: nalgebra::Isometry3::identity(),
                up: None,
            };
            for (x0, y0, x1, y1) in [(40, 30, 90, 120), (0, 0, 256, 192), (200, 150, 256, 192)] {
                let mut m = Mask::new(256, 192);
                for y in y0..y1 {
                    for x in x0..x1 {
                        m.data[(y * 256 + x) as usize] = rng.f64() < 0.7;
                    }
                }
                let want = PlacedMask::from_mask(&mask_to_color(&m, &view));
                assert_eq!(
                    mask_to_color_placed(&m, &view),
                    want,
                    "{depth_k:?} {x0},{y0}"
                );
            }
            let empty = mask_to_color_placed(&Mask::new(256, 192), &view);
            assert_eq!(empty.crop.count(), 0);
        }
    }
}
