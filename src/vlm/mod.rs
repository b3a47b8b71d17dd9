//! Vision-language model backends: one request/reply model for all of them, the HTTP
//! exchange with timeouts and bounded retries, and the record of every exchange.
//!
//! Backends: [`openai`] (any OpenAI-compatible server), [`gemini`] (native generateContent,
//! image output), [`ollama`] (native /api/chat), [`recorded`] (answers from an earlier run
//! file). [`grounding_dino`] is a box detector, not a VLM, but shares the HTTP layer.

pub mod config;
pub mod gemini;
pub mod grounding_dino;
pub mod ollama;
pub mod openai;
pub mod parse;
pub mod prompts;
pub mod recorded;

use std::time::{Duration, Instant};

use base64::Engine as _;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// The calls a replay makes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Stage 1: which tools to use.
    ToolSelection,
    /// A box for the target in one frame.
    Grounding,
    /// The image-editing model's 2x2 cross-section sheet.
    CrossSection,
    /// Stage 2: the mass.
    Mass,
    /// Stage 2's follow-up when no answer parsed.
    MassReask,
    /// `physquant vlm ping`.
    Ping,
}

impl Stage {
    pub fn name(self) -> &'static str {
        match self {
            Stage::ToolSelection => "tool_selection",
            Stage::Grounding => "grounding",
            Stage::CrossSection => "cross_section",
            Stage::Mass => "mass",
            Stage::MassReask => "mass_reask",
            Stage::Ping => "ping",
        }
    }
}

/// An image in a request or a reply.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// `image/jpeg` or `image/png`.
    pub mime: String,
    pub bytes: Vec<u8>,
    /// What it is, for the record ("frame 30", "scale_estimation").
    pub label: String,
}

impl Image {
    pub fn jpeg(bytes: Vec<u8>, label: impl Into<String>) -> Self {
        Self {
            mime: "image/jpeg".into(),
            bytes,
            label: label.into(),
        }
    }

    pub fn png(bytes: Vec<u8>, label: impl Into<String>) -> Self {
        Self {
            mime: "image/png".into(),
            bytes,
            label: label.into(),
        }
    }

    pub fn digest(&self) -> String {
        hex(&Sha256::digest(&self.bytes))
    }

    pub fn base64(&self) -> String {
        base64::engine::general_purpose::STANDARD.encode(&self.bytes)
    }

    pub fn data_url(&self) -> String {
        format!("data:{};base64,{}", self.mime, self.base64())
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// A piece of a user turn, in order.
#[derive(Debug, Clone, PartialEq)]
pub enum Part {
    Text(String),
    Image(Image),
}

/// An earlier turn, sent back on a follow-up.
#[derive(Debug, Clone, PartialEq)]
pub enum Turn {
    User(Vec<Part>),
    /// The model's reply; `raw` is the backend's own content (Gemini parts with their
    /// `thoughtSignature`), sent back verbatim when present.
    Model {
        text: String,
        raw: Option<serde_json::Value>,
    },
}

#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    pub stage: Stage,
    /// The frame this call is about (grounding).
    pub frame: Option<usize>,
    /// Earlier turns, then `parts` as the last user turn.
    pub history: Vec<Turn>,
    pub parts: Vec<Part>,
    /// A JSON schema the reply must follow (structured output), with its name.
    pub schema: Option<(String, serde_json::Value)>,
    /// Ask for images in the reply (image-editing models).
    pub want_image: bool,
    /// Override of the model for this call (the image model).
    pub model: Option<String>,
}

impl Request {
    pub fn new(stage: Stage, parts: Vec<Part>) -> Self {
        Self {
            stage,
            frame: None,
            history: Vec::new(),
            parts,
            schema: None,
            want_image: false,
            model: None,
        }
    }

    /// The text of the last user turn.
    pub fn prompt_text(&self) -> String {
        self.parts
            .iter()
            .filter_map(|p| match p {
                Part::Text(t) => Some(t.as_str()),
                Part::Image(_) => None,
            })
            .collect::<Vec<_>>()
            .join("\n")
    }

    pub fn images(&self) -> impl Iterator<Item = &Image> {
        self.parts.iter().filter_map(|p| match p {
            Part::Image(i) => Some(i),
            Part::Text(_) => None,
        })
    }

