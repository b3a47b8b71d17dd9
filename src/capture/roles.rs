//! Topic roles: which channel is the color stream, which the depth, which camera model belongs
//! to each, which channels carry poses and robot state. Found from schemas and encodings (and,
//! for raw images, the encoding of the first message), with explicit overrides.

use serde::Serialize;

use super::decode::{self, MessageKind};
use crate::mcapio::read::McapSource;

/// One channel as `inspect` shows it.
#[derive(Debug, Clone, Serialize)]
pub struct TopicInfo {
    pub topic: String,
    pub channel_id: u16,
    pub schema: String,
    pub schema_encoding: String,
    pub message_encoding: String,
    pub kind: MessageKind,
    pub messages: usize,
    pub first_log_time_ns: Option<u64>,
    pub last_log_time_ns: Option<u64>,
    /// For images: encoding (or compressed format) and declared size of the first message.
    pub image: Option<ImageSummary>,
    /// For camera models: the first message's frame id and size.
    pub camera: Option<CameraSummary>,
    /// Why the first message could not be read, if it could not.
    pub peek_error: Option<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct ImageSummary {
    pub encoding: String,
    pub width: u32,
    pub height: u32,
    pub frame_id: String,
    pub depth: bool,
}

/// A camera-model topic's first model, as `inspect` shows it.
#[derive(Debug, Clone, Serialize)]
pub struct CameraSummary {
    pub frame_id: String,
    #[serde(flatten)]
    pub k: crate::geometry::Intrinsics,
}

/// The topic of each role, or null.
#[derive(Debug, Clone, Default, Serialize, PartialEq, Eq)]
pub struct Roles {
    pub color: Option<String>,
    pub depth: Option<String>,
    pub color_info: Option<String>,
    pub depth_info: Option<String>,
    pub poses: Vec<String>,
    pub robot_state: Vec<String>,
}

/// Explicit topic choices (`--color-topic`, `--depth-topic`, `--info-topic`,
/// `--depth-info-topic`).
#[derive(Debug, Clone, Default)]
pub struct TopicOverrides {
    pub color: Option<String>,
    pub depth: Option<String>,
    pub color_info: Option<String>,
    pub depth_info: Option<String>,
}

/// Lists every channel with what its schema and first message say.
pub fn describe_topics(src: &McapSource) -> Vec<TopicInfo> {
    let mut out = Vec::new();
    for ch in src.channels() {
        let (schema, schema_encoding) = src
            .schema(ch.schema_id)
            .map(|s| (s.name.clone(), s.encoding.clone()))
            .unwrap_or_default();
        let kind = MessageKind::classify(&schema, &ch.message_encoding);
        let msgs = src.channel_messages(ch.id);
        let mut info = TopicInfo {
            topic: ch.topic.clone(),
            channel_id: ch.id,
            schema,
            schema_encoding,
            message_encoding: ch.message_encoding.clone(),
            kind,
            messages: msgs.len(),
            first_log_time_ns: msgs.first().map(|m| m.log_time),
            last_log_time_ns: msgs.last().map(|m| m.log_time),
            image: None,
            camera: None,
            peek_error: None,
        };
        let ros1 = src
            .schema(ch.schema_id)
            .filter(|_| ch.message_encoding == "cdr")
            .and_then(|s| ros1_definition(&s.name, &s.data));
        if let Some(why) = ros1 {
            // Its messages are not CDR either: nothing of the channel is read.
            info.kind = MessageKind::Other;
            info.peek_error = Some(why);
            out.push(info);
            continue;
        }
        let peek_image = kind.is_raw_image() || kind.is_compressed_image();
        if let Some(first) = msgs
            .first()
            .filter(|_| peek_image || kind.is_camera_model())
        {
            match src.read(first) {
                Err(e) => info.peek_error = Some(e.to_string()),
                Ok(msg) if peek_image => match decode::image_header(kind, &msg.data) {
                    Ok(h) => {
                        let depth = h.is_depth()
                            || (kind.is_compressed_image() && topic_says_depth(&ch.topic));
                        info.image = Some(ImageSummary {
                            encoding: h.encoding,
                            width: h.width,
                            height: h.height,
                            frame_id: h.frame_id,
                            depth,
                        })
                    }
                    Err(e) => info.peek_error = Some(e.to_string()),
                },
                Ok(msg) => match decode::decode_camera(kind, &msg.data) {
                    Ok(c) => {
                        info.camera = Some(CameraSummary {
                            frame_id: c.frame_id,
                            k: c.k,
                        })
                    }
                    Err(e) => info.peek_error = Some(e.to_string()),
                },
            }
        }
        out.push(info);
    }
    out.sort_by(|a, b| a.topic.cmp(&b.topic));
    out
}

/// Why a schema with a ROS 2 type name (`pkg/msg/Type`) holds a ROS 1 definition, if it
/// does: ROS 1's `std_msgs/Header` begins with `uint32 seq`, which ROS 2 removed, and ROS 1
/// writes `time`/`duration` where ROS 2 has `builtin_interfaces/Time`. A bag converted without
/// its types translated keeps them, and its messages are ROS 1 serialised, not CDR.
pub fn ros1_definition(name: &str, data: &[u8]) -> Option<String> {
    if !name.contains("/msg/") {
        return None;
    }
    let text = String::from_utf8_lossy(data);
    let mut section = "";
    for line in text.lines() {
        let line = line.trim();
        if let Some(s) = line.strip_prefix("MSG: ") {
            section = s.trim();
            continue;
        }
        let is_header = section == "std_msgs/Header" || section == "Header";
        let ros1_field = (is_header
            && line.split_whitespace().collect::<Vec<_>>() == ["uint32", "seq"])
            || line
                .split_whitespace()
                .next()
                .is_some_and(|t| t == "time" || t == "duration");
        if ros1_field {
            return Some(format!(
                "the schema {name} holds a ROS 1 definition under a ROS 2 type name (it has \
                 `{line}`, which ROS 2 messages do not); its messages are ROS 1 data, not CDR. \
                 Convert the bag with its types translated (rosbags-convert with \
                 --src-typestore ros1_noetic --dst-typestore ros2_humble)"
            ));
        }
    }
    None
}

fn topic_says_depth(topic: &str) -> bool {
    let t = topic.to_ascii_lowercase();
    t.contains("depth")
}

fn color_score(t: &TopicInfo) -> i64 {
    let topic = t.topic.to_ascii_lowercase();
    let mut s = 0;
    if topic.contains("color") || topic.contains("rgb") {
        s += 4;
    }
    if topic.contains("infra") || topic.contains("/ir") || topic.contains("mask") {
        s -= 4;
    }
    if topic.starts_with("/physquant/") {
        s -= 8;
    }
    s
}

fn depth_score(t: &TopicInfo) -> i64 {
    let topic = t.topic.to_ascii_lowercase();
    let mut s = 0;
    if topic.contains("aligned") || topic.contains("registered") {
        s += 2;
    }
    if topic.contains("depth") {
        s += 1;
    }
    s
}

/// Topic path components shared by two topics, not counting their last component.
fn shared_prefix(a: &str, b: &str) -> usize {
    let pa: Vec<&str> = a.split('/').filter(|s| !s.is_empty()).collect();
    let pb: Vec<&str> = b.split('/').filter(|s| !s.is_empty()).collect();
    let (pa, pb) = (
        &pa[..pa.len().saturating_sub(1)],
        &pb[..pb.len().saturating_sub(1)],
    );
    pa.iter().zip(pb).take_while(|(x, y)| x == y).count()
}

/// Picks the topic of each role. Overrides win; an override naming no suitable topic is an
/// error, reported by the caller from [`check_override`].
pub fn assign_roles(topics: &[TopicInfo], overrides: &TopicOverrides) -> Roles {
    let images = |depth: bool| {
        topics.iter().filter(move |t| {
            t.image.as_ref().is_some_and(|i| i.depth == depth)
                && t.messages > 0
                && !t.topic.starts_with("/physquant/")
        })
    };
    let best = |it: Vec<&TopicInfo>, score: fn(&TopicInfo) -> i64| {
        it.into_iter()
            .max_by(|a, b| {
                score(a)
                    .cmp(&score(b))
                    .then(a.messages.cmp(&b.messages))
                    .then(b.topic.cmp(&a.topic))
            })
            .map(|t| t.topic.clone())
    };
    let color = overrides
        .color
        .clone()
        .or_else(|| best(images(false).collect(), color_score));
    let depth = overrides
        .depth
        .clone()
        .or_else(|| best(images(true).collect(), depth_score));

    let infos: Vec<&TopicInfo> = topics.iter().filter(|t| t.kind.is_camera_model()).collect();
    let info_for = |image_topic: &Option<String>| -> Option<String> {
        let image_topic = image_topic.as_ref()?;
        let image = topics.iter().find(|t| &t.topic == image_topic)?;
        let frame = image
            .image
            .as_ref()
            .map(|i| i.frame_id.as_str())
            .unwrap_or("");
        infos
            .iter()
            .map(|i| {
                let same_frame =
                    !frame.is_empty() && i.camera.as_ref().is_some_and(|c| c.frame_id == frame);
                let score =
                    if same_frame { 1000 } else { 0 } + shared_prefix(&i.topic, image_topic) as i64;
                (score, *i)
            })
            .max_by(|a, b| a.0.cmp(&b.0).then(b.1.topic.cmp(&a.1.topic)))
            .map(|(_, i)| i.topic.clone())
    };
    let color_info = overrides.color_info.clone().or_else(|| info_for(&color));
    let depth_info = overrides.depth_info.clone().or_else(|| info_for(&depth));
    let poses = topics
        .iter()
        .filter(|t| t.kind.is_transform() && t.messages > 0)
        .map(|t| t.topic.clone())
        .collect();
    let robot_state = topics
        .iter()
        .filter(|t| {
            matches!(t.kind, MessageKind::RosJointState | MessageKind::OtherJson)
                && !t.topic.starts_with("/physquant/")
                && t.messages > 0
        })
        .map(|t| t.topic.clone())
        .collect();
    Roles {
        color,
        depth,
        color_info,
        depth_info,
        poses,
        robot_state,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefix_ignores_the_last_component() {
        assert_eq!(
            shared_prefix(
                "/device_0/sensor_0/Depth_0/image/data",
                "/device_0/sensor_0/Depth_0/info/camera_info"
            ),
            3
        );
        assert_eq!(
            shared_prefix(
                "/device_0/sensor_0/Depth_0/image/data",
                "/device_0/sensor_1/Color_0/info/camera_info"
            ),
            1
        );
    }
}
