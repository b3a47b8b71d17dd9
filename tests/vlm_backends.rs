//! The model backends against a loopback server that speaks each protocol: what the client
//! sends (asserted byte for byte where it matters) and how it reads realistic replies,
//! including the failure modes (429 then success, 500 forever, a reply slower than the
//! timeout, a key echoed in an error).

use std::time::{Duration, Instant};

use crate::common::server::{chat_completion, gemini_reply, openai_rejects, Response, Server};
use base64::Engine as _;
use image::{Rgb, RgbImage};
use physquant::contracts::model::{Exchange, Part, Reply, Request, Stage};
use physquant::contracts::{Backend, DetectorKind, Tool, WarningCode};
use physquant::pipeline::agent::{Agent, AgentSettings, Trace};
use physquant::vlm::{ApiKey, Connection, HttpSettings, ModelConfig, VlmError};
use serde_json::{json, Value};

const KEY: &str = "sk-physquant-FAKE-0123456789abcdef";

/// A model connection and how the method uses it, as the command line resolves them.
struct Setup {
    connection: ModelConfig,
    agent: AgentSettings,
}

fn settings(backend: Backend, base_url: String, model: &str) -> Setup {
    Setup {
        connection: ModelConfig {
            backend,
            model: Some(model.into()),
            base_url: Some(base_url),
            api_key_env: None,
            image_model: None,
            grounding_dino_url: None,
            http: HttpSettings {
                timeout: Duration::from_secs(10),
                max_retries: 2,
                retry_budget: Duration::from_secs(20),
                backoff: Duration::from_millis(20),
                pacer: None,
            },
            concurrency: 4,
            temperature: None,
            num_ctx: None,
            recorded_from: None,
        },
        agent: AgentSettings {
            detector: DetectorKind::Auto,
            box_format: None,
            max_image_side: 1024,
            prompts: physquant::contracts::PromptSet::Physquant,
        },
    }
}

/// An open connection (holding the test key) and the agent settings to speak to it with.
struct Harness {
    connection: Connection,
    agent: AgentSettings,
}

impl Harness {
    fn agent(&self) -> Agent<'_> {
        Agent::new(&self.connection, self.agent.clone())
    }
}

fn agent(s: Setup) -> Harness {
    Harness {
        connection: Connection::with_key(&s.connection, ApiKey::new(KEY.into()))
            .expect("a connection"),
        agent: s.agent,
    }
}

/// A 640x480 frame: a grey table with a darker object in the middle.
fn frame() -> RgbImage {
    RgbImage::from_fn(640, 480, |x, y| {
        if (220..420).contains(&x) && (90..390).contains(&y) {
            Rgb([90, 60, 40])
        } else {
            Rgb([180, 180, 175])
        }
    })
}

fn jpeg_part(label: &str) -> Part {
    let bytes = physquant::draw::encode_jpeg(&frame(), 90).unwrap();
    Part::Image(physquant::contracts::model::Image::jpeg(bytes, label))
}

fn exchange(h: &Harness, req: Request) -> (Result<Reply, VlmError>, Exchange) {
    h.connection.exchange(&req)
}

/// Stage 2 in one sentence.
fn how_heavy() -> Request {
    Request::new(Stage::Mass, vec![Part::Text("How heavy?".into())])
}

/// A 64x64 grey PNG of level `c`, base64 (an image model's returned sheet).
fn grey_png(c: u8) -> String {
    let img = RgbImage::from_pixel(64, 64, Rgb([c, c, c]));
    base64::engine::general_purpose::STANDARD.encode(physquant::draw::encode_png(&img).unwrap())
}

fn assert_no_key(what: &str, text: &str) {
    assert!(!text.contains(KEY), "the API key appears in {what}: {text}");
}

#[test]
fn openai_sends_data_urls_and_the_nested_schema_and_reads_vllm_reasoning() {
    let server = Server::start(|_, _| {
        Response::json(chat_completion(
            "Qwen/Qwen3-VL-8B-Instruct",
            "{\"tools\": [\"scale_estimation\", \"cross_section\"], \"reason\": \"A mug: size and wall thickness matter.\"}",
            Some(("reasoning", "The object is a ceramic mug; its size is unclear from the frames.")),
        ))
    });
    let a = agent(settings(
        Backend::Openai,
        format!("{}/v1", server.url()),
        "Qwen/Qwen3-VL-8B-Instruct",
    ));
    let f = frame();
    let frames = vec![&f; 8];
    let mut trace = Trace::default();
    let (tools, reason) = a.agent().select_tools(&frames, Some("mug"), &mut trace);
    assert_eq!(tools, vec![Tool::ScaleEstimation, Tool::CrossSection]);
    assert!(reason.contains("wall thickness"), "{reason}");
    assert!(trace.warnings.is_empty(), "{:?}", trace.warnings);
    let ex = &trace.exchanges[0];
    assert_eq!(ex.stage, Stage::ToolSelection);
    assert_eq!(
        ex.reasoning.as_deref(),
        Some("The object is a ceramic mug; its size is unclear from the frames.")
    );
    assert_eq!(ex.usage.total_tokens, Some(3199));
    assert_eq!(
        ex.image_labels.len(),
        3,
        "frames 0, 3 and 7: {:?}",
        ex.image_labels
    );

    let reqs = server.requests();
    assert_eq!(reqs.len(), 1);
    let r = &reqs[0];
    assert_eq!(
        (r.method.as_str(), r.path.as_str()),
        ("POST", "/v1/chat/completions")
    );
    assert_eq!(
        r.header("authorization"),
        Some(format!("Bearer {KEY}").as_str())
    );
    assert_eq!(r.header("content-type"), Some("application/json"));
    assert_no_key("the request body", &String::from_utf8_lossy(&r.body));
    let body = r.json();
    assert_eq!(body["model"], "Qwen/Qwen3-VL-8B-Instruct");
    // The nested structured-output form, never the flat one.
    assert_eq!(body["response_format"]["type"], "json_schema");
    assert_eq!(
        body["response_format"]["json_schema"]["name"],
        "tool_selection"
    );
    let schema = &body["response_format"]["json_schema"]["schema"];
    assert_eq!(schema["type"], "object");
    assert_eq!(
        schema["properties"]["tools"]["items"]["enum"],
        json!(["object_detection", "scale_estimation", "cross_section"]),
        "{schema}"
    );
    assert!(body.get("json_schema").is_none());
    // Images only as data URLs, at half size.
    let content = body["messages"][0]["content"].as_array().unwrap();
    let urls: Vec<&str> = content
        .iter()
        .filter(|p| p["type"] == "image_url")
        .map(|p| p["image_url"]["url"].as_str().unwrap())
        .collect();
    assert_eq!(urls.len(), 3);
    for u in &urls {
        let b64 = u
            .strip_prefix("data:image/jpeg;base64,")
            .expect("a JPEG data URL");
        let bytes = base64::engine::general_purpose::STANDARD
            .decode(b64)
            .unwrap();
        let img = image::load_from_memory(&bytes).unwrap();
        assert_eq!((img.width(), img.height()), (320, 240), "half size");
    }
    let text: String = content.iter().filter_map(|p| p["text"].as_str()).collect();
    assert!(text.contains("The object is: mug."), "{text}");
}

