//! OpenAI-compatible chat completions: OpenAI, vLLM, llama.cpp's llama-server, Ollama's /v1,
//! LM Studio. Images go as `data:` URLs; structured output uses the nested
//! `response_format: {type: json_schema, json_schema: {name, schema, strict}}` form (the flat
//! form is silently ignored by llama-server); reasoning comes back as `message.reasoning`
//! (vLLM) or `message.reasoning_content` (llama.cpp, DeepSeek).

use serde_json::{json, Value};

use super::{post_json, ApiKey, HttpSettings, ReplyError, VlmError};
use crate::contracts::model::{Part, Reply, Request, Stop, StopKind, Turn, Usage};

pub const DEFAULT_BASE_URL: &str = "https://api.openai.com/v1";

/// Whether a base URL is the OpenAI API's own host (over https), whatever its path or
/// trailing slash: the only server `OPENAI_API_KEY` is ever sent to.
pub fn is_openai_api(base_url: &str) -> bool {
    reqwest::Url::parse(base_url.trim())
        .is_ok_and(|u| u.scheme() == "https" && u.host_str() == Some("api.openai.com"))
}

#[derive(Debug)]
pub struct OpenAi {
    pub base_url: String,
    pub model: String,
    pub key: ApiKey,
    pub http: reqwest::Client,
    pub settings: HttpSettings,
    /// Sent only when set: reasoning models answer 400 to any value but their default.
    pub temperature: Option<f64>,
    /// The largest context a request needed, for servers that cannot be told (below).
    pub context: ContextNote,
    /// The context the server was started with, as the user declares it (`--num-ctx`).
    pub declared_context: Option<u32>,
}

/// The context length an OpenAI-compatible server cannot be told: the chat-completions API
/// has no field for it, and local servers start with small ones (Ollama's OpenAI endpoint
/// and llama-server default to 4096 tokens and cut longer prompts). The largest need is kept,
/// to warn once.
#[derive(Debug, Default)]
pub struct ContextNote {
    needed: std::sync::atomic::AtomicU32,
    warned: std::sync::atomic::AtomicBool,
}

/// The context local OpenAI-compatible servers may have unless told otherwise.
pub const SMALL_CONTEXT: u32 = 4096;

impl ContextNote {
    /// A request of `tokens` was sent.
    pub fn needs(&self, tokens: u32) {
        self.needed
            .fetch_max(tokens, std::sync::atomic::Ordering::Relaxed);
    }

    /// The warning, once, when a request needed more than the server is known to hold
    /// (`declared`, else [`SMALL_CONTEXT`]).
    pub fn take_warning(&self, declared: Option<u32>) -> Option<String> {
        use std::sync::atomic::Ordering::Relaxed;
        let needed = self.needed.load(Relaxed);
        let holds = declared.unwrap_or(SMALL_CONTEXT);
        (needed > holds && !self.warned.swap(true, Relaxed)).then(|| {
            format!(
                "a request needed about {needed} tokens of context, and an OpenAI-compatible \
                 server cannot be told its context length: make sure the server holds that \
                 much (vLLM --max-model-len, llama-server -c, Ollama OLLAMA_CONTEXT_LENGTH) \
                 and say so with --num-ctx, or it may cut the prompt"
            )
        })
    }
}

fn content(parts: &[Part]) -> Value {
    Value::Array(
        parts
            .iter()
            .map(|p| match p {
                Part::Text(t) => json!({"type": "text", "text": t}),
                Part::Image(i) => json!({"type": "image_url", "image_url": {"url": i.data_url()}}),
            })
            .collect(),
    )
}

impl OpenAi {
    pub fn url(&self) -> String {
        format!("{}/chat/completions", self.base_url.trim_end_matches('/'))
    }

    /// The request body (public for the tests that check what goes on the wire).
    pub fn body(&self, req: &Request) -> Value {
        let mut messages = Vec::new();
        for t in &req.history {
            match t {
                Turn::User(parts) => {
                    messages.push(json!({"role": "user", "content": content(parts)}))
                }
                Turn::Model { text, .. } => {
                    messages.push(json!({"role": "assistant", "content": text}))
                }
            }
        }
        messages.push(json!({"role": "user", "content": content(&req.parts)}));
        let mut body = json!({
            "model": req.model.clone().unwrap_or_else(|| self.model.clone()),
            "messages": messages,
        });
        if let Some(t) = self.temperature {
            body["temperature"] = json!(t);
        }
        if let Some((name, schema)) = &req.schema {
            body["response_format"] = json!({
                "type": "json_schema",
                "json_schema": {"name": name, "schema": schema, "strict": true},
            });
        }
        body
    }

    pub async fn complete(&self, req: &Request, seed: u64) -> Result<(Reply, u32), VlmError> {
        let url = self.url();
        if !is_openai_api(&self.base_url) {
            // The prompt and a modest answer's room.
            let tokens = super::prompt_tokens(req) + 1024;
            self.context.needs(tokens.min(u32::MAX as u64) as u32);
        }
        let mut headers = Vec::new();
        if !self.key.is_empty() {
            headers.push(("authorization", format!("Bearer {}", self.key.expose())));
        }
        let (v, attempts) = post_json(
            &self.http,
            &url,
            &headers,
            &self.body(req),
            &self.settings,
            &self.key,
            seed,
        )
        .await?;
        Ok((parse_reply(&v).map_err(|e| e.at(url, attempts))?, attempts))
    }
}

/// Reads a chat-completions reply.
pub fn parse_reply(v: &Value) -> Result<Reply, ReplyError> {
    let msg = v
        .pointer("/choices/0/message")
        .ok_or(ReplyError::Missing("choices[0].message"))?;
    let text = match msg.get("content") {
        Some(Value::String(s)) => s.clone(),
        Some(Value::Array(parts)) => parts
            .iter()
            .filter_map(|p| p.get("text").and_then(Value::as_str))
            .collect::<Vec<_>>()
            .join(""),
        _ => String::new(),
    };
    let reasoning = ["reasoning", "reasoning_content"]
        .iter()
        .find_map(|k| msg.get(*k).and_then(Value::as_str))
        .filter(|s| !s.trim().is_empty())
        .map(str::to_owned);
    let finish = v
        .pointer("/choices/0/finish_reason")
        .and_then(Value::as_str);
    let refusal = msg
        .get("refusal")
        .and_then(Value::as_str)
        .filter(|r| !r.trim().is_empty());
    let stop = match (refusal, finish) {
        (Some(r), _) => Some(Stop::new(StopKind::Refused, r)),
        (None, Some("length")) => Some(Stop::new(StopKind::Truncated, "finish_reason length")),
        (None, Some("content_filter")) => {
            Some(Stop::new(StopKind::Blocked, "finish_reason content_filter"))
        }
        _ => None,
    };
    if text.trim().is_empty() && reasoning.is_none() && stop.is_none() {
        return Err(ReplyError::EmptyFinished(finish.unwrap_or("?").to_owned()));
    }
    let u = v.get("usage");
    let n = |k: &str| u.and_then(|u| u.get(k)).and_then(Value::as_u64);
    Ok(Reply {
        text,
        stop,
        reasoning,
        images: Vec::new(),
        usage: Usage {
            prompt_tokens: n("prompt_tokens"),
            completion_tokens: n("completion_tokens"),
            total_tokens: n("total_tokens"),
        },
        model: v.get("model").and_then(Value::as_str).map(str::to_owned),
        raw_turn: None,
    })
}