    /// A digest of what was asked: stage, every turn's text, every image's bytes, the schema.
    /// The backend and the model are left out, so a recorded run answers the same question
    /// whichever backend asks it.
    pub fn digest(&self) -> String {
        let mut h = Sha256::new();
        h.update(self.stage.name().as_bytes());
        let mut part = |p: &Part| match p {
            Part::Text(t) => {
                h.update(b"T");
                h.update(t.as_bytes());
            }
            Part::Image(i) => {
                h.update(b"I");
                h.update(Sha256::digest(&i.bytes));
            }
        };
        for t in &self.history {
            match t {
                Turn::User(ps) => ps.iter().for_each(&mut part),
                Turn::Model { text, .. } => part(&Part::Text(text.clone())),
            }
        }
        self.parts.iter().for_each(&mut part);
        if let Some((name, schema)) = &self.schema {
            h.update(name.as_bytes());
            h.update(schema.to_string().as_bytes());
        }
        hex(&h.finalize())
    }
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Usage {
    pub prompt_tokens: Option<u64>,
    pub completion_tokens: Option<u64>,
    pub total_tokens: Option<u64>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Reply {
    pub text: String,
    /// Reasoning or thought summaries, when the model returns them.
    pub reasoning: Option<String>,
    pub images: Vec<Image>,
    pub usage: Usage,
    pub model: Option<String>,
    /// The backend's content of this turn, to send back on a follow-up.
    pub raw_turn: Option<serde_json::Value>,
}

/// The record of one exchange (`/physquant/vlm`, the viewer's stage panels, `recorded`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Exchange {
    pub stage: Stage,
    pub frame: Option<usize>,
    pub backend: String,
    pub model: Option<String>,
    pub request_digest: String,
    pub prompt_text: String,
    pub image_digests: Vec<String>,
    pub image_labels: Vec<String>,
    pub reply_text: Option<String>,
    pub reasoning: Option<String>,
    /// Images the model returned, base64 (so a recorded run can answer with them).
    pub reply_images: Vec<RecordedImage>,
    pub raw_turn: Option<serde_json::Value>,
    pub latency_ms: u64,
    pub attempts: u32,
    pub usage: Usage,
    pub error: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordedImage {
    pub mime: String,
    pub base64: String,
}

#[derive(Debug, thiserror::Error)]
pub enum VlmError {
    #[error("{0}")]
    Config(String),
    #[error("request to {url} timed out after {secs:.1} s")]
    Timeout { url: String, secs: f64 },
    #[error("{url} answered HTTP {status}: {body}")]
    Http {
        url: String,
        status: u16,
        body: String,
    },
    #[error("cannot reach {url}: {detail}")]
    Connect { url: String, detail: String },
    #[error("{url} sent a reply this backend cannot read: {detail}")]
    Protocol { url: String, detail: String },
    #[error("{0}")]
    Recorded(String),
}

/// An API key: never printed, never serialized.
#[derive(Clone, Default)]
pub struct ApiKey(String);

impl ApiKey {
    pub fn new(key: String) -> Self {
        Self(key)
    }

    pub fn expose(&self) -> &str {
        &self.0
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// Replaces the key wherever it appears in `s` (error bodies, echoed requests).
    pub fn redact(&self, s: &str) -> String {
        if self.0.len() < 4 {
            return s.to_owned();
        }
        s.replace(&self.0, "[redacted]")
    }
}

impl std::fmt::Debug for ApiKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_empty() {
            "ApiKey(none)"
        } else {
            "ApiKey([redacted])"
        })
    }
}

/// How calls are made.
#[derive(Debug, Clone)]
pub struct HttpSettings {
    pub timeout: Duration,
    /// Retries after the first attempt, on 429, 5xx and connection errors.
    pub max_retries: u32,
    /// Total time the retries of one call may take.
    pub retry_budget: Duration,
    /// First backoff; doubled each retry, with jitter.
    pub backoff: Duration,
}

impl Default for HttpSettings {
    fn default() -> Self {
        Self {
            timeout: Duration::from_secs(120),
            max_retries: 4,
            retry_budget: Duration::from_secs(180),
            backoff: Duration::from_millis(500),
        }
    }
}

/// A JSON POST with retries; returns the reply body, the attempts made and the latency.
pub async fn post_json(
    http: &reqwest::Client,
    url: &str,
    headers: &[(&str, String)],
    body: &serde_json::Value,
    settings: &HttpSettings,
    key: &ApiKey,
    jitter_seed: u64,
) -> Result<(serde_json::Value, u32), VlmError> {
    let started = Instant::now();
    let payload = serde_json::to_vec(body).map_err(|e| VlmError::Config(e.to_string()))?;
    let mut rng = crate::geometry::Rng::new(jitter_seed);
    let mut attempt = 0u32;
    loop {
        attempt += 1;
        let mut req = http
            .post(url)
            .timeout(settings.timeout)
            .header("content-type", "application/json")
            .body(payload.clone());
        for (k, v) in headers {
            req = req.header(*k, v);
        }
        let result = req.send().await;
        let (retryable, retry_after, err) = match result {
            Ok(resp) => {
                let status = resp.status().as_u16();
                let retry_after = resp
                    .headers()
                    .get("retry-after")
                    .and_then(|v| v.to_str().ok())
                    .and_then(|v| v.trim().parse::<f64>().ok())
                    .map(|s| Duration::from_secs_f64(s.clamp(0.0, 3600.0)));
                let text = match resp.text().await {
                    Ok(t) => t,
                    Err(e) => {
                        let err = if e.is_timeout() {
                            VlmError::Timeout {
                                url: url.to_owned(),
                                secs: settings.timeout.as_secs_f64(),
                            }
                        } else {
                            VlmError::Connect {
                                url: url.to_owned(),
                                detail: key.redact(&e.to_string()),
                            }
                        };
                        return Err(err);
                    }
                };
                if (200..300).contains(&status) {
                    let v = serde_json::from_str(&text).map_err(|e| VlmError::Protocol {
                        url: url.to_owned(),
                        detail: format!("not JSON ({e}): {}", key.redact(&truncate(&text, 300))),
                    })?;
                    return Ok((v, attempt));
                }
                let err = VlmError::Http {
                    url: url.to_owned(),
                    status,
                    body: key.redact(&truncate(&text, 500)),
                };
                (status == 429 || status >= 500, retry_after, err)
            }
            Err(e) if e.is_timeout() => (
                false,
                None,
                VlmError::Timeout {
                    url: url.to_owned(),
                    secs: settings.timeout.as_secs_f64(),
                },
            ),
            Err(e) => (
                true,
                None,
                VlmError::Connect {
                    url: url.to_owned(),
                    detail: key.redact(&error_chain(&e)),
                },
            ),
        };
        if !retryable || attempt > settings.max_retries {
            return Err(err);
        }
        // Exponential backoff with jitter (half to full), or the server's Retry-After.
        let base = settings.backoff.as_secs_f64() * 2f64.powi(attempt as i32 - 1);
        let wait =
            retry_after.unwrap_or_else(|| Duration::from_secs_f64(base * (0.5 + 0.5 * rng.f64())));
        if started.elapsed() + wait > settings.retry_budget {
            return Err(err);
        }
        tracing::info!(
            "{url}: {err}; retrying in {:.2} s (attempt {})",
            wait.as_secs_f64(),
            attempt + 1
        );
        tokio::time::sleep(wait).await;
    }
}

fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cur = e.source();
    while let Some(c) = cur {
        s.push_str(": ");
        s.push_str(&c.to_string());
        cur = c.source();
    }
    s
}