#[test]
fn llama_server_reasoning_content_and_fenced_json_are_read() {
    let server = Server::start(|_, _| {
        Response::json(chat_completion(
            "qwen3-vl-8b-instruct-q4_k_m.gguf",
            "Here is my choice:\n```json\n{\"tools\": [\"object_detection\"], \"reason\": \"Two objects on the table.\"}\n```",
            Some(("reasoning_content", "There are two objects; the target must be singled out.")),
        ))
    });
    let a = agent(settings(
        Backend::Openai,
        format!("{}/v1", server.url()),
        "qwen3-vl",
    ));
    let f = frame();
    let mut trace = Trace::default();
    let (tools, _) = a.agent().select_tools(&[&f], None, &mut trace);
    assert_eq!(tools, vec![Tool::ObjectDetection]);
    assert_eq!(
        trace.exchanges[0].reasoning.as_deref(),
        Some("There are two objects; the target must be singled out.")
    );
    assert_eq!(
        trace.exchanges[0].model.as_deref(),
        Some("qwen3-vl-8b-instruct-q4_k_m.gguf")
    );
}

#[test]
fn an_unparseable_tool_choice_falls_back_to_scale_estimation_with_a_warning() {
    let server = Server::start(|_, _| {
        Response::json(chat_completion(
            "m",
            "I would use a ruler and a scale.",
            None,
        ))
    });
    let a = agent(settings(
        Backend::Openai,
        format!("{}/v1", server.url()),
        "m",
    ));
    let f = frame();
    let mut trace = Trace::default();
    let (tools, _) = a.agent().select_tools(&[&f], None, &mut trace);
    assert_eq!(tools, vec![Tool::ScaleEstimation]);
    assert!(
        trace
            .warnings
            .iter()
            .any(|w| w.code == WarningCode::ToolSelectionUnparsed),
        "{:?}",
        trace.warnings
    );
}

#[test]
fn a_429_is_retried_after_its_retry_after_and_then_succeeds() {
    let server = Server::start(|_, n| {
        if n == 0 {
            Response::status(
                429,
                &format!("{{\"error\": {{\"message\": \"Rate limit reached for key {KEY}\"}}}}"),
            )
            .with_header("retry-after", "1")
        } else {
            Response::json(chat_completion("m", "Answer: 0.3 kg", None))
        }
    });
    let a = agent(settings(
        Backend::Openai,
        format!("{}/v1", server.url()),
        "m",
    ));
    let t = Instant::now();
    let (reply, ex) = exchange(&a, how_heavy());
    let took = t.elapsed();
    assert_eq!(reply.unwrap().text, "Answer: 0.3 kg");
    assert_eq!(ex.attempts, 2);
    assert_eq!(server.requests().len(), 2);
    // Retry-After (1 s) wins over the 20 ms backoff.
    assert!(took >= Duration::from_millis(950), "retried after {took:?}");
}

#[test]
fn a_500_that_never_recovers_fails_after_the_bounded_retries() {
    let server = Server::start(|_, _| Response::status(500, "{\"error\": \"CUDA out of memory\"}"));
    let a = agent(settings(
        Backend::Openai,
        format!("{}/v1", server.url()),
        "m",
    ));
    let (reply, ex) = exchange(&a, how_heavy());
    let err = reply.unwrap_err().to_string();
    assert!(
        err.contains("HTTP 500") && err.contains("CUDA out of memory"),
        "{err}"
    );
    assert_eq!(server.requests().len(), 3, "1 attempt + max_retries 2");
    assert!(ex.error.as_deref().unwrap().contains("HTTP 500"));
}

#[test]
fn a_dropped_connection_is_retried_and_the_record_counts_the_attempts() {
    let server = Server::start(|_, n| {
        if n < 2 {
            Response::hang_up()
        } else {
            Response::json(chat_completion("m", "Answer: 0.3 kg", None))
        }
    });
    let a = agent(settings(
        Backend::Openai,
        format!("{}/v1", server.url()),
        "m",
    ));
    let (reply, ex) = exchange(&a, how_heavy());
    assert_eq!(reply.unwrap().text, "Answer: 0.3 kg");
    assert_eq!(server.requests().len(), 3, "two hang-ups, then the answer");
    assert_eq!(ex.attempts, 3);
    assert!(ex.error.is_none());
}

#[test]
fn a_server_that_keeps_hanging_up_fails_naming_the_attempts() {
    let server = Server::start(|_, _| Response::hang_up());
    let a = agent(settings(
        Backend::Openai,
        format!("{}/v1", server.url()),
        "m",
    ));
    let (reply, ex) = exchange(&a, how_heavy());
    let err = reply.unwrap_err().to_string();
    assert!(
        err.starts_with(&format!(
            "cannot reach {}/v1/chat/completions",
            server.url()
        )) && err.ends_with("(after 3 attempts)"),
        "{err}"
    );
    // The URL once, not again in the transport's own words.
    assert_eq!(err.matches(&server.url()).count(), 1, "{err}");
    assert_eq!(server.requests().len(), 3, "1 attempt + max_retries 2");
    assert_eq!(ex.attempts, 3);
    assert_eq!(ex.error.as_deref(), Some(err.as_str()));
}

