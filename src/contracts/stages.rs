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
    /// Where an extreme point's depth came from.
    pub enum DepthSource {
        /// The paper's 5x5 median.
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
    pub timings_ms: BTreeMap<String, u64>,
    /// The grip-force plan of `--gripper` (null without one).
    #[serde(default)]
    pub grasp: Option<super::grasp::GraspPlan>,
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
