//! A loopback HTTP/1.1 server for the model-backend tests: it records every request and
//! answers each from a handler, the way the real servers do on the wire (JSON bodies,
//! status codes, `Retry-After`, slow replies). One thread per connection; `Connection:
//! close` on every reply.

use std::io::{BufRead as _, BufReader, Read as _, Write as _};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// One request as the server received it.
#[derive(Debug, Clone)]
pub struct Captured {
    pub method: String,
    pub path: String,
    /// Lower-cased names.
    pub headers: Vec<(String, String)>,
    pub body: Vec<u8>,
}

impl Captured {
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k == &name.to_ascii_lowercase())
            .map(|(_, v)| v.as_str())
    }

    pub fn json(&self) -> serde_json::Value {
        serde_json::from_slice(&self.body).expect("the client sent a JSON body")
    }

    /// Everything received, for greps.
    pub fn raw_text(&self) -> String {
        let mut s = format!("{} {}\n", self.method, self.path);
        for (k, v) in &self.headers {
            s.push_str(&format!("{k}: {v}\n"));
        }
        s.push_str(&String::from_utf8_lossy(&self.body));
        s
    }
}

/// What the server answers.
#[derive(Debug, Clone)]
pub struct Response {
    pub status: u16,
    pub headers: Vec<(String, String)>,
    pub body: String,
    /// Wait this long before answering.
    pub delay: Duration,
    /// Close the connection after reading the request, without answering (a server that
    /// restarts or a proxy that drops the connection).
    pub hang_up: bool,
}

impl Response {
    pub fn json(value: serde_json::Value) -> Self {
        Self {
            status: 200,
            headers: vec![("content-type".into(), "application/json".into())],
            body: value.to_string(),
            delay: Duration::ZERO,
            hang_up: false,
        }
    }

    pub fn status(status: u16, body: &str) -> Self {
        Self {
            status,
            headers: vec![("content-type".into(), "application/json".into())],
            body: body.to_owned(),
            delay: Duration::ZERO,
            hang_up: false,
        }
    }

    pub fn json_status(status: u16, value: serde_json::Value) -> Self {
        Self::status(status, &value.to_string())
    }

    pub fn with_header(mut self, k: &str, v: &str) -> Self {
        self.headers.push((k.into(), v.into()));
        self
    }

    /// No answer at all: the connection is closed once the request has been read.
    pub fn hang_up() -> Self {
        Self {
            hang_up: true,
            ..Self::status(200, "")
        }
    }

    pub fn delayed(mut self, d: Duration) -> Self {
        self.delay = d;
        self
    }
}

type Handler = dyn Fn(&Captured, usize) -> Response + Send + Sync;

pub struct Server {
    pub addr: SocketAddr,
    requests: Arc<Mutex<Vec<Captured>>>,
    stop: Arc<AtomicBool>,
}

