//! The run file (`replay --results RUN.mcap`): the sampled input frames and their intrinsics
//! and poses, copied from the capture on their own topics (so the run file replays alone),
//! then one channel per stage output (docs/contracts.md, "Result channels").

use std::collections::BTreeMap;
use std::path::Path;

use foxglove::schemas::{
    Color, CompressedImage, ImageAnnotations, Point2, PointsAnnotation, RawImage, TextAnnotation,
    Timestamp,
};
use serde::Serialize;

use crate::contracts::model::Exchange;
use crate::contracts::run::{topics, RunRecord, RunSettings, RUN_METADATA};
use crate::contracts::stages::{PromptImage, PromptKind};
use crate::contracts::{
    Detection, FrameOutput, Fused, MassEstimate, RgbdFrame, ScaleResult, SourceMessage, Summary,
    Tool, Warning,
};
use crate::geometry::Mask;
use crate::mcapio::McapOut;
use crate::pipeline::{Recorder, Replay};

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
    pub fn copy(&mut self, msg: &SourceMessage) -> anyhow::Result<()> {
        let key = (msg.channel.id, msg.log_time_ns, msg.position);
        if !self.copied_locs.insert(key) {
            return Ok(());
        }
        let id = match self.copied.get(&msg.channel.id) {
            Some(id) => *id,
            None => {
                let ch = &msg.channel;
                let id = self.out.raw_channel(
                    &ch.topic,
                    ch.schema.as_ref().map(|(name, encoding, data)| {
                        (name.as_str(), encoding.as_str(), &data[..])
                    }),
                    &ch.message_encoding,
                    &ch.metadata,
                )?;
                self.copied.insert(ch.id, id);
                id
            }
        };
        self.out.write_raw(id, msg.log_time_ns, &msg.data)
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

/// The summary of a run file: its last `/physquant/estimate` record.
pub fn read_summary(path: &Path) -> anyhow::Result<Summary> {
    read_estimate(path).map(|(s, _)| s)
}

/// The summary of a run file and the log time of its estimate record.
pub fn read_estimate(path: &Path) -> anyhow::Result<(Summary, u64)> {
    let src = crate::mcapio::McapSource::open(path)?;
    let ch = src.channel_by_topic(topics::ESTIMATE).ok_or_else(|| {
        anyhow::anyhow!(
            "{} has no {} channel: it is not a run file (write one with replay --results)",
            path.display(),
            topics::ESTIMATE
        )
    })?;
    let loc = src.channel_messages(ch.id).last().ok_or_else(|| {
        anyhow::anyhow!(
            "{}: the {} channel is empty",
            path.display(),
            topics::ESTIMATE
        )
    })?;
    let msg = src.read(loc)?;
    #[derive(serde::Deserialize)]
    struct Record {
        summary: Summary,
    }
    let r: Record = serde_json::from_slice(&msg.data).map_err(|e| {
        anyhow::anyhow!(
            "{}: the {} record is not readable: {e}",
            path.display(),
            topics::ESTIMATE
        )
    })?;
    Ok((r.summary, msg.log_time))
}

/// The run file as a pipeline recorder.
pub struct RunRecorder {
    writer: RunWriter,
    settings: RunSettings,
    /// (log time, frame number) of every copied frame.
    frames: Vec<(u64, usize)>,
}

impl RunRecorder {
    pub fn new(writer: RunWriter, settings: &RunSettings) -> Self {
        Self {
            writer,
            settings: settings.clone(),
            frames: Vec::new(),
        }
    }
}

/// How the mass of the estimate record was found: the model's Stage 2 answer in a model run
/// (the geometry estimate is in `estimate`), else the geometry backend's method.
fn estimate_method(summary: &Summary, fused: Option<&Fused>) -> String {
    if summary.backend.is_model() {
        let model = summary.model.as_deref().unwrap_or("?");
        let parsed = if summary.parsed {
            "answer"
        } else {
            "answer (unparsed: no mass)"
        };
        return format!("{}: model {model}, Stage 2 {parsed}", summary.backend);
    }
    match fused {
        Some(f) => format!("geometry: {} volume x density prior", f.method),
        None => "geometry: no volume".to_owned(),
    }
}

impl Recorder for RunRecorder {
    fn frame(&mut self, frame: &RgbdFrame) -> anyhow::Result<()> {
        for msg in &frame.source {
            self.writer.copy(msg)?;
        }
        self.frames.push((frame.log_time_ns, frame.index));
        Ok(())
    }

    fn detection(&mut self, frame: &RgbdFrame, det: &Detection, label: &str) -> anyhow::Result<()> {
        let t = frame.log_time_ns;
        self.writer.detection(t, det.bbox_px, label)?;
        self.writer
            .mask(t, &frame.color_frame_id, &det.mask_color.full())?;
        #[derive(Serialize)]
        struct DetectionRecord<'a> {
            frame: usize,
            label: &'a str,
            detection: &'a Detection,
        }
        self.writer.json(
            topics::DETECTION_INFO,
            "physquant.Detection",
            t,
            &DetectionRecord {
                frame: frame.index,
                label,
                detection: det,
            },
        )
    }

    fn scale(&mut self, frame: &RgbdFrame, s: &ScaleResult) -> anyhow::Result<()> {
        self.writer
            .json(topics::SCALE, "physquant.Scale", frame.log_time_ns, s)
    }

    fn prompt_image(&mut self, p: &PromptImage) -> anyhow::Result<()> {
        let topic = format!("{}/{}", topics::PROMPT_IMAGE, p.kind.name());
        let format = p.image.format.name();
        self.writer
            .image(&topic, p.log_time_ns, format, &p.image.bytes)?;
        if p.kind == PromptKind::Tool(Tool::CrossSection) {
            self.writer
                .image(topics::CROSS_SECTION, p.log_time_ns, format, &p.image.bytes)?;
        }
        Ok(())
    }

    fn exchange(&mut self, ex: &Exchange, log_time_ns: u64) -> anyhow::Result<()> {
        self.writer
            .json(topics::VLM, "physquant.VlmExchange", log_time_ns, ex)
    }

    fn estimate(&mut self, replay: &Replay) -> anyhow::Result<()> {
        #[derive(Serialize)]
        struct EstimateRecord<'a> {
            mass_kg: Option<f64>,
            mass_interval_kg: Option<[f64; 2]>,
            method: String,
            estimate: &'a Option<MassEstimate>,
            fused: &'a Option<Fused>,
            frames: &'a [FrameOutput],
            summary: &'a Summary,
        }
        let t = replay.frames.last().map(|f| f.log_time_ns).unwrap_or(0);
        self.writer.json(
            topics::ESTIMATE,
            "physquant.Estimate",
            t,
            &EstimateRecord {
                mass_kg: replay.summary.mass_kg,
                mass_interval_kg: replay.summary.mass_interval_kg,
                method: estimate_method(&replay.summary, replay.fused.as_ref()),
                estimate: &replay.estimate,
                fused: &replay.fused,
                frames: &replay.frames,
                summary: &replay.summary,
            },
        )?;
        match &replay.summary.grasp {
            Some(plan) => self
                .writer
                .json(topics::GRASP, "physquant.GraspPlan", t, plan),
            None => Ok(()),
        }
    }

    fn warning(&mut self, w: &Warning, at: (usize, u64)) -> anyhow::Result<()> {
        self.writer
            .json(topics::WARNINGS, "physquant.Warning", at.1, w)
    }

    fn finish(self: Box<Self>) -> anyhow::Result<()> {
        let mut me = *self;
        me.frames.sort_unstable();
        me.frames.dedup();
        let record = RunRecord {
            settings: me.settings.clone(),
            frames: me.frames.iter().map(|f| f.1).collect(),
        };
        me.writer.metadata(RUN_METADATA, record.to_map()?)?;
        me.writer.finish().map(drop)
    }
}