pub fn truncate(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        s.to_owned()
    } else {
        format!("{}…", s.chars().take(n).collect::<String>())
    }
}

/// The backends that answer model calls.
#[derive(Debug)]
pub enum Client {
    OpenAi(openai::OpenAi),
    Gemini(gemini::Gemini),
    Ollama(ollama::Ollama),
    Recorded(recorded::Recorded),
}

impl Client {
    pub fn backend(&self) -> &'static str {
        match self {
            Client::OpenAi(_) => "openai",
            Client::Gemini(_) => "gemini",
            Client::Ollama(_) => "ollama",
            Client::Recorded(_) => "recorded",
        }
    }

    pub fn model(&self) -> Option<String> {
        match self {
            Client::OpenAi(c) => Some(c.model.clone()),
            Client::Gemini(c) => Some(c.model.clone()),
            Client::Ollama(c) => Some(c.model.clone()),
            Client::Recorded(c) => c.model(),
        }
    }

    /// Whether this backend can make images (the cross-section sheet).
    pub fn image_model(&self) -> Option<String> {
        match self {
            Client::Gemini(c) => c.image_model.clone(),
            Client::Recorded(c) => c.has_stage(Stage::CrossSection).then(|| "recorded".into()),
            _ => None,
        }
    }

    async fn call(&self, req: &Request, seed: u64) -> Result<(Reply, u32), VlmError> {
        match self {
            Client::OpenAi(c) => c.complete(req, seed).await,
            Client::Gemini(c) => c.complete(req, seed).await,
            Client::Ollama(c) => c.complete(req, seed).await,
            Client::Recorded(c) => c.complete(req).map(|r| (r, 1)),
        }
    }

    fn key(&self) -> Option<&ApiKey> {
        match self {
            Client::OpenAi(c) => Some(&c.key),
            Client::Gemini(c) => Some(&c.key),
            _ => None,
        }
    }

    /// Makes a call and records it, whatever happens.
    pub async fn exchange(&self, req: &Request) -> (Result<Reply, VlmError>, Exchange) {
        let started = Instant::now();
        let digest = req.digest();
        let result = self.call(req, seed_of(&digest)).await;
        let model = req.model.clone().or_else(|| self.model());
        let ex = Exchange::record(
            req,
            digest,
            self.backend(),
            model,
            &result,
            self.key(),
            started,
        );
        (result.map(|(r, _)| r), ex)
    }
}

