//! The replay pipeline: the explicit, ordered list of stages of PhysQuantAgent, each a plain
//! function with typed inputs and outputs ([`sample`], [`detect`], [`scale`], [`fuse`],
//! [`mass`], [`prompt`]). [`run`] calls them in order and hands every output to the
//! [`Recorder`]s (the Rerun viewer, the run MCAP); stages never touch rerun, mcap or HTTP.

pub mod agent;
pub mod detect;
pub mod fuse;
pub mod mass;
pub mod prompt;
pub mod sample;
pub mod scale;

use std::collections::BTreeMap;
use std::time::Instant;

use anyhow::bail;
use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::capture::decode::MessageKind;
use crate::capture::{Capture, RgbdFrame};
use crate::geometry::Plane;
use crate::geometry::{DepthMap, Mask};
use crate::warnings::{Warning, Warnings};
use detect::{DepthView, TargetHint};
use fuse::{FuseFrame, Fused};
use mass::MassEstimate;
use scale::ScaleResult;

/// The paper's three visual-prompting tools.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Tool {
    ObjectDetection,
    ScaleEstimation,
    CrossSection,
}

impl Tool {
    pub const ALL: [Tool; 3] = [
        Tool::ObjectDetection,
        Tool::ScaleEstimation,
        Tool::CrossSection,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Tool::ObjectDetection => "object_detection",
            Tool::ScaleEstimation => "scale_estimation",
            Tool::CrossSection => "cross_section",
        }
    }

    /// Accepts the snake-case names and a few spellings people type.
    pub fn parse(s: &str) -> Option<Tool> {
        match s
            .trim()
            .to_ascii_lowercase()
            .replace(['-', ' '], "_")
            .as_str()
        {
            "object_detection" | "detection" | "bbox" => Some(Tool::ObjectDetection),
            "scale_estimation" | "scale" => Some(Tool::ScaleEstimation),
            "cross_section" | "cross_sectional_image" | "cross_sectional" => {
                Some(Tool::CrossSection)
            }
            _ => None,
        }
    }
}

/// `--tools auto|none|LIST`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ToolsSetting {
    Auto,
    None,
    List(Vec<Tool>),
}

#[derive(Debug, Clone)]
pub struct ReplaySettings {
    /// Object label (`--object`; else the capture's metadata).
    pub object: Option<String>,
    pub hint: TargetHint,
    /// `--frames N`: evenly spaced instead of the paper's one per second.
    pub frames: Option<usize>,
    /// Use exactly these color frames (a run file's own frames).
    pub fixed_frames: Option<Vec<usize>>,
    pub tools: ToolsSetting,
    /// Longest side of prompt images.
    pub prompt_max_side: u32,
    pub seed: u64,
}

impl Default for ReplaySettings {
    fn default() -> Self {
        Self {
            object: None,
            hint: TargetHint::default(),
            frames: None,
            fixed_frames: None,
            tools: ToolsSetting::Auto,
            prompt_max_side: 1024,
            seed: 7,
        }
    }
}

/// What detection found in one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    pub bbox_px: [f64; 4],
    /// Share of what stands on the plane that belongs to the target (1: the only thing).
    pub score: f64,
    /// `depth_component` or `roi` (the user's box, when depth shows nothing there).
    pub source: String,
    /// The mask touches the image border: part of the object may be outside the frame.
    pub partial: bool,
    pub plane: Plane,
    pub plane_threshold_m: f64,
    pub components: usize,
    /// Target mask on the depth grid.
    #[serde(skip)]
    pub mask: Mask,
}

/// One sampled frame's results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameOutput {
    pub index: usize,
    pub log_time_ns: u64,
    pub detection: Option<Detection>,
    pub scale: Option<ScaleResult>,
    /// This frame alone, through the single-view fusion and the same prior.
    pub single_view_mass_kg: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Extent {
    pub x: Option<f64>,
    pub y: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Size {
    pub length: f64,
    pub width: f64,
    pub height: f64,
}

/// The `replay --json` summary (DESIGN.md); unknown values are null, never absent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub capture: String,
    pub object: Option<String>,
    pub backend: String,
    pub model: Option<String>,
    pub frames_used: Vec<usize>,
    pub tools: Vec<Tool>,
    pub tools_reason: Option<String>,
    pub bbox_px: Option<[f64; 4]>,
    pub extent_m: Option<Extent>,
    pub size_m: Option<Size>,
    pub volume_m3: Option<f64>,
    pub mass_kg: Option<f64>,
    pub mass_interval_kg: Option<[f64; 2]>,
    pub answer_text: Option<String>,
    pub parsed: bool,
    /// Ground truth from the capture's metadata, when it has one.
    pub true_mass_kg: Option<f64>,
    /// min(m/m̂, m̂/m) against the ground truth.
    pub mnre: Option<f64>,
    /// The geometry backend's estimate, also computed when a model gives the mass.
    pub geometry_mass_kg: Option<f64>,
    /// The model's reasoning or thought summary, when it returns one.
    pub reasoning: Option<String>,
    pub warnings: Vec<Warning>,
    pub timings_ms: BTreeMap<String, u64>,
}

