//! One decoded RGB-D observation, with what the adapters downstream need of its source: the
//! color image as it was encoded (the viewer logs a JPEG as it is) and the messages it was
//! made of (a run file copies them, so that it replays alone). No recorder reaches back into
//! the capture.

use std::collections::BTreeMap;
use std::sync::{Arc, OnceLock};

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

/// A JPEG or PNG color image to pixels (the capture adapter's decoder), or why not.
pub type ColorDecoder = fn(&[u8]) -> Result<RgbImage, Box<dyn std::error::Error + Send + Sync>>;

/// Why a frame of a capture cannot be loaded; each names the frame, or the topic and log time
/// of the message at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrameError {
    #[error("frame {0} does not exist")]
    NoSuchFrame(usize),
    #[error("frame {0} has no depth frame within the pairing tolerance")]
    NoDepth(usize),
    /// One of the frame's messages cannot be read or decoded.
    #[error("{topic} at log time {log_time}: {detail}")]
    Message {
        topic: String,
        log_time: u64,
        detail: String,
    },
    #[error("no color camera model")]
    NoColorCamera,
    /// The camera model in force for an image topic cannot be had.
    #[error("camera model for {topic}: {detail}")]
    Camera { topic: String, detail: String },
    #[error(transparent)]
    Pixels(#[from] ColorError),
}

/// The color image of a frame cannot be decoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{origin}: the color image cannot be decoded: {reason}")]
pub struct ColorError {
    /// Where the image came from (topic and log time).
    pub origin: String,
    pub reason: String,
}

/// A frame's color image. A JPEG or PNG stays encoded until a stage asks for its pixels, and
/// is then decoded once: detection by depth, the viewer and the run file never do (they take
/// the encoded bytes), so a replay decodes only the frames whose pixels something looks at.
#[derive(Debug, Clone)]
pub struct FrameColor {
    width: u32,
    height: u32,
    encoded: Option<Encoded>,
    pixels: OnceLock<Result<RgbImage, ColorError>>,
}

/// An encoded color image, how to decode it, and where it came from (for the error).
#[derive(Debug, Clone)]
struct Encoded {
    image: EncodedImage,
    decoder: ColorDecoder,
    origin: String,
}

impl FrameColor {
    /// Pixels already decoded (raw frames, or an image made here).
    pub fn decoded(img: RgbImage) -> Self {
        let pixels = OnceLock::new();
        let (width, height) = img.dimensions();
        let _ = pixels.set(Ok(img));
        Self {
            width,
            height,
            encoded: None,
            pixels,
        }
    }

    /// An encoded image whose header gave its size; `origin` names it in a decoding error.
    pub fn encoded(
        image: EncodedImage,
        (width, height): (u32, u32),
        decoder: ColorDecoder,
        origin: String,
    ) -> Self {
        Self {
            width,
            height,
            encoded: Some(Encoded {
                image,
                decoder,
                origin,
            }),
            pixels: OnceLock::new(),
        }
    }

    pub fn dimensions(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// The image as it was encoded in the capture, when it was JPEG or PNG.
    pub fn encoded_image(&self) -> Option<&EncodedImage> {
        self.encoded.as_ref().map(|e| &e.image)
    }

    /// The pixels, decoded on the first call (a decoded size other than the header's is an
    /// error: every stage measures in the header's pixels).
    pub fn pixels(&self) -> Result<&RgbImage, ColorError> {
        self.pixels
            .get_or_init(|| {
                // Decoded frames are made with their pixels set, so only an encoded one is here.
                let Some(e) = &self.encoded else {
                    return Err(ColorError {
                        origin: String::new(),
                        reason: "no pixels and no encoded image".into(),
                    });
                };
                let fail = |reason: String| ColorError {
                    origin: e.origin.clone(),
                    reason,
                };
                let img = (e.decoder)(&e.image.bytes).map_err(|why| fail(why.to_string()))?;
                if img.dimensions() != (self.width, self.height) {
                    return Err(fail(format!(
                        "decoded to {}x{}, its header says {}x{}",
                        img.width(),
                        img.height(),
                        self.width,
                        self.height
                    )));
                }
                Ok(img)
            })
            .as_ref()
            .map_err(Clone::clone)
    }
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
    pub color: FrameColor,
    pub color_k: Intrinsics,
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

#[cfg(test)]
mod tests {
    use super::*;

    fn gray_4x3(_: &[u8]) -> Result<RgbImage, Box<dyn std::error::Error + Send + Sync>> {
        Ok(RgbImage::from_pixel(4, 3, image::Rgb([9, 9, 9])))
    }

    fn broken(_: &[u8]) -> Result<RgbImage, Box<dyn std::error::Error + Send + Sync>> {
        Err("bad Huffman code".into())
    }

    fn jpeg() -> EncodedImage {
        EncodedImage {
            format: ImageFormat::Jpeg,
            bytes: vec![0xFF, 0xD8, 0xFF, 0xD9],
        }
    }

    #[test]
    fn encoded_color_is_decoded_when_asked_and_its_failures_name_where_it_came_from() {
        let c = FrameColor::encoded(jpeg(), (4, 3), gray_4x3, "/color at 5".into());
        assert_eq!(c.dimensions(), (4, 3));
        assert_eq!(c.pixels().unwrap().get_pixel(3, 2).0, [9, 9, 9]);
        assert!(c.encoded_image().is_some());
        // A header that disagrees with the pixels is refused: stages measure in its pixels.
        let wrong = FrameColor::encoded(jpeg(), (8, 6), gray_4x3, "/color at 5".into());
        let e = wrong.pixels().unwrap_err().to_string();
        assert!(
            e.contains("/color at 5") && e.contains("4x3") && e.contains("8x6"),
            "{e}"
        );
        let bad = FrameColor::encoded(jpeg(), (4, 3), broken, "/color at 7".into());
        let e = bad.pixels().unwrap_err().to_string();
        assert_eq!(
            e,
            "/color at 7: the color image cannot be decoded: bad Huffman code"
        );
        // Raw pixels are there from the start and have no encoded form.
        let raw = FrameColor::decoded(RgbImage::new(2, 2));
        assert!(raw.pixels().is_ok() && raw.encoded_image().is_none());
    }
}
