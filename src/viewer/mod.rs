//! The Rerun adapter: entity paths (docs/contracts.md, the viewer), one log function per stage
//! output, and the layout, built in code and embedded in every recording.
//!
//! Timelines are `frame` (the capture's color frame index) and `log_time` (the MCAP log time);
//! the SDK's wall-clock `log_time` and `log_tick` are switched off.

use std::path::Path;

use rerun::blueprint::{
    Blueprint, BlueprintActivation, BlueprintPanel, Horizontal, SelectionPanel, Spatial2DView,
    Spatial3DView, Tabs, TextDocumentView, TextLogView, TimePanel, TimeSeriesView, Vertical,
};
use rerun::RecordingStream;

use crate::contracts::units::length_text;
use crate::contracts::{RgbdFrame, ScaleResult, Warning};
use crate::geometry::{isometry_parts, PlacedMask};

mod diff;
mod error;
mod meshes;
mod recorder;
mod serve;
mod text;

pub use diff::save_diff;
use error::Cause;
pub use error::{ViewerError, ViewerResult};
use meshes::primitive_strips;
pub use recorder::ViewerRecorder;
use serve::serve_recording;
pub use serve::{serve_rrd, Serve, Served};
pub use text::{estimate_markdown, exchange_markdown};

pub const APP_ID: &str = "physquant";

/// Entity paths of the viewer contract.
pub mod paths {
    pub const CAMERA: &str = "world/camera";
    pub const RGB: &str = "world/camera/rgb";
    pub const DEPTH: &str = "world/camera/depth";
    pub const MASK: &str = "world/camera/rgb/mask";
    pub const DETECTION: &str = "world/camera/rgb/detection";
    pub const SCALE_AXES: &str = "world/camera/rgb/scale_axes";
    pub const OBJECT_POINTS: &str = "world/object/points";
    pub const OBJECT_BOX: &str = "world/object/size";
    pub const OBJECT_PRIMITIVE: &str = "world/object/primitive";
    /// The largest the unseen side can be: where the camera saw free space behind it.
    pub const OBJECT_FREE_SPACE: &str = "world/object/free_space";
    pub const CROSS_SECTION: &str = "stages/cross_section";
    pub const VLM: &str = "stages/vlm";
    pub const GEOMETRY: &str = "stages/geometry";
    pub const GRASP: &str = "stages/grasp";
    pub const PROMPT: &str = "stages/prompt";
    pub const MASS: &str = "metrics/mass_kg";
    pub const MASS_PER_FRAME: &str = "metrics/mass_kg/single_view";
    pub const WARNINGS: &str = "stages/warnings";
}

pub const TIMELINE_FRAME: &str = "frame";
pub const TIMELINE_LOG_TIME: &str = "log_time";

/// Where the recording goes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Sink {
    Save(std::path::PathBuf),
    Spawn,
    Connect(String),
    /// Serve the recording over gRPC and Rerun's web viewer over HTTP, for a browser.
    Serve(Serve),
}

/// The layout: the camera view with its overlays, the 3D world, depth, and the stage panels.
pub fn blueprint() -> Blueprint {
    let camera = Spatial2DView::new("camera")
        .with_origin(paths::CAMERA)
        .with_contents([format!("{}/**", paths::RGB)]);
    let depth = Spatial2DView::new("depth")
        .with_origin(paths::CAMERA)
        .with_contents([paths::DEPTH.to_owned(), paths::DETECTION.to_owned()]);
    // The object, its size box and the camera; the whole-scene depth cloud would zoom the
    // view out to the table.
    let world = Spatial3DView::new("world")
        .with_origin("world")
        .with_contents(["+ world/**".to_owned(), format!("- {}", paths::DEPTH)]);
    let mass_doc = TextDocumentView::new("mass").with_origin(format!("{}/mass", paths::VLM));
    let tools_doc = TextDocumentView::new("tool selection")
        .with_origin(format!("{}/tool_selection", paths::VLM));
    let grounding_doc =
        TextDocumentView::new("grounding").with_origin(format!("{}/grounding", paths::VLM));
    let geometry_doc = TextDocumentView::new("geometry").with_origin(paths::GEOMETRY);
    let grasp_doc = TextDocumentView::new("grasp").with_origin(paths::GRASP);
    let sections = Spatial2DView::new("cross-section").with_origin(paths::CROSS_SECTION);
    let prompts = Spatial2DView::new("prompt images").with_origin(paths::PROMPT);
    let mass = TimeSeriesView::new("mass (kg)").with_origin("metrics");
    let warnings = TextLogView::new("warnings").with_origin(paths::WARNINGS);
    let left = Vertical::new([
        camera.into(),
        Horizontal::new([depth.into(), world.into()]).into(),
    ])
    .with_row_shares([0.6, 0.4]);
    let right = Vertical::new([
        Tabs::new([
            mass_doc.into(),
            tools_doc.into(),
            grounding_doc.into(),
            geometry_doc.into(),
            grasp_doc.into(),
            prompts.into(),
            sections.into(),
        ])
        .into(),
        Tabs::new([mass.into(), warnings.into()]).into(),
    ])
    .with_row_shares([0.62, 0.38]);
    Blueprint::new(Horizontal::new([left.into(), right.into()]).with_column_shares([0.62, 0.38]))
        .with_blueprint_panel(
            BlueprintPanel::new().with_state(rerun::blueprint::components::PanelState::Collapsed),
        )
        .with_selection_panel(
            SelectionPanel::new().with_state(rerun::blueprint::components::PanelState::Collapsed),
        )
        .with_time_panel(
            TimePanel::new().with_state(rerun::blueprint::components::PanelState::Collapsed),
        )
}

