//! The JSON encoding of Foxglove messages: the protobuf field names, `bytes` as base64.

use base64::Engine as _;
use serde_json::Value;

use super::{stamp, MessageError, TransformMsg};

pub(super) fn json_value(data: &[u8]) -> Result<Value, MessageError> {
    serde_json::from_slice(data).map_err(|e| MessageError::Json(e.to_string()))
}

pub(super) fn json_str(v: &Value, field: &str) -> Result<String, MessageError> {
    v.get(field)
        .and_then(Value::as_str)
        .map(str::to_owned)
        .ok_or_else(|| MessageError::json_field(field, "a string"))
}

pub(super) fn json_u32(v: &Value, field: &str) -> Result<u32, MessageError> {
    v.get(field)
        .and_then(Value::as_u64)
        .and_then(|n| u32::try_from(n).ok())
        .ok_or_else(|| MessageError::json_field(field, "a 32-bit unsigned integer"))
}

pub(super) fn json_f64(v: &Value, field: &str) -> Result<f64, MessageError> {
    v.get(field)
        .and_then(Value::as_f64)
        .ok_or_else(|| MessageError::json_field(field, "a number"))
}

pub(super) fn json_f64s(v: &Value, field: &str) -> Result<Vec<f64>, MessageError> {
    let arr = v
        .get(field)
        .and_then(Value::as_array)
        .ok_or_else(|| MessageError::json_field(field, "an array"))?;
    arr.iter()
        .map(|x| {
            x.as_f64()
                .ok_or_else(|| invalid!("field `{field}` holds a non-number"))
        })
        .collect()
}

pub(super) fn json_b64(v: &Value, field: &str) -> Result<Vec<u8>, MessageError> {
    let s = v
        .get(field)
        .and_then(Value::as_str)
        .ok_or_else(|| MessageError::json_field(field, "a base64 string"))?;
    base64::engine::general_purpose::STANDARD
        .decode(s)
        .map_err(|e| invalid!("field `{field}` is not valid base64: {e}"))
}

pub(super) fn json_stamp(v: &Value) -> u64 {
    let Some(t) = v.get("timestamp") else {
        return 0;
    };
    let sec = t.get("sec").and_then(Value::as_i64).unwrap_or(0);
    let nsec = t.get("nsec").and_then(Value::as_u64).unwrap_or(0);
    stamp(sec, nsec)
}

pub(super) fn json_vec3(v: &Value, field: &str) -> Result<[f64; 3], MessageError> {
    let o = v.get(field).ok_or_else(|| MessageError::Missing {
        field: field.into(),
    })?;
    Ok([json_f64(o, "x")?, json_f64(o, "y")?, json_f64(o, "z")?])
}

pub(super) fn json_quat(v: &Value, field: &str) -> Result<[f64; 4], MessageError> {
    let o = v.get(field).ok_or_else(|| MessageError::Missing {
        field: field.into(),
    })?;
    Ok([
        json_f64(o, "x")?,
        json_f64(o, "y")?,
        json_f64(o, "z")?,
        json_f64(o, "w")?,
    ])
}

pub(super) fn json_transform(v: &Value) -> Result<TransformMsg, MessageError> {
    Ok(TransformMsg {
        stamp_ns: json_stamp(v),
        parent: json_str(v, "parent_frame_id")?,
        child: json_str(v, "child_frame_id")?,
        translation: json_vec3(v, "translation")?,
        rotation_xyzw: json_quat(v, "rotation")?,
    })
}
