//! Captures: an MCAP file seen as a sequence of RGB-D frames with intrinsics and poses.
//!
//! [`Capture::open`] catalogs the file ([`McapSource`]), assigns topic roles, pairs each color
//! message with the nearest depth message in log time (within a tolerance) and reads the
//! `physquant.capture` metadata. [`Capture::load_frame`] then decodes one pair: color as RGB,
//! depth in metres at its own resolution, both cameras' intrinsics, the depth→color extrinsic
//! and the camera pose when the capture has them.

pub mod cdr;
pub mod decode;
pub mod roles;
pub mod tf;
pub mod writer;

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::{Arc, Mutex};

use rayon::prelude::*;

use crate::contracts::capture::CAPTURE_METADATA;
use crate::contracts::frame::SourceChannel;
use crate::contracts::run::{RunRecord, RUN_METADATA};
use crate::contracts::{
    CaptureMeta, FrameColor, FrameError, RgbdFrame, SourceMessage, Warning, WarningCode,
    WarningStage,
};
use crate::geometry::Intrinsics;
use crate::mcapio::read::{McapSource, MsgLoc, ReadError};
use decode::{CameraModel, ImageData, MessageKind, TransformMsg};
pub use roles::{Roles, TopicInfo, TopicOverrides};

/// Why the camera model in force at a time cannot be had.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
enum CameraError {
    #[error("the camera model topic has no messages")]
    NoMessages,
    #[error("{0}")]
    Unreadable(String),
}
pub use tf::transform_isometry;
use tf::TfTree;

/// How to open a capture.
#[derive(Debug, Clone)]
pub struct CaptureOptions {
    pub topics: TopicOverrides,
    /// Largest color–depth log-time difference for a pair.
    pub pair_tolerance_ns: u64,
}

impl Default for CaptureOptions {
    fn default() -> Self {
        Self {
            topics: TopicOverrides::default(),
            pair_tolerance_ns: 100_000_000,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error("{0}")]
    Roles(String),
}

/// A color message and its depth partner.
#[derive(Debug, Clone, Copy)]
pub struct FramePair {
    pub color: MsgLoc,
    pub depth: Option<MsgLoc>,
}

#[derive(Debug, Clone, Copy)]
struct RoleChannel {
    id: u16,
    kind: MessageKind,
}

/// An opened capture.
pub struct Capture {
    pub source: McapSource,
    pub topics: Vec<TopicInfo>,
    pub roles: Roles,
    pub meta: CaptureMeta,
    pub pairs: Vec<FramePair>,
    /// The number of each pair's frame (identity, or a run file's original frame numbers).
    pub frame_numbers: Vec<usize>,
    /// The file is a physquant run file (it carries a `physquant.run` record).
    pub is_run_file: bool,
    /// Problems found while opening (damaged file, unpaired frames, bad metadata).
    pub warnings: Vec<Warning>,
    color: RoleChannel,
    depth: RoleChannel,
    color_info: Option<RoleChannel>,
    depth_info: Option<RoleChannel>,
    poses: Vec<RoleChannel>,
    /// Every channel as a frame's source messages name it.
    source_channels: BTreeMap<u16, Arc<SourceChannel>>,
    camera_cache: Mutex<BTreeMap<(u16, u64), Result<CameraModel, CameraError>>>,
}

impl std::fmt::Debug for Capture {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Capture")
            .field("path", &self.source.path())
            .field("roles", &self.roles)
            .field("pairs", &self.pairs.len())
            .finish_non_exhaustive()
    }
}

/// Reads the capture metadata record, if any.
pub fn read_meta(src: &McapSource, warnings: &mut Vec<Warning>) -> CaptureMeta {
    src.metadata_named(CAPTURE_METADATA)
        .map(|m| CaptureMeta::from_map(&m.metadata, warnings))
        .unwrap_or_default()
}