/// The layouts `viewer_layouts/` holds, by file name.
pub const LAYOUTS: &[&str] = &["replay.rbl"];

/// Writes every layout into `dir`.
pub fn write_layouts(dir: &Path) -> ViewerResult<Vec<std::path::PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|source| ViewerError::Folder {
        path: dir.to_path_buf(),
        source,
    })?;
    let path = dir.join(LAYOUTS[0]);
    write_layout(&path)?;
    Ok(vec![path])
}

/// Sends the layout to a recording as its active and default blueprint.
fn send_layout(rec: &RecordingStream) -> Result<(), rerun::RecordingStreamError> {
    blueprint().send(
        rec,
        BlueprintActivation {
            make_active: true,
            make_default: true,
        },
    )
}

/// Writes the layout as a `.rbl` file (a blueprint-only Rerun file).
pub fn write_layout(path: &Path) -> ViewerResult<()> {
    let (rec, storage) = rerun::RecordingStreamBuilder::new(APP_ID)
        .memory()
        .map_err(ViewerError::Memory)?;
    send_layout(&rec)?;
    rec.flush_blocking().ok();
    let msgs: Vec<_> = storage
        .take()
        .into_iter()
        .filter(|m| m.store_id().kind() == rerun::StoreKind::Blueprint)
        .collect();
    let unwritable = |source: Cause| ViewerError::Write {
        path: path.to_path_buf(),
        source,
    };
    let sink = rerun::sink::FileSink::new(path).map_err(|e| unwritable(error::flat(e)))?;
    for m in msgs {
        sink.send(m);
    }
    sink.flush_blocking(std::time::Duration::from_secs(10))
        .map_err(|e| unwritable(error::flat(e)))?;
    Ok(())
}

/// How a frame's depth goes to the viewer.
pub enum DepthShown<'a> {
    /// At the sensor's own resolution, placed on the color image by `[sx, sy, tx, ty]`
    /// ([`Intrinsics::pixels_in`](crate::geometry::Intrinsics::pixels_in)): the two cameras
    /// share their optical centre, so a scale and an offset are exact.
    Own {
        depth: &'a crate::geometry::DepthMap,
        in_color: [f64; 4],
    },
    /// Registered to the color pixels: the depth camera sits apart from the color camera (an
    /// extrinsic), so each point lands where its own parallax puts it.
    Registered(crate::geometry::DepthMap),
}

impl<'a> DepthShown<'a> {
    /// The depth image and its map onto the color pixels, `[sx, sy, tx, ty]`.
    fn placed(&self) -> (&crate::geometry::DepthMap, [f64; 4]) {
        match self {
            DepthShown::Own { depth, in_color } => (depth, *in_color),
            DepthShown::Registered(d) => (d, [1.0, 1.0, 0.0, 0.0]),
        }
    }

    pub fn of(frame: &'a RgbdFrame) -> Self {
        match frame.color_from_depth {
            None => DepthShown::Own {
                depth: &frame.depth,
                in_color: frame.depth_k.pixels_in(&frame.color_k),
            },
            Some(_) => DepthShown::Registered(frame.depth_in_color()),
        }
    }
}

