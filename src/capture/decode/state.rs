//! Camera models, transforms and joint states: the messages that say how each camera sees
//! and where it is.

use bytes::Bytes;
use prost::Message as _;
use serde_json::Value;

use super::json::*;
use super::{pb_err, ros_header, ts_ns, CameraModel, MessageError, MessageKind, TransformMsg};
use crate::capture::cdr::Cdr;

/// Decodes a camera model message.
pub fn decode_camera(kind: MessageKind, data: &Bytes) -> Result<CameraModel, MessageError> {
    let (stamp_ns, frame_id, width, height, distortion_model, distortion, k) = match kind {
        MessageKind::RosCameraInfo => {
            let mut c = Cdr::new(data)?;
            let (stamp_ns, frame_id) = ros_header(&mut c)?;
            let height = c.u32("height")?;
            let width = c.u32("width")?;
            let model = c.string("distortion_model")?;
            let d = c.f64_seq("d")?;
            let k: [f64; 9] = c.f64_array("k")?;
            (stamp_ns, frame_id, width, height, model, d, k.to_vec())
        }
        MessageKind::FoxgloveCameraCalibration { json: false } => {
            let m = foxglove::schemas::CameraCalibration::decode(data.clone()).map_err(pb_err)?;
            (
                m.timestamp.map(ts_ns).unwrap_or(0),
                m.frame_id,
                m.width,
                m.height,
                m.distortion_model,
                m.d,
                m.k,
            )
        }
        MessageKind::FoxgloveCameraCalibration { json: true } => {
            let v = json_value(data)?;
            (
                json_stamp(&v),
                json_str(&v, "frame_id").unwrap_or_default(),
                json_u32(&v, "width")?,
                json_u32(&v, "height")?,
                json_str(&v, "distortion_model").unwrap_or_default(),
                json_f64s(&v, "D")
                    .or_else(|_| json_f64s(&v, "d"))
                    .unwrap_or_default(),
                json_f64s(&v, "K").or_else(|_| json_f64s(&v, "k"))?,
            )
        }
        _ => {
            return Err(MessageError::WrongKind {
                kind,
                want: "a camera model message",
            })
        }
    };
    if k.len() != 9 {
        return Err(invalid!("K has {} values, not 9", k.len()));
    }
    let (fx, fy, cx, cy) = (k[0], k[4], k[2], k[5]);
    if !(fx.is_finite() && fy.is_finite() && fx > 0.0 && fy > 0.0) {
        return Err(invalid!(
            "K has fx={fx}, fy={fy}: the camera is not calibrated (focal lengths must be positive)"
        ));
    }
    if !(cx.is_finite() && cy.is_finite()) {
        return Err(invalid!("K has a non-finite principal point"));
    }
    Ok(CameraModel {
        stamp_ns,
        frame_id,
        k: crate::geometry::Intrinsics {
            width,
            height,
            fx,
            fy,
            cx,
            cy,
        },
        distortion_model,
        distortion,
    })
}

fn ros_transform(c: &mut Cdr<'_>) -> Result<([f64; 3], [f64; 4]), MessageError> {
    let t: [f64; 3] = c.f64_array("translation")?;
    let r: [f64; 4] = c.f64_array("rotation")?;
    Ok((t, r))
}