impl Server {
    /// Serves `handler(request, n)` where `n` counts requests from 0.
    pub fn start(handler: impl Fn(&Captured, usize) -> Response + Send + Sync + 'static) -> Self {
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind a loopback port");
        let addr = listener.local_addr().expect("local address");
        listener
            .set_nonblocking(true)
            .expect("nonblocking listener");
        let requests = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let handler: Arc<Handler> = Arc::new(handler);
        let count = Arc::new(AtomicUsize::new(0));
        {
            let (requests, stop) = (requests.clone(), stop.clone());
            std::thread::spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    match listener.accept() {
                        Ok((stream, _)) => {
                            let (requests, handler, count) =
                                (requests.clone(), handler.clone(), count.clone());
                            std::thread::spawn(move || {
                                serve(stream, &requests, &*handler, &count);
                            });
                        }
                        Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                            std::thread::sleep(Duration::from_millis(2));
                        }
                        Err(_) => break,
                    }
                }
            });
        }
        Self {
            addr,
            requests,
            stop,
        }
    }

    pub fn url(&self) -> String {
        format!("http://{}", self.addr)
    }

    pub fn requests(&self) -> Vec<Captured> {
        self.requests.lock().unwrap().clone()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

fn serve(
    stream: TcpStream,
    requests: &Mutex<Vec<Captured>>,
    handler: &Handler,
    count: &AtomicUsize,
) {
    stream.set_nonblocking(false).ok();
    stream.set_read_timeout(Some(Duration::from_secs(30))).ok();
    let mut reader = BufReader::new(match stream.try_clone() {
        Ok(s) => s,
        Err(_) => return,
    });
    let mut line = String::new();
    if reader.read_line(&mut line).unwrap_or(0) == 0 {
        return;
    }
    let mut it = line.split_whitespace();
    let method = it.next().unwrap_or("").to_owned();
    let path = it.next().unwrap_or("").to_owned();
    let mut headers = Vec::new();
    loop {
        let mut h = String::new();
        if reader.read_line(&mut h).unwrap_or(0) == 0 {
            return;
        }
        let h = h.trim_end();
        if h.is_empty() {
            break;
        }
        if let Some((k, v)) = h.split_once(':') {
            headers.push((k.trim().to_ascii_lowercase(), v.trim().to_owned()));
        }
    }
    let len: usize = headers
        .iter()
        .find(|(k, _)| k == "content-length")
        .and_then(|(_, v)| v.parse().ok())
        .unwrap_or(0);
    let mut body = vec![0; len];
    if reader.read_exact(&mut body).is_err() {
        return;
    }
    let req = Captured {
        method,
        path,
        headers,
        body,
    };
    let n = count.fetch_add(1, Ordering::SeqCst);
    requests.lock().unwrap().push(req.clone());
    let resp = handler(&req, n);
    std::thread::sleep(resp.delay);
    if resp.hang_up {
        stream.shutdown(std::net::Shutdown::Both).ok();
        return;
    }
    let reason = match resp.status {
        200 => "OK",
        429 => "Too Many Requests",
        500 => "Internal Server Error",
        503 => "Service Unavailable",
        _ => "Status",
    };
    let mut out = format!("HTTP/1.1 {} {reason}\r\n", resp.status);
    for (k, v) in &resp.headers {
        out.push_str(&format!("{k}: {v}\r\n"));
    }
    out.push_str(&format!(
        "content-length: {}\r\nconnection: close\r\n\r\n",
        resp.body.len()
    ));
    out.push_str(&resp.body);
    let mut stream = stream;
    stream.write_all(out.as_bytes()).ok();
    stream.flush().ok();
}

/// An OpenAI-compatible chat completion, as vLLM sends it (`reasoning`), or llama-server
/// (`reasoning_content`) with `reasoning_key`.
pub fn chat_completion(
    model: &str,
    content: &str,
    reasoning_key: Option<(&str, &str)>,
) -> serde_json::Value {
    // As the OpenAI API sends it: `refusal` is always there, null unless the model refused.
    let mut message = serde_json::json!({"role": "assistant", "content": content, "refusal": null});
    if let Some((k, v)) = reasoning_key {
        message[k] = serde_json::json!(v);
    }
    serde_json::json!({
        "id": "chatcmpl-7f3a9c1e2b",
        "object": "chat.completion",
        "created": 1765584000,
        "model": model,
        "choices": [{"index": 0, "message": message, "logprobs": null, "finish_reason": "stop"}],
        "usage": {"prompt_tokens": 3012, "completion_tokens": 187, "total_tokens": 3199}
    })
}

/// A Gemini generateContent reply: optional thought summary, then the answer parts.
pub fn gemini_reply(
    model: &str,
    thought: Option<&str>,
    parts: Vec<serde_json::Value>,
) -> serde_json::Value {
    let mut all = Vec::new();
    if let Some(t) = thought {
        all.push(serde_json::json!({"text": t, "thought": true}));
    }
    all.extend(parts);
    serde_json::json!({
        "candidates": [{
            "content": {"parts": all, "role": "model"},
            "finishReason": "STOP",
            "index": 0
        }],
        "usageMetadata": {
            "promptTokenCount": 2580,
            "candidatesTokenCount": 96,
            "totalTokenCount": 3120,
            "thoughtsTokenCount": 444
        },
        "modelVersion": model,
        "responseId": "mJ5cab2rLfKxvdIPmK3x2Qc"
    })
}

/// What the OpenAI API answers to a chat completion it rejects, or None when it would accept
/// the body. It mirrors two checks of the real API: structured outputs with `strict: true`
/// take only a subset of JSON Schema (no `uniqueItems`, `minLength`, `maxLength`,
/// `minItems`, `maxItems`; every object `additionalProperties: false` with every property
/// required), and reasoning models (o1, o3, o4, gpt-5 families) take no `temperature` other
/// than the default 1. Status and bodies as the API sends them.
pub fn openai_rejects(body: &serde_json::Value) -> Option<Response> {
    let error = |message: String, param: &str, code: serde_json::Value| {
        Response::json_status(
            400,
            serde_json::json!({"error": {"message": message, "type": "invalid_request_error", "param": param, "code": code}}),
        )
    };
    let model = body["model"].as_str().unwrap_or_default();
    let reasoning = ["o1", "o3", "o4", "gpt-5"]
        .iter()
        .any(|p| model.starts_with(p));
    if reasoning {
        if let Some(t) = body.get("temperature").filter(|t| t.as_f64() != Some(1.0)) {
            return Some(error(
                format!("Unsupported value: 'temperature' does not support {t} with this model. Only the default (1) value is supported."),
                "temperature",
                serde_json::json!("unsupported_value"),
            ));
        }
    }
    let format = &body["response_format"]["json_schema"];
    if format["strict"] == true {
        let name = format["name"].as_str().unwrap_or_default();
        if let Some(why) = strict_violation(&format["schema"], &mut Vec::new()) {
            return Some(error(
                format!("Invalid schema for response_format '{name}': {why}"),
                "response_format",
                serde_json::Value::Null,
            ));
        }
    }
    None
}

fn strict_violation(schema: &serde_json::Value, at: &mut Vec<String>) -> Option<String> {
    let context = format!(
        "In context=({})",
        at.iter()
            .map(|s| format!("'{s}'"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let obj = schema.as_object()?;
    for k in [
        "uniqueItems",
        "minLength",
        "maxLength",
        "minItems",
        "maxItems",
        "patternProperties",
    ] {
        if obj.contains_key(k) {
            return Some(format!("{}, '{k}' is not permitted.", context));
        }
    }
    if obj.get("type").and_then(|t| t.as_str()) == Some("object") {
        if obj.get("additionalProperties") != Some(&serde_json::Value::Bool(false)) {
            return Some(format!(
                "{}, 'additionalProperties' is required to be supplied and to be false.",
                context
            ));
        }
        let props = obj.get("properties").and_then(|p| p.as_object());
        let required: Vec<&str> = obj
            .get("required")
            .and_then(|r| r.as_array())
            .map(|r| r.iter().filter_map(|v| v.as_str()).collect())
            .unwrap_or_default();
        for (k, v) in props.into_iter().flatten() {
            if !required.contains(&k.as_str()) {
                return Some(format!("{}, 'required' is required to be supplied and to be an array including every key in properties. Missing '{k}'.", context));
            }
            at.extend(["properties".to_owned(), k.clone()]);
            let inner = strict_violation(v, at);
            at.truncate(at.len() - 2);
            if inner.is_some() {
                return inner;
            }
        }
    }
    if let Some(items) = obj.get("items") {
        at.push("items".to_owned());
        let inner = strict_violation(items, at);
        at.pop();
        return inner;
    }
    None
}