/// Logs stage outputs to a recording.
pub struct Viewer {
    pub rec: RecordingStream,
}

impl Viewer {
    /// Opens a recording with the layout embedded.
    pub fn open(sink: &Sink, recording_name: &str) -> ViewerResult<Self> {
        let builder = rerun::RecordingStreamBuilder::new(APP_ID);
        let rec =
            match sink {
                Sink::Save(path) => builder.save(path).map_err(|e| ViewerError::Write {
                    path: path.clone(),
                    source: error::flat(e),
                })?,
                Sink::Spawn => builder.spawn().map_err(ViewerError::Spawn)?,
                Sink::Connect(url) => builder.connect_grpc_opts(url.clone()).map_err(|source| {
                    ViewerError::Connect {
                        url: url.clone(),
                        source,
                    }
                })?,
                Sink::Serve(serve) => serve_recording(builder, serve)?,
            };
        Self::with_recording(rec, recording_name)
    }

    /// A handle that keeps the servers of a served recording running after the replay.
    pub fn served(&self) -> Served {
        Served(Box::new(self.rec.clone()))
    }

    /// Wraps an existing recording (the tests use an in-memory one).
    pub fn with_recording(rec: RecordingStream, recording_name: &str) -> ViewerResult<Self> {
        rec.set_log_time_enabled(false);
        rec.set_log_tick_enabled(false);
        rec.send_recording_name(recording_name)
            .map_err(ViewerError::Log)?;
        send_layout(&rec).map_err(ViewerError::Log)?;
        rec.log_static(
            paths::MASK,
            &rerun::AnnotationContext::new([
                (
                    0,
                    "background",
                    rerun::Rgba32::from_unmultiplied_rgba(0, 0, 0, 0),
                ),
                (1, "target", rerun::Rgba32::from_rgb(250, 210, 40)),
            ]),
        )
        .map_err(ViewerError::Log)?;
        Ok(Self { rec })
    }

    fn at(&self, frame: usize, log_time_ns: u64) {
        self.rec.set_time_sequence(TIMELINE_FRAME, frame as i64);
        self.rec
            .set_timestamp_nanos_since_epoch(TIMELINE_LOG_TIME, log_time_ns as i64);
    }

    /// Camera (pinhole and pose), color, and depth as [`DepthShown`] says.
    pub fn frame(
        &self,
        frame: &RgbdFrame,
        color_encoded: Option<&[u8]>,
        depth: DepthShown<'_>,
    ) -> ViewerResult<()> {
        self.at(frame.index, frame.log_time_ns);
        let k = &frame.color_k;
        self.rec
            .log(
                paths::CAMERA,
                &rerun::Pinhole::from_focal_length_and_resolution(
                    [k.fx as f32, k.fy as f32],
                    [k.width as f32, k.height as f32],
                )
                .with_principal_point([k.cx as f32, k.cy as f32])
                .with_camera_xyz(rerun::components::ViewCoordinates::RDF)
                .with_image_plane_distance(0.15),
            )
            .map_err(ViewerError::Log)?;
        if let Some(pose) = &frame.world_from_camera {
            let (t, q) = isometry_parts(pose);
            self.rec
                .log(
                    paths::CAMERA,
                    &rerun::Transform3D::from_translation_rotation(
                        [t[0] as f32, t[1] as f32, t[2] as f32],
                        rerun::Quaternion::from_xyzw([
                            q[0] as f32,
                            q[1] as f32,
                            q[2] as f32,
                            q[3] as f32,
                        ]),
                    ),
                )
                .map_err(ViewerError::Log)?;
        }
        match color_encoded {
            Some(bytes) => self
                .rec
                .log(
                    paths::RGB,
                    &rerun::EncodedImage::from_file_contents(bytes.to_vec()),
                )
                .map_err(ViewerError::Log)?,
            None => {
                let img = frame.color.pixels()?;
                self.rec
                    .log(
                        paths::RGB,
                        &rerun::Image::from_rgb24(
                            img.as_raw().clone(),
                            [img.width(), img.height()],
                        ),
                    )
                    .map_err(ViewerError::Log)?
            }
        }
        // The depth pixels' place on the color image: Rerun's pixel (i, j) spans [i, i+1), so
        // a centre at integer u lies at u + 0.5 there.
        let (depth, [sx, sy, tx, ty]) = depth.placed();
        self.rec
            .log(
                paths::DEPTH,
                &rerun::Transform3D::from_translation_scale(
                    [
                        (tx + 0.5 - 0.5 * sx) as f32,
                        (ty + 0.5 - 0.5 * sy) as f32,
                        0.0,
                    ],
                    rerun::Scale3D::from([sx as f32, sy as f32, 1.0]),
                ),
            )
            .map_err(ViewerError::Log)?;
        // Millimetres; the float-to-int cast saturates at 0 and 65535.
        let mm: Vec<u8> = depth
            .data
            .iter()
            .flat_map(|z| ((z * 1000.0 + 0.5) as u16).to_ne_bytes())
            .collect();
        self.rec
            .log(
                paths::DEPTH,
                &rerun::DepthImage::from_gray16(mm, [depth.width, depth.height]).with_meter(1000.0),
            )
            .map_err(ViewerError::Log)?;
        Ok(())
    }

