//! What each stage gives: detections, scale measurements, the fused shape, the mass
//! estimate, the per-frame record and the `replay --json` summary. Unknown values are null,
//! never absent.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::frame::EncodedImage;
use super::warning::{named_enum, Warning};
use super::{Backend, PromptSet, Tool};
use crate::geometry::{Mask, PlacedMask, Plane, VoxelGrid};

named_enum! {
    /// A timed stage of a replay: the keys of the summary's `timings_ms`, in the order they run
    /// (`vlm` is the model calls' time, `total` the whole run's).
    pub enum Stage {
        Sample = "sample",
        Decode = "decode",
        Detect = "detect",
        Scale = "scale",
        Record = "record",
        Fuse = "fuse",
        Mass = "mass",
        Prompt = "prompt",
        Vlm = "vlm",
        Total = "total",
    }
}

named_enum! {
    /// Where a frame's target mask came from.
    pub enum DetectionSource {
        /// A component of what stands on the support plane (the embedded depth detector).
        DepthComponent = "depth_component",
        /// A model's box, refined by the depth mask.
        VlmBox = "vlm_box",
        /// Grounding DINO's box, refined by the depth mask.
        GroundingDinoBox = "grounding_dino_box",
        /// The plane-parallax color cue (a transparent object depth cannot see).
        ColorParallax = "color_parallax",
        /// The user's (or a model's) box itself: depth showed nothing there.
        Roi = "roi",
        /// The graph cut of color and depth inside the user's box or around the user's point.
        BoxCut = "box_cut",
    }
}

named_enum! {
    /// Which prompt defined a frame's target.
    pub enum TargetFrom {
        /// The user's `--roi` (or a manifest's `roi`).
        UserRoi = "user_roi",
        /// The user's `--point`.
        UserPoint = "user_point",
        /// A grounding model's (or Grounding DINO's) box: nobody gave a prompt.
        Model = "model",
        /// No prompt: the embedded depth detector chose the target.
        Detector = "detector",
    }
}

named_enum! {
    /// Where an extreme point's depth came from.
    pub enum DepthSource {
        /// PhysQuantAgent's 5x5 median.
        Patch5 = "patch5",
        /// An 11x11 median, after a hole in the 5x5 patch.
        Patch11 = "patch11",
        /// The support plane under the object (depth passes through it).
        Plane = "plane",
    }
}

named_enum! {
    /// How a frame's extents were measured.
    pub enum ScaleMethod {
        Depth = "depth",
        /// The mask's footprint on the support plane (depth passes through the object).
        PlaneFootprint = "plane_footprint",
    }
}

named_enum! {
    /// How the views were combined.
    pub enum FuseMethod {
        VoxelCarving = "voxel_carving",
        /// Carving by silhouettes alone (depth unusable).
        SilhouetteCarving = "silhouette_carving",
        SingleView = "single_view",
        /// Posed views all on one side of the object: the prompt view's primitive, fitted to
        /// every view's points inside the carved hull and no larger than the hull.
        PrimitiveInHull = "primitive_in_hull",
        /// One view whose depth passes through a round thing (a glass, a clear cup): the
        /// upright cylinder its silhouette bounds on the support plane, no points fitted.
        SilhouetteOnPlane = "silhouette_on_plane",
    }
}

named_enum! {
    /// The primitive fitted to a single view's visible surface.
    pub enum PrimitiveKind {
        /// An oriented box standing on the support plane.
        Box = "box",
        UprightCylinder = "upright_cylinder",
        /// A cylinder lying on the plane, its axis along the first extent.
        LyingCylinder = "lying_cylinder",
        /// A sphere (or, with unequal extents, an ellipsoid) resting on the plane.
        Sphere = "sphere",
        /// The footprint's convex hull raised to the height: only what is seen.
        Hull = "hull",
    }
}