fn describe_available(topics: &[TopicInfo]) -> String {
    if topics.is_empty() {
        return "the file has no channels".into();
    }
    let list: Vec<String> = topics
        .iter()
        .take(12)
        .map(|t| {
            let extra = t
                .image
                .as_ref()
                .map(|i| format!(" {}", i.encoding))
                .unwrap_or_default();
            format!(
                "{} ({}{extra})",
                t.topic,
                if t.schema.is_empty() {
                    "no schema"
                } else {
                    &t.schema
                }
            )
        })
        .collect();
    let more = if topics.len() > 12 {
        format!(" and {} more", topics.len() - 12)
    } else {
        String::new()
    };
    // Each reason a topic could not be read, once, with the topics it applies to.
    let mut unreadable: Vec<(&str, Vec<&str>)> = Vec::new();
    for t in topics {
        let Some(e) = t.peek_error.as_deref() else {
            continue;
        };
        match unreadable.iter_mut().find(|(r, _)| *r == e) {
            Some((_, ts)) => ts.push(&t.topic),
            None => unreadable.push((e, vec![&t.topic])),
        }
    }
    let why: String = unreadable
        .iter()
        .map(|(r, ts)| format!("; unreadable {}: {r}", ts.join(", ")))
        .collect();
    format!(
        "the file has {} topics: {}{more}{why}",
        topics.len(),
        list.join(", ")
    )
}

impl Capture {
    pub fn open(path: impl AsRef<Path>, opts: &CaptureOptions) -> Result<Self, CaptureError> {
        let source = McapSource::open(path)?;
        Self::from_source(source, opts)
    }

    pub fn from_source(source: McapSource, opts: &CaptureOptions) -> Result<Self, CaptureError> {
        let mut warnings: Vec<Warning> = source.warnings().to_vec();
        let topics = roles::describe_topics(&source);
        let roles = roles::assign_roles(&topics, &opts.topics);
        let file = source.path().display().to_string();
        let ch = RoleChannels::find(&topics, &roles, &file)?;
        let meta = read_meta(&source, &mut warnings);
        let pairs = pair_frames(
            &source,
            &ch,
            &roles,
            opts.pair_tolerance_ns,
            &file,
            &mut warnings,
        )?;
        let source_channels = source
            .channels()
            .map(|c| {
                let schema = source
                    .schema(c.schema_id)
                    .map(|s| (s.name.clone(), s.encoding.clone(), s.data.clone()));
                let channel = SourceChannel {
                    id: c.id,
                    topic: c.topic.clone(),
                    message_encoding: c.message_encoding.clone(),
                    metadata: c.metadata.clone(),
                    schema,
                };
                (c.id, Arc::new(channel))
            })
            .collect();
        let run = source.metadata_named(RUN_METADATA);
        let is_run_file = run.is_some();
        let frame_numbers = run
            .map(|m| RunRecord::from_map(&m.metadata).frames)
            .filter(|v| v.len() == pairs.len())
            .unwrap_or_else(|| (0..pairs.len()).collect());
        Ok(Self {
            source,
            topics,
            roles,
            meta,
            pairs,
            frame_numbers,
            is_run_file,
            warnings,
            color: ch.color,
            depth: ch.depth,
            color_info: ch.color_info,
            depth_info: ch.depth_info,
            poses: ch.poses,
            source_channels,
            camera_cache: Mutex::new(BTreeMap::new()),
        })
    }