    /// The target's box (green) and, when a grounding model's box was kept beside the user's
    /// prompt, the model's box (magenta, labelled) in the same view.
    pub fn detection(
        &self,
        frame: usize,
        log_time_ns: u64,
        bbox: [f64; 4],
        label: &str,
        model_box: Option<[f64; 4]>,
    ) -> ViewerResult<()> {
        self.at(frame, log_time_ns);
        let mut boxes = vec![(bbox, label.to_owned(), rerun::Color::from_rgb(40, 220, 60))];
        if let Some(m) = model_box {
            boxes.push((
                m,
                "model's box (not used: the user's prompt is the target)".to_owned(),
                rerun::Color::from_rgb(240, 60, 220),
            ));
        }
        self.rec
            .log(
                paths::DETECTION,
                &rerun::Boxes2D::from_mins_and_sizes(
                    boxes.iter().map(|(b, _, _)| (b[0] as f32, b[1] as f32)),
                    boxes
                        .iter()
                        .map(|(b, _, _)| ((b[2] - b[0]) as f32, (b[3] - b[1]) as f32)),
                )
                .with_labels(boxes.iter().map(|(_, l, _)| l.clone()))
                .with_colors(boxes.iter().map(|(_, _, c)| *c)),
            )
            .map_err(ViewerError::Log)
    }

    /// The target's mask as its bounding box, placed on the color image by a translation
    /// (a 1920x1440 frame's mask is a small part of it).
    pub fn mask(&self, frame: usize, log_time_ns: u64, mask: &PlacedMask) -> ViewerResult<()> {
        self.at(frame, log_time_ns);
        let (w, h) = (mask.crop.width.max(1), mask.crop.height.max(1));
        let mut data: Vec<u8> = mask.crop.data.iter().map(|b| u8::from(*b)).collect();
        data.resize((w * h) as usize, 0);
        self.rec
            .log(
                paths::MASK,
                &rerun::Transform3D::from_translation([mask.x0 as f32, mask.y0 as f32, 0.0]),
            )
            .map_err(ViewerError::Log)?;
        self.rec
            .log(
                paths::MASK,
                &rerun::SegmentationImage::new(
                    data,
                    rerun::components::ImageFormat::segmentation(
                        [w, h],
                        rerun::datatypes::ChannelDatatype::U8,
                    ),
                )
                .with_opacity(0.35),
            )
            .map_err(ViewerError::Log)
    }

    pub fn scale(&self, frame: usize, log_time_ns: u64, s: &ScaleResult) -> ViewerResult<()> {
        self.at(frame, log_time_ns);
        let p = |e: &crate::contracts::ExtremePoint| (e.px[0] as f32, e.px[1] as f32);
        let fmt = |v: Option<f64>, a: &str| match v {
            Some(m) => format!("{a} {}", length_text(m)),
            None => format!("{a} ?"),
        };
        // X green, Y blue: the lines and the labelled points at their ends.
        let colors = [
            rerun::Color::from_rgb(40, 220, 60),
            rerun::Color::from_rgb(40, 110, 255),
        ];
        self.rec
            .log(
                paths::SCALE_AXES,
                &rerun::LineStrips2D::new([
                    vec![p(&s.min_x), p(&s.max_x)],
                    vec![p(&s.min_y), p(&s.max_y)],
                ])
                .with_colors(colors)
                .with_radii([rerun::Radius::new_ui_points(2.5)]),
            )
            .map_err(ViewerError::Log)?;
        // Each length at an end of its axis (the right end of X, the upper end of Y, clear of
        // the detection box's label below the box): a strip's label sits at its middle, where
        // the two axes cross and the labels overlap.
        self.rec
            .log(
                paths::SCALE_AXES,
                &rerun::Points2D::new([p(&s.max_x), p(&s.min_y)])
                    .with_colors(colors)
                    .with_labels([fmt(s.extent_x_m, "X"), fmt(s.extent_y_m, "Y")])
                    .with_radii([rerun::Radius::new_ui_points(4.0)]),
            )
            .map_err(ViewerError::Log)
    }