#[test]
fn retries_stop_at_the_time_budget() {
    // The server asks for 5 s, the budget is 1 s: give up at once instead of sleeping.
    let server = Server::start(|_, _| {
        Response::status(429, "{\"error\": \"slow down\"}").with_header("retry-after", "5")
    });
    let mut s = settings(Backend::Openai, format!("{}/v1", server.url()), "m");
    s.connection.http.max_retries = 10;
    s.connection.http.retry_budget = Duration::from_secs(1);
    let a = agent(s);
    let t = Instant::now();
    let (reply, ex) = exchange(&a, how_heavy());
    let took = t.elapsed();
    assert!(reply.unwrap_err().to_string().contains("HTTP 429"));
    assert_eq!(server.requests().len(), 1);
    assert_eq!(ex.attempts, 1);
    assert!(took < Duration::from_millis(900), "gave up after {took:?}");

    // Backoff alone (200 ms doubling, with jitter) spends the budget within a few retries,
    // far short of max_retries, and never sleeps past the budget.
    let server = Server::start(|_, _| Response::status(503, "{\"error\": \"loading\"}"));
    let mut s = settings(Backend::Openai, format!("{}/v1", server.url()), "m");
    s.connection.http.max_retries = 10;
    s.connection.http.retry_budget = Duration::from_secs(1);
    s.connection.http.backoff = Duration::from_millis(200);
    let a = agent(s);
    let t = Instant::now();
    let (reply, ex) = exchange(&a, how_heavy());
    let took = t.elapsed();
    let err = reply.unwrap_err().to_string();
    assert!(err.contains("HTTP 503"), "{err}");
    let n = server.requests().len() as u32;
    assert!((2..=4).contains(&n), "{n} attempts");
    assert_eq!(ex.attempts, n);
    assert!(err.ends_with(&format!("(after {n} attempts)")), "{err}");
    assert!(took < Duration::from_millis(1300), "gave up after {took:?}");
}

#[test]
fn a_reply_slower_than_the_timeout_is_a_timeout_error() {
    let server = Server::start(|_, _| {
        Response::json(chat_completion("m", "Answer: 1 kg", None)).delayed(Duration::from_secs(3))
    });
    let mut s = settings(Backend::Openai, format!("{}/v1", server.url()), "m");
    s.connection.http.timeout = Duration::from_millis(300);
    s.connection.http.max_retries = 0;
    let a = agent(s);
    let t = Instant::now();
    let (reply, _) = exchange(&a, how_heavy());
    let err = reply.unwrap_err();
    assert!(matches!(err, VlmError::Timeout { .. }), "{err}");
    assert!(err.to_string().contains("timed out after 0.3 s"), "{err}");
    assert!(
        t.elapsed() < Duration::from_secs(2),
        "did not wait for the slow reply"
    );
}

#[test]
fn a_key_echoed_in_an_error_is_redacted() {
    let server = Server::start(|_, _| {
        Response::status(
            401,
            &format!("{{\"error\": {{\"message\": \"Incorrect API key provided: {KEY}\"}}}}"),
        )
    });
    let a = agent(settings(
        Backend::Openai,
        format!("{}/v1", server.url()),
        "m",
    ));
    let (reply, ex) = exchange(&a, how_heavy());
    // The error as the client returns it, word for word: the body it quotes is redacted.
    let err = reply.unwrap_err().to_string();
    assert!(
        err.contains("Incorrect API key provided: [redacted]"),
        "{err}"
    );
    let recorded = serde_json::to_string(&ex).unwrap();
    assert_no_key("the exchange record", &recorded);
    assert!(
        ex.error.as_deref().unwrap().contains("[redacted]"),
        "{:?}",
        ex.error
    );
    assert_no_key("the error message", &err);
    assert_eq!(server.requests().len(), 1, "a 401 is not retried");
}

#[test]
fn gemini_keeps_thoughts_and_the_signature_and_sends_them_back_verbatim() {
    let server = Server::start(|req, n| {
        let body: Value = serde_json::from_slice(&req.body).unwrap();
        if n == 0 {
            Response::json(gemini_reply(
                "gemini-2.5-pro",
                Some("**Estimating the mug**\nA ceramic mug of this size is usually 300-400 g."),
                vec![
                    json!({"text": "It looks like an ordinary ceramic mug.", "thoughtSignature": "CiQB0e2Kb7Yd9mX4pQ=="}),
                ],
            ))
        } else {
            // The follow-up carries the model's own turn back, signature included.
            let turn = &body["contents"][1];
            assert_eq!(turn["role"], "model");
            assert_eq!(turn["parts"][1]["thoughtSignature"], "CiQB0e2Kb7Yd9mX4pQ==");
            Response::json(gemini_reply(
                "gemini-2.5-pro",
                None,
                vec![json!({"text": "Answer: 0.35 kg"})],
            ))
        }
    });
    let a = agent(settings(Backend::Gemini, server.url(), "gemini-2.5-pro"));
    let img = match jpeg_part("frame 0") {
        Part::Image(i) => i,
        Part::Text(_) => unreachable!(),
    };
    let mut trace = Trace::default();
    let ans = a.agent().mass(&[img], &[], Some("mug"), &mut trace);
    assert_eq!(ans.parsed.as_ref().map(|p| p.kg), Some(0.35));
    assert!(ans.reasoning.as_deref().unwrap().contains("300-400 g"));
    assert_eq!(trace.exchanges.len(), 2, "one re-ask");
    assert_eq!(trace.exchanges[1].stage, Stage::MassReask);
    let reqs = server.requests();
    for r in &reqs {
        assert_eq!(r.path, "/v1beta/models/gemini-2.5-pro:generateContent");
        assert_eq!(r.header("x-goog-api-key"), Some(KEY));
        assert!(r.header("authorization").is_none());
        assert_no_key("a request body", &String::from_utf8_lossy(&r.body));
        assert_no_key("a request path", &r.path);
    }
    let first = reqs[0].json();
    assert_eq!(
        first["generationConfig"]["thinkingConfig"]["includeThoughts"],
        true
    );
    let parts = first["contents"][0]["parts"].as_array().unwrap();
    let inline = parts
        .iter()
        .find_map(|p| p.get("inline_data"))
        .expect("an inline_data image");
    assert_eq!(inline["mime_type"], "image/jpeg");
    // The very bytes handed to the agent, not merely some valid base64.
    let sent = base64::engine::general_purpose::STANDARD
        .decode(inline["data"].as_str().unwrap())
        .unwrap();
    let given = match jpeg_part("frame 0") {
        Part::Image(i) => i.bytes,
        Part::Text(_) => unreachable!(),
    };
    assert!(
        sent == given,
        "the JPEG sent ({} bytes) is not the one given ({} bytes)",
        sent.len(),
        given.len()
    );
}