    /// Decodes one frame pair.
    pub fn load_frame(&self, index: usize) -> Result<RgbdFrame, FrameError> {
        let pair = self
            .pairs
            .get(index)
            .ok_or(FrameError::NoSuchFrame(index))?;
        let depth_loc = pair.depth.ok_or(FrameError::NoDepth(index))?;
        let at = |loc: &MsgLoc, detail: &dyn std::fmt::Display| self.message_error(loc, detail);
        let read = |loc: &MsgLoc| {
            self.source
                .read(loc)
                .map(|m| m.data)
                .map_err(|e| at(loc, &e))
        };
        let cdata = read(&pair.color)?;
        // A JPEG or PNG is decoded when a stage first asks for its pixels; its header is read
        // here (its size sets the intrinsics, and a broken header fails the frame now).
        let (color_img, color_frame_id) = match decode::compressed_payload(self.color.kind, &cdata)
        {
            Some((frame_id, image)) => {
                let size =
                    decode::compressed_dimensions(&image).map_err(|e| at(&pair.color, &e))?;
                let origin = format!(
                    "{} at log time {}",
                    self.topic_of(pair.color.channel_id),
                    pair.color.log_time
                );
                let color = FrameColor::encoded(
                    image,
                    size,
                    |data| decode::color_pixels(data).map_err(Into::into),
                    origin,
                );
                (color, frame_id)
            }
            None => {
                let color = decode::decode_image(self.color.kind, &cdata)
                    .map_err(|e| at(&pair.color, &e))?;
                let ImageData::Color(img) = color.image else {
                    return Err(at(&pair.color, &"the color topic carries depth"));
                };
                (FrameColor::decoded(img), color.frame_id)
            }
        };
        let ddata = read(&depth_loc)?;
        let depth =
            decode::decode_image(self.depth.kind, &ddata).map_err(|e| at(&depth_loc, &e))?;
        let ImageData::Depth(depth_map) = depth.image else {
            return Err(at(
                &depth_loc,
                &"the depth topic carries a color image, not depth",
            ));
        };
        let t = pair.color.log_time;
        let (cw, ch) = color_img.dimensions();
        let camera = |e: CameraError, id: u16| FrameError::Camera {
            topic: self.topic_of(id),
            detail: e.to_string(),
        };
        let color_cam = self
            .camera_at(self.color_info.ok_or(FrameError::NoColorCamera)?, t)
            .map_err(|e| camera(e, self.color.id))?;
        let color_k = intrinsics_for(&color_cam, cw, ch);
        let depth_k = match self.depth_info {
            Some(di) if Some(di.id) != self.color_info.map(|c| c.id) => {
                let cam = self
                    .camera_at(di, depth_loc.log_time)
                    .map_err(|e| camera(e, self.depth.id))?;
                intrinsics_for(&cam, depth_map.width, depth_map.height)
            }
            // One camera model for both: depth is registered to color (possibly at a lower
            // resolution, as Record3D's LiDAR depth is).
            _ => color_k.scaled_to(depth_map.width, depth_map.height),
        };
        let mut color_from_depth = None;
        let mut world_from_camera = None;
        if !self.poses.is_empty() {
            let tfs = self.transforms_near(t, 100_000_000);
            let tree = TfTree::new(&tfs, t);
            let cf = color_frame_id.as_str();
            let df = depth.frame_id.as_str();
            if !cf.is_empty() && !df.is_empty() && cf != df {
                color_from_depth = tree.relative(cf, df);
            }
            world_from_camera = tree.root_from(cf).or_else(|| tree.pose_without_child());
        }
        Ok(RgbdFrame {
            index: self.frame_numbers.get(index).copied().unwrap_or(index),
            pair: index,
            log_time_ns: t,
            color: color_img,
            color_k,
            depth: depth_map,
            depth_k,
            color_from_depth,
            world_from_camera,
            color_frame_id,
            source: self.source_messages(index, &read)?,
        })
    }

    /// The messages a frame is made of, copied out of their chunks.
    fn source_messages(
        &self,
        index: usize,
        read: &dyn Fn(&MsgLoc) -> Result<bytes::Bytes, FrameError>,
    ) -> Result<Vec<SourceMessage>, FrameError> {
        self.frame_messages(index)
            .iter()
            .filter_map(|loc| {
                let channel = self.source_channels.get(&loc.channel_id)?.clone();
                Some(read(loc).map(|data| SourceMessage {
                    channel,
                    log_time_ns: loc.log_time,
                    position: loc.record_end,
                    data: bytes::Bytes::copy_from_slice(&data),
                }))
            })
            .collect()
    }

    /// Decodes several frames on all cores; results in the order asked.
    pub fn load_frames(&self, indices: &[usize]) -> Vec<Result<RgbdFrame, FrameError>> {
        indices.par_iter().map(|&i| self.load_frame(i)).collect()
    }

    /// Decodes frames in order on all cores, handing each to `f` and dropping it: memory holds
    /// a few frames whatever the number asked.
    pub fn for_each_frame(
        &self,
        indices: &[usize],
        mut f: impl FnMut(usize, Result<RgbdFrame, FrameError>),
    ) {
        let batch = 2 * rayon::current_num_threads();
        for chunk in indices.chunks(batch) {
            for (i, r) in chunk.iter().zip(self.load_frames(chunk)) {
                f(*i, r);
            }
        }
    }