/// Everything a replay produced.
#[derive(Debug, Clone)]
pub struct Replay {
    pub summary: Summary,
    pub frames: Vec<FrameOutput>,
    pub fused: Option<Fused>,
    pub estimate: Option<MassEstimate>,
    /// The frame the prompt images were drawn from.
    pub reference_frame: Option<usize>,
}

/// Receives each stage's output as it is produced (the viewer, the run file).
pub trait Recorder {
    fn frame(
        &mut self,
        capture: &Capture,
        frame: &RgbdFrame,
        depth_in_color: &DepthMap,
    ) -> anyhow::Result<()>;
    fn detection(
        &mut self,
        frame: &RgbdFrame,
        det: &Detection,
        mask_color: &Mask,
        label: &str,
    ) -> anyhow::Result<()>;
    fn scale(&mut self, frame: &RgbdFrame, s: &ScaleResult) -> anyhow::Result<()>;
    fn single_view_mass(&mut self, frame: usize, log_time_ns: u64, kg: f64) -> anyhow::Result<()>;
    fn fused(&mut self, fused: &Fused) -> anyhow::Result<()>;
    /// An image exactly as a model would be shown it; `format` is `jpeg` or `png`.
    fn prompt_image(
        &mut self,
        name: &str,
        log_time_ns: u64,
        format: &str,
        bytes: &[u8],
    ) -> anyhow::Result<()>;
    /// One model exchange (Stage 1, grounding, image model, Stage 2), as sent and received.
    fn vlm(&mut self, ex: &crate::vlm::Exchange, log_time_ns: u64) -> anyhow::Result<()>;
    fn estimate(&mut self, replay: &Replay, markdown: &str, log_time_ns: u64)
        -> anyhow::Result<()>;
    fn warning(&mut self, at: (usize, u64), w: &Warning) -> anyhow::Result<()>;
    fn finish(self: Box<Self>) -> anyhow::Result<()>;
}

/// Milliseconds since `t`.
fn ms(t: Instant) -> u64 {
    t.elapsed().as_millis() as u64
}

/// Sharpness of an encoded frame: its compressed size (blur removes the detail that costs
/// bits); for raw frames, the mean squared gradient of a subsampled luma.
fn sharpness(kind: MessageKind, data: &[u8]) -> Option<f64> {
    if kind.is_compressed_image() {
        return Some(data.len() as f64);
    }
    let msg =
        crate::capture::decode::decode_image(kind, &bytes::Bytes::copy_from_slice(data)).ok()?;
    let crate::capture::decode::ImageData::Color(img) = msg.image else {
        return None;
    };
    let (w, h) = img.dimensions();
    let step = (w / 320).max(1);
    let luma = |x: u32, y: u32| {
        let p = img.get_pixel(x, y).0;
        0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64
    };
    let (mut sum, mut n) = (0.0, 0usize);
    for y in (0..h.saturating_sub(step)).step_by(step as usize) {
        for x in (0..w.saturating_sub(step)).step_by(step as usize) {
            let (gx, gy) = (
                luma(x + step, y) - luma(x, y),
                luma(x, y + step) - luma(x, y),
            );
            sum += gx * gx + gy * gy;
            n += 1;
        }
    }
    (n > 0).then(|| sum / n as f64)
}

/// Stage 1 with I/O: the frames to use.
pub fn sample_frames(
    capture: &Capture,
    settings: &ReplaySettings,
) -> (Vec<sample::Choice>, Vec<Warning>) {
    let mut warnings = Vec::new();
    let n = capture.frame_count();
    if let Some(fixed) = &settings.fixed_frames {
        let choices = fixed
            .iter()
            .filter(|i| **i < n && capture.pairs[**i].depth.is_some())
            .map(|&i| sample::Choice {
                target: i,
                chosen: i,
                gain: 1.0,
            })
            .collect();
        return (choices, warnings);
    }
    let times: Vec<u64> = capture.pairs.iter().map(|p| p.color.log_time).collect();
    let stride = sample::stride_for(&times);
    let targets = sample::targets(n, stride, settings.frames);
    let candidates: Vec<Vec<sample::Candidate>> = targets
        .iter()
        .map(|&t| {
            let lo = t.saturating_sub(sample::NEIGHBOURS);
            let hi = (t + sample::NEIGHBOURS).min(n.saturating_sub(1));
            (lo..=hi)
                .map(|i| sample::Candidate {
                    index: i,
                    has_depth: capture.pairs[i].depth.is_some(),
                    sharpness: capture
                        .color_bytes(i)
                        .ok()
                        .and_then(|b| sharpness(capture.color_kind(), &b)),
                })
                .collect()
        })
        .collect();
    let choices = sample::choose(&targets, &candidates);
    if choices.len() < targets.len() {
        warnings.push(Warning::new(
            "sample",
            "no_depth_partner",
            format!(
                "{} of {} target frames have no depth frame near them and were skipped",
                targets.len() - choices.len(),
                targets.len()
            ),
        ));
    }
    (choices, warnings)
}

