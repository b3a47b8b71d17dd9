//! Vision-language model backends: one request/reply model for all of them, the HTTP
//! exchange with timeouts and bounded retries, and the record of every exchange.
//!
//! Backends: [`openai`] (any OpenAI-compatible server), [`gemini`] (native generateContent,
//! image output), [`ollama`] (native /api/chat), [`recorded`] (answers from an earlier run
//! file). [`grounding_dino`] is a box detector, not a VLM, but shares the HTTP layer.

pub mod connection;
pub mod gemini;
pub mod grounding_dino;
pub mod ollama;
pub mod openai;
pub mod recorded;

use std::time::{Duration, Instant};

use crate::contracts::model::{Exchange, Image, RecordedImage, Reply, Request};
use crate::contracts::units::truncate;
pub use connection::{Connection, ModelConfig, OpenError};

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
    /// The last error of a call that was tried more than once.
    #[error("{last} (after {attempts} attempts)")]
    Retried { attempts: u32, last: Box<VlmError> },
}

impl VlmError {
    /// `self` as the outcome of a call that took `attempts` attempts.
    pub fn after(self, attempts: u32) -> Self {
        match self {
            e @ VlmError::Retried { .. } => e,
            e if attempts > 1 => VlmError::Retried {
                attempts,
                last: Box::new(e),
            },
            e => e,
        }
    }

    /// The attempts the call took: none when it could not be sent, one unless it was retried.
    pub fn attempts(&self) -> u32 {
        match self {
            VlmError::Retried { attempts, .. } => *attempts,
            VlmError::Config(_) => 0,
            _ => 1,
        }
    }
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
#[derive(Debug, Clone, PartialEq)]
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
                        return Err(err.after(attempt));
                    }
                };
                if (200..300).contains(&status) {
                    let v = serde_json::from_str(&text).map_err(|e| {
                        VlmError::Protocol {
                            url: url.to_owned(),
                            detail: format!(
                                "not JSON ({e}): {}",
                                key.redact(&truncate(&text, 300))
                            ),
                        }
                        .after(attempt)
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
                    detail: key.redact(&error_chain(&e.without_url())),
                },
            ),
        };
        if !retryable || attempt > settings.max_retries {
            return Err(err.after(attempt));
        }
        // Exponential backoff with jitter (half to full), or the server's Retry-After.
        let base = settings.backoff.as_secs_f64() * 2f64.powi(attempt as i32 - 1);
        let wait =
            retry_after.unwrap_or_else(|| Duration::from_secs_f64(base * (0.5 + 0.5 * rng.f64())));
        if started.elapsed() + wait > settings.retry_budget {
            return Err(err.after(attempt));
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

/// The jitter seed of a call, from its request digest (so retries are reproducible).
pub fn seed_of(digest: &str) -> u64 {
    u64::from_str_radix(&digest[..16.min(digest.len())], 16).unwrap_or(0)
}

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
) -> Exchange {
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
        attempts: match result {
            Ok((_, a)) => *a,
            Err(e) => e.attempts(),
        },
        usage: reply.map(|r| r.usage.clone()).unwrap_or_default(),
        error: result.as_ref().err().map(|e| redact(&e.to_string())),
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
}
