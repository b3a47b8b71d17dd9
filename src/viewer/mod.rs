//! The Rerun adapter: entity paths (docs/contracts.md, the viewer), one log function per stage
//! output, and the layout, built in code and embedded in every recording.
//!
//! Timelines are `frame` (the capture's color frame index) and `log_time` (the MCAP log time);
//! the SDK's wall-clock `log_time` and `log_tick` are switched off.

use std::path::Path;

use anyhow::Context as _;
use rayon::prelude::*;
use rerun::blueprint::{
    Blueprint, BlueprintActivation, BlueprintPanel, Horizontal, SelectionPanel, Spatial2DView,
    Spatial3DView, Tabs, TextDocumentView, TextLogView, TimePanel, TimeSeriesView, Vertical,
};
use rerun::RecordingStream;

use crate::contracts::model::{Exchange, Stage};
use crate::contracts::stages::{PromptImage, PromptKind};
use crate::contracts::units::{format_kg, length_text, truncate};
use crate::contracts::{
    Backend, Detection, FrameOutput, FuseMethod, Fused, RgbdFrame, ScaleResult, Tool, Warning,
};
use crate::geometry::{isometry_parts, Mask};
use crate::pipeline::agent::answers;
use crate::pipeline::summary::{geometry_answer, min_ratio};
use crate::pipeline::{Recorder, Replay};

pub const APP_ID: &str = "physquant";

/// The wireframe of a primitive: polylines in its plane's frame.
fn primitive_strips(p: &crate::contracts::Primitive) -> Vec<Vec<[f32; 3]>> {
    use crate::contracts::PrimitiveKind;
    use nalgebra::Vector3;
    let [e1, e2, up] = p.axes.map(Vector3::from);
    let base = Vector3::from(p.base_centre_m);
    let [l, w, h] = p.extents_m;
    let at = |x: f64, y: f64, z: f64| {
        let v = base + e1 * x + e2 * y + up * z;
        [v.x as f32, v.y as f32, v.z as f32]
    };
    let ring = |f: &dyn Fn(f64) -> [f32; 3]| -> Vec<[f32; 3]> {
        (0..=48)
            .map(|i| f(i as f64 / 48.0 * std::f64::consts::TAU))
            .collect()
    };
    let (a, b) = (l / 2.0, w / 2.0);
    match p.kind {
        PrimitiveKind::Box | PrimitiveKind::Hull => {
            let corners = [(-a, -b), (a, -b), (a, b), (-a, b), (-a, -b)];
            let mut out = vec![
                corners.iter().map(|(x, y)| at(*x, *y, 0.0)).collect(),
                corners.iter().map(|(x, y)| at(*x, *y, h)).collect(),
            ];
            out.extend(
                corners[..4]
                    .iter()
                    .map(|(x, y)| vec![at(*x, *y, 0.0), at(*x, *y, h)]),
            );
            out
        }
        PrimitiveKind::UprightCylinder => {
            let mut out = vec![
                ring(&|t| at(a * t.cos(), b * t.sin(), 0.0)),
                ring(&|t| at(a * t.cos(), b * t.sin(), h)),
            ];
            out.extend((0..4).map(|k| {
                let t = k as f64 * std::f64::consts::FRAC_PI_2;
                vec![
                    at(a * t.cos(), b * t.sin(), 0.0),
                    at(a * t.cos(), b * t.sin(), h),
                ]
            }));
            out
        }
        PrimitiveKind::LyingCylinder => {
            let r = h / 2.0;
            let mut out = vec![
                ring(&|t| at(-a, b * t.cos(), r + r * t.sin())),
                ring(&|t| at(a, b * t.cos(), r + r * t.sin())),
            ];
            out.extend((0..4).map(|k| {
                let t = k as f64 * std::f64::consts::FRAC_PI_2;
                vec![
                    at(-a, b * t.cos(), r + r * t.sin()),
                    at(a, b * t.cos(), r + r * t.sin()),
                ]
            }));
            out
        }
        PrimitiveKind::Sphere => {
            let r = h / 2.0;
            vec![
                ring(&|t| at(a * t.cos(), b * t.sin(), r)),
                ring(&|t| at(a * t.cos(), 0.0, r + r * t.sin())),
                ring(&|t| at(0.0, b * t.cos(), r + r * t.sin())),
            ]
        }
    }
}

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