    /// Sharpness of a frame's color message: its compressed size (blur removes the detail
    /// that costs bits), read from the file's index without decompressing anything; for raw
    /// frames, the mean squared gradient of a subsampled luma.
    pub fn sharpness(&self, index: usize) -> Option<f64> {
        let pair = self.pairs.get(index)?;
        let kind = self.color.kind;
        if kind.is_compressed_image() {
            return self.source.data_len(&pair.color).map(|n| n as f64);
        }
        let data = self.source.read(&pair.color).ok()?.data;
        let msg = decode::decode_image(kind, &data).ok()?;
        let ImageData::Color(img) = msg.image else {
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

    /// Number of color frames.
    pub fn frame_count(&self) -> usize {
        self.pairs.len()
    }

    pub fn has_poses(&self) -> bool {
        !self.poses.is_empty()
    }

    /// Raw bytes of a frame's color message, as recorded.
    pub fn color_bytes(&self, index: usize) -> Result<bytes::Bytes, FrameError> {
        let pair = self
            .pairs
            .get(index)
            .ok_or(FrameError::NoSuchFrame(index))?;
        self.source
            .read(&pair.color)
            .map(|m| m.data)
            .map_err(|e| self.message_error(&pair.color, &e))
    }

    /// A channel's topic ("" when the file does not declare it).
    fn topic_of(&self, channel_id: u16) -> String {
        self.source
            .channel(channel_id)
            .map(|c| c.topic.clone())
            .unwrap_or_default()
    }

    /// The error of a frame's message: its topic, log time and what is wrong with it.
    fn message_error(&self, loc: &MsgLoc, detail: &dyn std::fmt::Display) -> FrameError {
        FrameError::Message {
            topic: self.topic_of(loc.channel_id),
            log_time: loc.log_time,
            detail: detail.to_string(),
        }
    }

    /// The camera model nearest in time on a camera-model channel.
    fn camera_at(&self, ch: RoleChannel, t: u64) -> Result<CameraModel, CameraError> {
        let msgs = self.source.channel_messages(ch.id);
        let i = msgs.partition_point(|m| m.log_time <= t);
        // The latest model at or before t, else the first one after it.
        let loc = i
            .checked_sub(1)
            .and_then(|j| msgs.get(j))
            .or_else(|| msgs.get(i))
            .ok_or(CameraError::NoMessages)?;
        let key = (ch.id, loc.log_time);
        if let Some(c) = self
            .camera_cache
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(&key)
        {
            return c.clone();
        }
        let res = self
            .source
            .read(loc)
            .map_err(|e| CameraError::Unreadable(e.to_string()))
            .and_then(|m| {
                decode::decode_camera(ch.kind, &m.data)
                    .map_err(|e| CameraError::Unreadable(e.to_string()))
            });
        self.camera_cache
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .insert(key, res.clone());
        res
    }

    /// The messages a frame is made of: color, depth, the camera models in force and the
    /// pose messages around it (what a run file copies so that it replays alone).
    pub fn frame_messages(&self, index: usize) -> Vec<MsgLoc> {
        let Some(pair) = self.pairs.get(index) else {
            return Vec::new();
        };
        let t = pair.color.log_time;
        let mut out = vec![pair.color];
        out.extend(pair.depth);
        for ch in [self.color_info, self.depth_info].into_iter().flatten() {
            let msgs = self.source.channel_messages(ch.id);
            let i = msgs.partition_point(|m| m.log_time <= t);
            if let Some(m) = i
                .checked_sub(1)
                .and_then(|j| msgs.get(j))
                .or_else(|| msgs.get(i))
            {
                out.push(*m);
            }
        }
        out.extend(
            self.pose_messages_near(t, 100_000_000)
                .into_iter()
                .map(|(_, m)| m),
        );
        out
    }

    fn pose_messages_near(&self, t: u64, window_ns: u64) -> Vec<(RoleChannel, MsgLoc)> {
        let mut out = Vec::new();
        for ch in &self.poses {
            let msgs = self.source.channel_messages(ch.id);
            let static_tf = self
                .source
                .channel(ch.id)
                .is_some_and(|c| c.topic.contains("tf_static"));
            let lo = msgs.partition_point(|m| m.log_time + window_ns < t);
            let hi = msgs.partition_point(|m| m.log_time <= t.saturating_add(window_ns));
            let slice: &[MsgLoc] = if static_tf {
                &msgs[..msgs.len().min(64)]
            } else if lo < hi {
                &msgs[lo..hi.min(lo + 64)]
            } else {
                // Nothing in the window: the nearest message on either side.
                let j = msgs.partition_point(|m| m.log_time < t);
                let near = [j.checked_sub(1), Some(j)]
                    .into_iter()
                    .flatten()
                    .filter(|&k| k < msgs.len())
                    .min_by_key(|&k| msgs[k].log_time.abs_diff(t));
                match near {
                    Some(k) => &msgs[k..k + 1],
                    None => &[],
                }
            };
            out.extend(slice.iter().map(|m| (*ch, *m)));
        }
        out
    }

    /// Transform messages near time `t` on every pose channel.
    fn transforms_near(&self, t: u64, window_ns: u64) -> Vec<TransformMsg> {
        let mut out = Vec::new();
        for (ch, loc) in self.pose_messages_near(t, window_ns) {
            let Ok(m) = self.source.read(&loc) else {
                continue;
            };
            if let Ok(ts) = decode::decode_transforms(ch.kind, &m.data) {
                for mut tr in ts {
                    if tr.stamp_ns == 0 {
                        tr.stamp_ns = loc.log_time;
                    }
                    out.push(tr);
                }
            }
        }
        out
    }
}

/// The channels of each role, checked: color and depth images on two topics, a color camera
/// model; an explicit topic that does not exist or carries the wrong type is an error naming
/// the flag.
struct RoleChannels {
    color: RoleChannel,
    depth: RoleChannel,
    color_info: Option<RoleChannel>,
    depth_info: Option<RoleChannel>,
    poses: Vec<RoleChannel>,
}

impl RoleChannels {
    fn find(topics: &[TopicInfo], roles: &Roles, file: &str) -> Result<Self, CaptureError> {
        let color = role_channel(topics, &roles.color, "image", "--color-topic", file)?;
        let depth = role_channel(topics, &roles.depth, "image", "--depth-topic", file)?;
        let (color, depth) = match (color, depth) {
            (Some(c), Some(d)) => (c, d),
            (c, d) => {
                let missing = match (c.is_some(), d.is_some()) {
                    (false, false) => "no color or depth image topic",
                    (true, false) => "a color topic but no depth image topic",
                    _ => "a depth topic but no color image topic",
                };
                return Err(CaptureError::Roles(format!(
                    "not an RGB-D capture: found {missing} (color: sensor_msgs/msg/Image, \
                     sensor_msgs/msg/CompressedImage, foxglove.RawImage or \
                     foxglove.CompressedImage; depth: 16UC1, mono16 or 32FC1 images); {}; \
                     choose topics with --color-topic/--depth-topic: {file}",
                    describe_available(topics)
                )));
            }
        };
        if color.id == depth.id {
            return Err(CaptureError::Roles(format!(
                "the color and depth roles name the same topic: {file}"
            )));
        }
        let color_info = role_channel(
            topics,
            &roles.color_info,
            "camera model",
            "--info-topic",
            file,
        )?;
        let depth_info = role_channel(
            topics,
            &roles.depth_info,
            "camera model",
            "--depth-info-topic",
            file,
        )?;
        if color_info.is_none() {
            return Err(CaptureError::Roles(format!(
                "no camera intrinsics: the capture has no sensor_msgs/msg/CameraInfo or \
                 foxglove.CameraCalibration topic, and metric scale needs fx, fy, cx, cy; {}: {file}",
                describe_available(topics)
            )));
        }
        let poses = roles
            .poses
            .iter()
            .filter_map(|p| topics.iter().find(|t| &t.topic == p))
            .map(|t| RoleChannel {
                id: t.channel_id,
                kind: t.kind,
            })
            .collect();
        Ok(Self {
            color,
            depth,
            color_info,
            depth_info,
            poses,
        })
    }
}

/// The channel of one role's topic, when the role has one; `what` is `image` or `camera model`.
fn role_channel(
    topics: &[TopicInfo],
    topic: &Option<String>,
    what: &str,
    flag: &str,
    file: &str,
) -> Result<Option<RoleChannel>, CaptureError> {
    let Some(topic) = topic else { return Ok(None) };
    let t = topics.iter().find(|t| &t.topic == topic).ok_or_else(|| {
        CaptureError::Roles(format!(
            "{flag} {topic}: no such topic; {}: {file}",
            describe_available(topics)
        ))
    })?;
    let ok = match what {
        "image" => t.kind.is_raw_image() || t.kind.is_compressed_image(),
        _ => t.kind.is_camera_model(),
    };
    if !ok {
        return Err(CaptureError::Roles(format!(
            "{flag} {topic}: the topic carries {} ({}), not an {what} message type physquant \
             reads: {file}",
            if t.schema.is_empty() {
                "no schema"
            } else {
                &t.schema
            },
            t.message_encoding
        )));
    }
    Ok(Some(RoleChannel {
        id: t.channel_id,
        kind: t.kind,
    }))
}

/// Every color frame with the nearest depth frame in log time, within the tolerance; a
/// warning for frames that have none, an error when no frame has one.
fn pair_frames(
    source: &McapSource,
    ch: &RoleChannels,
    roles: &Roles,
    tolerance_ns: u64,
    file: &str,
    warnings: &mut Vec<Warning>,
) -> Result<Vec<FramePair>, CaptureError> {
    let depth_msgs = source.channel_messages(ch.depth.id);
    let mut pairs = Vec::new();
    let mut unpaired = 0usize;
    for c in source.channel_messages(ch.color.id) {
        let i = depth_msgs.partition_point(|d| d.log_time < c.log_time);
        let best = [i.checked_sub(1), Some(i)]
            .into_iter()
            .flatten()
            .filter_map(|j| depth_msgs.get(j))
            .min_by_key(|d| d.log_time.abs_diff(c.log_time))
            .filter(|d| d.log_time.abs_diff(c.log_time) <= tolerance_ns)
            .copied();
        if best.is_none() {
            unpaired += 1;
        }
        pairs.push(FramePair {
            color: *c,
            depth: best,
        });
    }
    if pairs.is_empty() {
        return Err(CaptureError::Roles(format!(
            "the color topic {} has no messages: {file}",
            roles.color.as_deref().unwrap_or("")
        )));
    }
    if unpaired == pairs.len() {
        return Err(CaptureError::Roles(format!(
            "no color frame has a depth frame within {:.0} ms of it (color {}, depth {}): \
             {file}",
            tolerance_ns as f64 / 1e6,
            roles.color.as_deref().unwrap_or(""),
            roles.depth.as_deref().unwrap_or("")
        )));
    }
    if unpaired > 0 {
        warnings.push(Warning::new(
            WarningStage::Read,
            WarningCode::UnpairedFrames,
            format!(
                "{unpaired} of {} color frames have no depth frame within {:.0} ms and \
                 cannot be used",
                pairs.len(),
                tolerance_ns as f64 / 1e6
            ),
        ));
    }
    Ok(pairs)
}

/// Intrinsics at the image's size (a camera model for another resolution is rescaled).
fn intrinsics_for(cam: &CameraModel, width: u32, height: u32) -> Intrinsics {
    let k = Intrinsics {
        width: if cam.k.width == 0 { width } else { cam.k.width },
        height: if cam.k.height == 0 {
            height
        } else {
            cam.k.height
        },
        ..cam.k
    };
    if k.width == width && k.height == height {
        k
    } else {
        k.scaled_to(width, height)
    }
}

impl crate::pipeline::FrameSource for Capture {
    fn name(&self) -> String {
        self.source.path().display().to_string()
    }

    fn frame_count(&self) -> usize {
        self.pairs.len()
    }

    fn has_depth(&self, pair: usize) -> bool {
        self.pairs.get(pair).is_some_and(|p| p.depth.is_some())
    }

    fn sharpness(&self, pair: usize) -> Option<f64> {
        Capture::sharpness(self, pair)
    }

    fn load(&self, pair: usize) -> Result<RgbdFrame, FrameError> {
        self.load_frame(pair)
    }

    fn meta(&self) -> &CaptureMeta {
        &self.meta
    }

    fn warnings(&self) -> &[Warning] {
        &self.warnings
    }
}
