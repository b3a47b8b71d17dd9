//! End to end through the binary: a replay against a loopback OpenAI-compatible server, its
//! run file replayed with `--backend recorded` and no server, and every output searched for
//! the API key.

use std::path::Path;
use std::process::{Command, Output};
use std::time::Duration;

use crate::common::server::{chat_completion, Response, Server};
use serde_json::Value;

const KEY: &str = "sk-physquant-FAKE-0123456789abcdef";
const MODEL: &str = "Qwen/Qwen3-VL-8B-Instruct";

fn mug() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/mug.mcap")
}

/// A vLLM serving Qwen3-VL: it answers by what it is asked.
fn answer(req: &crate::common::server::Captured) -> Response {
    let body: Value = serde_json::from_slice(&req.body).unwrap();
    let schema = body["response_format"]["json_schema"]["name"].as_str();
    let text = body["messages"][0]["content"]
        .as_array()
        .map(|parts| {
            parts
                .iter()
                .filter_map(|p| p["text"].as_str())
                .collect::<String>()
        })
        .unwrap_or_default();
    let (content, reasoning) = if schema == Some("tool_selection") {
        (
            "{\"tools\": [\"object_detection\", \"scale_estimation\"], \"reason\": \"One mug; its size needs a metric reference.\"}".to_owned(),
            "The frames show a mug on a table.",
        )
    } else if text.contains("bbox_2d") {
        (
            "```json\n[{\"bbox_2d\": [281, 229, 719, 771], \"label\": \"mug\"}]\n```".to_owned(),
            "",
        )
    } else {
        (
            "The mug is glazed ceramic, about 8 cm across and 9.5 cm tall; the scale image \
             confirms it. Ceramic mugs of this size weigh 300–400 g.\n\nAnswer: 0.35 kg"
                .to_owned(),
            "Ceramic, ~8 cm wide: a typical mug.",
        )
    };
    let r = (!reasoning.is_empty()).then_some(("reasoning", reasoning));
    Response::json(chat_completion(MODEL, &content, r))
}

/// The server, with its first call rate-limited and the key echoed in the body, as some
/// gateways do.
fn vllm() -> Server {
    Server::start(|req, n| {
        if n == 0 {
            return Response::status(
                429,
                &format!(
                    "{{\"error\": {{\"message\": \"Rate limit for key {KEY}, retry later\"}}}}"
                ),
            )
            .with_header("retry-after", "0");
        }
        answer(req)
    })
}

fn physquant(args: &[&str], dir: &Path) -> Output {
    let out = Command::new(crate::common::bin())
        .args(args)
        .current_dir(dir)
        .env("OPENAI_API_KEY", KEY)
        .env("PHYSQUANT_TEST_SERVER_KEY", KEY)
        .env_remove("GEMINI_API_KEY")
        .output()
        .expect("run physquant");
    out
}

