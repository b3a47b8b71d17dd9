//! The run file (`replay --results RUN.mcap`): the sampled input frames and their intrinsics
//! and poses, copied from the capture on their own topics (so the run file replays alone),
//! then one channel per stage output (DESIGN.md, "Result channels").

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Context as _;
use foxglove::schemas::{
    Color, CompressedImage, ImageAnnotations, Point2, PointsAnnotation, RawImage, TextAnnotation,
    Timestamp,
};
use serde::Serialize;

use crate::capture::Capture;
use crate::geometry::Mask;
use crate::mcapio::{McapOut, MsgLoc};

pub mod topics {
    pub const DETECTION: &str = "/physquant/detection";
    pub const MASK: &str = "/physquant/mask";
    pub const SCALE: &str = "/physquant/scale";
    pub const PROMPT_IMAGE: &str = "/physquant/prompt_image";
    pub const CROSS_SECTION: &str = "/physquant/cross_section";
    pub const VLM: &str = "/physquant/vlm";
    pub const ESTIMATE: &str = "/physquant/estimate";
    pub const WARNINGS: &str = "/physquant/warnings";
}

/// Metadata record describing the run (settings, frame indices of the copied frames).
pub const RUN_METADATA: &str = "physquant.run";

/// A permissive JSON schema naming the type (Foxglove shows the fields either way).
fn json_schema(title: &str) -> String {
    format!(r#"{{"title":"{title}","type":"object"}}"#)
}

fn stamp(ns: u64) -> Timestamp {
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

pub struct RunWriter {
    out: McapOut,
    copied: BTreeMap<u16, u16>,
    copied_locs: std::collections::BTreeSet<(u16, u64, u64)>,
}

impl RunWriter {
    pub fn create(path: &Path) -> anyhow::Result<Self> {
        Ok(Self {
            out: McapOut::create(path)?,
            copied: BTreeMap::new(),
            copied_locs: Default::default(),
        })
    }

    pub fn metadata(&mut self, name: &str, values: BTreeMap<String, String>) -> anyhow::Result<()> {
        self.out.metadata(name, values)
    }

    /// Copies one message of the capture onto the same topic and schema (once).
    pub fn copy(&mut self, capture: &Capture, loc: &MsgLoc) -> anyhow::Result<()> {
        let key = (loc.channel_id, loc.log_time, loc.record_end);
        if !self.copied_locs.insert(key) {
            return Ok(());
        }
        let src = &capture.source;
        let msg = src
            .read(loc)
            .with_context(|| format!("cannot copy a message from {}", src.path().display()))?;
        let id = match self.copied.get(&loc.channel_id) {
            Some(id) => *id,
            None => {
                let ch = &msg.channel;
                let schema = src.schema(ch.schema_id);
                let id = self.out.raw_channel(
                    &ch.topic,
                    schema.map(|s| (s.name.as_str(), s.encoding.as_str(), s.data.as_slice())),
                    &ch.message_encoding,
                    &ch.metadata,
                )?;
                self.copied.insert(loc.channel_id, id);
                id
            }
        };
        self.out.write_raw(id, msg.log_time, &msg.data)
    }

    pub fn detection(&mut self, t: u64, bbox: [f64; 4], label: &str) -> anyhow::Result<()> {
        let ch = self.out.channel::<ImageAnnotations>(topics::DETECTION)?;
        let p = |x: f64, y: f64| Point2 { x, y };
        let green = Color {
            r: 0.16,
            g: 0.86,
            b: 0.24,
            a: 1.0,
        };
        let msg = ImageAnnotations {
            circles: vec![],
            points: vec![PointsAnnotation {
                timestamp: Some(stamp(t)),
                r#type: foxglove::schemas::points_annotation::Type::LineLoop as i32,
                points: vec![
                    p(bbox[0], bbox[1]),
                    p(bbox[2], bbox[1]),
                    p(bbox[2], bbox[3]),
                    p(bbox[0], bbox[3]),
                ],
                outline_color: Some(green),
                outline_colors: vec![],
                fill_color: None,
                thickness: 3.0,
                ..Default::default()
            }],
            texts: vec![TextAnnotation {
                timestamp: Some(stamp(t)),
                position: Some(p(bbox[0], (bbox[1] - 4.0).max(0.0))),
                text: label.to_owned(),
                font_size: 18.0,
                text_color: Some(green),
                background_color: Some(Color {
                    r: 0.0,
                    g: 0.0,
                    b: 0.0,
                    a: 0.6,
                }),
                ..Default::default()
            }],
            ..Default::default()
        };
        self.out.write(ch, t, &msg)
    }

    pub fn mask(&mut self, t: u64, frame_id: &str, mask: &Mask) -> anyhow::Result<()> {
        let ch = self.out.channel::<RawImage>(topics::MASK)?;
        let data: Vec<u8> = mask.data.iter().map(|b| if *b { 255 } else { 0 }).collect();
        let msg = RawImage {
            timestamp: Some(stamp(t)),
            frame_id: frame_id.to_owned(),
            width: mask.width,
            height: mask.height,
            encoding: "mono8".to_owned(),
            step: mask.width,
            data: data.into(),
        };
        self.out.write(ch, t, &msg)
    }

    pub fn json<T: Serialize>(
        &mut self,
        topic: &str,
        title: &str,
        t: u64,
        value: &T,
    ) -> anyhow::Result<()> {
        let ch = self.out.json_channel(topic, title, &json_schema(title))?;
        self.out.write_json(ch, t, value)
    }

    pub fn image(&mut self, topic: &str, t: u64, format: &str, bytes: &[u8]) -> anyhow::Result<()> {
        let ch = self.out.channel::<CompressedImage>(topic)?;
        let msg = CompressedImage {
            timestamp: Some(stamp(t)),
            frame_id: String::new(),
            data: bytes.to_vec().into(),
            format: format.to_owned(),
        };
        self.out.write(ch, t, &msg)
    }

    pub fn finish(self) -> anyhow::Result<std::path::PathBuf> {
        self.out.finish()
    }
}

/// The run file as a pipeline recorder.
pub struct RunRecorder {
    writer: RunWriter,
    settings: crate::replay::RunSettings,
    /// (log time, frame number) of every copied frame.
    frames: Vec<(u64, usize)>,
}

impl RunRecorder {
    pub fn new(writer: RunWriter, settings: &crate::replay::RunSettings) -> anyhow::Result<Self> {
        Ok(Self {
            writer,
            settings: settings.clone(),
            frames: Vec::new(),
        })
    }
}

impl crate::pipeline::Recorder for RunRecorder {
    fn frame(
        &mut self,
        capture: &Capture,
        frame: &crate::capture::RgbdFrame,
        _depth_in_color: &crate::geometry::DepthMap,
    ) -> anyhow::Result<()> {
        for loc in capture.frame_messages(frame.pair) {
            self.writer.copy(capture, &loc)?;
        }
        self.frames.push((frame.log_time_ns, frame.index));
        Ok(())
    }

    fn detection(
        &mut self,
        frame: &crate::capture::RgbdFrame,
        det: &crate::pipeline::Detection,
        mask_color: &Mask,
        label: &str,
    ) -> anyhow::Result<()> {
        let t = frame.log_time_ns;
        self.writer.detection(t, det.bbox_px, label)?;
        self.writer.mask(t, &frame.color_frame_id, mask_color)?;
        #[derive(Serialize)]
        struct DetectionRecord<'a> {
            frame: usize,
            label: &'a str,
            detection: &'a crate::pipeline::Detection,
        }
        self.writer.json(
            &format!("{}/info", topics::DETECTION),
            "physquant.Detection",
            t,
            &DetectionRecord {
                frame: frame.index,
                label,
                detection: det,
            },
        )
    }

    fn scale(
        &mut self,
        frame: &crate::capture::RgbdFrame,
        s: &crate::pipeline::scale::ScaleResult,
    ) -> anyhow::Result<()> {
        self.writer
            .json(topics::SCALE, "physquant.Scale", frame.log_time_ns, s)
    }

    fn single_view_mass(&mut self, _frame: usize, _t: u64, _kg: f64) -> anyhow::Result<()> {
        // Part of the per-frame records written with the estimate.
        Ok(())
    }

    fn fused(&mut self, _fused: &crate::pipeline::fuse::Fused) -> anyhow::Result<()> {
        // Written with the estimate (one record).
        Ok(())
    }

    fn prompt_image(
        &mut self,
        name: &str,
        log_time_ns: u64,
        format: &str,
        bytes: &[u8],
    ) -> anyhow::Result<()> {
        let topic = format!("{}/{name}", topics::PROMPT_IMAGE);
        self.writer.image(&topic, log_time_ns, format, bytes)?;
        if name == crate::pipeline::Tool::CrossSection.name() {
            self.writer
                .image(topics::CROSS_SECTION, log_time_ns, format, bytes)?;
        }
        Ok(())
    }

    fn vlm(&mut self, ex: &crate::vlm::Exchange, log_time_ns: u64) -> anyhow::Result<()> {
        self.writer
            .json(topics::VLM, "physquant.VlmExchange", log_time_ns, ex)
    }

    fn estimate(
        &mut self,
        replay: &crate::pipeline::Replay,
        _markdown: &str,
        log_time_ns: u64,
    ) -> anyhow::Result<()> {
        #[derive(Serialize)]
        struct EstimateRecord<'a> {
            mass_kg: Option<f64>,
            mass_interval_kg: Option<[f64; 2]>,
            method: String,
            estimate: &'a Option<crate::pipeline::mass::MassEstimate>,
            fused: &'a Option<crate::pipeline::fuse::Fused>,
            frames: &'a [crate::pipeline::FrameOutput],
            summary: &'a crate::pipeline::Summary,
        }
        let method = match &replay.fused {
            Some(f) => format!("geometry: {} volume x density prior", f.method),
            None => "geometry: no volume".to_owned(),
        };
        self.writer.json(
            topics::ESTIMATE,
            "physquant.Estimate",
            log_time_ns,
            &EstimateRecord {
                mass_kg: replay.summary.mass_kg,
                mass_interval_kg: replay.summary.mass_interval_kg,
                method,
                estimate: &replay.estimate,
                fused: &replay.fused,
                frames: &replay.frames,
                summary: &replay.summary,
            },
        )
    }

    fn warning(&mut self, at: (usize, u64), w: &crate::warnings::Warning) -> anyhow::Result<()> {
        self.writer
            .json(topics::WARNINGS, "physquant.Warning", at.1, w)
    }

    fn finish(self: Box<Self>) -> anyhow::Result<()> {
        let mut me = *self;
        me.frames.sort_unstable();
        me.frames.dedup();
        let numbers: Vec<usize> = me.frames.iter().map(|f| f.1).collect();
        me.writer.metadata(
            RUN_METADATA,
            crate::replay::run_metadata(&me.settings, &numbers)?,
        )?;
        me.writer.finish().map(drop)
    }
}