/// A single view's fitted primitive, in the frame of the support plane it stands on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Primitive {
    pub kind: PrimitiveKind,
    /// RMS distance of the visible points to the primitive's surface.
    pub residual_m: f64,
    /// Centre of the footprint on the plane, in the plane's (camera or world) frame.
    pub base_centre_m: [f64; 3],
    /// Unit axes: the first extent's direction, across it, and up (the plane's normal).
    pub axes: [[f64; 3]; 3],
    /// Full lengths along the axes.
    pub extents_m: [f64; 3],
    /// Height of its base above the support plane: 0 when it stands on the plane, the
    /// height of what it rests on otherwise (a can on a can).
    #[serde(default)]
    pub base_height_m: f64,
    /// The extent the view cannot see (its depth along the line of sight), and how it was
    /// chosen.
    #[serde(default)]
    pub hidden: Option<HiddenExtent>,
    /// Fits that were refused, with why.
    #[serde(default)]
    pub refused: Vec<RefusedFit>,
    /// For a cylinder, the share of it that the thing's profile fills: less than 1 where it
    /// narrows at its top (upright: a bottle's shoulder, neck and cap above the highest height
    /// the view sees it as wide as its body) or at an end (lying); null for the other kinds.
    #[serde(default)]
    pub profile_fill: Option<f64>,
    /// Where the cylinder narrows, each slice's width as a share of the body's, in equal
    /// slices from the base up (upright) or along the first axis (lying); null where it
    /// does not narrow.
    #[serde(default)]
    pub profile_widths: Option<Vec<f64>>,
    /// For a circular thing's upright cylinder widened to its silhouette, the width its fit to
    /// the visible arc gave and the width the rays grazing its sides give; null otherwise.
    #[serde(default)]
    pub widened: Option<Widened>,
    /// For a flat thing within the support plane's noise (its depth flagged as passing
    /// through it, its label not round), the thickness used and the range it lies in; null
    /// otherwise.
    #[serde(default)]
    pub flat: Option<FlatThickness>,
}

/// The thickness of a flat thing whose points lie within the plane's noise
/// ([`Primitive::flat`]): between their median height (at least a millimetre) and their 90th
/// percentile, taken at the geometric middle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FlatThickness {
    pub thickness_m: f64,
    pub low_m: f64,
    pub high_m: f64,
}

/// An upright cylinder widened to its silhouette ([`Primitive::widened`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Widened {
    /// The width of the fit to the visible arc.
    pub fitted_m: f64,
    /// The width the rays grazing its sides give, the one used.
    pub silhouette_m: f64,
}

named_enum! {
    /// How the hidden extent of a single view was chosen.
    pub enum HiddenFrom {
        /// The silhouette: the far edge of a visible top face (where free space begins).
        Silhouette = "silhouette",
        /// The label's shape class: a round thing is as deep as it is wide.
        LabelShape = "label_shape",
        /// The fit itself (a circle's arc, a sphere's cap).
        Fit = "fit",
        /// Nothing tells: what is seen, with the interval up to the free-space bound.
        Unknown = "unknown",
    }
}

/// The extent along the line of sight of a single view.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HiddenExtent {
    /// Which of the primitive's axes (0 or 1) it is.
    pub axis: usize,
    /// What the visible points span along it.
    pub seen_m: f64,
    /// The largest extent the camera's free space and the prompt box allow (null: unbounded).
    pub bound_m: Option<f64>,
    /// The extent used.
    pub chosen_m: f64,
    pub from: HiddenFrom,
}