#[test]
fn gemini_image_model_returns_the_last_non_thought_image() {
    let (draft, fin) = (grey_png(10), grey_png(200));
    let server = Server::start(move |_, _| {
        Response::json(gemini_reply(
            "gemini-2.5-flash-image",
            Some("Planning a 2x2 sheet."),
            vec![
                json!({"inlineData": {"mimeType": "image/png", "data": draft}, "thought": true}),
                json!({"text": "Here is the sheet."}),
                json!({"inlineData": {"mimeType": "image/png", "data": fin}}),
            ],
        ))
    });
    let mut s = settings(Backend::Gemini, server.url(), "gemini-2.5-pro");
    s.connection.image_model = Some("gemini-2.5-flash-image".into());
    let a = agent(s);
    let mut trace = Trace::default();
    let img = a
        .agent()
        .cross_section(&frame(), [220.0, 90.0, 420.0, 390.0], &mut trace)
        .expect("a sheet");
    let decoded = image::load_from_memory(&img.bytes).unwrap().to_rgb8();
    assert_eq!(
        decoded.get_pixel(0, 0).0,
        [200, 200, 200],
        "the final image, not the thought draft"
    );
    let r = &server.requests()[0];
    assert_eq!(
        r.path,
        "/v1beta/models/gemini-2.5-flash-image:generateContent"
    );
    let body = r.json();
    assert_eq!(
        body["generationConfig"]["responseModalities"],
        json!(["TEXT", "IMAGE"])
    );
    let prompt = body["contents"][0]["parts"][0]["text"].as_str().unwrap();
    assert!(prompt.contains("2x2") || prompt.contains("2×2"), "{prompt}");
    // The reply images are recorded so that a recorded run can answer with them.
    assert_eq!(trace.exchanges[0].reply_images.len(), 1);
}

#[test]
fn ollama_sends_raw_base64_images_and_a_format_schema() {
    let server = Server::start(|_, _| {
        Response::json(json!({
            "model": "qwen2.5vl:7b",
            "created_at": "2026-12-13T10:00:00.000000Z",
            "message": {"role": "assistant", "content": "{\"tools\": [\"scale_estimation\"], \"reason\": \"size\"}", "thinking": "Size matters most."},
            "done_reason": "stop",
            "done": true,
            "total_duration": 5_191_566_416u64,
            "prompt_eval_count": 1520,
            "eval_count": 32
        }))
    });
    let a = agent(settings(Backend::Ollama, server.url(), "qwen2.5vl:7b"));
    let f = frame();
    let mut trace = Trace::default();
    let (tools, _) = a.agent().select_tools(&[&f], None, &mut trace);
    assert_eq!(tools, vec![Tool::ScaleEstimation]);
    assert_eq!(trace.exchanges[0].usage.total_tokens, Some(1552));
    assert_eq!(
        trace.exchanges[0].reasoning.as_deref(),
        Some("Size matters most.")
    );
    let r = &server.requests()[0];
    assert_eq!(r.path, "/api/chat");
    let body = r.json();
    assert_eq!(body["stream"], false);
    assert_eq!(body["format"]["type"], "object");
    let img = body["messages"]
        .as_array()
        .unwrap()
        .iter()
        .find_map(|m| m["images"][0].as_str())
        .expect("an image message");
    assert!(!img.starts_with("data:"), "raw base64, no data URL");
    // The frame itself (up to JPEG loss), not merely some valid base64.
    let bytes = base64::engine::general_purpose::STANDARD
        .decode(img)
        .unwrap();
    let sent = image::load_from_memory(&bytes).unwrap().to_rgb8();
    assert_eq!(
        sent.dimensions(),
        (320, 240),
        "half size, as for every backend"
    );
    let half = image::imageops::resize(&f, 320, 240, image::imageops::FilterType::Triangle);
    let diff: u64 = sent
        .pixels()
        .zip(half.pixels())
        .flat_map(|(a, b)| a.0.iter().zip(b.0).map(|(x, y)| x.abs_diff(y) as u64))
        .sum();
    let mean = diff as f64 / (3 * 320 * 240) as f64;
    assert!(mean < 3.0, "mean difference {mean:.2} per channel");
}

fn ground(h: &Harness) -> Option<[f64; 4]> {
    let a = h.agent();
    let f = frame();
    let mut trace = Trace::default();
    let b = a.ground(&[(0, &f)], "mug", &mut trace);
    assert!(trace.warnings.is_empty(), "{:?}", trace.warnings);
    b[0]
}

fn near(a: [f64; 4], b: [f64; 4]) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1.5)
}

#[test]
fn qwen3_boxes_on_0_to_1000_are_converted_to_pixels() {
    let server = Server::start(|_, _| {
        Response::json(chat_completion(
            "Qwen/Qwen3-VL-8B-Instruct",
            "```json\n[{\"bbox_2d\": [344, 188, 656, 813], \"label\": \"mug\"}]\n```",
            None,
        ))
    });
    let a = agent(settings(
        Backend::Openai,
        format!("{}/v1", server.url()),
        "Qwen/Qwen3-VL-8B-Instruct",
    ));
    let b = ground(&a).expect("a box");
    assert!(near(b, [220.0, 90.0, 420.0, 390.0]), "{b:?}");
    let body = server.requests()[0].json();
    let text = body["messages"][0]["content"][0]["text"].as_str().unwrap();
    assert!(text.contains("0-1000"), "{text}");
}

#[test]
fn qwen25_boxes_are_in_pixels_of_an_image_sent_in_multiples_of_28() {
    let server = Server::start(|_, _| {
        // 616x476 is what the client sends for 640x480: rounded down, never past the frame.
        Response::json(chat_completion(
            "Qwen/Qwen2.5-VL-7B-Instruct",
            "[{\"bbox_2d\": [221, 89, 423, 387], \"label\": \"mug\"}]",
            None,
        ))
    });
    let a = agent(settings(
        Backend::Openai,
        format!("{}/v1", server.url()),
        "Qwen/Qwen2.5-VL-7B-Instruct",
    ));
    let b = ground(&a).expect("a box");
    assert!(
        near(
            b,
            [
                221.0 * 640.0 / 616.0,
                89.0 * 480.0 / 476.0,
                423.0 * 640.0 / 616.0,
                387.0 * 480.0 / 476.0
            ]
        ),
        "{b:?}"
    );
    let body = server.requests()[0].json();
    let url = body["messages"][0]["content"][1]["image_url"]["url"]
        .as_str()
        .unwrap();
    let bytes = base64::engine::general_purpose::STANDARD
        .decode(url.strip_prefix("data:image/jpeg;base64,").unwrap())
        .unwrap();
    let img = image::load_from_memory(&bytes).unwrap();
    assert_eq!(
        (img.width() % 28, img.height() % 28),
        (0, 0),
        "{}x{}",
        img.width(),
        img.height()
    );
    assert_eq!((img.width(), img.height()), (616, 476));
}