    /// The world's axes: z up for captures with poses (synthetic and imported captures use a
    /// z-up world); without poses the world is the camera's own frame (x right, y down, z
    /// forward).
    pub fn world_axes(&self, posed: bool) -> ViewerResult<()> {
        let axes = if posed {
            rerun::ViewCoordinates::RIGHT_HAND_Z_UP()
        } else {
            rerun::ViewCoordinates::RDF()
        };
        self.rec
            .log_static("world", &axes)
            .map_err(ViewerError::Log)
    }

    /// The estimated size as an oriented box on the support plane.
    pub fn object_box(
        &self,
        grid: &crate::geometry::VoxelGrid,
        size: [f64; 3],
        label: &str,
    ) -> ViewerResult<()> {
        use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
        let [a0, a1, a2] = grid.axes.map(Vector3::from);
        // Axis 0 of the grid is the footprint's length.
        let centre = grid.centre(0, 0, 0) - (a0 + a1 + a2) * (grid.voxel_m / 2.0)
            + a0 * (grid.dims[0] as f64 * grid.voxel_m / 2.0)
            + a1 * (grid.dims[1] as f64 * grid.voxel_m / 2.0)
            + a2 * (size[2] / 2.0);
        let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[a0, a1, a2]));
        let q = UnitQuaternion::from_rotation_matrix(&rot);
        self.rec
            .log_static(
                paths::OBJECT_BOX,
                &rerun::Boxes3D::from_centers_and_half_sizes(
                    [(centre.x as f32, centre.y as f32, centre.z as f32)],
                    [(
                        (size[0] / 2.0) as f32,
                        (size[1] / 2.0) as f32,
                        (size[2] / 2.0) as f32,
                    )],
                )
                .with_quaternions([rerun::Quaternion::from_xyzw([
                    q.i as f32, q.j as f32, q.k as f32, q.w as f32,
                ])])
                .with_labels([label.to_owned()])
                .with_colors([rerun::Color::from_rgb(250, 210, 40)]),
            )
            .map_err(ViewerError::Log)
    }

    /// A single view's fitted primitive as a wireframe: its outline at the base and the top
    /// and the lines between (rings for round shapes).
    /// `fit` says how it was found (its residual, or from its silhouette).
    pub fn object_primitive(&self, p: &crate::contracts::Primitive, fit: &str) -> ViewerResult<()> {
        let strips = primitive_strips(p);
        let label = format!(
            "{} {} x {} x {}, {fit}",
            p.kind.name().replace('_', " "),
            length_text(p.extents_m[0]),
            length_text(p.extents_m[1]),
            length_text(p.extents_m[2]),
        );
        let n = strips.len();
        self.rec
            .log_static(
                paths::OBJECT_PRIMITIVE,
                &rerun::LineStrips3D::new(strips)
                    .with_colors(vec![rerun::Color::from_rgb(250, 150, 40); n])
                    .with_labels(
                        std::iter::once(label).chain(std::iter::repeat_n(String::new(), n - 1)),
                    ),
            )
            .map_err(ViewerError::Log)
    }

    /// The free-space bound of a single view's unseen side: the primitive as deep as the
    /// camera's free space allows, as a dashed-looking thin wireframe.
    pub fn object_free_space(&self, p: &crate::contracts::Primitive) -> ViewerResult<()> {
        let Some(h) = &p.hidden else {
            return Ok(());
        };
        let Some(bound) = h.bound_m.filter(|b| *b > h.chosen_m * 1.01) else {
            return Ok(());
        };
        // The primitive grown along its hidden axis to the bound, its near side in place.
        let mut q = p.clone();
        let axis = nalgebra::Vector3::from(p.axes[h.axis]);
        let base = nalgebra::Vector3::from(p.base_centre_m);
        let away = if base.dot(&axis) >= 0.0 { 1.0 } else { -1.0 };
        let shift = axis * (0.5 * (bound - h.chosen_m) * away);
        q.base_centre_m = [base.x + shift.x, base.y + shift.y, base.z + shift.z];
        q.extents_m[h.axis] = bound;
        let strips = primitive_strips(&q);
        let n = strips.len();
        let label = format!(
            "free-space bound: at most {} deep ({} seen, {} used)",
            length_text(bound),
            length_text(h.seen_m),
            length_text(h.chosen_m)
        );
        self.rec
            .log_static(
                paths::OBJECT_FREE_SPACE,
                &rerun::LineStrips3D::new(strips)
                    .with_colors(vec![rerun::Color::from_rgb(160, 160, 170); n])
                    .with_radii(vec![rerun::Radius::new_ui_points(0.5); n])
                    .with_labels(
                        std::iter::once(label).chain(std::iter::repeat_n(String::new(), n - 1)),
                    ),
            )
            .map_err(ViewerError::Log)
    }

    pub fn object_points(&self, points: &[[f32; 3]]) -> ViewerResult<()> {
        self.rec
            .log_static(
                paths::OBJECT_POINTS,
                &rerun::Points3D::new(points.iter().copied())
                    .with_colors([rerun::Color::from_rgb(120, 190, 255)])
                    .with_radii([rerun::Radius::new_ui_points(2.0)]),
            )
            .map_err(ViewerError::Log)
    }

    pub fn image_png(&self, path: &str, png: &[u8]) -> ViewerResult<()> {
        self.rec
            .log_static(path, &rerun::EncodedImage::from_file_contents(png.to_vec()))
            .map_err(ViewerError::Log)
    }

    pub fn markdown(&self, path: &str, md: &str) -> ViewerResult<()> {
        self.rec
            .log_static(path, &rerun::TextDocument::from_markdown(md))
            .map_err(ViewerError::Log)
    }

    pub fn mass(&self, path: &str, frame: usize, log_time_ns: u64, kg: f64) -> ViewerResult<()> {
        self.at(frame, log_time_ns);
        self.rec
            .log(path, &rerun::Scalars::new([kg]))
            .map_err(ViewerError::Log)
    }

    /// A warning on the timeline at the frame it concerns.
    pub fn warning(&self, at: (usize, u64), w: &Warning) -> ViewerResult<()> {
        let text = format!("[{}/{}] {}", w.stage, w.code, w.message);
        self.at(at.0, at.1);
        self.rec
            .log(
                paths::WARNINGS,
                &rerun::TextLog::new(text).with_level(rerun::TextLogLevel::WARN),
            )
            .map_err(ViewerError::Log)
    }

    pub fn finish(self) -> ViewerResult<()> {
        self.rec
            .flush_blocking()
            .map_err(|e| ViewerError::Finish(Box::new(e)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contracts::FrameColor;
    use crate::geometry::{DepthMap, Intrinsics};

    fn frame(color_from_depth: Option<nalgebra::Isometry3<f64>>) -> RgbdFrame {
        let color_k = Intrinsics {
            width: 640,
            height: 480,
            fx: 532.6,
            fy: 532.6,
            cx: 319.5,
            cy: 239.5,
        };
        let depth_k = color_k.scaled_to(256, 192);
        let mut depth = DepthMap::new(256, 192);
        depth.data.fill(0.8);
        RgbdFrame {
            index: 0,
            pair: 0,
            log_time_ns: 0,
            color: FrameColor::decoded(image::RgbImage::new(640, 480)),
            color_k,
            depth,
            depth_k,
            color_from_depth,
            world_from_camera: None,
            color_frame_id: "camera".into(),
            source: Vec::new(),
        }
    }

    #[test]
    fn depth_goes_at_its_own_resolution_unless_the_cameras_sit_apart() {
        // One optical centre: the sensor's 256 x 192, scaled by 2.5 onto the color image.
        let f = frame(None);
        let DepthShown::Own { depth, in_color } = DepthShown::of(&f) else {
            panic!("registered although the cameras share their centre");
        };
        assert_eq!((depth.width, depth.height), (256, 192));
        assert!((in_color[0] - 2.5).abs() < 1e-9 && (in_color[1] - 2.5).abs() < 1e-9);
        // A baseline between them: registered, at the color resolution.
        let apart = nalgebra::Isometry3::translation(0.015, 0.0, 0.0);
        let f = frame(Some(apart));
        let DepthShown::Registered(d) = DepthShown::of(&f) else {
            panic!("placed by a scale although the cameras sit 15 mm apart");
        };
        assert_eq!((d.width, d.height), (640, 480));
    }
}