fn summary(out: &Output) -> Value {
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "not a JSON summary ({e}): {}\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

fn contains(hay: &[u8], needle: &str) -> bool {
    hay.windows(needle.len()).any(|w| w == needle.as_bytes())
}

#[test]
fn a_vlm_replay_gives_the_servers_mass_and_its_run_file_replays_without_the_server() {
    let tmp = crate::common::TempDir::new("vlm-e2e");
    let server = vllm();
    let base = format!("{}/v1", server.url());
    let mug = mug();
    let out = physquant(
        &[
            "-v",
            "replay",
            mug.to_str().unwrap(),
            "--backend",
            "openai",
            "--base-url",
            &base,
            "--model",
            MODEL,
            // The loopback server's context, as a user of vLLM or llama-server declares it.
            "--num-ctx",
            "32768",
            // A server other than the OpenAI API gets a key only from a variable named for it.
            "--api-key-env",
            "PHYSQUANT_TEST_SERVER_KEY",
            "--prompts",
            "physquant",
            "--save",
            "vlm.rrd",
            "--results",
            "run.mcap",
            "--json",
        ],
        tmp.path(),
    );
    let first = summary(&out);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(0), "{stderr}\n{first:#}");
    assert_eq!(first["backend"], "openai");
    assert_eq!(first["model"], MODEL);
    assert_eq!(first["mass_kg"], 0.35);
    assert!(first["answer_text"]
        .as_str()
        .unwrap()
        .ends_with("Answer: 0.35 kg"));
    assert_eq!(first["reasoning"], "Ceramic, ~8 cm wide: a typical mug.");
    assert_eq!(
        first["tools"],
        serde_json::json!(["object_detection", "scale_estimation"])
    );
    assert_eq!(
        first["tools_reason"],
        "One mug; its size needs a metric reference."
    );
    // The geometry estimate is kept beside, and it is the mug's (0.36 kg) within 20%.
    let (g, t) = (
        first["geometry_mass_kg"].as_f64().unwrap(),
        first["true_mass_kg"].as_f64().unwrap(),
    );
    assert!((g / t).min(t / g) > 0.8, "geometry {g} kg, truth {t} kg");
    let frames = first["frames_used"].as_array().unwrap().len();
    assert!(frames >= 10, "{first:#}");

    // What went over the wire: Stage 1, a grounding call per frame, Stage 2 (plus the 429).
    let reqs = server.requests();
    assert_eq!(reqs.len(), 1 + 1 + frames + 1, "requests");
    let stage2 = reqs.last().unwrap().json();
    let content = stage2["messages"][0]["content"].as_array().unwrap();
    let images = content.iter().filter(|p| p["type"] == "image_url").count();
    assert_eq!(
        images,
        frames + 2,
        "the frames, then the bbox and scale images"
    );
    let caveat = content
        .iter()
        .position(|p| {
            p["text"]
                .as_str()
                .is_some_and(|t| t.contains("hallucination"))
        })
        .expect("the caveat about the reference images");
    let first_image = content
        .iter()
        .position(|p| p["type"] == "image_url")
        .unwrap();
    assert!(
        caveat > first_image,
        "frames first, then the caveat and the tools' images"
    );
    for r in &reqs {
        assert_eq!(
            r.header("authorization"),
            Some(format!("Bearer {KEY}").as_str())
        );
        assert!(!contains(&r.body, KEY), "the key is in a request body");
    }
    drop(server);

    // Replayed from the run file alone: the same summary, no server.
    let out2 = physquant(
        &[
            "replay",
            "run.mcap",
            "--backend",
            "recorded",
            "--save",
            "again.rrd",
            "--json",
        ],
        tmp.path(),
    );
    let second = summary(&out2);
    assert_eq!(
        out2.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out2.stderr)
    );
    assert_eq!(second["backend"], "recorded");
    let comparable = |s: &Value| {
        let mut s = s.clone();
        for k in ["backend", "timings_ms", "capture"] {
            s.as_object_mut().unwrap().remove(k);
        }
        s
    };
    assert_eq!(
        comparable(&first),
        comparable(&second),
        "the recorded replay differs"
    );
    // A run file of a model backend replays its own answers by default.
    let out3 = physquant(
        &["replay", "run.mcap", "--save", "third.rrd", "--json"],
        tmp.path(),
    );
    assert_eq!(comparable(&summary(&out3)), comparable(&first));

    // The key is nowhere: not in stdout or stderr (the retry is logged at -v), not in the
    // viewer recording, not in the run file, raw or decompressed.
    assert!(
        stderr.contains("retrying"),
        "the 429 retry is logged: {stderr}"
    );
    assert!(
        stderr.contains("[redacted]"),
        "the echoed key is redacted: {stderr}"
    );
    for (what, bytes) in [
        ("stdout", out.stdout.clone()),
        ("stderr", out.stderr.clone()),
        ("recorded stdout", out2.stdout.clone()),
        ("recorded stderr", out2.stderr.clone()),
    ] {
        assert!(!contains(&bytes, KEY), "the key is in {what}");
    }
    // The recordings, decoded (their chunks are LZ4-compressed on disk): the search sees the
    // model's answer in each, and the key in none.
    for f in ["vlm.rrd", "again.rrd", "third.rrd"] {
        let (buffers, _) = viewer_buffers(crate::common::decode_rrd(&tmp.join(f)));
        let found = |s: &str| buffers.iter().any(|b| contains(b, s));
        assert!(
            found("Answer: 0.35 kg"),
            "{f}: the search does not see the answer"
        );
        assert!(!found(KEY), "the key is in {f}");
    }
    assert!(!contains(
        &std::fs::read(tmp.join("run.mcap")).unwrap(),
        KEY
    ));
    let run = physquant::mcapio::McapSource::open(tmp.join("run.mcap")).unwrap();
    let mut vlm_records = 0;
    let mut texts = 0;
    for loc in run.messages() {
        let m = run.read(loc).unwrap();
        assert!(!contains(&m.data, KEY), "the key is in a run-file message");
        if contains(&m.data, "Answer: 0.35 kg") {
            texts += 1;
        }
        if m.channel.topic == "/physquant/vlm" {
            vlm_records += 1;
        }
        if m.channel.topic == "/physquant/estimate" {
            // The estimate of a model run is the model's, and says so (it used to name the
            // geometry method).
            let v: Value = serde_json::from_slice(&m.data).unwrap();
            assert_eq!(v["mass_kg"], 0.35);
            assert_eq!(
                v["method"],
                format!("openai: model {MODEL}, Stage 2 answer"),
                "{v}"
            );
            assert!(
                v["estimate"]["mass_kg"].as_f64().is_some(),
                "the geometry estimate beside"
            );
        }
    }
    assert!(texts > 0, "the search sees decompressed content");
    assert_eq!(vlm_records, 1 + frames + 1);
    for md in run.metadata() {
        assert!(
            !md.metadata.values().any(|v| v.contains(KEY)),
            "the key is in metadata"
        );
    }
}

