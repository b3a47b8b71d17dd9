//! Every chat-completions body the OpenAI backend builds (Stage 1, grounding, Stage 2, the
//! re-ask, the ping) validates against `CreateChatCompletionRequest` of OpenAI's published
//! OpenAPI spec (OpenAPI 3.1: its schemas are JSON Schema 2020-12), and the replies the tests
//! send validate against `CreateChatCompletionResponse`.

use std::path::Path;

use crate::common::server::{chat_completion, Response, Server};
use serde_json::{json, Value};

const MODEL: &str = "gpt-4o-2024-08-06";

struct Spec {
    schemas: boon::Schemas,
    request: boon::SchemaIndex,
    response: boon::SchemaIndex,
}

impl Spec {
    fn load() -> Self {
        let path = crate::common::fixtures().join("api_specs/openai/openapi.json");
        let doc: Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
        let mut compiler = boon::Compiler::new();
        compiler.set_default_draft(boon::Draft::V2020_12);
        let base = "file:///openai/openapi.json";
        compiler.add_resource(base, doc).unwrap();
        let mut schemas = boon::Schemas::new();
        let mut compile = |name: &str| {
            compiler
                .compile(&format!("{base}#/components/schemas/{name}"), &mut schemas)
                .unwrap_or_else(|e| panic!("{name}: {e:#}"))
        };
        let (request, response) = (
            compile("CreateChatCompletionRequest"),
            compile("CreateChatCompletionResponse"),
        );
        Self {
            schemas,
            request,
            response,
        }
    }

    fn check(&self, what: &str, v: &Value, index: boon::SchemaIndex) {
        if let Err(e) = self.schemas.validate(v, index) {
            panic!("{what} does not validate: {e}\n{}", truncate(v));
        }
    }
}

fn truncate(v: &Value) -> String {
    let s = v.to_string();
    s.chars().take(1500).collect()
}

/// What a request asks for: "stage 1", "grounding", "ping", "re-ask" or "stage 2".
fn kind(body: &Value) -> &'static str {
    let text = body.to_string();
    if body.get("response_format").is_some() {
        "stage 1"
    } else if text.contains("bbox_2d") {
        "grounding"
    } else if text.contains("pong") {
        "ping"
    } else if body["messages"].as_array().map_or(0, Vec::len) > 1 {
        "re-ask"
    } else {
        "stage 2"
    }
}

/// The loopback server's answers, by what is asked.
fn answer(body: &Value) -> Value {
    let content = match kind(body) {
        "stage 1" => "{\"tools\": [\"object_detection\", \"scale_estimation\"], \"reason\": \"find it, then measure it\"}",
        "grounding" => "[{\"bbox_2d\": [300, 200, 700, 800], \"label\": \"mug\"}]",
        "ping" => "pong",
        "re-ask" => "Answer: 0.36 kg",
        _ => "A mug, ceramic by the look of it.",
    };
    chat_completion(MODEL, content, None)
}

#[test]
fn every_request_and_reply_validates_against_openais_published_spec() {
    let spec = Spec::load();
    // The replies the loopback servers send, first: they are what the client is tested on.
    for sample in [
        chat_completion(MODEL, "Answer: 0.3 kg", None),
        chat_completion(
            MODEL,
            "{\"tools\": []}",
            Some(("reasoning_content", "thinking")),
        ),
    ] {
        spec.check("a test reply", &sample, spec.response);
    }
    let server = Server::start(|req, _| Response::json(answer(&req.json())));
    let tmp = crate::common::TempDir::new("openapi");
    let mug = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/mug.mcap");
    let url = format!("{}/v1", server.url());
    let run = |args: &[&str]| {
        let o = std::process::Command::new(crate::common::bin())
            .args(args)
            .current_dir(tmp.path())
            .env_remove("OPENAI_API_KEY")
            .output()
            .unwrap();
        assert!(
            o.status.code().is_some_and(|c| c == 0 || c == 3),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
    };
    run(&[
        "replay",
        mug.to_str().unwrap(),
        "--backend",
        "openai",
        "--base-url",
        &url,
        "--model",
        MODEL,
        "--detector",
        "vlm",
        "--prompts",
        "physquant",
        "--frames",
        "3",
        "--json",
    ]);
    run(&[
        "vlm",
        "ping",
        "--backend",
        "openai",
        "--base-url",
        &url,
        "--model",
        MODEL,
    ]);
    let reqs = server.requests();
    let bodies: Vec<Value> = reqs.iter().map(|r| r.json()).collect();
    let kinds: std::collections::BTreeSet<&str> = bodies.iter().map(kind).collect();
    assert_eq!(
        kinds,
        ["grounding", "ping", "re-ask", "stage 1", "stage 2"]
            .into_iter()
            .collect(),
        "every kind of request was made"
    );
    for b in &bodies {
        spec.check(&format!("the {} request", kind(b)), b, spec.request);
        spec.check("its reply", &answer(b), spec.response);
    }
    // The check is not vacuous: a body OpenAI would refuse does not validate.
    let mut bad = bodies[0].clone();
    bad["messages"] = json!([]);
    assert!(
        spec.schemas.validate(&bad, spec.request).is_err(),
        "an empty message list passed"
    );
    let mut bad = bodies[0].clone();
    bad["messages"][0]["role"] = json!("robot");
    assert!(
        spec.schemas.validate(&bad, spec.request).is_err(),
        "an unknown role passed"
    );
}
