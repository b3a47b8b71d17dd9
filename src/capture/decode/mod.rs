//! Decoding the message types of a capture into neutral types: images (color or depth in
//! metres), camera models and transforms. Pure functions over bytes; no I/O.
//!
//! Supported (docs/contracts.md, "Captures"): ROS 2 CDR `sensor_msgs/msg/{Image, CompressedImage,
//! CameraInfo, JointState}`, `tf2_msgs/msg/TFMessage`, `geometry_msgs/msg/PoseStamped`, and the
//! Foxglove `RawImage`, `CompressedImage`, `CameraCalibration`, `FrameTransform(s)` and
//! `PoseInFrame` in protobuf and in JSON encoding.

use crate::contracts::{EncodedImage, ImageFormat};
use crate::geometry::{DepthMap, Intrinsics};
use crate::wire::FieldError;
use bytes::Bytes;
use image::RgbImage;
use prost::Message as _;

use super::cdr::Cdr;
use json::*;

/// Largest image side accepted from a message (guards allocations from damaged headers).
pub const MAX_IMAGE_SIDE: u32 = 16_384;

/// Why a message cannot be decoded. The texts are what the bad-input matrix pins; the
/// capture layer puts the topic and log time in front of them.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MessageError {
    /// A CDR field that cannot be read.
    #[error(transparent)]
    Field(#[from] FieldError),
    #[error("protobuf decoding failed: {0}")]
    Protobuf(String),
    #[error("invalid JSON: {0}")]
    Json(String),
    /// A JSON field that is missing or of the wrong type (`what` it should be).
    #[error("field `{field}` is missing or not {what}")]
    JsonField { field: String, what: &'static str },
    #[error("field `{field}` is missing")]
    Missing { field: String },
    /// The channel's schema is not the kind of message asked for.
    #[error("{kind:?} is not {want}")]
    WrongKind {
        kind: MessageKind,
        want: &'static str,
    },
    /// The fields are read but do not make an image, a calibration or a transform (sizes,
    /// encodings, values out of range).
    #[error("{0}")]
    Invalid(String),
}

impl MessageError {
    fn json_field(field: &str, what: &'static str) -> Self {
        Self::JsonField {
            field: field.to_owned(),
            what,
        }
    }
}

/// The capture layer reports a message's failure inside its own text.
/// [`MessageError::Invalid`] from a format string.
macro_rules! invalid {
    ($($t:tt)*) => {
        MessageError::Invalid(format!($($t)*))
    };
}

// After the macro, which they use.
mod json;
mod state;
pub use state::{decode_camera, decode_joint_state, decode_transforms};

/// What a channel carries, from its schema name and encodings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MessageKind {
    RosImage,
    RosCompressedImage,
    RosCameraInfo,
    RosTfMessage,
    RosPoseStamped,
    RosJointState,
    FoxgloveRawImage {
        json: bool,
    },
    FoxgloveCompressedImage {
        json: bool,
    },
    FoxgloveCameraCalibration {
        json: bool,
    },
    FoxgloveFrameTransform {
        json: bool,
    },
    FoxgloveFrameTransforms {
        json: bool,
    },
    FoxglovePoseInFrame {
        json: bool,
    },
    /// A JSON channel of some other type (robot state, annotations, ...).
    OtherJson,
    Other,
}

impl MessageKind {
    pub fn classify(schema_name: &str, message_encoding: &str) -> Self {
        let json = message_encoding == "json";
        match (message_encoding, schema_name) {
            ("cdr", "sensor_msgs/msg/Image") => Self::RosImage,
            ("cdr", "sensor_msgs/msg/CompressedImage") => Self::RosCompressedImage,
            ("cdr", "sensor_msgs/msg/CameraInfo") => Self::RosCameraInfo,
            ("cdr", "tf2_msgs/msg/TFMessage") => Self::RosTfMessage,
            ("cdr", "geometry_msgs/msg/PoseStamped") => Self::RosPoseStamped,
            ("cdr", "sensor_msgs/msg/JointState") => Self::RosJointState,
            ("protobuf" | "json", name) => match name {
                "foxglove.RawImage" => Self::FoxgloveRawImage { json },
                "foxglove.CompressedImage" => Self::FoxgloveCompressedImage { json },
                "foxglove.CameraCalibration" => Self::FoxgloveCameraCalibration { json },
                "foxglove.FrameTransform" => Self::FoxgloveFrameTransform { json },
                "foxglove.FrameTransforms" => Self::FoxgloveFrameTransforms { json },
                "foxglove.PoseInFrame" => Self::FoxglovePoseInFrame { json },
                _ if json => Self::OtherJson,
                _ => Self::Other,
            },
            _ => Self::Other,
        }
    }