/// Where a served recording is watched from a browser.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Serve {
    /// The address both servers listen on (127.0.0.1 unless asked otherwise).
    pub bind: String,
    pub web_port: u16,
    pub grpc_port: u16,
}

impl Serve {
    /// The host a browser reaches the servers by: the bound address, or this machine's name
    /// when bound to every interface.
    fn host(&self) -> String {
        if self.bind == "0.0.0.0" || self.bind == "::" {
            std::fs::read_to_string("/proc/sys/kernel/hostname")
                .map(|h| h.trim().to_owned())
                .ok()
                .filter(|h| !h.is_empty())
                .unwrap_or_else(|| "127.0.0.1".to_owned())
        } else if self.bind.contains(':') {
            format!("[{}]", self.bind)
        } else {
            self.bind.clone()
        }
    }

    /// The recording's gRPC address, as the viewer connects to it.
    pub fn grpc_url(&self) -> String {
        format!("rerun+http://{}:{}/proxy", self.host(), self.grpc_port)
    }

    /// The page to open: the web viewer, told where the recording is.
    pub fn page_url(&self) -> String {
        let encoded: String = self
            .grpc_url()
            .bytes()
            .map(|b| {
                if b.is_ascii_alphanumeric() {
                    (b as char).to_string()
                } else {
                    format!("%{b:02X}")
                }
            })
            .collect();
        format!("http://{}:{}/?url={encoded}", self.host(), self.web_port)
    }
}

