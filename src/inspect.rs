//! `physquant inspect`: what a file holds and how physquant would read it.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use rayon::prelude::*;
use serde::Serialize;

use crate::capture::roles::{self, Roles, TopicInfo, TopicOverrides};
use crate::contracts::CaptureMeta;
use crate::contracts::{Warning, WarningCode, WarningStage};
use crate::mcapio::read::{McapSource, MsgLoc, ReadError, ScanStats};

#[derive(Debug, Serialize)]
pub struct InspectReport {
    pub file: String,
    pub bytes: u64,
    pub profile: String,
    pub library: String,
    pub layout: ScanStats,
    pub messages: usize,
    pub start_ns: Option<u64>,
    pub end_ns: Option<u64>,
    pub duration_s: Option<f64>,
    pub topics: Vec<TopicInfo>,
    pub roles: Roles,
    /// The `physquant.capture` record, parsed.
    pub capture: Option<CaptureMeta>,
    /// Every metadata record, as stored.
    pub metadata: Vec<MetadataEntry>,
    pub attachments: Vec<AttachmentEntry>,
    /// With `--check`: every message of a type physquant reads, decoded.
    pub check: Option<Vec<TopicCheck>>,
    pub warnings: Vec<Warning>,
}

#[derive(Debug, Serialize)]
pub struct TopicCheck {
    pub topic: String,
    pub decoded: usize,
    pub failed: usize,
}

#[derive(Debug, Serialize)]
pub struct MetadataEntry {
    pub name: String,
    pub values: BTreeMap<String, String>,
}

#[derive(Debug, Serialize)]
pub struct AttachmentEntry {
    pub name: String,
    pub media_type: String,
    pub bytes: u64,
    pub log_time_ns: u64,
}

pub fn inspect(
    path: &Path,
    overrides: &TopicOverrides,
    check: bool,
) -> Result<InspectReport, ReadError> {
    let src = McapSource::open(path)?;
    let mut r = report(&src, overrides);
    if check {
        let (checks, warnings) = check_messages(&src, &r.topics);
        r.check = Some(checks);
        r.warnings.extend(warnings);
    }
    Ok(r)
}

/// Decodes every message whose type physquant reads; each failure is a warning naming the
/// topic, sequence and log time.
///
/// The messages are decoded on every core in file order, all topics together, so each chunk
/// is decompressed once (topic by topic, a chunk holding several topics would be decompressed
/// once for each); the counts and warnings are reported topic by topic, in file order within
/// each.
pub fn check_messages(src: &McapSource, topics: &[TopicInfo]) -> (Vec<TopicCheck>, Vec<Warning>) {
    use crate::capture::decode::{self, MessageKind};
    let checked: Vec<&TopicInfo> = topics
        .iter()
        .filter(|t| !matches!(t.kind, MessageKind::Other | MessageKind::OtherJson))
        .collect();
    let topic_of: BTreeMap<u16, usize> = checked
        .iter()
        .enumerate()
        .map(|(i, t)| (t.channel_id, i))
        .collect();
    let locs: Vec<(usize, &MsgLoc)> = src
        .messages()
        .iter()
        .filter_map(|loc| Some((*topic_of.get(&loc.channel_id)?, loc)))
        .collect();
    // One task per chunk (messages outside chunks one each): a chunk's messages are decoded
    // by the thread that decompressed it, so no two threads decompress the same chunk.
    let groups: Vec<&[(usize, &MsgLoc)]> = locs
        .chunk_by(|a, b| a.1.chunk().is_some() && a.1.chunk() == b.1.chunk())
        .collect();
    let results: Vec<(usize, Result<(), String>)> = groups
        .par_iter()
        .flat_map_iter(|g| g.iter())
        .map(|&(i, loc)| {
            let kind = checked[i].kind;
            let r = src.read(loc).map_err(|e| e.to_string()).and_then(|m| {
                let r = if kind.is_raw_image() || kind.is_compressed_image() {
                    decode::decode_image(kind, &m.data).map(drop)
                } else if kind.is_camera_model() {
                    decode::decode_camera(kind, &m.data).map(drop)
                } else if kind.is_transform() {
                    decode::decode_transforms(kind, &m.data).map(drop)
                } else {
                    decode::decode_joint_state(&m.data).map(drop)
                };
                r.map_err(|e| format!("message {} at log time {}: {e}", m.sequence, m.log_time))
            });
            (i, r)
        })
        .collect();
    let mut checks: Vec<TopicCheck> = checked
        .iter()
        .map(|t| TopicCheck {
            topic: t.topic.clone(),
            decoded: 0,
            failed: 0,
        })
        .collect();
    let mut failures: Vec<Vec<Warning>> = vec![Vec::new(); checked.len()];
    for (i, res) in results {
        match res {
            Ok(()) => checks[i].decoded += 1,
            Err(e) => {
                checks[i].failed += 1;
                let t = checked[i];
                failures[i].push(Warning::new(
                    WarningStage::Decode,
                    WarningCode::BadMessage,
                    format!("{} ({}): {e}", t.topic, t.schema),
                ));
            }
        }
    }
    (checks, failures.into_iter().flatten().collect())
}