    pub fn is_raw_image(self) -> bool {
        matches!(self, Self::RosImage | Self::FoxgloveRawImage { .. })
    }

    pub fn is_compressed_image(self) -> bool {
        matches!(
            self,
            Self::RosCompressedImage | Self::FoxgloveCompressedImage { .. }
        )
    }

    pub fn is_camera_model(self) -> bool {
        matches!(
            self,
            Self::RosCameraInfo | Self::FoxgloveCameraCalibration { .. }
        )
    }

    pub fn is_transform(self) -> bool {
        matches!(
            self,
            Self::RosTfMessage
                | Self::RosPoseStamped
                | Self::FoxgloveFrameTransform { .. }
                | Self::FoxgloveFrameTransforms { .. }
                | Self::FoxglovePoseInFrame { .. }
        )
    }
}

/// Sanitises one depth value: non-finite or non-positive means "no depth".
#[inline]
pub fn clean_depth(v: f32) -> f32 {
    if v.is_finite() && v > 0.0 {
        v
    } else {
        0.0
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum ImageData {
    Color(RgbImage),
    Depth(DepthMap),
}

impl ImageData {
    pub fn dimensions(&self) -> (u32, u32) {
        match self {
            ImageData::Color(c) => c.dimensions(),
            ImageData::Depth(d) => (d.width, d.height),
        }
    }
}

/// A decoded image message.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageMsg {
    pub stamp_ns: u64,
    pub frame_id: String,
    pub image: ImageData,
}

/// What an image message declares, without decoding pixels (for topic roles).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ImageHeader {
    pub frame_id: String,
    pub width: u32,
    pub height: u32,
    /// The raw encoding (`rgb8`, `16UC1`, ...) or the compressed format (`jpeg`, `png`).
    pub encoding: String,
}

impl ImageHeader {
    /// Whether this encoding carries depth.
    pub fn is_depth(&self) -> bool {
        is_depth_encoding(&self.encoding)
    }
}

pub fn is_depth_encoding(encoding: &str) -> bool {
    matches!(
        encoding.to_ascii_lowercase().as_str(),
        "16uc1" | "mono16" | "32fc1"
    ) || encoding.contains("compressedDepth")
}

/// A camera model message: the pinhole at the size the message gives (0 where it gives
/// none), its frame and time; distortion is kept but not applied.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CameraModel {
    pub stamp_ns: u64,
    pub frame_id: String,
    #[serde(flatten)]
    pub k: Intrinsics,
    pub distortion_model: String,
    pub distortion: Vec<f64>,
}

/// A rigid transform `parent_from_child`, quaternion scalar-last.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TransformMsg {
    pub stamp_ns: u64,
    pub parent: String,
    /// Empty for poses (PoseStamped, PoseInFrame): the pose of "the camera" in `parent`.
    pub child: String,
    pub translation: [f64; 3],
    pub rotation_xyzw: [f64; 4],
}

fn stamp(sec: i64, nsec: u64) -> u64 {
    if sec < 0 {
        return 0;
    }
    (sec as u64)
        .saturating_mul(1_000_000_000)
        .saturating_add(nsec)
}

fn ros_header(c: &mut Cdr<'_>) -> Result<(u64, String), MessageError> {
    let sec = c.i32("header.stamp.sec")?;
    let nsec = c.u32("header.stamp.nanosec")?;
    let frame_id = c.string("header.frame_id")?;
    Ok((stamp(sec.into(), nsec.into()), frame_id))
}