/// Depth-grid pixels whose rays fall inside a color-pixel rectangle.
fn rect_on_depth_grid(view: &DepthView<'_>, r: &[f64; 4]) -> Mask {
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

/// Runs the pipeline: with `agent`, the model chooses the tools, grounds the target, draws the
/// cross-sections (when it has an image model) and gives the mass; without, the geometry
/// backend does.
pub fn run(
    capture: &Capture,
    settings: &ReplaySettings,
    agent: Option<&agent::Agent>,
    recorders: &mut [Box<dyn Recorder>],
) -> anyhow::Result<Replay> {
    let t_total = Instant::now();
    let mut warnings = Warnings::new();
    warnings.extend(capture.warnings.iter().cloned());
    let mut timings = BTreeMap::new();
    let file = capture.source.path().display().to_string();
    let label = settings
        .object
        .clone()
        .or_else(|| capture.meta.object.clone());
    let label_text = label.clone().unwrap_or_else(|| "object".into());

    // 1. sample
    let t = Instant::now();
    let (choices, w) = sample_frames(capture, settings);
    warnings.extend(w);
    if choices.is_empty() {
        bail!("no frame of {file} has both color and depth to use");
    }
    let indices: Vec<usize> = choices.iter().map(|c| c.chosen).collect();
    timings.insert("sample".into(), ms(t));

    // 2. decode
    let t = Instant::now();
    let mut frames: Vec<RgbdFrame> = Vec::new();
    for (i, r) in indices.iter().zip(capture.load_frames(&indices)) {
        match r {
            Ok(f) => frames.push(f),
            Err(e) => warnings.warn(
                "decode",
                "frame_unreadable",
                format!("frame {i} is skipped: {e}"),
            ),
        }
    }
    if frames.is_empty() {
        bail!(
            "none of the {} sampled frames of {file} could be decoded",
            indices.len()
        );
    }
    timings.insert("decode".into(), ms(t));

    // Stage 1 (with a model): which tools.
    let mut trace = agent::Trace::default();
    let (tools, tools_reason): (Vec<Tool>, Option<String>) = match (&settings.tools, agent) {
        (ToolsSetting::Auto, Some(a)) => {
            let colors: Vec<&image::RgbImage> = frames.iter().map(|f| &f.color).collect();
            let (t, r) = a.select_tools(&colors, label.as_deref(), &mut trace);
            (t, Some(r))
        }
        (ToolsSetting::Auto, None) => (
            Tool::ALL.to_vec(),
            Some("geometry backend: no model chooses tools, so every tool's image is made for inspection".to_owned()),
        ),
        (ToolsSetting::None, _) => (Vec::new(), Some("--tools none: frames only (the paper's baseline)".to_owned())),
        (ToolsSetting::List(l), _) => (l.clone(), Some("fixed by --tools".to_owned())),
    };
    // Grounding (with a model or a Grounding DINO server): a box per frame, which the depth
    // detector then refines.
    let grounder = agent.filter(|a| match a.settings.detector {
        crate::vlm::config::Detector::Embedded => false,
        crate::vlm::config::Detector::Auto => tools.contains(&Tool::ObjectDetection),
        _ => true,
    });
    let boxes: Vec<Option<[f64; 4]>> = match grounder {
        Some(a) => {
            let views: Vec<(usize, &image::RgbImage)> =
                frames.iter().map(|f| (f.index, &f.color)).collect();
            a.ground(&views, &label_text, &mut trace)
        }
        None => vec![None; frames.len()],
    };
    let box_source = match grounder.map(|a| &a.settings.detector) {
        Some(crate::vlm::config::Detector::GroundingDino { .. }) => "grounding_dino_box",
        _ => "vlm_box",
    };
    let hints: Vec<TargetHint> = boxes
        .iter()
        .map(|b| TargetHint {
            roi: b.or(settings.hint.roi),
            point: settings.hint.point,
        })
        .collect();

    // 3. detect
    let t = Instant::now();
    let extrinsics: Vec<Isometry3<f64>> = frames
        .iter()
        .map(|f| f.color_from_depth.unwrap_or_else(Isometry3::identity))
        .collect();
    let mut segs = Vec::with_capacity(frames.len());
    for ((f, ext), hint) in frames.iter().zip(&extrinsics).zip(&hints) {
        let view = DepthView {
            depth: &f.depth,
            depth_k: &f.depth_k,
            color_k: &f.color_k,
            color_from_depth: ext,
        };
        segs.push(detect::segment(&view, hint, settings.seed ^ f.index as u64));
    }
    let mut chosen: Vec<Option<usize>> = segs
        .iter()
        .zip(&frames)
        .zip(&hints)
        .map(|((s, f), hint)| {
            s.as_ref()
                .and_then(|s| detect::choose(s, hint, &f.color_k, None))
        })
        .collect();
    // Across frames with poses, the target is the same object: re-choose outliers by the
    // median world position of the picks.
    if hints.iter().all(|h| h.roi.is_none()) && frames.iter().all(|f| f.world_from_camera.is_some())
    {
        let world: Vec<Vector3<f64>> = frames
            .iter()
            .zip(&segs)
            .zip(&chosen)
            .filter_map(|((f, s), c)| {
                let c = &s.as_ref()?.components[(*c)?];
                Some((f.world_from_camera? * Point3::from(Vector3::from(c.centroid))).coords)
            })
            .collect();
        if world.len() >= 3 {
            let med = |k: usize| {
                let mut v: Vec<f64> = world.iter().map(|p| p[k]).collect();
                crate::geometry::median(&mut v).unwrap_or(0.0)
            };
            let m = Vector3::new(med(0), med(1), med(2));
            for ((f, s), c) in frames.iter().zip(&segs).zip(chosen.iter_mut()) {
                let (Some(s), Some(pose)) = (s, f.world_from_camera) else {
                    continue;
                };
                let pc = pose.inverse() * Point3::from(m);
                if let Some(px) = f.color_k.project(&pc.coords) {
                    let again = detect::choose(s, &settings.hint, &f.color_k, Some(px));
                    if again.is_some() && again != *c {
                        tracing::info!(
                            "frame {}: target re-chosen to match the other views",
                            f.index
                        );
                        *c = again;
                    }
                }
            }
        }
    }
    // Where depth shows nothing (a transparent object), the plane-parallax color cue: needs
    // poses, a support plane, and depth sharing the color camera's optical centre.
    // Thumbnails at the depth grid's size, only when some frame needs the cue.
    let needed = chosen
        .iter()
        .zip(&segs)
        .any(|(c, s)| c.is_none() && s.is_some());
    let small: Vec<Option<(image::RgbImage, crate::geometry::Intrinsics)>> = frames
        .iter()
        .map(|f| {
            let usable = needed && f.world_from_camera.is_some() && f.color_from_depth.is_none();
            usable.then(|| {
                let (w, h) = (f.depth.width, f.depth.height);
                let img =
                    image::imageops::resize(&f.color, w, h, image::imageops::FilterType::Triangle);
                (img, f.color_k.scaled_to(w, h))
            })
        })
        .collect();
    let mut parallax: Vec<Option<Mask>> = vec![None; frames.len()];
    for (i, f) in frames.iter().enumerate() {
        let (Some(seg), None, Some((img, k)), Some(pose)) =
            (&segs[i], chosen[i], &small[i], f.world_from_camera)
        else {
            continue;
        };
        // Views spread around the capture, so that the regions the object hides from each of
        // them (their "ghosts") do not line up.
        let posed: Vec<usize> = (0..frames.len())
            .filter(|&j| j != i && small[j].is_some())
            .collect();
        let near: Vec<usize> = if posed.len() <= 4 {
            posed.clone()
        } else {
            (1..=4).map(|q| posed[(q * posed.len()) / 5]).collect()
        };
        let others: Vec<detect::ParallaxView<'_>> = near
            .iter()
            .filter_map(|&j| {
                let (img, k) = small[j].as_ref()?;
                Some(detect::ParallaxView {
                    color: img,
                    k: *k,
                    world_from_camera: frames[j].world_from_camera?,
                })
            })
            .collect();
        let this = detect::ParallaxView {
            color: img,
            k: *k,
            world_from_camera: pose,
        };
        let on_plane = detect::OnPlane {
            depth: &f.depth,
            threshold_m: seg.plane_threshold_m,
        };
        parallax[i] =
            detect::parallax_mask(&this, &seg.plane, &on_plane, &others, &hints[i], &f.color_k);
    }
    drop(small);
    let mut outputs: Vec<FrameOutput> = Vec::new();
    let mut masks_color: Vec<Option<Mask>> = Vec::new();
    for (k, ((((f, ext), seg), pick), cue)) in frames
        .iter()
        .zip(&extrinsics)
        .zip(&segs)
        .zip(&chosen)
        .zip(parallax)
        .enumerate()
    {
        let hint = &hints[k];
        let from_box = boxes[k].is_some();
        let view = DepthView {
            depth: &f.depth,
            depth_k: &f.depth_k,
            color_k: &f.color_k,
            color_from_depth: ext,
        };
        let mut out = FrameOutput {
            index: f.index,
            log_time_ns: f.log_time_ns,
            detection: None,
            scale: None,
            single_view_mass_kg: None,
        };
        let det = match (seg, pick) {
            (Some(s), Some(i)) => {
                let mut mask = detect::component_mask(s, *i);
                if let Some(r) = &hint.roi {
                    // The user's (or the model's) box bounds the object: what lies outside it
                    // is something else that touches it (a chair, the wall behind).
                    detect::clip_to_rect(&mut mask, &view, r, 0.1);
                }
                let c = &s.components[*i];
                let total: usize = s.components.iter().map(|c| c.pixels).sum();
                let bbox_px = if hint.roi.is_some() {
                    detect::mask_bbox_px(&mask, &view).unwrap_or(c.bbox_px)
                } else {
                    c.bbox_px
                };
                let partial = if hint.roi.is_some() {
                    mask.touches_border()
                } else {
                    c.touches_border
                };
                Some(Detection {
                    bbox_px,
                    score: c.pixels as f64 / total.max(1) as f64,
                    source: if from_box {
                        box_source
                    } else {
                        "depth_component"
                    }
                    .into(),
                    partial,
                    plane: s.plane,
                    plane_threshold_m: s.plane_threshold_m,
                    components: s.components.len(),
                    mask,
                })
            }
            (Some(s), None) if cue.is_some() => {
                let mask = cue.unwrap_or_default();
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
                    source: "color_parallax".into(),
                    partial: mask.touches_border(),
                    plane: s.plane,
                    plane_threshold_m: s.plane_threshold_m,
                    components: s.components.len(),
                    mask,
                })
            }
            (Some(s), None) if hint.roi.is_some() => {
                let r = hint.roi.unwrap_or_default();
                warnings.warn(
                    "detect",
                    "roi_fallback",
                    format!(
                        "frame {}: nothing stands out of the support plane in the {} box; the \
                         box itself is used as the object's mask",
                        f.index,
                        if from_box { "model's" } else { "--roi" }
                    ),
                );
                Some(Detection {
                    bbox_px: r,
                    score: 0.0,
                    source: "roi".into(),
                    partial: false,
                    plane: s.plane,
                    plane_threshold_m: s.plane_threshold_m,
                    components: s.components.len(),
                    mask: rect_on_depth_grid(&view, &r),
                })
            }
            (seg, _) => {
                let why = if seg.is_none() {
                    "too little depth to find a support plane"
                } else {
                    "nothing stands out of the support plane"
                };
                warnings.warn(
                    "detect",
                    "no_object",
                    format!("frame {}: no object found ({why})", f.index),
                );
                None
            }
        };
        let mask_color = det.as_ref().map(|d| {
            if d.source == "roi" {
                crate::geometry::raster::rect_mask(f.color_k.width, f.color_k.height, &d.bbox_px)
            } else {
                detect::mask_to_color(&d.mask, &view)
            }
        });
        if let Some(d) = &det {
            if d.partial {
                warnings.warn(
                    "detect",
                    "object_partially_outside",
                    format!(
                        "frame {}: the object touches the image border and may be cut off",
                        f.index
                    ),
                );
            }
        }
        out.detection = det;
        outputs.push(out);
        masks_color.push(mask_color);
    }
    if outputs.iter().all(|o| o.detection.is_none()) {
        bail!(
            "no object found in any of the {} sampled frames of {file}: nothing stands out of \
             the support plane (a transparent or very flat object?); give --roi X0,Y0,X1,Y1 \
             around it",
            outputs.len()
        );
    }
    timings.insert("detect".into(), ms(t));

    // 4. scale (per frame, at color resolution) and recording of the per-frame outputs.
    let t = Instant::now();
    let mut record_ms = 0u64;
    for ((f, out), mask_color) in frames.iter().zip(outputs.iter_mut()).zip(&masks_color) {
        let depth_color = f.depth_in_color();
        let tr = Instant::now();
        for r in recorders.iter_mut() {
            r.frame(capture, f, &depth_color)?;
        }
        record_ms += ms(tr);
        let (Some(det), Some(mask_color)) = (&out.detection, mask_color) else {
            continue;
        };
        match scale::measure(
            f.index,
            mask_color,
            &depth_color,
            &f.color_k,
            &det.plane,
            det.plane_threshold_m,
        ) {
            Ok(s) => {
                if s.through_object {
                    let why = if s.depth_valid_fraction < 0.25 {
                        format!(
                            "only {:.0}% of the mask has depth",
                            100.0 * s.depth_valid_fraction
                        )
                    } else {
                        format!(
                            "{:.0}% of the depth inside the mask lies on or behind the support plane",
                            100.0 * s.depth_behind_fraction
                        )
                    };
                    warnings.warn(
                        "scale",
                        "depth_through_object",
                        format!(
                            "frame {}: {why}: the depth passes through the object (transparent or \
                             reflective?); the extents use the mask's footprint on the plane",
                            f.index
                        ),
                    );
                } else if [&s.min_x, &s.max_x, &s.min_y, &s.max_y]
                    .iter()
                    .any(|p| p.depth_source.as_deref() != Some("patch5"))
                {
                    warnings.warn(
                        "scale",
                        "depth_holes",
                        format!("frame {}: an extreme point has no depth in its 5x5 patch; a wider patch was used or the extent is unknown", f.index),
                    );
                }
                out.scale = Some(s);
            }
            Err(e) => warnings.warn("scale", "scale_failed", format!("frame {}: {e}", f.index)),
        }
        let tr = Instant::now();
        for r in recorders.iter_mut() {
            r.detection(f, det, mask_color, &label_text)?;
            if let Some(s) = &out.scale {
                r.scale(f, s)?;
            }
        }
        record_ms += ms(tr);
    }
    timings.insert("scale".into(), ms(t).saturating_sub(record_ms));

    // 5. fuse
    let t = Instant::now();
    let fuse_frames: Vec<FuseFrame<'_>> = frames
        .iter()
        .zip(&extrinsics)
        .zip(&outputs)
        .filter_map(|((f, ext), o)| {
            let d = o.detection.as_ref()?;
            Some(FuseFrame {
                frame: f.index,
                view: DepthView {
                    depth: &f.depth,
                    depth_k: &f.depth_k,
                    color_k: &f.color_k,
                    color_from_depth: ext,
                },
                mask: &d.mask,
                plane: d.plane,
                world_from_camera: f.world_from_camera,
                through_object: o.scale.as_ref().is_some_and(|s| s.through_object),
            })
        })
        .collect();
    let fused = match fuse::fuse(&fuse_frames) {
        Ok(f) => {
            for d in &f.dropped_frames {
                warnings.warn(
                    "fuse",
                    "mask_inconsistent",
                    format!("frame {d}: its mask disagrees with the other views and was left out of the fusion"),
                );
            }
            Some(f)
        }
        Err(e) => {
            warnings.warn("fuse", "fusion_failed", format!("no volume: {e}"));
            None
        }
    };
    timings.insert("fuse".into(), ms(t));

    // 6. mass (geometry backend)
    let t = Instant::now();
    match &label {
        None => warnings.warn(
            "mass",
            "no_object_label",
            "no object label (--object, or `object` in the capture's metadata): the generic \
             density prior is used",
        ),
        Some(l) if mass::prior_for(l).1.is_none() => warnings.warn(
            "mass",
            "unknown_object_label",
            format!(
                "no density prior matches {l:?}: the generic prior is used, with a wide interval"
            ),
        ),
        _ => {}
    }
    let estimate = fused
        .as_ref()
        .map(|f| mass::estimate(label.as_deref(), f.volume_m3));
    let single_views: Vec<(usize, f64)> = fuse_frames
        .iter()
        .filter(|fr| !fr.through_object)
        .filter_map(|fr| {
            let one = FuseFrame {
                world_from_camera: None,
                ..*fr
            };
            let single = fuse::fuse(std::slice::from_ref(&one)).ok()?;
            Some((
                fr.frame,
                mass::estimate(label.as_deref(), single.volume_m3).mass_kg,
            ))
        })
        .collect();
    drop(fuse_frames);
    for (frame, kg) in single_views {
        if let Some(o) = outputs.iter_mut().find(|o| o.index == frame) {
            o.single_view_mass_kg = Some(kg);
        }
    }
    timings.insert("mass".into(), ms(t));

    // 7. prompt images: exactly what the model sees (or would see).
    let t = Instant::now();
    let reference = outputs
        .iter()
        .position(|o| {
            o.detection.as_ref().is_some_and(|d| !d.partial)
                && o.scale.as_ref().is_some_and(|s| !s.through_object)
        })
        .or_else(|| outputs.iter().position(|o| o.detection.is_some()));
    // In the reference order: the bounding-box image first, scale and cross-section last.
    let mut prompt_images: Vec<(Tool, &'static str, Vec<u8>)> = Vec::new();
    if let Some(r) = reference {
        let (f, o) = (&frames[r], &outputs[r]);
        if let (Some(det), Some(mask_color)) = (&o.detection, &masks_color[r]) {
            for tool in Tool::ALL.iter().filter(|t| tools.contains(t)) {
                let drawn = match tool {
                    Tool::ObjectDetection => Some(prompt::bbox_image(
                        &f.color,
                        det.bbox_px,
                        &label_text,
                        settings.prompt_max_side,
                    )),
                    Tool::ScaleEstimation => o.scale.as_ref().map(|s| {
                        prompt::scale_image(&f.color, mask_color, s, settings.prompt_max_side)
                    }),
                    Tool::CrossSection => {
                        // The image model's sheet when there is one; else the geometric one.
                        let generated =
                            agent.and_then(|a| a.cross_section(&f.color, det.bbox_px, &mut trace));
                        if let Some(img) = generated {
                            let format = if img.mime == "image/jpeg" {
                                "jpeg"
                            } else {
                                "png"
                            };
                            prompt_images.push((*tool, format, img.bytes));
                            continue;
                        }
                        fused.as_ref().and_then(|fu| {
                            prompt::cross_section_sheet(
                                &f.color,
                                det.bbox_px,
                                fu,
                                settings.prompt_max_side / 2,
                            )
                        })
                    }
                };
                let Some(img) = drawn else { continue };
                let (format, bytes) = if *tool == Tool::CrossSection {
                    ("png", crate::draw::encode_png(&img)?)
                } else {
                    ("jpeg", crate::draw::encode_jpeg(&img, 90)?)
                };
                prompt_images.push((*tool, format, bytes));
            }
        }
    }
    timings.insert("prompt".into(), ms(t));

    // Stage 2 (with a model): the mass from the frames and the tools' images.
    // One per decoded frame, in the same order.
    let mut frame_images: Vec<crate::vlm::Image> = Vec::new();
    let answer = match agent {
        Some(a) => {
            for f in &frames {
                frame_images.push(agent::frame_image(
                    &f.color,
                    a.settings.max_image_side,
                    format!("frame {}", f.index),
                )?);
            }
            let tool_images: Vec<crate::vlm::Image> = prompt_images
                .iter()
                .map(|(t, format, bytes)| crate::vlm::Image {
                    mime: format!("image/{format}"),
                    bytes: bytes.clone(),
                    label: t.name().to_owned(),
                })
                .collect();
            Some(a.mass(&frame_images, &tool_images, label.as_deref(), &mut trace))
        }
        None => None,
    };
    warnings.extend(trace.warnings.drain(..));

    // Summary.
    let used: Vec<&FrameOutput> = outputs.iter().filter(|o| o.scale.is_some()).collect();
    let med = |f: &dyn Fn(&ScaleResult) -> Option<f64>| {
        let mut v: Vec<f64> = used
            .iter()
            .filter_map(|o| o.scale.as_ref().and_then(f))
            .collect();
        crate::geometry::median(&mut v)
    };
    let extent = (!used.is_empty()).then(|| Extent {
        x: med(&|s: &ScaleResult| s.extent_x_m),
        y: med(&|s: &ScaleResult| s.extent_y_m),
    });
    let geometry_answer = estimate.as_ref().map(|e| {
        let f = fused.as_ref();
        format!(
            "Geometry estimate: enclosed volume {:.3e} m³ ({}, {} view{}) × effective density {:.0} \
             kg/m³ ({} {:.0} kg/m³ × fill {:.2}, prior {}). Answer: {} kg",
            e.volume_m3,
            f.map(|f| f.method.replace('_', " ")).unwrap_or_default(),
            f.map(|f| f.views).unwrap_or(0),
            if f.map(|f| f.views).unwrap_or(0) == 1 { "" } else { "s" },
            e.effective_density_kg_m3,
            e.material,
            e.density_kg_m3,
            e.fill,
            e.prior_key.as_deref().map(|k| format!("{k:?}")).unwrap_or_else(|| "generic".into()),
            format_kg(e.mass_kg)
        )
    });
    let true_mass = capture.meta.mass_kg;
    let geometry_mass = estimate.as_ref().map(|e| e.mass_kg);
    let (backend, model, mass_kg, interval, answer_text) = match (&answer, agent) {
        (Some(ans), Some(a)) => (
            a.backend().to_owned(),
            ans.model.clone(),
            ans.parsed.as_ref().map(|p| p.kg),
            ans.parsed
                .as_ref()
                .and_then(|p| p.range_kg)
                .map(|(lo, hi)| [lo, hi]),
            ans.text.clone(),
        ),
        _ => (
            "geometry".to_owned(),
            None,
            geometry_mass,
            estimate.as_ref().map(|e| e.interval_kg),
            geometry_answer,
        ),
    };
    let mut summary = Summary {
        capture: file.clone(),
        object: label.clone(),
        backend,
        model,
        frames_used: outputs
            .iter()
            .filter(|o| o.detection.is_some())
            .map(|o| o.index)
            .collect(),
        tools: prompt_images.iter().map(|p| p.0).collect(),
        tools_reason,
        bbox_px: reference.and_then(|r| outputs[r].detection.as_ref().map(|d| d.bbox_px)),
        extent_m: extent,
        size_m: fused.as_ref().map(|f| Size {
            length: f.length_m,
            width: f.width_m,
            height: f.height_m,
        }),
        volume_m3: fused.as_ref().map(|f| f.volume_m3),
        mass_kg,
        mass_interval_kg: interval,
        answer_text,
        parsed: mass_kg.is_some(),
        geometry_mass_kg: geometry_mass,
        reasoning: answer.as_ref().and_then(|a| a.reasoning.clone()),
        true_mass_kg: true_mass,
        mnre: match (mass_kg, true_mass) {
            (Some(m), Some(t)) if m > 0.0 && t > 0.0 => Some((m / t).min(t / m)),
            _ => None,
        },
        warnings: Vec::new(),
        timings_ms: BTreeMap::new(),
    };

    // Recording of the run-level outputs.
    let tr = Instant::now();
    let last_t = frames.last().map(|f| f.log_time_ns).unwrap_or(0);
    let ref_t = reference.map(|r| frames[r].log_time_ns).unwrap_or(last_t);
    for r in recorders.iter_mut() {
        for o in &outputs {
            if let Some(kg) = o.single_view_mass_kg {
                r.single_view_mass(o.index, o.log_time_ns, kg)?;
            }
        }
        if let Some(f) = &fused {
            r.fused(f)?;
        }
        for (tool, format, bytes) in &prompt_images {
            r.prompt_image(tool.name(), ref_t, format, bytes)?;
        }
        for (i, (f, img)) in frames.iter().zip(&frame_images).enumerate() {
            let format = if img.mime == "image/png" {
                "png"
            } else {
                "jpeg"
            };
            r.prompt_image(&format!("frame/{i}"), f.log_time_ns, format, &img.bytes)?;
        }
        for ex in &trace.exchanges {
            let t = ex
                .frame
                .and_then(|n| frames.iter().find(|f| f.index == n))
                .map(|f| f.log_time_ns)
                .unwrap_or(ref_t);
            r.vlm(ex, t)?;
        }
    }
    summary.warnings = warnings.as_slice().to_vec();
    let replay = Replay {
        summary,
        frames: outputs,
        fused,
        estimate,
        reference_frame: reference.map(|r| frames[r].index),
    };
    let md = estimate_markdown(&replay);
    let at = |w: &Warning| -> (usize, u64) {
        // Attach a frame warning to its frame on the timeline; the rest to the last frame.
        frames
            .iter()
            .find(|f| w.message.starts_with(&format!("frame {}:", f.index)))
            .map(|f| (f.index, f.log_time_ns))
            .unwrap_or((frames.last().map(|f| f.index).unwrap_or(0), last_t))
    };
    for r in recorders.iter_mut() {
        r.estimate(&replay, &md, last_t)?;
        for w in &replay.summary.warnings {
            r.warning(at(w), w)?;
        }
    }
    record_ms += ms(tr);
    let mut replay = replay;
    timings.insert("record".into(), record_ms);
    timings.insert("vlm".into(), trace.vlm_ms);
    timings.insert("total".into(), ms(t_total));
    replay.summary.timings_ms = timings;
    Ok(replay)
}