pub fn report(src: &McapSource, overrides: &TopicOverrides) -> InspectReport {
    let topics = roles::describe_topics(src);
    let roles = roles::assign_roles(&topics, overrides);
    let mut warnings = src.warnings().to_vec();
    let capture = src
        .metadata_named(crate::contracts::capture::CAPTURE_METADATA)
        .map(|m| CaptureMeta::from_map(&m.metadata, &mut warnings));
    let span = src.time_span();
    InspectReport {
        file: src.path().display().to_string(),
        bytes: src.file_len(),
        profile: src.profile.clone(),
        library: src.library.clone(),
        layout: src.stats().clone(),
        messages: src.messages().len(),
        start_ns: span.map(|s| s.0),
        end_ns: span.map(|s| s.1),
        duration_s: span.map(|(a, b)| (b - a) as f64 / 1e9),
        topics,
        roles,
        capture,
        metadata: src
            .metadata()
            .iter()
            .map(|m| MetadataEntry {
                name: m.name.clone(),
                values: m.metadata.clone(),
            })
            .collect(),
        attachments: src
            .attachments()
            .iter()
            .map(|a| AttachmentEntry {
                name: a.name.clone(),
                media_type: a.media_type.clone(),
                bytes: a.data_len,
                log_time_ns: a.log_time,
            })
            .collect(),
        check: None,
        warnings,
    }
}

/// A metadata value on one line: long or multi-line values are cut.
fn one_line(v: &str) -> String {
    let first = v.lines().next().unwrap_or("");
    if first.len() == v.len() && v.len() <= 80 {
        return v.to_owned();
    }
    let cut: String = first.chars().take(60).collect();
    format!("{cut}… ({} bytes)", v.len())
}