/// Reads just the declared size and encoding of an image message.
pub fn image_header(kind: MessageKind, data: &[u8]) -> Result<ImageHeader, MessageError> {
    match kind {
        MessageKind::RosImage => {
            let mut c = Cdr::new(data)?;
            let (_, frame_id) = ros_header(&mut c)?;
            let height = c.u32("height")?;
            let width = c.u32("width")?;
            let encoding = c.string("encoding")?;
            Ok(ImageHeader {
                frame_id,
                width,
                height,
                encoding,
            })
        }
        MessageKind::RosCompressedImage => {
            let mut c = Cdr::new(data)?;
            let (_, frame_id) = ros_header(&mut c)?;
            let format = c.string("format")?;
            Ok(ImageHeader {
                frame_id,
                width: 0,
                height: 0,
                encoding: format,
            })
        }
        MessageKind::FoxgloveRawImage { json: false } => {
            let m = foxglove::schemas::RawImage::decode(data).map_err(pb_err)?;
            Ok(ImageHeader {
                frame_id: m.frame_id,
                width: m.width,
                height: m.height,
                encoding: m.encoding,
            })
        }
        MessageKind::FoxgloveCompressedImage { json: false } => {
            let m = foxglove::schemas::CompressedImage::decode(data).map_err(pb_err)?;
            Ok(ImageHeader {
                frame_id: m.frame_id,
                width: 0,
                height: 0,
                encoding: m.format,
            })
        }
        MessageKind::FoxgloveRawImage { json: true }
        | MessageKind::FoxgloveCompressedImage { json: true } => {
            let v = json_value(data)?;
            let raw = matches!(kind, MessageKind::FoxgloveRawImage { .. });
            Ok(ImageHeader {
                frame_id: json_str(&v, "frame_id").unwrap_or_default(),
                width: if raw { json_u32(&v, "width")? } else { 0 },
                height: if raw { json_u32(&v, "height")? } else { 0 },
                encoding: json_str(&v, if raw { "encoding" } else { "format" })?,
            })
        }
        _ => Err(MessageError::WrongKind {
            kind,
            want: "an image message",
        }),
    }
}

fn pb_err(e: prost::DecodeError) -> MessageError {
    MessageError::Protobuf(e.to_string())
}

/// Decodes an image message (raw or compressed) into color or depth.
pub fn decode_image(kind: MessageKind, data: &Bytes) -> Result<ImageMsg, MessageError> {
    match kind {
        MessageKind::RosImage => {
            let mut c = Cdr::new(data)?;
            let (stamp_ns, frame_id) = ros_header(&mut c)?;
            let height = c.u32("height")?;
            let width = c.u32("width")?;
            let encoding = c.string("encoding")?;
            let big_endian = c.u8("is_bigendian")? != 0;
            let step = c.u32("step")?;
            let pixels = c.bytes("data")?;
            let image = raw_image(width, height, &encoding, step, big_endian, pixels)?;
            Ok(ImageMsg {
                stamp_ns,
                frame_id,
                image,
            })
        }
        MessageKind::RosCompressedImage => {
            let mut c = Cdr::new(data)?;
            let (stamp_ns, frame_id) = ros_header(&mut c)?;
            let format = c.string("format")?;
            let bytes = c.bytes("data")?;
            Ok(ImageMsg {
                stamp_ns,
                frame_id,
                image: compressed_image(&format, bytes)?,
            })
        }
        MessageKind::FoxgloveRawImage { json: false } => {
            let m = foxglove::schemas::RawImage::decode(data.clone()).map_err(pb_err)?;
            let image = raw_image(m.width, m.height, &m.encoding, m.step, false, &m.data)?;
            Ok(ImageMsg {
                stamp_ns: m.timestamp.map(ts_ns).unwrap_or(0),
                frame_id: m.frame_id,
                image,
            })
        }
        MessageKind::FoxgloveCompressedImage { json: false } => {
            let m = foxglove::schemas::CompressedImage::decode(data.clone()).map_err(pb_err)?;
            Ok(ImageMsg {
                stamp_ns: m.timestamp.map(ts_ns).unwrap_or(0),
                frame_id: m.frame_id,
                image: compressed_image(&m.format, &m.data)?,
            })
        }
        MessageKind::FoxgloveRawImage { json: true } => {
            let v = json_value(data)?;
            let pixels = json_b64(&v, "data")?;
            let image = raw_image(
                json_u32(&v, "width")?,
                json_u32(&v, "height")?,
                &json_str(&v, "encoding")?,
                json_u32(&v, "step")?,
                false,
                &pixels,
            )?;
            Ok(ImageMsg {
                stamp_ns: json_stamp(&v),
                frame_id: json_str(&v, "frame_id").unwrap_or_default(),
                image,
            })
        }
        MessageKind::FoxgloveCompressedImage { json: true } => {
            let v = json_value(data)?;
            let bytes = json_b64(&v, "data")?;
            Ok(ImageMsg {
                stamp_ns: json_stamp(&v),
                frame_id: json_str(&v, "frame_id").unwrap_or_default(),
                image: compressed_image(&json_str(&v, "format").unwrap_or_default(), &bytes)?,
            })
        }
        _ => Err(MessageError::WrongKind {
            kind,
            want: "an image message",
        }),
    }
}

