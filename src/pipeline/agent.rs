//! The VLM side of PhysQuantAgent: Stage 1 tool selection, grounding the target per frame,
//! the image model's cross-section sheet, Stage 2 mass. Each step builds requests, hands them
//! to the backend, and interprets the replies; every exchange is returned for the record.

use std::sync::Arc;

use image::RgbImage;

use super::Tool;
use crate::draw;
use crate::vlm::config::{Detector, ModelSettings};
use crate::vlm::grounding_dino::GroundingDino;
use crate::vlm::parse::{self, BoxFormat, ParsedMass};
use crate::vlm::{prompts, Client, Exchange, Image, Part, Request, Stage, Turn};
use crate::warnings::Warning;

/// A backend, its settings and the runtime its calls run on.
pub struct Agent {
    pub client: Arc<Client>,
    pub settings: ModelSettings,
    dino: Option<Arc<GroundingDino>>,
    rt: tokio::runtime::Runtime,
}

impl std::fmt::Debug for Agent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Agent")
            .field("backend", &self.client.backend())
            .field("model", &self.client.model())
            .finish_non_exhaustive()
    }
}

/// What one agent step produced besides its result.
#[derive(Debug, Default)]
pub struct Trace {
    pub exchanges: Vec<Exchange>,
    pub warnings: Vec<Warning>,
    pub vlm_ms: u64,
}

impl Trace {
    fn push(&mut self, ex: Exchange) {
        self.vlm_ms += ex.latency_ms;
        if let Some(e) = &ex.error {
            self.warnings.push(Warning::new(
                "vlm",
                "vlm_failed",
                format!(
                    "the {} call{} failed: {e}",
                    ex.stage.name(),
                    ex.frame
                        .map(|f| format!(" for frame {f}"))
                        .unwrap_or_default()
                ),
            ));
        }
        self.exchanges.push(ex);
    }
}

/// Stage 2's outcome.
#[derive(Debug, Clone)]
pub struct MassAnswer {
    pub parsed: Option<ParsedMass>,
    /// The reply that was parsed (or the last reply).
    pub text: Option<String>,
    pub reasoning: Option<String>,
    pub model: Option<String>,
}

/// A frame as a model sees it: resized so its longest side is at most `max_side`, JPEG.
pub fn frame_image(color: &RgbImage, max_side: u32, label: String) -> anyhow::Result<Image> {
    let img = draw::fit_within(color, max_side);
    Ok(Image::jpeg(draw::encode_jpeg(&img, 90)?, label))
}

/// One Grounding DINO call, recorded like a model exchange: the reply is the best box as
/// `[{"bbox_2d": [x0, y0, x1, y1], "label", "confidence"}]` in the sent image's pixels (or
/// `[]`), under the digest of `req`.
async fn dino_exchange(
    d: &GroundingDino,
    req: &Request,
    label: &str,
) -> (Option<String>, Exchange) {
    let started = std::time::Instant::now();
    let digest = req.digest();
    let im = req
        .images()
        .next()
        .cloned()
        .unwrap_or_else(|| Image::jpeg(Vec::new(), "none"));
    let result = d
        .detect(&im, label, crate::vlm::seed_of(&digest))
        .await
        .map(|(best, attempts)| {
            let text = match best {
                Some(b) => serde_json::json!([{"bbox_2d": b.bbox, "label": label, "confidence": b.confidence}]).to_string(),
                None => "[]".to_owned(),
            };
            let reply = crate::vlm::Reply {
                text,
                reasoning: None,
                images: Vec::new(),
                usage: Default::default(),
                model: None,
                raw_turn: None,
            };
            (reply, attempts)
        });
    let ex = Exchange::record(
        req,
        digest,
        "grounding-dino",
        Some("grounding-dino".into()),
        &result,
        Some(&d.key),
        started,
    );
    (result.ok().map(|(r, _)| r.text), ex)
}

/// For Qwen2.5-VL: sides rounded to multiples of 28 (its patch size), so that it does not
/// resize the image and its absolute boxes are in this image's pixels.
fn multiple_of_28(color: &RgbImage, max_side: u32) -> RgbImage {
    let (w, h) = color.dimensions();
    let s = (max_side as f64 / w.max(h) as f64).min(1.0);
    let r = |v: u32| (((v as f64 * s) / 28.0).round().max(1.0) as u32) * 28;
    image::imageops::resize(color, r(w), r(h), image::imageops::FilterType::Triangle)
}

