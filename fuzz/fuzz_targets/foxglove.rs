//! Foxglove schemas in protobuf and in JSON: RawImage, CompressedImage, CameraCalibration,
//! FrameTransform(s), PoseInFrame. The first byte picks the type and the encoding.
#![no_main]

use bytes::Bytes;
use libfuzzer_sys::fuzz_target;
use physquant::capture::decode::{self, MessageKind};

fn kind(pick: u8) -> MessageKind {
    let json = pick & 1 == 1;
    match (pick >> 1) % 6 {
        0 => MessageKind::FoxgloveRawImage { json },
        1 => MessageKind::FoxgloveCompressedImage { json },
        2 => MessageKind::FoxgloveCameraCalibration { json },
        3 => MessageKind::FoxgloveFrameTransform { json },
        4 => MessageKind::FoxgloveFrameTransforms { json },
        _ => MessageKind::FoxglovePoseInFrame { json },
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&pick, msg)) = data.split_first() else {
        return;
    };
    let kind = kind(pick);
    let msg = Bytes::copy_from_slice(msg);
    match kind {
        MessageKind::FoxgloveRawImage { .. } | MessageKind::FoxgloveCompressedImage { .. } => {
            let _ = decode::image_header(kind, &msg);
            let _ = decode::decode_image(kind, &msg);
        }
        MessageKind::FoxgloveCameraCalibration { .. } => {
            let _ = decode::decode_camera(kind, &msg);
        }
        _ => {
            let _ = decode::decode_transforms(kind, &msg);
        }
    }
});