#[test]
fn a_missing_key_is_a_clear_error_before_any_work() {
    let tmp = crate::common::TempDir::new("vlm-key");
    let mug = mug();
    let out = Command::new(crate::common::bin())
        .args([
            "replay",
            mug.to_str().unwrap(),
            "--backend",
            "gemini",
            "--model",
            "gemini-2.5-pro",
        ])
        .current_dir(tmp.path())
        .env_remove("GEMINI_API_KEY")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("GEMINI_API_KEY"), "{stderr}");
    assert!(
        !tmp.join("mug.rrd").exists(),
        "work started before the key was checked"
    );
}

#[test]
fn a_key_echoed_by_the_server_never_reaches_the_terminal() {
    // The server refuses the key and quotes it back, as OpenAI's 401 does.
    let server = Server::start(|_, _| {
        Response::status(
            401,
            &format!(
                "{{\"error\": {{\"message\": \"Incorrect API key provided: {KEY}.\", \"type\": \"invalid_request_error\", \"code\": \"invalid_api_key\"}}}}"
            ),
        )
    });
    let tmp = crate::common::TempDir::new("vlm-echo");
    let out = physquant(
        &[
            "vlm",
            "ping",
            "--backend",
            "openai",
            "--base-url",
            &format!("{}/v1", server.url()),
            "--model",
            MODEL,
            "--api-key-env",
            "OPENAI_API_KEY",
        ],
        tmp.path(),
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    // The error the command prints, as it prints it.
    assert!(
        stderr.contains("HTTP 401") && stderr.contains("Incorrect API key provided: [redacted]"),
        "{stderr}"
    );
    assert!(
        !contains(&out.stderr, KEY),
        "the key is in stderr: {stderr}"
    );
    assert!(!contains(&out.stdout, KEY), "the key is in stdout");
}

#[test]
fn ping_checks_a_profile() {
    let tmp = crate::common::TempDir::new("vlm-ping");
    let server = Server::start(|_, _| Response::json(chat_completion("llava:13b", "pong", None)));
    std::fs::write(
        tmp.join("physquant.toml"),
        format!(
            "[profiles.local]\nbackend = \"openai\"\nbase_url = \"{}/v1\"\nmodel = \"llava:13b\"\ntimeout_s = 5\n",
            server.url()
        ),
    )
    .unwrap();
    let out = physquant(&["vlm", "ping", "--profile", "local"], tmp.path());
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("openai llava:13b: \"pong\""), "{stdout}");
    let body = server.requests()[0].json();
    assert_eq!(body["model"], "llava:13b");

    // An unknown profile names the ones there are.
    let out = physquant(&["vlm", "ping", "--profile", "nope"], tmp.path());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr.contains("no profile \"nope\"") && stderr.contains("local"),
        "{stderr}"
    );

    // A server that is not there: a clear error naming it, exit 1.
    drop(server);
    std::thread::sleep(Duration::from_millis(50));
    let out = physquant(
        &[
            "vlm",
            "ping",
            "--backend",
            "openai",
            "--base-url",
            "http://127.0.0.1:9/v1",
            "--model",
            "m",
            "--max-retries",
            "0",
        ],
        tmp.path(),
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("cannot reach http://127.0.0.1:9/v1/chat/completions"),
        "{stderr}"
    );
}