impl Agent {
    pub fn new(settings: ModelSettings) -> anyhow::Result<Self> {
        let rt = crate::vlm::runtime()?;
        let client = Arc::new(crate::vlm::config::client(&settings)?);
        let dino = match &settings.detector {
            // A recorded run answers the detector's calls from its records too.
            Detector::GroundingDino { url } if settings.backend != "recorded" => {
                Some(Arc::new(GroundingDino {
                    url: url.clone(),
                    key: crate::vlm::ApiKey::new(
                        std::env::var("ROBOFLOW_API_KEY").unwrap_or_default(),
                    ),
                    http: crate::vlm::http_client()?,
                    settings: settings.http.clone(),
                }))
            }
            _ => None,
        };
        Ok(Self {
            client,
            settings,
            dino,
            rt,
        })
    }

    pub fn backend(&self) -> &'static str {
        self.client.backend()
    }

    pub fn model(&self) -> Option<String> {
        self.client.model()
    }

    pub fn box_format(&self) -> BoxFormat {
        self.settings
            .box_format
            .unwrap_or_else(|| BoxFormat::guess(self.backend(), &self.model().unwrap_or_default()))
    }

    /// Mismatch notes of the recorded backend, as warnings.
    fn recorded_notes(&self, trace: &mut Trace) {
        if let Client::Recorded(r) = &*self.client {
            for m in r.take_mismatches() {
                trace
                    .warnings
                    .push(Warning::new("vlm", "recorded_mismatch", m));
            }
        }
    }

    fn call(&self, req: &Request, trace: &mut Trace) -> Option<crate::vlm::Reply> {
        let (reply, ex) = self.rt.block_on(self.client.exchange(req));
        trace.push(ex);
        self.recorded_notes(trace);
        reply.ok()
    }

    /// One tiny request, to check that the backend answers (`physquant vlm ping`).
    pub fn ping(&self) -> Exchange {
        let req = Request::new(Stage::Ping, vec![Part::Text(prompts::PING.into())]);
        self.rt.block_on(self.client.exchange(&req)).1
    }

    /// Stage 1: which tools, from a few frames at half size (the reference uses frames 0, 3
    /// and 7 of the sampled ones).
    pub fn select_tools(
        &self,
        frames: &[&RgbImage],
        label: Option<&str>,
        trace: &mut Trace,
    ) -> (Vec<Tool>, String) {
        let picks: Vec<usize> = [0, 3, 7]
            .into_iter()
            .filter(|i| *i < frames.len())
            .collect();
        let mut parts = vec![Part::Text(prompts::TOOL_SELECTION.into())];
        if let Some(l) = prompts::label_line(label) {
            parts.push(Part::Text(l));
        }
        parts.push(Part::Text(prompts::TOOL_SELECTION_FORMAT.into()));
        for &i in &picks {
            let img = frames[i];
            let half = (img.width().max(img.height()) / 2).max(64);
            match frame_image(
                img,
                half.min(self.settings.max_image_side),
                format!("frame {i} (half size)"),
            ) {
                Ok(im) => parts.push(Part::Image(im)),
                Err(e) => trace
                    .warnings
                    .push(Warning::new("vlm", "image_encoding", e.to_string())),
            }
        }
        let mut req = Request::new(Stage::ToolSelection, parts);
        req.schema = Some(("tool_selection".into(), prompts::tool_selection_schema()));
        let fallback = (vec![Tool::ScaleEstimation], String::new());
        let Some(reply) = self.call(&req, trace) else {
            trace.warnings.push(Warning::new(
                "vlm",
                "tool_selection_unparsed",
                "no tool choice (the call failed): scale estimation is used, as in the paper",
            ));
            return fallback;
        };
        match parse::parse_tools(&reply.text) {
            Some((tools, reason, unknown)) => {
                if !unknown.is_empty() {
                    trace.warnings.push(Warning::new(
                        "vlm",
                        "unknown_tool",
                        format!(
                            "the model chose tools that do not exist: {}",
                            unknown.join(", ")
                        ),
                    ));
                }
                (tools, reason)
            }
            None => {
                trace.warnings.push(Warning::new(
                    "vlm",
                    "tool_selection_unparsed",
                    format!(
                        "the tool choice is not the JSON asked for ({:?}): scale estimation is \
                         used, as in the paper",
                        crate::vlm::truncate(&reply.text, 120)
                    ),
                ));
                fallback
            }
        }
    }

    /// Boxes for the target in each frame (color pixels), asked concurrently.
    pub fn ground(
        &self,
        frames: &[(usize, &RgbImage)],
        label: &str,
        trace: &mut Trace,
    ) -> Vec<Option<[f64; 4]>> {
        let dino_mode = matches!(self.settings.detector, Detector::GroundingDino { .. });
        // Grounding DINO answers in pixels of the image it was sent, as Qwen2.5-VL does; its
        // records are written in that form so that a recorded run can answer them.
        let format = if dino_mode {
            BoxFormat::Qwen25
        } else {
            self.box_format()
        };
        let max_side = self.settings.max_image_side;
        // Requests per frame, with the size the image was sent at.
        let mut jobs = Vec::new();
        for (n, img) in frames {
            let sent = if format == BoxFormat::Qwen25 && !dino_mode {
                multiple_of_28(img, max_side)
            } else {
                draw::fit_within(img, max_side)
            };
            let (sw, sh) = sent.dimensions();
            let bytes = match draw::encode_jpeg(&sent, 90) {
                Ok(b) => b,
                Err(e) => {
                    trace
                        .warnings
                        .push(Warning::new("vlm", "image_encoding", e.to_string()));
                    jobs.push(None);
                    continue;
                }
            };
            let im = Image::jpeg(bytes, format!("frame {n}"));
            let text = if dino_mode {
                format!("grounding-dino: {label}")
            } else {
                prompts::grounding(label, format)
            };
            let mut req = Request::new(Stage::Grounding, vec![Part::Text(text), Part::Image(im)]);
            req.frame = Some(*n);
            let scale = (
                img.width() as f64 / sw as f64,
                img.height() as f64 / sh as f64,
            );
            jobs.push(Some((req, sw as f64, sh as f64, scale)));
        }
        let client = self.client.clone();
        let dino = self.dino.clone();
        let label_owned = label.to_owned();
        let limit = self.settings.concurrency;
        let results = self.rt.block_on(async move {
            let sem = Arc::new(tokio::sync::Semaphore::new(limit));
            let mut set = tokio::task::JoinSet::new();
            for (slot, job) in jobs.into_iter().enumerate() {
                let Some((req, sw, sh, scale)) = job else {
                    continue;
                };
                let (client, dino, sem, label) = (
                    client.clone(),
                    dino.clone(),
                    sem.clone(),
                    label_owned.clone(),
                );
                set.spawn(async move {
                    let _permit = sem.acquire_owned().await;
                    let (reply, ex) = match &dino {
                        Some(d) => dino_exchange(d, &req, &label).await,
                        None => {
                            let (r, ex) = client.exchange(&req).await;
                            (r.ok().map(|r| r.text), ex)
                        }
                    };
                    let bbox = reply.and_then(|t| parse::parse_box(&t, format, sw, sh));
                    (
                        slot,
                        bbox.map(|b| {
                            [
                                b[0] * scale.0,
                                b[1] * scale.1,
                                b[2] * scale.0,
                                b[3] * scale.1,
                            ]
                        }),
                        ex,
                    )
                });
            }
            let mut out = Vec::new();
            while let Some(r) = set.join_next().await {
                if let Ok(r) = r {
                    out.push(r);
                }
            }
            out
        });
        let mut boxes = vec![None; frames.len()];
        let mut results = results;
        results.sort_by_key(|r| r.0);
        for (slot, bbox, ex) in results {
            if bbox.is_none() && ex.error.is_none() {
                trace.warnings.push(Warning::new(
                    "detect",
                    "grounding_failed",
                    format!("frame {}: no box for {label:?} in the reply; the embedded detector is used", frames[slot].0),
                ));
            }
            boxes[slot] = bbox;
            trace.push(ex);
        }
        self.recorded_notes(trace);
        boxes
    }

    /// The image model's 2x2 cross-section sheet of the object (the last non-thought image).
    pub fn cross_section(
        &self,
        color: &RgbImage,
        bbox: [f64; 4],
        trace: &mut Trace,
    ) -> Option<Image> {
        let model = self.client.image_model()?;
        // The object, cropped with a margin, at the prompt size.
        let (bw, bh) = (bbox[2] - bbox[0], bbox[3] - bbox[1]);
        let side = bw.max(bh) * 1.6;
        let (cx, cy) = ((bbox[0] + bbox[2]) / 2.0, (bbox[1] + bbox[3]) / 2.0);
        let x0 = (cx - side / 2.0).clamp(0.0, color.width() as f64 - 1.0);
        let y0 = (cy - side / 2.0).clamp(0.0, color.height() as f64 - 1.0);
        let w = side.min(color.width() as f64 - x0).max(1.0) as u32;
        let h = side.min(color.height() as f64 - y0).max(1.0) as u32;
        let crop = image::imageops::crop_imm(color, x0 as u32, y0 as u32, w, h).to_image();
        let im = frame_image(&crop, self.settings.max_image_side, "object crop".into()).ok()?;
        let mut req = Request::new(
            Stage::CrossSection,
            vec![Part::Text(prompts::CROSS_SECTION.into()), Part::Image(im)],
        );
        req.want_image = true;
        req.model = (model != "recorded").then_some(model);
        let reply = self.call(&req, trace)?;
        let img = reply.images.into_iter().next_back();
        if img.is_none() {
            trace.warnings.push(Warning::new(
                "vlm",
                "cross_section_failed",
                "the image model returned no image: the geometric sheet is used",
            ));
        }
        img
    }

    /// Stage 2: the frames, then the tools' images (the bbox image first, the scale and
    /// cross-section images last), then the answer; one bounded re-ask if nothing parses.
    pub fn mass(
        &self,
        frames: &[Image],
        tools: &[Image],
        label: Option<&str>,
        trace: &mut Trace,
    ) -> MassAnswer {
        let mut parts = vec![Part::Text(prompts::MASS.into())];
        if let Some(l) = prompts::label_line(label) {
            parts.push(Part::Text(l));
        }
        parts.extend(frames.iter().cloned().map(Part::Image));
        if !tools.is_empty() {
            parts.push(Part::Text(prompts::TOOL_CAVEAT.into()));
            parts.extend(tools.iter().cloned().map(Part::Image));
        }
        let req = Request::new(Stage::Mass, parts);
        let Some(reply) = self.call(&req, trace) else {
            return MassAnswer {
                parsed: None,
                text: None,
                reasoning: None,
                model: self.model(),
            };
        };
        if let Some(p) = parse::parse_mass(&reply.text) {
            return MassAnswer {
                parsed: Some(p),
                text: Some(reply.text),
                reasoning: reply.reasoning,
                model: reply.model.or_else(|| self.model()),
            };
        }
        // One follow-up asking for the final answer only.
        let mut again = Request::new(
            Stage::MassReask,
            vec![Part::Text(prompts::MASS_REASK.into())],
        );
        again.history = vec![
            Turn::User(req.parts),
            Turn::Model {
                text: reply.text.clone(),
                raw: reply.raw_turn.clone(),
            },
        ];
        let second = self.call(&again, trace);
        let parsed = second.as_ref().and_then(|r| parse::parse_mass(&r.text));
        if parsed.is_none() {
            trace.warnings.push(Warning::new(
                "vlm",
                "mass_unparsed",
                format!(
                    "no \"Answer: X kg\" in the reply, nor after asking again ({:?}): the mass is \
                     recorded as unparsed",
                    crate::vlm::truncate(
                        second
                            .as_ref()
                            .map(|r| r.text.as_str())
                            .unwrap_or(&reply.text),
                        120
                    )
                ),
            ));
        }
        let (text, reasoning, model) = match second {
            Some(r) if parsed.is_some() => (
                format!("{}\n\n{}", reply.text, r.text),
                reply.reasoning,
                r.model,
            ),
            _ => (reply.text, reply.reasoning, reply.model),
        };
        MassAnswer {
            parsed,
            text: Some(text),
            reasoning,
            model: model.or_else(|| self.model()),
        }
    }
}