#[test]
fn gemini_boxes_are_ymin_xmin_ymax_xmax_on_0_to_1000() {
    let server = Server::start(|_, _| {
        Response::json(gemini_reply(
            "gemini-2.5-pro",
            None,
            vec![
                json!({"text": "```json\n[{\"box_2d\": [188, 344, 813, 656], \"label\": \"mug\"}]\n```"}),
            ],
        ))
    });
    let a = agent(settings(Backend::Gemini, server.url(), "gemini-2.5-pro"));
    let b = ground(&a).expect("a box");
    assert!(near(b, [220.0, 90.0, 420.0, 390.0]), "{b:?}");
}

#[test]
fn grounding_dino_centre_boxes_with_the_papers_thresholds() {
    let server = Server::start(|_, _| {
        Response::json(json!({
            "time": 0.412,
            "image": {"width": 640, "height": 480},
            "predictions": [
                {"x": 100.0, "y": 100.0, "width": 40.0, "height": 40.0, "confidence": 0.31, "class": "mug", "class_id": 0, "detection_id": "a1"},
                {"x": 320.0, "y": 240.0, "width": 200.0, "height": 300.0, "confidence": 0.62, "class": "mug", "class_id": 0, "detection_id": "b2"}
            ]
        }))
    });
    let mut s = settings(Backend::Openai, "http://127.0.0.1:9/v1".into(), "unused");
    s.connection.grounding_dino_url = Some(server.url());
    s.agent.detector = DetectorKind::GroundingDino;
    let a = agent(s);
    let f = frame();
    let mut trace = Trace::default();
    let b = a.agent().ground(&[(0, &f)], "mug", &mut trace)[0].expect("a box");
    assert!(near(b, [220.0, 90.0, 420.0, 390.0]), "{b:?}");
    let r = &server.requests()[0];
    assert_eq!(r.path, "/grounding_dino/infer");
    let body = r.json();
    assert_eq!(body["box_threshold"], 0.35);
    assert_eq!(body["text_threshold"], 0.25);
    assert_eq!(body["text"], json!(["mug"]));
    assert_eq!(body["image"]["type"], "base64");
    assert_eq!(trace.exchanges[0].backend, "grounding-dino");
}

#[test]
fn grounding_calls_run_concurrently_under_the_bound() {
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::Arc;
    let (now, peak) = (Arc::new(AtomicUsize::new(0)), Arc::new(AtomicUsize::new(0)));
    let (n2, p2) = (now.clone(), peak.clone());
    let server = Server::start(move |_, _| {
        let c = n2.fetch_add(1, Ordering::SeqCst) + 1;
        p2.fetch_max(c, Ordering::SeqCst);
        std::thread::sleep(Duration::from_millis(150));
        n2.fetch_sub(1, Ordering::SeqCst);
        Response::json(chat_completion(
            "qwen3-vl",
            "[{\"bbox_2d\": [344, 188, 656, 813]}]",
            None,
        ))
    });
    let mut s = settings(Backend::Openai, format!("{}/v1", server.url()), "qwen3-vl");
    s.connection.concurrency = 3;
    let a = agent(s);
    let f = frame();
    let views: Vec<(usize, &RgbImage)> = (0..9).map(|i| (i * 30, &f)).collect();
    let mut trace = Trace::default();
    let boxes = a.agent().ground(&views, "mug", &mut trace);
    assert!(boxes.iter().all(Option::is_some));
    // Results stay in frame order whatever order they finish in.
    let frames: Vec<Option<usize>> = trace.exchanges.iter().map(|e| e.frame).collect();
    assert_eq!(frames, (0..9).map(|i| Some(i * 30)).collect::<Vec<_>>());
    let p = peak.load(Ordering::SeqCst);
    assert!(p > 1 && p <= 3, "peak concurrency {p}");
}

#[test]
fn recorded_answers_match_by_digest_and_say_when_a_request_changed() {
    use physquant::vlm::recorded::Recorded;
    let asked = Request::new(Stage::Mass, vec![Part::Text("How heavy is it?".into())]);
    let rec = |req: &Request, reply: &str| Exchange {
        stage: req.stage,
        frame: None,
        backend: "openai".into(),
        model: Some("m".into()),
        request_digest: req.digest(),
        prompt_text: req.prompt_text(),
        image_digests: Vec::new(),
        image_labels: Vec::new(),
        reply_text: Some(reply.into()),
        reasoning: None,
        reply_images: Vec::new(),
        raw_turn: None,
        latency_ms: 10,
        attempts: 1,
        usage: Default::default(),
        error: None,
        stop: None,
        attempt_log: Vec::new(),
    };
    let r = Recorded::from_records("run.mcap", vec![rec(&asked, "Answer: 0.2 kg")]);
    assert_eq!(r.complete(&asked).unwrap().text, "Answer: 0.2 kg");
    assert!(r.take_mismatches().is_empty());
    // Used once: nothing left for a second identical call.
    let err = r.complete(&asked).unwrap_err().to_string();
    assert!(
        err.contains("no recorded mass exchange is left in run.mcap"),
        "{err}"
    );

    let r = Recorded::from_records("run.mcap", vec![rec(&asked, "Answer: 0.2 kg")]);
    let changed = Request::new(
        Stage::Mass,
        vec![Part::Text("How heavy is the mug?".into())],
    );
    assert_eq!(r.complete(&changed).unwrap().text, "Answer: 0.2 kg");
    let notes = r.take_mismatches();
    assert_eq!(notes.len(), 1);
    assert!(
        notes[0].contains("no longer matches the recording in run.mcap"),
        "{}",
        notes[0]
    );
}

/// A server that checks bodies as the OpenAI API does, then answers Stage 1.
fn strict_openai() -> Server {
    Server::start(|req, _| {
        openai_rejects(&req.json()).unwrap_or_else(|| {
            Response::json(chat_completion(
                "gpt-5-mini-2025-08-07",
                "{\"tools\": [\"scale_estimation\"], \"reason\": \"Size decides.\"}",
                None,
            ))
        })
    })
}