/// Decodes a transform or pose message into `parent_from_child` transforms.
pub fn decode_transforms(
    kind: MessageKind,
    data: &Bytes,
) -> Result<Vec<TransformMsg>, MessageError> {
    let out = match kind {
        MessageKind::RosTfMessage => {
            let mut c = Cdr::new(data)?;
            let n = c.u32("transforms")? as usize;
            c.check_count(n, 8 + 4 + 4 + 56, "transforms")?;
            let mut out = Vec::with_capacity(n);
            for _ in 0..n {
                let (stamp_ns, parent) = ros_header(&mut c)?;
                let child = c.string("child_frame_id")?;
                let (translation, rotation_xyzw) = ros_transform(&mut c)?;
                out.push(TransformMsg {
                    stamp_ns,
                    parent,
                    child,
                    translation,
                    rotation_xyzw,
                });
            }
            out
        }
        MessageKind::RosPoseStamped => {
            let mut c = Cdr::new(data)?;
            let (stamp_ns, parent) = ros_header(&mut c)?;
            let (translation, rotation_xyzw) = ros_transform(&mut c)?;
            vec![TransformMsg {
                stamp_ns,
                parent,
                child: String::new(),
                translation,
                rotation_xyzw,
            }]
        }
        MessageKind::FoxgloveFrameTransform { json: false } => {
            vec![fg_transform(
                foxglove::schemas::FrameTransform::decode(data.clone()).map_err(pb_err)?,
            )]
        }
        MessageKind::FoxgloveFrameTransforms { json: false } => {
            foxglove::schemas::FrameTransforms::decode(data.clone())
                .map_err(pb_err)?
                .transforms
                .into_iter()
                .map(fg_transform)
                .collect()
        }
        MessageKind::FoxglovePoseInFrame { json: false } => {
            let m = foxglove::schemas::PoseInFrame::decode(data.clone()).map_err(pb_err)?;
            let pose = m.pose.unwrap_or_default();
            let p = pose.position.unwrap_or_default();
            let q = pose.orientation.unwrap_or_default();
            vec![TransformMsg {
                stamp_ns: m.timestamp.map(ts_ns).unwrap_or(0),
                parent: m.frame_id,
                child: String::new(),
                translation: [p.x, p.y, p.z],
                rotation_xyzw: [q.x, q.y, q.z, q.w],
            }]
        }
        MessageKind::FoxgloveFrameTransform { json: true } => {
            vec![json_transform(&json_value(data)?)?]
        }
        MessageKind::FoxgloveFrameTransforms { json: true } => {
            let v = json_value(data)?;
            let list = v
                .get("transforms")
                .and_then(Value::as_array)
                .ok_or_else(|| MessageError::json_field("transforms", "an array"))?;
            list.iter().map(json_transform).collect::<Result<_, _>>()?
        }
        MessageKind::FoxglovePoseInFrame { json: true } => {
            let v = json_value(data)?;
            let pose = v.get("pose").ok_or_else(|| MessageError::Missing {
                field: "pose".into(),
            })?;
            vec![TransformMsg {
                stamp_ns: json_stamp(&v),
                parent: json_str(&v, "frame_id").unwrap_or_default(),
                child: String::new(),
                translation: json_vec3(pose, "position")?,
                rotation_xyzw: json_quat(pose, "orientation")?,
            }]
        }
        _ => {
            return Err(MessageError::WrongKind {
                kind,
                want: "a transform message",
            })
        }
    };
    for t in &out {
        let [x, y, z, w] = t.rotation_xyzw;
        let n = (x * x + y * y + z * z + w * w).sqrt();
        if !n.is_finite() || (n - 1.0).abs() > 1e-2 || t.translation.iter().any(|v| !v.is_finite())
        {
            return Err(invalid!(
                "transform {}→{} has a non-unit rotation (norm {n:.4}) or a non-finite translation",
                t.parent,
                t.child
            ));
        }
    }
    Ok(out)
}

fn fg_transform(m: foxglove::schemas::FrameTransform) -> TransformMsg {
    let t = m.translation.unwrap_or_default();
    let q = m.rotation.unwrap_or_default();
    TransformMsg {
        stamp_ns: m.timestamp.map(ts_ns).unwrap_or(0),
        parent: m.parent_frame_id,
        child: m.child_frame_id,
        translation: [t.x, t.y, t.z],
        rotation_xyzw: [q.x, q.y, q.z, q.w],
    }
}

/// Joint names and positions of a `sensor_msgs/msg/JointState`.
pub fn decode_joint_state(data: &[u8]) -> Result<(u64, Vec<(String, f64)>), MessageError> {
    let mut c = Cdr::new(data)?;
    let (stamp_ns, _) = ros_header(&mut c)?;
    let names = c.string_seq("name")?;
    let positions = c.f64_seq("position")?;
    Ok((stamp_ns, names.into_iter().zip(positions).collect()))
}
