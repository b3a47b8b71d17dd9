//! Ollama's native `/api/chat`: images as raw base64 strings on a message, `"stream":
//! false`, `format` taking a JSON schema, and `options.num_ctx` large enough for what is sent.
//!
//! Ollama puts all of a message's images before its text, so each image goes in a message of
//! its own: frames, tool images and the text between them keep their order. Its default
//! context (4096 tokens on most GPUs) would cut a 15-frame Stage 2 from the front, silently;
//! the request says how much it needs.

use serde_json::{json, Value};

use super::{post_json, ApiKey, HttpSettings, ReplyError, VlmError};
use crate::contracts::model::{Part, Reply, Request, Stop, StopKind, Turn, Usage};

pub const DEFAULT_BASE_URL: &str = "http://localhost:11434";

#[derive(Debug)]
pub struct Ollama {
    pub base_url: String,
    pub model: String,
    pub http: reqwest::Client,
    pub settings: HttpSettings,
    /// Sent only when set (Qwen3 thinking models' cards warn against greedy decoding).
    pub temperature: Option<f64>,
    /// The context to ask for; None: estimated from each request ([`context_for`]).
    pub num_ctx: Option<u32>,
}

/// Room for the reply, reasoning included.
const REPLY_TOKENS: u64 = 4096;

/// The context a request needs: its prompt ([`super::prompt_tokens`]) and room for the reply; in
/// steps of 1024, at least 8192.
pub fn context_for(req: &Request) -> u32 {
    let tokens = super::prompt_tokens(req) + REPLY_TOKENS;
    (tokens.div_ceil(1024) * 1024).clamp(8192, 1 << 20) as u32
}

/// A turn's parts as messages in their order: the texts between two images in one message,
/// each image in one of its own.
fn messages(role: &str, parts: &[Part]) -> Vec<Value> {
    let mut out = Vec::new();
    let mut text: Vec<&str> = Vec::new();
    for p in parts {
        match p {
            Part::Text(t) => text.push(t),
            Part::Image(i) => {
                if !text.is_empty() {
                    out.push(json!({"role": role, "content": text.join("\n\n")}));
                    text.clear();
                }
                out.push(json!({"role": role, "content": "", "images": [i.base64()]}));
            }
        }
    }
    if !text.is_empty() || out.is_empty() {
        out.push(json!({"role": role, "content": text.join("\n\n")}));
    }
    out
}

impl Ollama {
    pub fn url(&self) -> String {
        format!("{}/api/chat", self.base_url.trim_end_matches('/'))
    }

    pub fn body(&self, req: &Request) -> Value {
        let mut messages = Vec::new();
        for t in &req.history {
            match t {
                Turn::User(parts) => messages.extend(self::messages("user", parts)),
                Turn::Model { text, .. } => {
                    messages.push(json!({"role": "assistant", "content": text}))
                }
            }
        }
        messages.extend(self::messages("user", &req.parts));
        let mut body = json!({
            "model": req.model.clone().unwrap_or_else(|| self.model.clone()),
            "messages": messages,
            "stream": false,
            "options": {"num_ctx": self.num_ctx.unwrap_or_else(|| context_for(req))},
        });
        if let Some(t) = self.temperature {
            body["options"]["temperature"] = json!(t);
        }
        if let Some((_, schema)) = &req.schema {
            body["format"] = schema.clone();
        }
        body
    }

    pub async fn complete(&self, req: &Request, seed: u64) -> Result<(Reply, u32), VlmError> {
        let url = self.url();
        let (v, attempts) = post_json(
            &self.http,
            &url,
            &[],
            &self.body(req),
            &self.settings,
            &ApiKey::default(),
            seed,
        )
        .await?;
        let reply = parse_reply(&v).map_err(|e| e.at(url, attempts))?;
        Ok((reply, attempts))
    }
}

pub fn parse_reply(v: &Value) -> Result<Reply, ReplyError> {
    let msg = v.get("message").ok_or(ReplyError::Missing("`message`"))?;
    let text = msg
        .get("content")
        .and_then(Value::as_str)
        .unwrap_or("")
        .to_owned();
    let reasoning = msg
        .get("thinking")
        .and_then(Value::as_str)
        .filter(|s| !s.trim().is_empty())
        .map(str::to_owned);
    let stop = (v.get("done_reason").and_then(Value::as_str) == Some("length"))
        .then(|| Stop::new(StopKind::Truncated, "done_reason length"));
    if text.trim().is_empty() && reasoning.is_none() && stop.is_none() {
        return Err(ReplyError::Empty);
    }
    let n = |k: &str| v.get(k).and_then(Value::as_u64);
    let (p, c) = (n("prompt_eval_count"), n("eval_count"));
    Ok(Reply {
        text,
        stop,
        reasoning,
        images: Vec::new(),
        usage: Usage {
            prompt_tokens: p,
            completion_tokens: c,
            total_tokens: p.zip(c).map(|(a, b)| a + b),
        },
        model: v.get("model").and_then(Value::as_str).map(str::to_owned),
        raw_turn: None,
    })
}