/// "0.352", "0.0027", "1.96": three significant digits.
pub fn format_kg(kg: f64) -> String {
    if kg <= 0.0 || !kg.is_finite() {
        return format!("{kg}");
    }
    let digits = (2 - kg.log10().floor() as i32).max(0) as usize;
    format!("{kg:.digits$}")
}

/// The estimate explained, for the viewer's reasoning panel.
pub fn estimate_markdown(replay: &Replay) -> String {
    let s = &replay.summary;
    let mut md = String::new();
    md.push_str("# Mass estimate (geometry backend)\n\n");
    md.push_str("No model was asked: the embedded estimator multiplies the fused volume by a density prior.\n\n");
    if let Some(f) = &replay.fused {
        md.push_str(&format!(
            "- **Volume**: {:.3e} m³ enclosed ({}; {} view(s){}).\n- **Size**: {} × {} × {} (length × width × height on the support plane).\n",
            f.volume_m3,
            f.method.replace('_', " "),
            f.views,
            f.shape_prior.as_ref().map(|p| format!(", {p} prior")).unwrap_or_default(),
            prompt::length_text(f.length_m),
            prompt::length_text(f.width_m),
            prompt::length_text(f.height_m),
        ));
    }
    if let Some(e) = &replay.estimate {
        md.push_str(&format!(
            "- **Density prior**: {} — {} at {:.0} kg/m³ × fill {:.2} = {:.0} kg/m³.\n",
            e.prior_key
                .as_deref()
                .map(|k| format!("\"{k}\""))
                .unwrap_or_else(|| "generic (no label matched)".into()),
            e.material,
            e.density_kg_m3,
            e.fill,
            e.effective_density_kg_m3
        ));
        md.push_str(&format!(
            "- **Mass**: **{} kg** (interval {}–{} kg).\n",
            format_kg(e.mass_kg),
            format_kg(e.interval_kg[0]),
            format_kg(e.interval_kg[1])
        ));
    }
    if let (Some(t), Some(r)) = (s.true_mass_kg, s.mnre) {
        md.push_str(&format!(
            "- **Ground truth**: {} kg (min ratio {:.3}).\n",
            format_kg(t),
            r
        ));
    }
    if let Some(x) = &s.extent_m {
        md.push_str(&format!(
            "- **Paper scale estimate** (median over frames): X {}, Y {}.\n",
            x.x.map(prompt::length_text).unwrap_or_else(|| "?".into()),
            x.y.map(prompt::length_text).unwrap_or_else(|| "?".into()),
        ));
    }
    if !s.warnings.is_empty() {
        md.push_str(&format!(
            "\n**{} warning(s)** — see the warnings panel.\n",
            s.warnings.len()
        ));
    }
    if let Some(a) = &s.answer_text {
        md.push_str(&format!("\n> {a}\n"));
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tool_names_round_trip() {
        for t in Tool::ALL {
            assert_eq!(Tool::parse(t.name()), Some(t));
        }
        assert_eq!(
            Tool::parse("Cross-sectional Image"),
            Some(Tool::CrossSection)
        );
        assert_eq!(Tool::parse("magic"), None);
    }

    #[test]
    fn kilograms_print_with_three_significant_digits() {
        assert_eq!(format_kg(0.35214), "0.352");
        assert_eq!(format_kg(0.0026604), "0.00266");
        assert_eq!(format_kg(1.9637), "1.96");
        assert_eq!(format_kg(12.34), "12.3");
    }
}