/// Every byte buffer of every Arrow array in the chunks the viewer received.
fn viewer_buffers(
    msgs: Vec<rerun::log::LogMsg>,
) -> (Vec<Vec<u8>>, std::collections::BTreeSet<String>) {
    use rerun::external::arrow::array::{Array as _, ArrayData};
    fn walk(d: &ArrayData, out: &mut Vec<Vec<u8>>) {
        for b in d.buffers() {
            out.push(b.as_slice().to_vec());
        }
        for c in d.child_data() {
            walk(c, out);
        }
    }
    let mut out = Vec::new();
    let mut entities = std::collections::BTreeSet::new();
    for msg in msgs {
        if let rerun::log::LogMsg::ArrowMsg(_, arrow) = &msg {
            if let Ok(chunk) = rerun::log::Chunk::from_arrow_msg(arrow) {
                entities.insert(chunk.entity_path().to_string());
            }
            out.push(format!("{:?}", arrow.batch.schema()).into_bytes());
            for col in arrow.batch.columns() {
                walk(&col.to_data(), &mut out);
            }
        }
    }
    (out, entities)
}

#[test]
fn the_viewer_gets_every_stages_exchanges_and_never_the_key() {
    use physquant::capture::{Capture, CaptureOptions};
    use physquant::contracts::{Backend, DetectorKind, WarningCode};
    use physquant::pipeline::agent::{Agent, AgentSettings};
    use physquant::pipeline::{self, Recorder, ReplaySettings};
    use physquant::viewer::{Viewer, ViewerRecorder};
    use physquant::vlm::{ApiKey, Connection, HttpSettings, ModelConfig};

    // The first grounding call is refused with the key echoed back: the failure reaches the
    // viewer's grounding panel, redacted.
    let server = Server::start(|req, n| {
        if n == 1 {
            return Response::status(
                401,
                &format!("{{\"error\": {{\"message\": \"Incorrect API key provided: {KEY}\"}}}}"),
            );
        }
        answer(req)
    });
    let connection = Connection::with_key(
        &ModelConfig {
            backend: Backend::Openai,
            model: Some(MODEL.into()),
            base_url: Some(format!("{}/v1", server.url())),
            api_key_env: None,
            image_model: None,
            grounding_dino_url: None,
            http: HttpSettings {
                backoff: Duration::from_millis(10),
                ..HttpSettings::default()
            },
            concurrency: 1,
            temperature: None,
            num_ctx: None,
            recorded_from: None,
        },
        ApiKey::new(KEY.into()),
    )
    .unwrap();
    let agent = Agent::new(
        &connection,
        AgentSettings {
            detector: DetectorKind::Auto,
            box_format: None,
            max_image_side: 1024,
            prompts: physquant::contracts::PromptSet::Physquant,
        },
    );
    let (rec, storage) = rerun::RecordingStreamBuilder::new(physquant::viewer::APP_ID)
        .memory()
        .unwrap();
    let viewer = Viewer::with_recording(rec, "test").unwrap();
    let cap = Capture::open(mug(), &CaptureOptions::default()).unwrap();
    let mut recorders: Vec<Box<dyn Recorder>> = vec![Box::new(ViewerRecorder::new(viewer))];
    let replay = pipeline::run(
        &cap,
        &ReplaySettings::default(),
        Some(&agent),
        &mut recorders,
    )
    .unwrap();
    for r in recorders {
        r.finish().unwrap();
    }
    assert_eq!(replay.summary.mass_kg, Some(0.35));
    assert!(
        replay
            .summary
            .warnings
            .iter()
            .any(|w| w.code == WarningCode::VlmFailed && w.message.contains("[redacted]")),
        "{:?}",
        replay.summary.warnings
    );
    let (buffers, entities) = viewer_buffers(storage.take());
    for stage in ["tool_selection", "grounding", "mass"] {
        assert!(
            entities.contains(&format!("/stages/vlm/{stage}")),
            "{stage}: {entities:?}"
        );
    }
    assert!(entities.contains("/stages/geometry"), "{entities:?}");
    let found = |s: &str| buffers.iter().any(|b| contains(b, s));
    // The search sees the text the viewer shows...
    assert!(
        found("Answer: 0.35 kg"),
        "the scan does not see the markdown"
    );
    assert!(
        found("Incorrect API key provided: [redacted]"),
        "the failure is shown, redacted"
    );
    // ...and the key is in none of it.
    assert!(!found(KEY), "the API key reached the viewer");
    // The geometry panel of a model run says that the model gave the mass (it used to say
    // that no model was asked).
    assert!(
        found("Geometry estimate (beside the openai model)"),
        "the geometry panel names the model beside it"
    );
    assert!(
        !found("No model was asked"),
        "the geometry panel of a model run says no model was asked"
    );
}