fn human_bytes(n: u64) -> String {
    const UNITS: [&str; 4] = ["B", "KiB", "MiB", "GiB"];
    let mut v = n as f64;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < UNITS.len() {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 {
        format!("{n} B")
    } else {
        format!("{v:.1} {}", UNITS[u])
    }
}

/// The report as text for a terminal.
pub fn render(r: &InspectReport) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "file:      {}", r.file);
    let _ = writeln!(
        s,
        "size:      {} ({} bytes); library {:?}, profile {:?}",
        human_bytes(r.bytes),
        r.bytes,
        r.library,
        r.profile
    );
    let _ = writeln!(
        s,
        "layout:    {}{} chunks read through their indexes, {} decompressed to index them",
        if r.layout.has_summary {
            "summary; "
        } else {
            "no summary; "
        },
        r.layout.chunks_indexed,
        r.layout.chunks_decompressed
    );
    match (r.start_ns, r.end_ns, r.duration_s) {
        (Some(a), Some(b), Some(d)) => {
            let _ = writeln!(
                s,
                "messages:  {} from {:.3} s to {:.3} s ({d:.3} s)",
                r.messages,
                a as f64 / 1e9,
                b as f64 / 1e9
            );
        }
        _ => {
            let _ = writeln!(s, "messages:  none");
        }
    }
    let _ = writeln!(s, "topics:");
    render_topics(&mut s, r);
    let role = |o: &Option<String>| o.clone().unwrap_or_else(|| "none".into());
    let _ = writeln!(
        s,
        "roles:     color {}, depth {}, color intrinsics {}, depth intrinsics {}",
        role(&r.roles.color),
        role(&r.roles.depth),
        role(&r.roles.color_info),
        role(&r.roles.depth_info)
    );
    if !r.roles.poses.is_empty() {
        let _ = writeln!(s, "           poses {}", r.roles.poses.join(", "));
    }
    if !r.roles.robot_state.is_empty() {
        let _ = writeln!(
            s,
            "           robot state {}",
            r.roles.robot_state.join(", ")
        );
    }
    if let Some(checks) = &r.check {
        for c in checks {
            let _ = writeln!(
                s,
                "check:     {}: {} decoded, {} failed",
                c.topic, c.decoded, c.failed
            );
        }
    }
    for m in &r.metadata {
        let values: Vec<String> = m
            .values
            .iter()
            .map(|(k, v)| format!("{k}={}", one_line(v)))
            .collect();
        let _ = writeln!(s, "metadata:  {}: {}", m.name, values.join(" "));
    }
    for a in &r.attachments {
        let _ = writeln!(
            s,
            "attachment: {} ({}, {})",
            a.name,
            a.media_type,
            human_bytes(a.bytes)
        );
    }
    for w in &r.warnings {
        let _ = writeln!(s, "warning:   {w}");
    }
    s
}

/// One line per topic: schema, encoding, count, what the first message shows, its roles.
fn render_topics(s: &mut String, r: &InspectReport) {
    let role_of = |t: &TopicInfo| -> Vec<&str> {
        let mut v = Vec::new();
        let is = |o: &Option<String>| o.as_deref() == Some(t.topic.as_str());
        if is(&r.roles.color) {
            v.push("color");
        }
        if is(&r.roles.depth) {
            v.push("depth");
        }
        if is(&r.roles.color_info) {
            v.push("color intrinsics");
        }
        if is(&r.roles.depth_info) {
            v.push("depth intrinsics");
        }
        if r.roles.poses.contains(&t.topic) {
            v.push("poses");
        }
        if r.roles.robot_state.contains(&t.topic) {
            v.push("robot state");
        }
        v
    };
    let width = r.topics.iter().map(|t| t.topic.len()).max().unwrap_or(0);
    for t in &r.topics {
        let schema = if t.schema.is_empty() {
            "(no schema)".to_owned()
        } else {
            t.schema.clone()
        };
        let mut extra = String::new();
        if let Some(i) = &t.image {
            let size = if i.width > 0 {
                format!(" {}x{}", i.width, i.height)
            } else {
                String::new()
            };
            let _ = write!(extra, "  {}{size}", i.encoding);
            if !i.frame_id.is_empty() {
                let _ = write!(extra, " frame {}", i.frame_id);
            }
        }
        if let Some(c) = &t.camera {
            let _ = write!(
                extra,
                "  {}x{} fx {:.1} fy {:.1} cx {:.1} cy {:.1}",
                c.k.width, c.k.height, c.k.fx, c.k.fy, c.k.cx, c.k.cy
            );
        }
        if let Some(e) = &t.peek_error {
            let _ = write!(extra, "  (first message unreadable: {e})");
        }
        let roles = role_of(t);
        let roles = if roles.is_empty() {
            String::new()
        } else {
            format!("  [{}]", roles.join(", "))
        };
        let _ = writeln!(
            *s,
            "  {:width$}  {} ({})  {} msgs{extra}{roles}",
            t.topic, schema, t.message_encoding, t.messages
        );
    }
}