fn ts_ns(t: foxglove::schemas::Timestamp) -> u64 {
    stamp(t.sec().into(), t.nsec().into())
}

/// The frame id and the JPEG or PNG inside a compressed-image message, without decoding
/// the image (None for other messages and other formats).
pub fn compressed_payload(kind: MessageKind, data: &Bytes) -> Option<(String, EncodedImage)> {
    let (frame_id, bytes) = match kind {
        MessageKind::RosCompressedImage => {
            let mut c = Cdr::new(data).ok()?;
            let (_, frame_id) = ros_header(&mut c).ok()?;
            c.string("format").ok()?;
            (frame_id, c.bytes("data").ok()?.to_vec())
        }
        MessageKind::FoxgloveCompressedImage { json: false } => {
            let m = foxglove::schemas::CompressedImage::decode(data.clone()).ok()?;
            (m.frame_id, m.data.to_vec())
        }
        MessageKind::FoxgloveCompressedImage { json: true } => {
            let v = json_value(data).ok()?;
            let frame_id = json_str(&v, "frame_id").unwrap_or_default();
            (frame_id, json_b64(&v, "data").ok()?)
        }
        _ => return None,
    };
    let format = if bytes.starts_with(&[0xFF, 0xD8, 0xFF]) {
        ImageFormat::Jpeg
    } else if bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
        ImageFormat::Png
    } else {
        return None;
    };
    Some((frame_id, EncodedImage { format, bytes }))
}

/// How far from its end an image's end marker may lie (encoders may pad after it).
const TRAILER_SEARCH: usize = 1024;

/// The size a JPEG or PNG declares in its header, read without decoding it. Larger than
/// physquant decodes is an error, as in [`compressed_image`], and so is an image cut short
/// (no end-of-image marker: JPEG's EOI, PNG's IEND, near its end), the usual damage of a
/// partly written frame. Damage inside the coded data shows only when it is decoded (and in
/// `inspect --check`, which decodes every message).
pub fn compressed_dimensions(image: &EncodedImage) -> Result<(u32, u32), MessageError> {
    let data = &image.bytes[..];
    let tail = &data[data.len().saturating_sub(TRAILER_SEARCH)..];
    let (fmt, end, name): (_, &[u8], _) = match image.format {
        ImageFormat::Jpeg => (
            image::ImageFormat::Jpeg,
            &[0xFF, 0xD9],
            "JPEG's end-of-image marker (FF D9)",
        ),
        ImageFormat::Png => (image::ImageFormat::Png, b"IEND", "PNG's IEND chunk"),
    };
    if !tail.windows(end.len()).any(|w| w == end) {
        return Err(invalid!(
            "the image is cut short: the {} bytes do not end with {name}",
            data.len()
        ));
    }
    let (w, h) = image::ImageReader::with_format(std::io::Cursor::new(data), fmt)
        .into_dimensions()
        .map_err(|e| invalid!("cannot read the header of the {} bytes: {e}", data.len()))?;
    if w == 0 || h == 0 || w > MAX_IMAGE_SIDE || h > MAX_IMAGE_SIDE {
        return Err(invalid!(
            "its header says {w}x{h} (at most {MAX_IMAGE_SIDE} a side, at least 1)"
        ));
    }
    Ok((w, h))
}