/// A prompt the design quotes from the paper, after `marker`: the text between its quotes,
/// its line breaks (the page's wrapping) as spaces.
fn quoted(design: &str, marker: &str) -> String {
    let start = design
        .find(marker)
        .unwrap_or_else(|| panic!("{marker} not in DESIGN.md"))
        + marker.len();
    let rest = &design[start..];
    let end = rest.find("\"").unwrap();
    rest[..end].split_whitespace().collect::<Vec<_>>().join(" ")
}

#[test]
fn paper_prompts_are_sent_character_for_character() {
    let design = std::fs::read_to_string(crate::common::fixtures().join("../DESIGN.md")).unwrap();
    let stage1 = quoted(&design, "tools. Prompt (paper): \"");
    let stage2 = quoted(&design, "tool images. Prompt (paper): \"");
    assert!(
        stage1.starts_with("You will be given an image") && stage2.starts_with("You are a physics")
    );
    let server = Server::start(|req, _| {
        let body = req.json();
        let text = body.to_string();
        let reply = if text.contains("tool_selection") {
            "{\"tools\": [\"scale_estimation\"], \"reason\": \"size\"}"
        } else {
            "It is a mug. Answer: 0.35 kg"
        };
        Response::json(chat_completion(MODEL, reply, None))
    });
    let tmp = crate::common::TempDir::new("paper-prompts");
    let out = physquant(
        &[
            "replay",
            mug().to_str().unwrap(),
            "--backend",
            "openai",
            "--base-url",
            &format!("{}/v1", server.url()),
            "--model",
            MODEL,
            "--detector",
            "embedded",
            "--num-ctx",
            "32768",
            "--json",
        ],
        tmp.path(),
    );
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = summary(&out);
    assert_eq!(s["prompts"], "paper");
    let reqs = server.requests();
    assert_eq!(reqs.len(), 2, "Stage 1 and Stage 2, no re-ask");
    let texts = |i: usize| -> Vec<String> {
        reqs[i].json()["messages"][0]["content"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|p| p["text"].as_str().map(str::to_owned))
            .collect()
    };
    // Exactly the paper's words, and nothing else in words: no object line, no caveat.
    assert_eq!(texts(0), vec![stage1]);
    assert_eq!(texts(1), vec![stage2]);
    // Stage 2: the frames, then the scale image, after them.
    let content = reqs[1].json()["messages"][0]["content"]
        .as_array()
        .unwrap()
        .clone();
    assert_eq!(content[0]["type"], "text");
    assert!(content[1..].iter().all(|p| p["type"] == "image_url"));
}

#[test]
fn the_paper_prompts_do_not_ask_again_when_no_answer_is_stated() {
    let server = Server::start(|req, _| {
        let text = req.json().to_string();
        let reply = if text.contains("tool_selection") {
            "{\"tools\": [], \"reason\": \"none needed\"}"
        } else {
            "It is a mug of ordinary size."
        };
        Response::json(chat_completion(MODEL, reply, None))
    });
    let tmp = crate::common::TempDir::new("paper-no-reask");
    let base = format!("{}/v1", server.url());
    let args = |set: &'static str| -> Vec<String> {
        [
            "replay",
            mug().to_str().unwrap(),
            "--backend",
            "openai",
            "--base-url",
            &base,
            "--model",
            MODEL,
            "--detector",
            "embedded",
            "--num-ctx",
            "32768",
            "--json",
            "--prompts",
            set,
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    let run = |set| {
        let a = args(set);
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        physquant(&a, tmp.path())
    };
    let out = run("paper");
    let s = summary(&out);
    assert_eq!(s["parsed"], false);
    assert_eq!(server.requests().len(), 2);
    let out = run("physquant");
    let s = summary(&out);
    assert_eq!(
        (s["parsed"].clone(), s["prompts"].clone()),
        (serde_json::json!(false), serde_json::json!("physquant"))
    );
    assert_eq!(
        server.requests().len(),
        2 + 3,
        "Stage 1, Stage 2 and the re-ask"
    );
}