/// A primitive fit that was not used, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RefusedFit {
    pub kind: PrimitiveKind,
    pub reason: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExtremePoint {
    /// Color pixel (u, v).
    pub px: [f64; 2],
    /// Depth used for it, metres.
    pub depth_m: Option<f64>,
    /// Where the depth came from.
    pub depth_source: Option<DepthSource>,
    /// Back-projected point in the color camera frame.
    pub point_m: Option<[f64; 3]>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScaleResult {
    pub frame: usize,
    pub min_x: ExtremePoint,
    pub max_x: ExtremePoint,
    pub min_y: ExtremePoint,
    pub max_y: ExtremePoint,
    /// The X and Y extents with both corrections.
    pub extent_x_m: Option<f64>,
    pub extent_y_m: Option<f64>,
    /// The literal paper values: image-plane lengths between the eroded extreme points.
    pub literal_x_m: Option<f64>,
    pub literal_y_m: Option<f64>,
    /// Share of mask pixels with depth.
    pub depth_valid_fraction: f64,
    /// Share of the valid depths inside the mask that lie on or behind the support plane.
    pub depth_behind_fraction: f64,
    pub through_object: bool,
    pub method: ScaleMethod,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fused {
    pub method: FuseMethod,
    /// For single views: the primitive whose volume is used.
    pub primitive: Option<Primitive>,
    /// Outer surface area of the envelope (for the container walls of the mass model).
    pub surface_m2: f64,
    /// Enclosed volume (cavities filled).
    pub volume_m3: f64,
    /// The range of volumes the views allow (a single view's hidden extent from what is seen
    /// to the free-space bound); null when the volume is measured all round.
    #[serde(default)]
    pub volume_range_m3: Option<[f64; 2]>,
    /// The carved volume before filling (multi-view only).
    pub carved_volume_m3: Option<f64>,
    pub length_m: f64,
    pub width_m: f64,
    pub height_m: f64,
    pub voxel_m: Option<f64>,
    pub views: usize,
    /// Frames left out because their mask disagreed with the other views.
    pub dropped_frames: Vec<usize>,
    /// Support plane in the world frame (multi-view) or the camera frame (single view).
    pub plane: Plane,
    #[serde(skip)]
    pub grid: Option<VoxelGrid>,
    /// The carved grid before slice filling (shows the cavities the views revealed).
    #[serde(skip)]
    pub carved: Option<VoxelGrid>,
    /// Surface points in the world (or camera) frame, for the viewer.
    #[serde(skip)]
    pub points: Vec<[f32; 3]>,
}

/// The geometry backend's estimate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MassEstimate {
    pub mass_kg: f64,
    pub interval_kg: [f64; 2],
    pub volume_m3: f64,
    pub material: String,
    pub density_kg_m3: f64,
    pub fill: f64,
    pub effective_density_kg_m3: f64,
    /// The table key that matched ("mug"), what the label was read as ("box of sugar",
    /// "plastic bowl"), or null for the generic prior.
    pub prior_key: Option<String>,
    pub label: Option<String>,
}

impl TargetFrom {
    fn detector() -> Self {
        Self::Detector
    }
}

/// One frame's target in the summary: which box it used and where that box came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameTarget {
    pub frame: usize,
    /// Which prompt defined the target (the `box_from` of the contract).
    pub box_from: TargetFrom,
    /// The target's box as found (the mask's box).
    pub bbox_px: [f64; 4],
    /// The prompt box it was cut in (null for a point or no prompt).
    pub prompt_box_px: Option<[f64; 4]>,
    /// A grounding model's box beside the user's prompt (null when none was asked).
    pub model_box_px: Option<[f64; 4]>,
    /// How it was separated from its neighbours (null without a cut).
    pub separation: Option<String>,
}

/// How the target was told apart from what touches it (the graph cut's surface patches).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Separation {
    /// Surface patches the target was made of.
    pub target_patches: usize,
    /// Patches of other objects set apart at concave creases and depth steps.
    pub neighbour_patches: usize,
    /// Share of the cut's cells in a concave crease band.
    pub crease_share: f64,
    /// Height above the support plane of what the target stands on, when it stands on
    /// another object (a can on a can): its size is measured from there.
    #[serde(default)]
    pub rests_on_m: Option<f64>,
}

impl Separation {
    /// The cut was by colour alone: no surface patch of the target's own, because the depth
    /// in the box did not see it.
    pub fn by_colour_alone(&self) -> bool {
        self.target_patches == 0
    }