#[test]
fn the_strict_check_of_the_loopback_server_rejects_what_openai_rejects() {
    // The check itself, on bodies the real API refuses (its own error texts).
    let bad = json!({"model": "gpt-4o", "response_format": {"type": "json_schema", "json_schema": {
        "name": "tool_selection", "strict": true,
        "schema": {"type": "object", "additionalProperties": false, "required": ["tools"],
            "properties": {"tools": {"type": "array", "uniqueItems": true, "items": {"type": "string"}}}}}}});
    let r = openai_rejects(&bad).expect("uniqueItems is refused");
    assert_eq!(r.status, 400);
    assert!(
        r.body
            .contains("In context=('properties', 'tools'), 'uniqueItems' is not permitted."),
        "{}",
        r.body
    );
    let hot = json!({"model": "o4-mini", "temperature": 0, "messages": []});
    let r = openai_rejects(&hot).expect("temperature 0 is refused by reasoning models");
    assert!(r.body.contains("\"param\":\"temperature\""), "{}", r.body);
    assert!(openai_rejects(&json!({"model": "gpt-4o", "temperature": 0})).is_none());
}

#[test]
fn stage_one_reaches_a_reasoning_model_with_a_strict_schema_and_no_sampling_parameters() {
    let server = strict_openai();
    let a = agent(settings(
        Backend::Openai,
        format!("{}/v1", server.url()),
        "gpt-5-mini",
    ));
    let f = frame();
    let frames = vec![&f; 4];
    let mut trace = Trace::default();
    let (tools, reason) = a.agent().select_tools(&frames, Some("mug"), &mut trace);
    // Accepted on the first request: no 400, no fallback.
    assert_eq!(tools, vec![Tool::ScaleEstimation], "{:?}", trace.warnings);
    assert_eq!(reason, "Size decides.");
    assert!(trace.warnings.is_empty(), "{:?}", trace.warnings);
    let reqs = server.requests();
    assert_eq!(reqs.len(), 1);
    let body = reqs[0].json();
    assert_eq!(body["response_format"]["json_schema"]["strict"], true);
    for k in ["temperature", "top_p", "seed"] {
        assert!(body.get(k).is_none(), "{k} was sent: {body}");
    }
}

