//! Ollama's native `/api/chat`: images as raw base64 strings on the message, `"stream":
//! false`, and `format` taking a JSON schema.

use serde_json::{json, Value};

use super::{post_json, ApiKey, HttpSettings, VlmError};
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
}

fn message(role: &str, parts: &[Part]) -> Value {
    let text: Vec<&str> = parts
        .iter()
        .filter_map(|p| match p {
            Part::Text(t) => Some(t.as_str()),
            Part::Image(_) => None,
        })
        .collect();
    let images: Vec<String> = parts
        .iter()
        .filter_map(|p| match p {
            Part::Image(i) => Some(i.base64()),
            Part::Text(_) => None,
        })
        .collect();
    let mut m = json!({"role": role, "content": text.join("\n\n")});
    if !images.is_empty() {
        m["images"] = json!(images);
    }
    m
}

impl Ollama {
    pub fn url(&self) -> String {
        format!("{}/api/chat", self.base_url.trim_end_matches('/'))
    }

    pub fn body(&self, req: &Request) -> Value {
        let mut messages = Vec::new();
        for t in &req.history {
            match t {
                Turn::User(parts) => messages.push(message("user", parts)),
                Turn::Model { text, .. } => {
                    messages.push(json!({"role": "assistant", "content": text}))
                }
            }
        }
        messages.push(message("user", &req.parts));
        let mut body = json!({
            "model": req.model.clone().unwrap_or_else(|| self.model.clone()),
            "messages": messages,
            "stream": false,
        });
        if let Some(t) = self.temperature {
            body["options"] = json!({"temperature": t});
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
        let reply =
            parse_reply(&v).map_err(|detail| VlmError::Protocol { url, detail }.after(attempts))?;
        Ok((reply, attempts))
    }
}

pub fn parse_reply(v: &Value) -> Result<Reply, String> {
    let msg = v.get("message").ok_or("no `message` in the reply")?;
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
        return Err("the reply's message has no content".into());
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
