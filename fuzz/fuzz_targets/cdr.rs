//! ROS 2 CDR messages: Image, CompressedImage, CameraInfo, TFMessage, PoseStamped,
//! JointState. The first byte picks the type; the rest is the message.
#![no_main]

use bytes::Bytes;
use libfuzzer_sys::fuzz_target;
use physquant::capture::decode::{self, MessageKind};

const KINDS: [MessageKind; 6] = [
    MessageKind::RosImage,
    MessageKind::RosCompressedImage,
    MessageKind::RosCameraInfo,
    MessageKind::RosTfMessage,
    MessageKind::RosPoseStamped,
    MessageKind::RosJointState,
];

fuzz_target!(|data: &[u8]| {
    let Some((&pick, msg)) = data.split_first() else {
        return;
    };
    let kind = KINDS[pick as usize % KINDS.len()];
    let msg = Bytes::copy_from_slice(msg);
    match kind {
        MessageKind::RosImage | MessageKind::RosCompressedImage => {
            let _ = decode::image_header(kind, &msg);
            let _ = decode::decode_image(kind, &msg);
        }
        MessageKind::RosCameraInfo => {
            let _ = decode::decode_camera(kind, &msg);
        }
        MessageKind::RosJointState => {
            let _ = decode::decode_joint_state(&msg);
        }
        _ => {
            let _ = decode::decode_transforms(kind, &msg);
        }
    }
});