/// A JPEG or PNG color image to RGB pixels: the decoder a frame's color uses when a stage
/// first asks for its pixels (the same decoding as [`compressed_image`]).
pub fn color_pixels(data: &[u8]) -> Result<image::RgbImage, MessageError> {
    match compressed_image("", data)? {
        ImageData::Color(c) => Ok(c),
        ImageData::Depth(_) => Err(invalid!("a 16-bit image, not color")),
    }
}

/// Decodes raw pixels. `step` is the row stride in bytes.
pub fn raw_image(
    width: u32,
    height: u32,
    encoding: &str,
    step: u32,
    big_endian: bool,
    data: &[u8],
) -> Result<ImageData, MessageError> {
    if width == 0 || height == 0 {
        return Err(invalid!("the image is {width}x{height}: no pixels"));
    }
    if width > MAX_IMAGE_SIDE || height > MAX_IMAGE_SIDE {
        return Err(invalid!(
            "the image declares {width}x{height}, beyond the {MAX_IMAGE_SIDE}-pixel limit"
        ));
    }
    let enc = encoding.to_ascii_lowercase();
    let bpp: usize = match enc.as_str() {
        "rgb8" | "bgr8" => 3,
        "rgba8" | "bgra8" => 4,
        "mono8" | "8uc1" => 1,
        "16uc1" | "mono16" => 2,
        "32fc1" => 4,
        _ => {
            return Err(invalid!(
                "unsupported image encoding {encoding:?} (supported: rgb8, bgr8, rgba8, bgra8, \
                 mono8, 16UC1, mono16, 32FC1)"
            ))
        }
    };
    let (w, h) = (width as usize, height as usize);
    let row = w * bpp;
    let step = step as usize;
    if step < row {
        return Err(invalid!(
            "{width}x{height} {encoding} needs rows of {row} bytes but `step` is {step}"
        ));
    }
    let needed = step * (h - 1) + row;
    if data.len() < needed {
        return Err(invalid!(
            "{width}x{height} {encoding} with step {step} needs {needed} bytes of pixel data, \
             the message has {}",
            data.len()
        ));
    }
    let rows = (0..h).map(|y| &data[y * step..y * step + row]);
    match enc.as_str() {
        "rgb8" | "bgr8" | "rgba8" | "bgra8" | "mono8" | "8uc1" => {
            let mut out = Vec::with_capacity(w * h * 3);
            for r in rows {
                match enc.as_str() {
                    "rgb8" => out.extend_from_slice(r),
                    "bgr8" => r
                        .chunks_exact(3)
                        .for_each(|p| out.extend([p[2], p[1], p[0]])),
                    "rgba8" => r
                        .chunks_exact(4)
                        .for_each(|p| out.extend([p[0], p[1], p[2]])),
                    "bgra8" => r
                        .chunks_exact(4)
                        .for_each(|p| out.extend([p[2], p[1], p[0]])),
                    _ => r.iter().for_each(|&g| out.extend([g, g, g])),
                }
            }
            RgbImage::from_raw(width, height, out)
                .map(ImageData::Color)
                .ok_or_else(|| invalid!("internal: pixel buffer size"))
        }
        "16uc1" | "mono16" => {
            let mut out = Vec::with_capacity(w * h);
            for r in rows {
                out.extend(r.chunks_exact(2).map(|b| {
                    let mm = if big_endian {
                        u16::from_be_bytes([b[0], b[1]])
                    } else {
                        u16::from_le_bytes([b[0], b[1]])
                    };
                    mm as f32 * 0.001
                }));
            }
            Ok(ImageData::Depth(DepthMap {
                width,
                height,
                data: out,
            }))
        }
        _ => {
            let mut out = Vec::with_capacity(w * h);
            for r in rows {
                out.extend(r.chunks_exact(4).map(|b| {
                    let b = [b[0], b[1], b[2], b[3]];
                    clean_depth(if big_endian {
                        f32::from_be_bytes(b)
                    } else {
                        f32::from_le_bytes(b)
                    })
                }));
            }
            Ok(ImageData::Depth(DepthMap {
                width,
                height,
                data: out,
            }))
        }
    }
}