/// Keeps a served recording's servers running while it is held.
pub struct Served(#[allow(dead_code)] Box<dyn std::any::Any>);

/// Fails, naming the flag, when a port to serve on is taken (the servers would only log it).
fn port_free(bind: &str, port: u16, flag: &str) -> anyhow::Result<()> {
    std::net::TcpListener::bind((bind, port))
        .map(drop)
        .with_context(|| format!("cannot serve on {bind}:{port} ({flag})"))
}

/// Starts the web viewer's HTTP server, pointed at the recording's gRPC address.
fn serve_page(serve: &Serve) -> anyhow::Result<()> {
    let web = rerun::serve_web_viewer(rerun::web_viewer::WebViewerConfig {
        bind_ip: serve.bind.clone(),
        web_port: serve.web_port.into(),
        connect_to: vec![serve.grpc_url()],
        open_browser: false,
        ..Default::default()
    })
    .with_context(|| {
        format!(
            "cannot serve the web viewer on {}:{} (--web-port)",
            serve.bind, serve.web_port
        )
    })?;
    web.detach();
    Ok(())
}

fn server_options(serve: &Serve) -> rerun::ServerOptions {
    rerun::ServerOptions {
        memory_limit: rerun::MemoryLimit::from_fraction_of_total(0.25),
        // The page is served from the web port; a browser elsewhere sends that origin.
        cors_allowed_origins: vec![format!("http://*:{}", serve.web_port)],
        ..Default::default()
    }
}

/// Serves a recording file (`.rrd`) as it is, for the web viewer.
pub fn serve_rrd(path: &Path, serve: &Serve) -> anyhow::Result<Served> {
    use rerun::external::re_log_encoding::Decoder;
    use rerun::sink::LogSink as _;
    let file = std::fs::File::open(path)
        .with_context(|| format!("cannot open the recording {}", path.display()))?;
    let messages = Decoder::<rerun::log::LogMsg>::decode_eager(std::io::BufReader::new(file))
        .with_context(|| format!("{} is not a Rerun recording", path.display()))?;
    port_free(&serve.bind, serve.grpc_port, "--grpc-port")?;
    port_free(&serve.bind, serve.web_port, "--web-port")?;
    let sink = rerun::grpc_server::GrpcServerSink::new(
        &serve.bind,
        serve.grpc_port,
        server_options(serve),
    )
    .with_context(|| {
        format!(
            "cannot serve on {}:{} (--bind)",
            serve.bind, serve.grpc_port
        )
    })?;
    for msg in messages {
        let msg = msg.with_context(|| format!("{}: a damaged message", path.display()))?;
        sink.send(msg);
    }
    serve_page(serve)?;
    Ok(Served(Box::new(sink)))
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
pub fn write_layouts(dir: &Path) -> anyhow::Result<Vec<std::path::PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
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
pub fn write_layout(path: &Path) -> anyhow::Result<()> {
    let (rec, storage) = rerun::RecordingStreamBuilder::new(APP_ID)
        .memory()
        .context("cannot start an in-memory recording")?;
    send_layout(&rec).context("cannot build the layout")?;
    rec.flush_blocking().ok();
    let msgs: Vec<_> = storage
        .take()
        .into_iter()
        .filter(|m| m.store_id().kind() == rerun::StoreKind::Blueprint)
        .collect();
    let sink = rerun::sink::FileSink::new(path)
        .with_context(|| format!("cannot write {}", path.display()))?;
    for m in msgs {
        sink.send(m);
    }
    sink.flush_blocking(std::time::Duration::from_secs(10))
        .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
    Ok(())
}

/// Starts the gRPC server holding the recording and the web viewer's HTTP server pointed at
/// it (the viewer ships inside the rerun crate: nothing else to install).
fn serve_recording(
    builder: rerun::RecordingStreamBuilder,
    serve: &Serve,
) -> anyhow::Result<RecordingStream> {
    port_free(&serve.bind, serve.grpc_port, "--grpc-port")?;
    port_free(&serve.bind, serve.web_port, "--web-port")?;
    let rec = builder
        .serve_grpc_opts(&serve.bind, serve.grpc_port, server_options(serve))
        .with_context(|| {
            format!(
                "cannot serve the recording on {}:{} (--bind)",
                serve.bind, serve.grpc_port
            )
        })?;
    serve_page(serve)?;
    Ok(rec)
}

/// Logs stage outputs to a recording.
pub struct Viewer {
    pub rec: RecordingStream,
}

fn err(e: rerun::RecordingStreamError) -> anyhow::Error {
    anyhow::anyhow!("viewer logging failed: {e}")
}

impl Viewer {
    /// Opens a recording with the layout embedded.
    pub fn open(sink: &Sink, recording_name: &str) -> anyhow::Result<Self> {
        let builder = rerun::RecordingStreamBuilder::new(APP_ID);
        let rec = match sink {
            Sink::Save(path) => builder
                .save(path)
                .with_context(|| format!("cannot write the recording {}", path.display()))?,
            Sink::Spawn => builder
                .spawn()
                .context("cannot spawn a Rerun viewer (is `rerun` on PATH?)")?,
            Sink::Connect(url) => builder
                .connect_grpc_opts(url.clone())
                .with_context(|| format!("cannot connect to a Rerun viewer at {url}"))?,
            Sink::Serve(serve) => serve_recording(builder, serve)?,
        };
        Self::with_recording(rec, recording_name)
    }

    /// A handle that keeps the servers of a served recording running after the replay.
    pub fn served(&self) -> Served {
        Served(Box::new(self.rec.clone()))
    }

    /// Wraps an existing recording (the tests use an in-memory one).
    pub fn with_recording(rec: RecordingStream, recording_name: &str) -> anyhow::Result<Self> {
        rec.set_log_time_enabled(false);
        rec.set_log_tick_enabled(false);
        rec.send_recording_name(recording_name).map_err(err)?;
        send_layout(&rec).map_err(err)?;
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
        .map_err(err)?;
        Ok(Self { rec })
    }

    fn at(&self, frame: usize, log_time_ns: u64) {
        self.rec.set_time_sequence(TIMELINE_FRAME, frame as i64);
        self.rec
            .set_timestamp_nanos_since_epoch(TIMELINE_LOG_TIME, log_time_ns as i64);
    }

    /// Camera (pinhole and pose), color and depth registered to color pixels.
    pub fn frame(
        &self,
        frame: &RgbdFrame,
        color_encoded: Option<&[u8]>,
        depth_in_color: &crate::geometry::DepthMap,
    ) -> anyhow::Result<()> {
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
            .map_err(err)?;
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
                .map_err(err)?;
        }
        match color_encoded {
            Some(bytes) => self
                .rec
                .log(
                    paths::RGB,
                    &rerun::EncodedImage::from_file_contents(bytes.to_vec()),
                )
                .map_err(err)?,
            None => self
                .rec
                .log(
                    paths::RGB,
                    &rerun::Image::from_rgb24(
                        frame.color.as_raw().clone(),
                        [frame.color.width(), frame.color.height()],
                    ),
                )
                .map_err(err)?,
        }
        // Millimetres, rows in parallel; the float-to-int cast saturates at 0 and 65535.
        let w = depth_in_color.width.max(1) as usize;
        let mut mm = vec![0u8; depth_in_color.data.len() * 2];
        mm.par_chunks_mut(2 * w)
            .zip(depth_in_color.data.par_chunks(w))
            .for_each(|(out, row)| {
                for (o, z) in out.chunks_exact_mut(2).zip(row) {
                    o.copy_from_slice(&((z * 1000.0 + 0.5) as u16).to_ne_bytes());
                }
            });
        self.rec
            .log(
                paths::DEPTH,
                &rerun::DepthImage::from_gray16(mm, [depth_in_color.width, depth_in_color.height])
                    .with_meter(1000.0),
            )
            .map_err(err)?;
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
    ) -> anyhow::Result<()> {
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
            .map_err(err)
    }

    pub fn mask(&self, frame: usize, log_time_ns: u64, mask: &Mask) -> anyhow::Result<()> {
        self.at(frame, log_time_ns);
        let data: Vec<u8> = mask.data.iter().map(|b| u8::from(*b)).collect();
        self.rec
            .log(
                paths::MASK,
                &rerun::SegmentationImage::new(
                    data,
                    rerun::components::ImageFormat::segmentation(
                        [mask.width, mask.height],
                        rerun::datatypes::ChannelDatatype::U8,
                    ),
                )
                .with_opacity(0.35),
            )
            .map_err(err)
    }

    pub fn scale(&self, frame: usize, log_time_ns: u64, s: &ScaleResult) -> anyhow::Result<()> {
        self.at(frame, log_time_ns);
        let p = |e: &crate::contracts::ExtremePoint| (e.px[0] as f32, e.px[1] as f32);
        let fmt = |v: Option<f64>, a: &str| match v {
            Some(m) => format!("{a} {}", length_text(m)),
            None => format!("{a} ?"),
        };
        self.rec
            .log(
                paths::SCALE_AXES,
                &rerun::LineStrips2D::new([
                    vec![p(&s.min_x), p(&s.max_x)],
                    vec![p(&s.min_y), p(&s.max_y)],
                ])
                .with_colors([
                    rerun::Color::from_rgb(40, 220, 60),
                    rerun::Color::from_rgb(40, 110, 255),
                ])
                .with_labels([fmt(s.extent_x_m, "X"), fmt(s.extent_y_m, "Y")])
                .with_radii([rerun::Radius::new_ui_points(2.5)]),
            )
            .map_err(err)
    }

    /// The world's axes: z up for captures with poses (synthetic and imported captures use a
    /// z-up world); without poses the world is the camera's own frame (x right, y down, z
    /// forward).
    pub fn world_axes(&self, posed: bool) -> anyhow::Result<()> {
        let axes = if posed {
            rerun::ViewCoordinates::RIGHT_HAND_Z_UP()
        } else {
            rerun::ViewCoordinates::RDF()
        };
        self.rec.log_static("world", &axes).map_err(err)
    }

    /// The estimated size as an oriented box on the support plane.
    pub fn object_box(
        &self,
        grid: &crate::geometry::VoxelGrid,
        size: [f64; 3],
        label: &str,
    ) -> anyhow::Result<()> {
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
            .map_err(err)
    }

    /// A single view's fitted primitive as a wireframe: its outline at the base and the top
    /// and the lines between (rings for round shapes).
    pub fn object_primitive(&self, p: &crate::contracts::Primitive) -> anyhow::Result<()> {
        let strips = primitive_strips(p);
        let label = format!(
            "{} {} x {} x {}, residual {:.1} mm",
            p.kind.name().replace('_', " "),
            length_text(p.extents_m[0]),
            length_text(p.extents_m[1]),
            length_text(p.extents_m[2]),
            p.residual_m * 1000.0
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
            .map_err(err)
    }

    /// The free-space bound of a single view's unseen side: the primitive as deep as the
    /// camera's free space allows, as a dashed-looking thin wireframe.
    pub fn object_free_space(&self, p: &crate::contracts::Primitive) -> anyhow::Result<()> {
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
            .map_err(err)
    }

    pub fn object_points(&self, points: &[[f32; 3]]) -> anyhow::Result<()> {
        self.rec
            .log_static(
                paths::OBJECT_POINTS,
                &rerun::Points3D::new(points.iter().copied())
                    .with_colors([rerun::Color::from_rgb(120, 190, 255)])
                    .with_radii([rerun::Radius::new_ui_points(2.0)]),
            )
            .map_err(err)
    }

    pub fn image_png(&self, path: &str, png: &[u8]) -> anyhow::Result<()> {
        self.rec
            .log_static(path, &rerun::EncodedImage::from_file_contents(png.to_vec()))
            .map_err(err)
    }

    pub fn markdown(&self, path: &str, md: &str) -> anyhow::Result<()> {
        self.rec
            .log_static(path, &rerun::TextDocument::from_markdown(md))
            .map_err(err)
    }

    pub fn mass(&self, path: &str, frame: usize, log_time_ns: u64, kg: f64) -> anyhow::Result<()> {
        self.at(frame, log_time_ns);
        self.rec.log(path, &rerun::Scalars::new([kg])).map_err(err)
    }

    /// A warning on the timeline at the frame it concerns.
    pub fn warning(&self, at: (usize, u64), w: &Warning) -> anyhow::Result<()> {
        let text = format!("[{}/{}] {}", w.stage, w.code, w.message);
        self.at(at.0, at.1);
        self.rec
            .log(
                paths::WARNINGS,
                &rerun::TextLog::new(text).with_level(rerun::TextLogLevel::WARN),
            )
            .map_err(err)
    }

    pub fn finish(self) -> anyhow::Result<()> {
        self.rec
            .flush_blocking()
            .map_err(|e| anyhow::anyhow!("cannot finish the recording: {e}"))
    }
}

/// The viewer as a pipeline recorder.
pub struct ViewerRecorder {
    pub viewer: Viewer,
    /// Markdown of each stage's exchanges so far.
    pub stage_docs: std::collections::BTreeMap<String, String>,
}

impl ViewerRecorder {
    pub fn new(viewer: Viewer) -> Self {
        Self {
            viewer,
            stage_docs: Default::default(),
        }
    }
}

/// One exchange for a person: what was asked, with which images, what came back.
pub fn exchange_markdown(ex: &Exchange) -> String {
    let mut md = format!(
        "## {}{}\n\n`{}` · model `{}` · {} ms · {} attempt(s) · request `{}`\n\n",
        ex.stage.name().replace('_', " "),
        ex.frame
            .map(|f| format!(" — frame {f}"))
            .unwrap_or_default(),
        ex.backend,
        ex.model.as_deref().unwrap_or("?"),
        ex.latency_ms,
        ex.attempts,
        &ex.request_digest[..ex.request_digest.len().min(12)]
    );
    md.push_str("**Prompt**\n\n");
    for line in ex.prompt_text.lines() {
        md.push_str(&format!("> {line}\n"));
    }
    if !ex.image_labels.is_empty() {
        md.push_str(&format!(
            "\n**Images** ({}): {}\n",
            ex.image_labels.len(),
            ex.image_labels.join(", ")
        ));
    }
    if let Some(r) = &ex.reasoning {
        md.push_str(&format!("\n**Reasoning**\n\n{}\n", truncate(r, 4000)));
    }
    match (&ex.reply_text, &ex.error) {
        (_, Some(e)) => md.push_str(&format!("\n**Error**: {e}\n")),
        (Some(t), None) => md.push_str(&format!("\n**Reply**\n\n{}\n", truncate(t, 6000))),
        _ => {}
    }
    if !ex.reply_images.is_empty() {
        md.push_str(&format!(
            "\n({} image(s) returned)\n",
            ex.reply_images.len()
        ));
    }
    if let (Some(t), None) = (&ex.reply_text, &ex.error) {
        let parsed = match ex.stage {
            Stage::Mass | Stage::MassReask => Some(match answers::parse_mass(t) {
                Some(p) => format!("{} kg (from {:?})", format_kg(p.kg), p.snippet),
                None => "no \"Answer: X kg\" found".to_owned(),
            }),
            Stage::ToolSelection => Some(match answers::parse_tools(t) {
                Some((tools, _, unknown)) => {
                    let mut names: Vec<&str> = tools.iter().map(|t| t.name()).collect();
                    if names.is_empty() {
                        names.push("none");
                    }
                    let mut s = names.join(", ");
                    if !unknown.is_empty() {
                        s.push_str(&format!(" (unknown: {})", unknown.join(", ")));
                    }
                    s
                }
                None => "not the JSON asked for: scale estimation is used".to_owned(),
            }),
            _ => None,
        };
        if let Some(p) = parsed {
            md.push_str(&format!("\n**Parsed**: {p}\n"));
        }
    }
    if let (Some(u), Some(c)) = (ex.usage.prompt_tokens, ex.usage.completion_tokens) {
        md.push_str(&format!("\nTokens: {u} in, {c} out\n"));
    }
    md.push_str("\n---\n\n");
    md
}

/// The estimate explained, for the viewer's reasoning panel.
pub fn estimate_markdown(replay: &Replay) -> String {
    let s = &replay.summary;
    let mut md = String::new();
    let model_run = s.backend.is_model();
    if model_run {
        md.push_str(&format!(
            "# Geometry estimate (beside the {} model)\n\n",
            s.backend
        ));
        md.push_str(&format!(
            "The {} model{} gave the mass (see the mass panel). The embedded estimator computed \
             this beside it: the fused volume times a density prior.\n\n",
            s.backend,
            s.model
                .as_deref()
                .map(|m| format!(" `{m}`"))
                .unwrap_or_default()
        ));
    } else {
        md.push_str("# Mass estimate (geometry backend)\n\n");
        md.push_str("No model was asked: the embedded estimator multiplies the fused volume by a density prior.\n\n");
    }
    if let Some(f) = &replay.fused {
        md.push_str(&format!(
            "- **Volume**: {:.3e} m³ enclosed ({}; {} view(s){}).\n- **Size**: {} × {} × {} (length × width × height on the support plane).\n",
            f.volume_m3,
            f.method.name().replace('_', " "),
            f.views,
            f.primitive
                .as_ref()
                .map(|p| format!(
                    ", fitted {} with a residual of {:.1} mm",
                    p.kind.name().replace('_', " "),
                    p.residual_m * 1000.0
                ))
                .unwrap_or_default(),
            length_text(f.length_m),
            length_text(f.width_m),
            length_text(f.height_m),
        ));
    }
    if let Some(sep) = &s.separation {
        md.push_str(&format!("- **Target**: {sep}.\n"));
    }
    if let Some(p) = replay.fused.as_ref().and_then(|f| f.primitive.as_ref()) {
        if p.base_height_m > 0.0 {
            md.push_str(&format!(
                "- **Support**: it stands on another object, {} above the plane; measured from there.\n",
                length_text(p.base_height_m)
            ));
        }
        if let Some(h) = &p.hidden {
            md.push_str(&format!(
                "- **Unseen depth**: {} used ({}); {} seen, at most {} by free space (grey wireframe).\n",
                length_text(h.chosen_m),
                h.from.name().replace('_', " "),
                length_text(h.seen_m),
                h.bound_m.map(length_text).unwrap_or_else(|| "unbounded".into()),
            ));
        }
        for r in &p.refused {
            md.push_str(&format!(
                "- **Refused fit**: {} — {}.\n",
                r.kind.name().replace('_', " "),
                r.reason
            ));
        }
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
    // The ratio of the estimate this panel shows (the geometry one, next to a model).
    let ratio = if model_run {
        min_ratio(s.geometry_mass_kg, s.true_mass_kg)
    } else {
        s.mnre
    };
    if let (Some(t), Some(r)) = (s.true_mass_kg, ratio) {
        md.push_str(&format!(
            "- **Ground truth**: {} kg (min ratio {:.3}).\n",
            format_kg(t),
            r
        ));
    }
    if let Some(x) = &s.extent_m {
        md.push_str(&format!(
            "- **Paper scale estimate** (median over frames): X {}, Y {}.\n",
            x.x.map(length_text).unwrap_or_else(|| "?".into()),
            x.y.map(length_text).unwrap_or_else(|| "?".into()),
        ));
    }
    if !s.warnings.is_empty() {
        md.push_str(&format!(
            "\n**{} warning(s)** — see the warnings panel.\n",
            s.warnings.len()
        ));
    }
    let answer = if model_run {
        replay
            .estimate
            .as_ref()
            .map(|e| geometry_answer(e, replay.fused.as_ref()))
    } else {
        s.answer_text.clone()
    };
    if let Some(a) = answer {
        md.push_str(&format!("\n> {a}\n"));
    }
    md
}

impl Recorder for ViewerRecorder {
    fn frame(&mut self, frame: &RgbdFrame) -> anyhow::Result<()> {
        // JPEG and PNG frames go in as they are; raw frames as pixels.
        let encoded = frame.color_encoded.as_ref().map(|e| e.bytes.as_slice());
        self.viewer.frame(frame, encoded, &frame.depth_in_color())
    }

    fn detection(&mut self, frame: &RgbdFrame, det: &Detection, label: &str) -> anyhow::Result<()> {
        let text = format!("{label} ({})", det.source.name().replace('_', " "));
        self.viewer.detection(
            frame.index,
            frame.log_time_ns,
            det.bbox_px,
            &text,
            det.model_box_px,
        )?;
        self.viewer
            .mask(frame.index, frame.log_time_ns, &det.mask_color.full())
    }

    fn scale(&mut self, frame: &RgbdFrame, s: &ScaleResult) -> anyhow::Result<()> {
        self.viewer.scale(frame.index, frame.log_time_ns, s)
    }

    fn single_view_mass(&mut self, frame: &FrameOutput) -> anyhow::Result<()> {
        match frame.single_view_mass_kg {
            Some(kg) => self
                .viewer
                .mass(paths::MASS_PER_FRAME, frame.index, frame.log_time_ns, kg),
            None => Ok(()),
        }
    }

    fn fused(&mut self, fused: &Fused) -> anyhow::Result<()> {
        self.viewer.object_points(&fused.points)?;
        if let Some(p) = &fused.primitive {
            self.viewer.object_primitive(p)?;
            self.viewer.object_free_space(p)?;
        }
        let posed = fused.method != FuseMethod::SingleView;
        self.viewer.world_axes(posed)?;
        if let (Some(grid), true) = (&fused.grid, posed) {
            let label = format!(
                "{} x {} x {}",
                length_text(fused.length_m),
                length_text(fused.width_m),
                length_text(fused.height_m)
            );
            self.viewer.object_box(
                grid,
                [fused.length_m, fused.width_m, fused.height_m],
                &label,
            )?;
        }
        Ok(())
    }

    fn prompt_image(&mut self, p: &PromptImage) -> anyhow::Result<()> {
        let PromptKind::Tool(tool) = p.kind else {
            // The frames a model sees are the camera frames, resized: not logged twice.
            return Ok(());
        };
        if tool == Tool::CrossSection {
            self.viewer
                .image_png(paths::CROSS_SECTION, &p.image.bytes)?;
        }
        self.viewer.image_png(
            &format!("{}/{}", paths::PROMPT, tool.name()),
            &p.image.bytes,
        )
    }

    fn exchange(&mut self, ex: &Exchange, _log_time_ns: u64) -> anyhow::Result<()> {
        // Gathered per stage, logged once with the estimate.
        let stage = match ex.stage {
            Stage::MassReask => Stage::Mass,
            s => s,
        };
        let doc = self.stage_docs.entry(stage.name().to_owned()).or_default();
        doc.push_str(&exchange_markdown(ex));
        Ok(())
    }

    fn estimate(&mut self, replay: &Replay) -> anyhow::Result<()> {
        // The geometry backend's reasoning is the mass panel; next to a model it is its own.
        let path = if replay.summary.backend == Backend::Geometry {
            format!("{}/mass", paths::VLM)
        } else {
            paths::GEOMETRY.to_owned()
        };
        self.viewer.markdown(&path, &estimate_markdown(replay))?;
        if let Some(plan) = &replay.summary.grasp {
            self.viewer
                .markdown(paths::GRASP, &crate::pipeline::grasp::describe(plan))?;
        }
        for (stage, doc) in std::mem::take(&mut self.stage_docs) {
            self.viewer
                .markdown(&format!("{}/{stage}", paths::VLM), &doc)?;
        }
        if let Some(kg) = replay.summary.mass_kg {
            // A flat line over the sampled frames: the fused estimate next to the single views.
            for f in &replay.frames {
                self.viewer.mass(paths::MASS, f.index, f.log_time_ns, kg)?;
            }
        }
        Ok(())
    }

    fn warning(&mut self, w: &Warning, at: (usize, u64)) -> anyhow::Result<()> {
        self.viewer.warning(at, w)
    }

    fn finish(self: Box<Self>) -> anyhow::Result<()> {
        self.viewer.finish()
    }
}