#[test]
fn openai_api_key_goes_only_to_the_openai_api_and_a_named_variable_to_its_server() {
    let server = Server::start(|_, _| {
        Response::json(chat_completion(
            "gpt-4o",
            "{\"tools\": [\"scale_estimation\"], \"reason\": \"size\"}\nAnswer: 0.35 kg",
            None,
        ))
    });
    let tmp = crate::common::TempDir::new("keys");
    let mug = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/mug.mcap");
    let url = format!("{}/v1", server.url());
    let run = |extra: &[&str]| {
        let mut args = vec![
            "replay",
            mug.to_str().unwrap(),
            "--backend",
            "openai",
            "--model",
            "gpt-4o",
            "--base-url",
            &url,
            "--detector",
            "embedded",
            "--num-ctx",
            "32768",
        ];
        args.extend_from_slice(extra);
        std::process::Command::new(crate::common::bin())
            .args(&args)
            .current_dir(tmp.path())
            .env("OPENAI_API_KEY", KEY)
            .env("PHYSQUANT_TEST_LAN_KEY", "token-for-the-lan-server")
            .output()
            .unwrap()
    };
    let o = run(&[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let first = server.requests();
    assert!(!first.is_empty());
    for r in &first {
        assert_eq!(
            r.header("authorization"),
            None,
            "a loopback server was sent a key"
        );
        assert_no_key("a request", &r.raw_text());
    }
    let o = run(&["--api-key-env", "PHYSQUANT_TEST_LAN_KEY"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let all = server.requests();
    let second = &all[first.len()..];
    assert!(!second.is_empty());
    for r in second {
        assert_eq!(
            r.header("authorization"),
            Some("Bearer token-for-the-lan-server")
        );
        assert_no_key("a request", &r.raw_text());
    }
}

/// Gemini's 400 for a thinking configuration sent to a model that does not think.
fn gemini_no_thinking(model: &str) -> Response {
    Response::json_status(
        400,
        json!({"error": {"code": 400, "message": format!("Thinking is not enabled for models/{model}"), "status": "INVALID_ARGUMENT"}}),
    )
}

#[test]
fn a_gemini_model_that_does_not_think_is_asked_again_without_thoughts_and_not_asked_for_them_again()
{
    let server = Server::start(|req, _| {
        let body = req.json();
        if body["generationConfig"].get("thinkingConfig").is_some() {
            gemini_no_thinking("gemini-2.0-flash")
        } else {
            Response::json(gemini_reply(
                "gemini-2.0-flash",
                None,
                vec![json!({"text": "Answer: 0.3 kg"})],
            ))
        }
    });
    let a = agent(settings(Backend::Gemini, server.url(), "gemini-2.0-flash"));
    let ask = || exchange(&a, how_heavy());
    let (reply, ex) = ask();
    assert_eq!(reply.unwrap().text, "Answer: 0.3 kg");
    assert_eq!(ex.attempts, 2);
    let (reply, ex) = ask();
    assert_eq!(reply.unwrap().text, "Answer: 0.3 kg");
    assert_eq!(
        ex.attempts, 1,
        "the second call knows the model does not think"
    );
    assert_eq!(server.requests().len(), 3);
}

fn gemini_429(quota_id: &str, delay: &str) -> Response {
    Response::json_status(
        429,
        json!({"error": {"code": 429, "message": "You exceeded your current quota, please check your plan and billing details.", "status": "RESOURCE_EXHAUSTED",
        "details": [
            {"@type": "type.googleapis.com/google.rpc.QuotaFailure", "violations": [{"quotaMetric": "generativelanguage.googleapis.com/generate_content_free_tier_requests", "quotaId": quota_id}]},
            {"@type": "type.googleapis.com/google.rpc.Help", "links": [{"description": "Learn more about Gemini API quotas", "url": "https://ai.google.dev/gemini-api/docs/rate-limits"}]},
            {"@type": "type.googleapis.com/google.rpc.RetryInfo", "retryDelay": delay}
        ]}}),
    )
}

#[test]
fn gemini_429s_wait_for_the_retry_info_in_their_body_unless_the_quota_is_daily() {
    let server = Server::start(|_, n| {
        if n == 0 {
            gemini_429("GenerateRequestsPerMinutePerProjectPerModel-FreeTier", "1s")
        } else {
            Response::json(gemini_reply(
                "gemini-2.5-flash",
                None,
                vec![json!({"text": "Answer: 0.3 kg"})],
            ))
        }
    });
    let a = agent(settings(Backend::Gemini, server.url(), "gemini-2.5-flash"));
    let t = Instant::now();
    let (reply, ex) = exchange(&a, how_heavy());
    assert_eq!(reply.unwrap().text, "Answer: 0.3 kg");
    assert_eq!(ex.attempts, 2);
    assert!(
        t.elapsed() >= Duration::from_millis(950),
        "waited {:?}",
        t.elapsed()
    );

    let daily = Server::start(|_, _| {
        gemini_429("GenerateRequestsPerDayPerProjectPerModel-FreeTier", "20s")
    });
    let a = agent(settings(Backend::Gemini, daily.url(), "gemini-2.5-flash"));
    let t = Instant::now();
    let (reply, ex) = exchange(&a, how_heavy());
    assert!(
        matches!(reply, Err(VlmError::Http { status: 429, .. })),
        "{reply:?}"
    );
    assert_eq!((ex.attempts, daily.requests().len()), (1, 1));
    assert!(t.elapsed() < Duration::from_secs(2));
}

#[test]
fn openai_insufficient_quota_is_not_retried_and_retry_after_ms_is_honoured() {
    let broke = Server::start(|_, _| {
        Response::json_status(
            429,
            json!({"error": {"message": "You exceeded your current quota, please check your plan and billing details.", "type": "insufficient_quota", "param": null, "code": "insufficient_quota"}}),
        )
    });
    let a = agent(settings(
        Backend::Openai,
        format!("{}/v1", broke.url()),
        "gpt-4o",
    ));
    let (reply, ex) = exchange(&a, how_heavy());
    assert!(reply.is_err());
    assert_eq!((ex.attempts, broke.requests().len()), (1, 1));
    let limited = Server::start(|_, n| {
        if n == 0 {
            Response::json_status(429, json!({"error": {"message": "Rate limit reached for gpt-4o on requests per min (RPM): Limit 500, Used 500, Requested 1.", "type": "requests", "param": null, "code": "rate_limit_exceeded"}}))
                .with_header("retry-after-ms", "700")
                .with_header("retry-after", "30")
        } else {
            Response::json(chat_completion("gpt-4o", "Answer: 0.3 kg", None))
        }
    });
    let a = agent(settings(
        Backend::Openai,
        format!("{}/v1", limited.url()),
        "gpt-4o",
    ));
    let t = Instant::now();
    let (reply, ex) = exchange(&a, how_heavy());
    assert_eq!(reply.unwrap().text, "Answer: 0.3 kg");
    assert_eq!(ex.attempts, 2);
    let took = t.elapsed();
    assert!(
        took >= Duration::from_millis(650) && took < Duration::from_secs(5),
        "{took:?}"
    );
}

#[test]
fn a_think_leak_before_the_json_still_gives_stage_one_its_tools() {
    // vLLM serving Qwen3-VL-Thinking without --reasoning-parser: the reasoning and a closing
    // tag arrive in `content`, the opening tag swallowed by the chat template.
    let server = Server::start(|_, _| {
        Response::json(chat_completion(
            "Qwen/Qwen3-VL-8B-Thinking",
            "The user asks which tools help. Boxes look like [x1, y1, x2, y2]; maybe {\"tools\": []} is too few.\n</think>\n\n{\"tools\": [\"object_detection\", \"scale_estimation\"], \"reason\": \"Find it, then measure it.\"}",
            None,
        ))
    });
    let a = agent(settings(
        Backend::Openai,
        format!("{}/v1", server.url()),
        "Qwen/Qwen3-VL-8B-Thinking",
    ));
    let f = frame();
    let frames = vec![&f; 3];
    let mut trace = Trace::default();
    let (tools, reason) = a.agent().select_tools(&frames, Some("mug"), &mut trace);
    assert_eq!(tools, vec![Tool::ObjectDetection, Tool::ScaleEstimation]);
    assert_eq!(reason, "Find it, then measure it.");
    assert!(trace.warnings.is_empty(), "{:?}", trace.warnings);
}

/// Stage 1 against `server`, and the codes of the warnings it left.
fn stage_one_warnings(
    backend: Backend,
    url: String,
    model: &str,
) -> (Vec<WarningCode>, Vec<String>) {
    let a = agent(settings(backend, url, model));
    let f = frame();
    let frames = vec![&f; 2];
    let mut trace = Trace::default();
    let _ = a.agent().select_tools(&frames, Some("mug"), &mut trace);
    (
        trace.warnings.iter().map(|w| w.code).collect(),
        trace.warnings.iter().map(|w| w.message.clone()).collect(),
    )
}

#[test]
fn truncated_refused_and_blocked_replies_are_warned_with_the_models_reason() {
    // OpenAI: cut off at max tokens.
    let cut = Server::start(|_, _| {
        let mut v = chat_completion("gpt-4o", "{\"tools\": [\"scale_est", None);
        v["choices"][0]["finish_reason"] = json!("length");
        Response::json(v)
    });
    let (codes, msgs) = stage_one_warnings(Backend::Openai, format!("{}/v1", cut.url()), "gpt-4o");
    assert!(
        codes.contains(&WarningCode::ReplyTruncated),
        "{codes:?} {msgs:?}"
    );
    assert!(
        msgs.iter().any(|m| m.contains("finish_reason length")),
        "{msgs:?}"
    );
    // OpenAI: a refusal, with null content.
    let no = Server::start(|_, _| {
        let mut v = chat_completion("gpt-4o", "", None);
        v["choices"][0]["message"] = json!({"role": "assistant", "content": null, "refusal": "I'm sorry, I can't help with that."});
        Response::json(v)
    });
    let (codes, msgs) = stage_one_warnings(Backend::Openai, format!("{}/v1", no.url()), "gpt-4o");
    assert!(codes.contains(&WarningCode::ModelRefused), "{codes:?}");
    assert!(
        !codes.contains(&WarningCode::VlmFailed),
        "a refusal is an answer, not a failure: {codes:?}"
    );
    assert!(
        msgs.iter()
            .any(|m| m.contains("I'm sorry, I can't help with that.")),
        "{msgs:?}"
    );
    // Gemini: stopped by its safety filter, no content.
    let blocked = Server::start(|_, _| {
        Response::json(
            json!({"candidates": [{"finishReason": "SAFETY", "index": 0, "safetyRatings": [{"category": "HARM_CATEGORY_DANGEROUS_CONTENT", "probability": "HIGH", "blocked": true}]}],
            "usageMetadata": {"promptTokenCount": 812, "totalTokenCount": 812}, "modelVersion": "gemini-2.5-flash"}),
        )
    });
    let (codes, msgs) = stage_one_warnings(Backend::Gemini, blocked.url(), "gemini-2.5-flash");
    assert!(codes.contains(&WarningCode::ReplyBlocked), "{codes:?}");
    assert!(msgs.iter().any(|m| m.contains("SAFETY")), "{msgs:?}");
    // Gemini: MAX_TOKENS.
    let long = Server::start(|_, _| {
        let mut v = gemini_reply(
            "gemini-2.5-flash",
            None,
            vec![json!({"text": "{\"tools\": ["})],
        );
        v["candidates"][0]["finishReason"] = json!("MAX_TOKENS");
        Response::json(v)
    });
    let (codes, _) = stage_one_warnings(Backend::Gemini, long.url(), "gemini-2.5-flash");
    assert!(codes.contains(&WarningCode::ReplyTruncated), "{codes:?}");
    // Ollama: done_reason length.
    let ol = Server::start(|_, _| {
        Response::json(
            json!({"model": "qwen2.5vl:7b", "created_at": "2026-12-16T10:00:00Z",
            "message": {"role": "assistant", "content": "{\"tools\": [\"scale"}, "done": true, "done_reason": "length",
            "prompt_eval_count": 4096, "eval_count": 64}),
        )
    });
    let (codes, _) = stage_one_warnings(Backend::Ollama, ol.url(), "qwen2.5vl:7b");
    assert!(codes.contains(&WarningCode::ReplyTruncated), "{codes:?}");
}

#[test]
fn ollama_keeps_the_order_of_frames_and_text_and_asks_for_the_context_it_needs() {
    // Ollama's behaviour: all images of a message before its text; the prompt cut from the
    // front when it exceeds num_ctx (4096 unless the request says otherwise).
    let server = Server::start(|req, _| {
        let body = req.json();
        let messages = body["messages"].as_array().unwrap();
        let images: usize = messages
            .iter()
            .map(|m| m["images"].as_array().map_or(0, Vec::len))
            .sum();
        let text: usize = messages
            .iter()
            .map(|m| m["content"].as_str().unwrap_or("").len())
            .sum();
        // The server's own count: Qwen2.5-VL's 28-pixel tokens for 320x240 images.
        let tokens = images * (12 * 9 + 2) + text / 4;
        let ctx = body["options"]["num_ctx"].as_u64().unwrap_or(4096) as usize;
        let content = if tokens + 1024 > ctx {
            "the frames are cut off"
        } else {
            "Answer: 0.3 kg"
        };
        Response::json(
            json!({"model": "qwen2.5vl:7b", "created_at": "2026-12-16T10:00:00Z",
            "message": {"role": "assistant", "content": content}, "done": true, "done_reason": "stop",
            "prompt_eval_count": tokens.min(ctx), "eval_count": 8}),
        )
    });
    let a = agent(settings(Backend::Ollama, server.url(), "qwen2.5vl:7b"));
    let mut parts = vec![Part::Text("Estimate the weight.".into())];
    for i in 0..40 {
        parts.push(Part::Text(format!("Frame {i}:")));
        parts.push(jpeg_part(&format!("frame {i}")));
    }
    parts.push(Part::Text("Answer in kg.".into()));
    let (reply, _) = exchange(&a, Request::new(Stage::Mass, parts));
    assert_eq!(reply.unwrap().text, "Answer: 0.3 kg");
    let body = server.requests()[0].json();
    let messages = body["messages"].as_array().unwrap();
    // Text, then each frame's caption before its image, in order.
    assert_eq!(messages[0]["content"], "Estimate the weight.\n\nFrame 0:");
    assert!(messages[1]["images"]
        .as_array()
        .is_some_and(|a| a.len() == 1));
    assert_eq!(messages[2]["content"], "Frame 1:");
    assert_eq!(messages.last().unwrap()["content"], "Answer in kg.");
    assert_eq!(messages.len(), 1 + 2 * 40);
    assert!(body["options"]["num_ctx"].as_u64().unwrap() >= 8192);
}

#[test]
fn a_gemini_image_that_comes_only_in_a_thought_part_is_still_the_sheet() {
    let only = grey_png(120);
    let server = Server::start(move |_, _| {
        Response::json(gemini_reply(
            "gemini-2.5-flash-image",
            None,
            vec![
                json!({"text": "Drawing the sections.", "thought": true}),
                json!({"inlineData": {"mimeType": "image/png", "data": only}, "thought": true}),
            ],
        ))
    });
    let mut s = settings(Backend::Gemini, server.url(), "gemini-2.5-pro");
    s.connection.image_model = Some("gemini-2.5-flash-image".into());
    let a = agent(s);
    let mut trace = Trace::default();
    let img = a
        .agent()
        .cross_section(&frame(), [220.0, 90.0, 420.0, 390.0], &mut trace)
        .expect("the thought-marked image is the only one: it is the sheet");
    let decoded = image::load_from_memory(&img.bytes).unwrap().to_rgb8();
    assert_eq!(decoded.get_pixel(0, 0).0, [120, 120, 120]);
    assert!(trace.warnings.is_empty(), "{:?}", trace.warnings);
}

#[test]
fn a_long_stage_two_to_a_local_openai_server_warns_that_its_context_cannot_be_set() {
    let server = Server::start(|_, _| {
        Response::json(chat_completion("qwen2.5vl:7b", "Answer: 0.3 kg", None))
    });
    let a = agent(settings(
        Backend::Openai,
        format!("{}/v1", server.url()),
        "qwen2.5vl:7b",
    ));
    let frames: Vec<physquant::contracts::model::Image> = (0..15)
        .map(|i| match jpeg_part(&format!("frame {i}")) {
            Part::Image(im) => im,
            Part::Text(_) => unreachable!(),
        })
        .collect();
    let mut trace = Trace::default();
    let answer = a.agent().mass(&frames[..1], &[], Some("mug"), &mut trace);
    assert!(answer.parsed.is_some());
    assert!(
        trace.warnings.is_empty(),
        "one small image fits: {:?}",
        trace.warnings
    );
    let answer = a.agent().mass(&frames, &[], Some("mug"), &mut trace);
    assert!(answer.parsed.is_some());
    let codes: Vec<WarningCode> = trace.warnings.iter().map(|w| w.code).collect();
    assert_eq!(
        codes,
        vec![WarningCode::ContextUnknown],
        "{:?}",
        trace.warnings
    );
    assert!(trace.warnings[0].message.contains("--max-model-len"));
    // Once per run.
    let _ = a.agent().mass(&frames, &[], Some("mug"), &mut trace);
    assert_eq!(trace.warnings.len(), 1);
}