/// Image-decoding limits: no decoder may allocate more than this for one frame.
fn limits() -> image::Limits {
    let mut l = image::Limits::default();
    l.max_image_width = Some(MAX_IMAGE_SIDE);
    l.max_image_height = Some(MAX_IMAGE_SIDE);
    l.max_alloc = Some(512 * 1024 * 1024);
    l
}

/// How a compressedDepth PNG holds depth.
#[derive(Debug, Clone, Copy, PartialEq)]
enum DepthPng {
    /// Millimetres (`16UC1`, `mono16`, and plain 16-bit PNGs).
    Millimetres,
    /// `32FC1; compressedDepth`: quantised inverse depth, depth = a / (v - b), 0 invalid.
    InverseDepth { a: f32, b: f32 },
}

/// Decodes a JPEG or PNG; a 16-bit grayscale PNG is depth in millimetres, or, in
/// compressed_depth_image_transport's `"32FC1; compressedDepth"` form, quantised inverse
/// depth with its two parameters in the 12-byte header (int32 format, float32 depthQuantA,
/// float32 depthQuantB).
pub fn compressed_image(format: &str, data: &[u8]) -> Result<ImageData, MessageError> {
    let (data, depth_png) = if format.contains("compressedDepth") {
        // image_transport's compressedDepth: a 12-byte configuration header, then a 16-bit PNG.
        if data.len() > 12 && data[12..].starts_with(b"\x89PNG") {
            let original = format.split(';').next().unwrap_or("").trim();
            let kind = if original.eq_ignore_ascii_case("32FC1") {
                let f =
                    |i: usize| f32::from_le_bytes([data[i], data[i + 1], data[i + 2], data[i + 3]]);
                let (a, b) = (f(4), f(8));
                if !(a.is_finite() && b.is_finite() && a > 0.0) {
                    return Err(invalid!(
                        "compressedDepth format {format:?}: the header's quantisation parameters \
                         are not usable (depthQuantA {a}, depthQuantB {b})"
                    ));
                }
                DepthPng::InverseDepth { a, b }
            } else {
                DepthPng::Millimetres
            };
            (&data[12..], kind)
        } else {
            return Err(invalid!(
                "compressedDepth format {format:?} without a 16-bit PNG payload is not supported"
            ));
        }
    } else {
        (data, DepthPng::Millimetres)
    };
    let fmt = if data.starts_with(&[0xFF, 0xD8, 0xFF]) {
        image::ImageFormat::Jpeg
    } else if data.starts_with(b"\x89PNG\r\n\x1a\n") {
        image::ImageFormat::Png
    } else {
        return Err(invalid!(
            "the {} bytes of this {format:?} image are neither JPEG nor PNG",
            data.len()
        ));
    };
    let mut reader = image::ImageReader::with_format(std::io::Cursor::new(data), fmt);
    reader.limits(limits());
    let img = reader.decode().map_err(|e| {
        invalid!(
            "cannot decode the {} bytes of {format:?} data: {e}",
            data.len()
        )
    })?;
    Ok(match img {
        image::DynamicImage::ImageLuma16(d) => {
            let (width, height) = d.dimensions();
            ImageData::Depth(DepthMap {
                width,
                height,
                data: d
                    .into_raw()
                    .into_iter()
                    .map(|v| match depth_png {
                        DepthPng::Millimetres => v as f32 * 0.001,
                        DepthPng::InverseDepth { .. } if v == 0 => 0.0,
                        DepthPng::InverseDepth { a, b } => {
                            let d = a / (v as f32 - b);
                            if d.is_finite() && d > 0.0 {
                                d
                            } else {
                                0.0
                            }
                        }
                    })
                    .collect(),
            })
        }
        image::DynamicImage::ImageRgb8(c) => ImageData::Color(c),
        other => ImageData::Color(other.to_rgb8()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raw_rgb_too_short_names_sizes() {
        let err = raw_image(640, 480, "rgb8", 1920, false, &[0; 30])
            .unwrap_err()
            .to_string();
        assert!(err.contains("921600") && err.contains("30"), "{err}");
    }

    #[test]
    fn a_message_of_another_kind_says_which_it_is() {
        let err =
            decode_camera(MessageKind::RosImage, &Bytes::from_static(&[0, 1, 0, 0])).unwrap_err();
        assert_eq!(
            err,
            MessageError::WrongKind {
                kind: MessageKind::RosImage,
                want: "a camera model message"
            }
        );
        assert_eq!(err.to_string(), "RosImage is not a camera model message");
        // A CDR message cut short names its field.
        let err = decode_camera(
            MessageKind::RosCameraInfo,
            &Bytes::from_static(&[0, 1, 0, 0]),
        )
        .unwrap_err();
        assert!(
            matches!(&err, MessageError::Field(FieldError::Short { field, .. }) if field == "header.stamp.sec"),
            "{err:?}"
        );
    }

    #[test]
    fn bgr_is_swapped_and_step_padding_skipped() {
        let data = [1, 2, 3, 9, 4, 5, 6, 9];
        let ImageData::Color(img) = raw_image(1, 2, "bgr8", 4, false, &data).unwrap() else {
            panic!("expected color")
        };
        assert_eq!(img.get_pixel(0, 0).0, [3, 2, 1]);
        assert_eq!(img.get_pixel(0, 1).0, [6, 5, 4]);
    }

    #[test]
    fn depth_16_is_millimetres_and_32f_nan_is_no_depth() {
        let ImageData::Depth(d) = raw_image(2, 1, "16UC1", 4, false, &[0xE8, 0x03, 0, 0]).unwrap()
        else {
            panic!()
        };
        assert_eq!(d.data, vec![1.0, 0.0]);
        let mut raw = Vec::new();
        raw.extend_from_slice(&0.5f32.to_le_bytes());
        raw.extend_from_slice(&f32::NAN.to_le_bytes());
        let ImageData::Depth(d) = raw_image(2, 1, "32FC1", 8, false, &raw).unwrap() else {
            panic!()
        };
        assert_eq!(d.data, vec![0.5, 0.0]);
    }

    #[test]
    fn big_endian_16_bit_depth() {
        let ImageData::Depth(d) = raw_image(1, 1, "mono16", 2, true, &[0x03, 0xE8]).unwrap() else {
            panic!()
        };
        assert_eq!(d.data, vec![1.0]);
    }

    #[test]
    fn stub_jpeg_is_a_clear_error() {
        let err = compressed_image("jpeg", &[255, 216, 255, 224, 0, 16, 74, 70, 73, 70])
            .unwrap_err()
            .to_string();
        assert!(err.contains("cannot decode the 10 bytes"), "{err}");
    }

    #[test]
    fn absurd_sizes_are_rejected() {
        // The limit itself, not the data being short (the data here is long enough for the
        // image it claims to be but for its side).
        let data = vec![0u8; 300_000 * 2];
        let err = |w, h, step| match raw_image(w, h, "rgb8", step, false, &data) {
            Ok(_) => panic!("{w}x{h} decoded"),
            Err(e) => e.to_string(),
        };
        let e = err(100_000, 2, 300_000);
        assert!(e.contains("beyond the 16384-pixel limit"), "{e}");
        let e = err(0, 2, 0);
        assert!(e.contains("no pixels"), "{e}");
        // Just inside the limit, it decodes.
        let row = 16_384 * 3;
        assert!(raw_image(16_384, 1, "rgb8", row as u32, false, &vec![0u8; row]).is_ok());
    }
}
