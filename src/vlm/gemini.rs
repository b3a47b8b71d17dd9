//! Gemini's native `generateContent`: the key in `x-goog-api-key`, images as `inline_data`
//! parts, thought summaries (`"thought": true` parts) kept as reasoning, the model's turn kept
//! verbatim (with its `thoughtSignature`) to send back on a follow-up, and image output
//! through `responseModalities` (the last non-thought image is the result).

use serde_json::{json, Value};

use super::{post_json, ApiKey, HttpSettings, ReplyError, VlmError};
use crate::contracts::model::{Image, Part, Reply, Request, Stop, StopKind, Turn, Usage};

pub const DEFAULT_BASE_URL: &str = "https://generativelanguage.googleapis.com";

#[derive(Debug)]
pub struct Gemini {
    pub base_url: String,
    pub model: String,
    /// The image-editing model for the cross-section sheet, if any.
    pub image_model: Option<String>,
    pub key: ApiKey,
    pub http: reqwest::Client,
    pub settings: HttpSettings,
    /// Cleared once the server said the model does not think (the 2.0 Flash family,
    /// Flash-Lite answer 400 "Thinking is not enabled for models/…"): thought summaries are
    /// asked for no more.
    pub thinking: std::sync::atomic::AtomicBool,
}

/// Gemini's answer to a thinking configuration for a model that does not think.
const NO_THINKING: &str = "Thinking is not enabled";

fn parts_json(parts: &[Part]) -> Value {
    Value::Array(
        parts
            .iter()
            .map(|p| match p {
                Part::Text(t) => json!({"text": t}),
                Part::Image(i) => json!({"inline_data": {"mime_type": i.mime, "data": i.base64()}}),
            })
            .collect(),
    )
}

impl Gemini {
    pub fn url(&self, model: &str) -> String {
        format!(
            "{}/v1beta/models/{}:generateContent",
            self.base_url.trim_end_matches('/'),
            model
        )
    }

    pub fn body(&self, req: &Request) -> Value {
        self.body_with(
            req,
            self.thinking.load(std::sync::atomic::Ordering::Relaxed),
        )
    }

    fn body_with(&self, req: &Request, thinking: bool) -> Value {
        let mut contents = Vec::new();
        for t in &req.history {
            match t {
                Turn::User(parts) => {
                    contents.push(json!({"role": "user", "parts": parts_json(parts)}))
                }
                // The model's own content goes back as it came, signatures and all.
                Turn::Model { raw: Some(raw), .. } => contents.push(raw.clone()),
                Turn::Model { text, raw: None } => {
                    contents.push(json!({"role": "model", "parts": [{"text": text}]}))
                }
            }
        }
        contents.push(json!({"role": "user", "parts": parts_json(&req.parts)}));
        let mut config = json!({});
        if req.want_image {
            config["responseModalities"] = json!(["TEXT", "IMAGE"]);
        } else if thinking {
            config["thinkingConfig"] = json!({"includeThoughts": true});
        }
        if let Some((_, schema)) = &req.schema {
            config["responseMimeType"] = json!("application/json");
            config["responseJsonSchema"] = schema.clone();
        }
        json!({"contents": contents, "generationConfig": config})
    }

    pub async fn complete(&self, req: &Request, seed: u64) -> Result<(Reply, u32), VlmError> {
        let model = req.model.clone().unwrap_or_else(|| self.model.clone());
        let url = self.url(&model);
        let headers = [("x-goog-api-key", self.key.expose().to_owned())];
        let post = |body: Value| {
            let (url, headers) = (&url, &headers);
            async move {
                post_json(
                    &self.http,
                    url,
                    headers,
                    &body,
                    &self.settings,
                    &self.key,
                    seed,
                )
                .await
            }
        };
        let (v, attempts) = match post(self.body(req)).await {
            // A model that does not think: once more without asking for thoughts.
            Err(e) if is_no_thinking(&e) && !req.want_image => {
                self.thinking
                    .store(false, std::sync::atomic::Ordering::Relaxed);
                let (v, more) = post(self.body_with(req, false))
                    .await
                    .map_err(|e2| e2.after(e.attempts() + 1))?;
                (v, e.attempts() + more)
            }
            other => other?,
        };
        let reply = parse_reply(&v).map_err(|e| e.at(url, attempts))?;
        Ok((reply, attempts))
    }
}