/// The jitter seed of a call, from its request digest (so retries are reproducible).
pub fn seed_of(digest: &str) -> u64 {
    u64::from_str_radix(&digest[..16.min(digest.len())], 16).unwrap_or(0)
}

impl Exchange {
    /// The record of one call: what `req` asked (its `digest`), what came back or went wrong,
    /// with `key` redacted from every text.
    pub fn record(
        req: &Request,
        digest: String,
        backend: &str,
        model: Option<String>,
        result: &Result<(Reply, u32), VlmError>,
        key: Option<&ApiKey>,
        started: Instant,
    ) -> Self {
        let redact = |s: &str| match key {
            Some(k) => k.redact(s),
            None => s.to_owned(),
        };
        let reply = result.as_ref().ok().map(|(r, _)| r);
        Exchange {
            stage: req.stage,
            frame: req.frame,
            backend: backend.into(),
            model: reply.and_then(|r| r.model.clone()).or(model),
            request_digest: digest,
            prompt_text: redact(&req.prompt_text()),
            image_digests: req.images().map(Image::digest).collect(),
            image_labels: req.images().map(|i| i.label.clone()).collect(),
            reply_text: reply.map(|r| redact(&r.text)),
            reasoning: reply.and_then(|r| r.reasoning.as_deref().map(redact)),
            reply_images: reply
                .map(|r| {
                    r.images
                        .iter()
                        .map(|i| RecordedImage {
                            mime: i.mime.clone(),
                            base64: i.base64(),
                        })
                        .collect()
                })
                .unwrap_or_default(),
            raw_turn: reply.and_then(|r| r.raw_turn.clone()),
            latency_ms: started.elapsed().as_millis() as u64,
            attempts: result.as_ref().map(|(_, a)| *a).unwrap_or(0),
            usage: reply.map(|r| r.usage.clone()).unwrap_or_default(),
            error: result.as_ref().err().map(|e| redact(&e.to_string())),
        }
    }
}

/// A runtime for the model calls of one command (the pipeline itself is synchronous).
pub fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| anyhow::anyhow!("cannot start the async runtime: {e}"))
}

/// An HTTP client for the backends.
pub fn http_client() -> Result<reqwest::Client, VlmError> {
    reqwest::Client::builder()
        .user_agent(concat!("physquant/", env!("CARGO_PKG_VERSION")))
        .build()
        .map_err(|e| VlmError::Config(format!("cannot build the HTTP client: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_never_print() {
        let k = ApiKey::new("sk-secret-1234".into());
        assert_eq!(format!("{k:?}"), "ApiKey([redacted])");
        assert_eq!(k.redact("bad key sk-secret-1234!"), "bad key [redacted]!");
    }

    #[test]
    fn digests_ignore_backend_but_not_content() {
        let a = Request::new(Stage::Mass, vec![Part::Text("hi".into())]);
        let mut b = a.clone();
        b.model = Some("other".into());
        assert_eq!(a.digest(), b.digest());
        let c = Request::new(Stage::Mass, vec![Part::Text("hi!".into())]);
        assert_ne!(a.digest(), c.digest());
        let d = Request::new(Stage::ToolSelection, vec![Part::Text("hi".into())]);
        assert_ne!(a.digest(), d.digest());
    }
}
