//! One decoded RGB-D observation, with what the adapters downstream need of its source: the
//! color image as it was encoded (the viewer logs a JPEG as it is) and the messages it was
//! made of (a run file copies them, so that it replays alone). No recorder reaches back into
//! the capture.

use std::collections::BTreeMap;
use std::sync::Arc;

use bytes::Bytes;
use image::RgbImage;
use nalgebra::Isometry3;

use super::warning::named_enum;
use crate::geometry::{register_depth, DepthMap, Intrinsics};

named_enum! {
    /// How an image is encoded.
    pub enum ImageFormat {
        Jpeg = "jpeg",
        Png = "png",
    }
}

impl ImageFormat {
    pub fn mime(self) -> &'static str {
        match self {
            Self::Jpeg => "image/jpeg",
            Self::Png => "image/png",
        }
    }

    /// JPEG for `image/jpeg`; anything else is written as PNG.
    pub fn from_mime(mime: &str) -> Self {
        if mime == "image/jpeg" {
            Self::Jpeg
        } else {
            Self::Png
        }
    }
}

/// An encoded image: its format and bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct EncodedImage {
    pub format: ImageFormat,
    pub bytes: Vec<u8>,
}

/// The channel a source message was read from, as the capture declares it.
#[derive(Debug, Clone, PartialEq)]
pub struct SourceChannel {
    /// The channel's id in the capture (messages of one channel share it).
    pub id: u16,
    pub topic: String,
    pub message_encoding: String,
    pub metadata: BTreeMap<String, String>,
    /// Schema name, encoding and data, when the channel has a schema.
    pub schema: Option<(String, String, Vec<u8>)>,
}

/// One message of the capture, as it was recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct SourceMessage {
    pub channel: Arc<SourceChannel>,
    pub log_time_ns: u64,
    /// Where the message ends in the capture: with the channel and the log time it tells one
    /// message from another (a message shared by two frames is copied once).
    pub position: u64,
    pub data: Bytes,
}

/// One decoded RGB-D observation.
#[derive(Debug, Clone)]
pub struct RgbdFrame {
    /// The frame's number: its index among the capture's color frames, or, for a run file,
    /// among the frames of the capture it was made from.
    pub index: usize,
    /// Which pair of the capture it is (the capture's own numbering).
    pub pair: usize,
    pub log_time_ns: u64,
    pub color: RgbImage,
    pub color_k: Intrinsics,
    /// The color image as it was encoded in the capture, when it was JPEG or PNG.
    pub color_encoded: Option<EncodedImage>,
    /// Depth in metres at the depth sensor's resolution; 0 = no depth.
    pub depth: DepthMap,
    pub depth_k: Intrinsics,
    /// Extrinsic from the depth camera to the color camera, when the capture has one; without
    /// it both share their optical centre.
    pub color_from_depth: Option<Isometry3<f64>>,
    /// Pose of the color camera (OpenCV axes) in the world, when the capture has poses.
    pub world_from_camera: Option<Isometry3<f64>>,
    pub color_frame_id: String,
    /// The messages the frame was made of: color, depth, camera models, poses.
    pub source: Vec<SourceMessage>,
}

impl RgbdFrame {
    /// Depth re-sampled onto the color pixel grid.
    pub fn depth_in_color(&self) -> DepthMap {
        register_depth(
            &self.depth,
            &self.depth_k,
            &self.color_k,
            self.color_from_depth.as_ref(),
        )
    }
}