    /// One line for people.
    pub fn describe(&self) -> String {
        let base = match (self.target_patches, self.neighbour_patches) {
            _ if self.by_colour_alone() => {
                "colour alone: the depth in the box shows no surface of its own (it sees \
                       through the target, or the target is too flat to stand out)"
                    .to_owned()
            }
            (t, 0) => format!("{t} surface patch(es) of its own; no neighbour touches it"),
            (t, n) => format!(
                "{t} surface patch(es) of its own; {n} of neighbouring objects set apart at \
                 concave creases and depth steps"
            ),
        };
        match self.rests_on_m {
            Some(h) => format!(
                "{base}; it stands on another object, cut at the contact {:.1} cm above the plane",
                h * 100.0
            ),
            None => base,
        }
    }
}

/// What detection found in one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    pub bbox_px: [f64; 4],
    /// Share of what stands on the plane that belongs to the target (1: the only thing).
    pub score: f64,
    pub source: DetectionSource,
    /// The mask touches the image border: part of the object may be outside the frame.
    pub partial: bool,
    pub plane: Plane,
    pub plane_threshold_m: f64,
    pub components: usize,
    /// How the target was separated from its neighbours (the graph cut of a prompt).
    #[serde(default)]
    pub separation: Option<Separation>,
    /// A grounding model's box for this frame when the user's prompt defined the target
    /// (shown beside it, never put in its place).
    #[serde(default)]
    pub model_box_px: Option<[f64; 4]>,
    /// The prompt box the target was cut in (the user's or the model's), which bounds it.
    #[serde(default)]
    pub prompt_box_px: Option<[f64; 4]>,
    /// Which prompt defined the target.
    #[serde(default = "TargetFrom::detector")]
    pub target_from: TargetFrom,
    /// Target mask on the depth grid.
    #[serde(skip)]
    pub mask: Mask,
    /// The same mask in color pixels (what the viewer shows and the scale stage measures),
    /// kept as its bounding box.
    #[serde(skip)]
    pub mask_color: PlacedMask,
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

/// The `replay --json` summary (docs/contracts.md); unknown values are null, never absent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub capture: String,
    pub object: Option<String>,
    pub backend: Backend,
    pub model: Option<String>,
    /// The prompt set the model was sent (null for the geometry backend).
    pub prompts: Option<PromptSet>,
    pub frames_used: Vec<usize>,
    pub tools: Vec<Tool>,
    pub tools_reason: Option<String>,
    pub bbox_px: Option<[f64; 4]>,
    pub extent_m: Option<Extent>,
    pub size_m: Option<Size>,
    /// A single view's fitted primitive (null when views were fused).
    pub primitive: Option<Primitive>,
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
    pub timings_ms: BTreeMap<Stage, u64>,
    /// The grip-force plan of `--gripper` (null without one).
    #[serde(default)]
    pub grasp: Option<super::grasp::GraspPlan>,
    /// How the reference frame's target was separated from its neighbours (null without a
    /// prompt's cut).
    #[serde(default)]
    pub separation: Option<String>,
    /// Each frame's target: which box it used, where the box came from, a model's box beside
    /// the user's.
    #[serde(default)]
    pub detections: Vec<FrameTarget>,
}

/// What a prompt image is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PromptKind {
    /// A tool's image (the bounding box, the scale axes, the cross-section sheet).
    Tool(Tool),
    /// The n-th sampled frame, resized, as the model sees it.
    Frame(usize),
}

impl PromptKind {
    /// `object_detection`, ..., or `frame/<n>` (the run file's topic suffix).
    pub fn name(self) -> String {
        match self {
            Self::Tool(t) => t.name().to_owned(),
            Self::Frame(n) => format!("frame/{n}"),
        }
    }

    pub fn tool(self) -> Option<Tool> {
        match self {
            Self::Tool(t) => Some(t),
            Self::Frame(_) => None,
        }
    }
}

/// An image exactly as a model is (or would be) shown it.
#[derive(Debug, Clone, PartialEq)]
pub struct PromptImage {
    pub kind: PromptKind,
    /// When it is shown on the timeline: its frame's log time.
    pub log_time_ns: u64,
    pub image: EncodedImage,
}