fn is_no_thinking(e: &VlmError) -> bool {
    let e = match e {
        VlmError::Retried { last, .. } => last.as_ref(),
        e => e,
    };
    matches!(e, VlmError::Http { status: 400, body, .. } if body.contains(NO_THINKING))
}

/// Reads a generateContent reply.
pub fn parse_reply(v: &Value) -> Result<Reply, ReplyError> {
    let finish = v
        .pointer("/candidates/0/finishReason")
        .and_then(Value::as_str);
    let stop = match finish {
        Some("MAX_TOKENS") => Some(Stop::new(StopKind::Truncated, "finishReason MAX_TOKENS")),
        Some(
            r @ ("SAFETY"
            | "IMAGE_SAFETY"
            | "NO_IMAGE"
            | "PROHIBITED_CONTENT"
            | "BLOCKLIST"
            | "SPII"
            | "RECITATION"
            | "IMAGE_PROHIBITED_CONTENT"
            | "IMAGE_RECITATION"),
        ) => Some(Stop::new(StopKind::Blocked, format!("finishReason {r}"))),
        _ => None,
    };
    let empty = |stop: Stop| Reply {
        text: String::new(),
        stop: Some(stop),
        reasoning: None,
        images: Vec::new(),
        usage: Usage::default(),
        model: v
            .get("modelVersion")
            .and_then(Value::as_str)
            .map(str::to_owned),
        raw_turn: None,
    };
    let Some(content) = v.pointer("/candidates/0/content") else {
        if let Some(r) = v
            .pointer("/promptFeedback/blockReason")
            .and_then(Value::as_str)
        {
            return Ok(empty(Stop::new(
                StopKind::Blocked,
                format!("the prompt was blocked ({r})"),
            )));
        }
        if let Some(s) = stop {
            return Ok(empty(s));
        }
        return Err(ReplyError::Missing("candidates[0].content"));
    };
    let parts = content
        .get("parts")
        .and_then(Value::as_array)
        .cloned()
        .unwrap_or_default();
    let (mut text, mut thoughts, mut images) = (String::new(), String::new(), Vec::new());
    for p in &parts {
        let thought = p.get("thought").and_then(Value::as_bool).unwrap_or(false);
        if let Some(t) = p.get("text").and_then(Value::as_str) {
            if thought {
                thoughts.push_str(t);
            } else {
                text.push_str(t);
            }
        }
        let inline = p.get("inlineData").or_else(|| p.get("inline_data"));
        if let Some(d) = inline {
            let mime = d
                .get("mimeType")
                .or_else(|| d.get("mime_type"))
                .and_then(Value::as_str)
                .unwrap_or("image/png");
            let data = d.get("data").and_then(Value::as_str).unwrap_or("");
            let bytes = base64::Engine::decode(&base64::engine::general_purpose::STANDARD, data)
                .map_err(|e| ReplyError::ImageNotBase64(e.to_string()))?;
            images.push((
                thought,
                Image {
                    mime: mime.to_owned(),
                    bytes,
                    label: "generated".into(),
                },
            ));
        }
    }
    // The last image that is not a thought (a draft the model thought in), else the last
    // image: image models may return their only image in a thought-marked part.
    let images: Vec<Image> = match images.iter().rposition(|(t, _)| !t) {
        Some(i) => vec![images.swap_remove(i).1],
        None => images.pop().map(|(_, im)| vec![im]).unwrap_or_default(),
    };
    if text.trim().is_empty() && images.is_empty() && stop.is_none() {
        return Err(ReplyError::NoTextNorImage(finish.unwrap_or("?").to_owned()));
    }
    let u = v.get("usageMetadata");
    let n = |k: &str| u.and_then(|u| u.get(k)).and_then(Value::as_u64);
    Ok(Reply {
        text,
        stop,
        reasoning: (!thoughts.is_empty()).then_some(thoughts),
        images,
        usage: Usage {
            prompt_tokens: n("promptTokenCount"),
            completion_tokens: n("candidatesTokenCount"),
            total_tokens: n("totalTokenCount"),
        },
        model: v
            .get("modelVersion")
            .and_then(Value::as_str)
            .map(str::to_owned),
        raw_turn: Some(content.clone()),
    })
}
