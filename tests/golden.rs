//! Golden outputs: what `physquant replay` prints and writes today, kept so that a change to
//! the code's shape cannot change its behaviour unseen. For each case, the `--json` summary
//! (timings removed) and a digest of every message and metadata record of its run file,
//! read back with the `mcap` crate (not physquant's own reader). JSON messages are digested
//! after removing the fields that measure time (`timings_ms`, `latency_ms`); every other
//! byte counts.
//!
//! Cases: the three committed recordings, the real development captures with their truth
//! boxes, a `synth --suite`, and a model run against a scripted loopback server.
//!
//! A deliberate change of behaviour re-blesses the files, in a commit that says why:
//! `cargo test --release --test physquant golden::bless -- --ignored`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::common::server::{chat_completion, Response, Server};
use serde_json::{json, Value};
use sha2::{Digest, Sha256};

fn golden_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden")
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Removes, at any depth, the fields that measure time, and writes the folder the case ran
/// in (a fresh temporary folder each time) as `DIR`.
fn normalise(v: &mut Value, dir: &str) {
    match v {
        Value::Object(o) => {
            o.remove("timings_ms");
            o.remove("latency_ms");
            o.values_mut().for_each(|v| normalise(v, dir));
        }
        Value::Array(a) => a.iter_mut().for_each(|v| normalise(v, dir)),
        Value::String(s) if s.contains(dir) => *s = s.replace(dir, "DIR"),
        _ => {}
    }
}

/// Every message (topic, log time, digest) and metadata record of a run file.
fn run_file_digest(path: &Path, dir: &str) -> Value {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut messages = Vec::new();
    for m in mcap::MessageStream::new(&bytes).expect("an MCAP run file") {
        let m = m.expect("a readable message");
        let digest = if m.channel.message_encoding == "json" {
            let mut v: Value = serde_json::from_slice(&m.data).expect("a JSON message");
            normalise(&mut v, dir);
            hex(&Sha256::digest(v.to_string().as_bytes()))
        } else {
            hex(&Sha256::digest(&m.data))
        };
        messages.push(json!([m.channel.topic, m.log_time, &digest[..16]]));
    }
    let mut metadata = BTreeMap::new();
    for r in mcap::read::LinearReader::new(&bytes).expect("an MCAP run file") {
        if let mcap::records::Record::Metadata(md) = r.expect("a readable record") {
            let mut v = serde_json::to_value(&md.metadata).unwrap();
            normalise(&mut v, dir);
            let text = v.to_string();
            metadata.insert(
                md.name.clone(),
                hex(&Sha256::digest(text.as_bytes()))[..16].to_owned(),
            );
        }
    }
    json!({"messages": messages, "metadata": metadata})
}

/// One replay through the binary: its summary and its run file's digest.
fn replay(dir: &Path, capture: &Path, extra: &[&str], env: &[(&str, &str)]) -> Value {
    let run = dir.join("run.mcap");
    let mut cmd = std::process::Command::new(crate::common::bin());
    cmd.arg("replay")
        .arg(capture)
        .args(["--json", "--save"])
        .arg(dir.join("run.rrd"))
        .arg("--results")
        .arg(&run)
        .args(extra)
        .current_dir(dir)
        .env_remove("OPENAI_API_KEY")
        .env_remove("GEMINI_API_KEY");
    for (k, v) in env {
        cmd.env(k, v);
    }
    let out = cmd.output().expect("run physquant");
    let code = out.status.code();
    let dir_text = capture.parent().unwrap().display().to_string();
    if code == Some(1) {
        // A failed replay: its error, with the machine's folders left out.
        let stderr = String::from_utf8_lossy(&out.stderr);
        let error = stderr
            .lines()
            .find(|l| l.starts_with("error: "))
            .unwrap_or_default()
            .replace(&dir_text, "DIR");
        return json!({"exit": code, "error": error});
    }
    assert!(
        matches!(code, Some(0) | Some(3)),
        "{}: exit {code:?}\n{}",
        capture.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let mut summary: Value = serde_json::from_slice(&out.stdout).expect("a JSON summary");
    normalise(&mut summary, &dir_text);
    json!({"exit": code, "summary": summary, "run_file": run_file_digest(&run, &dir_text)})
}

/// The scripted model server of the model case: Stage 1 picks two tools, grounding answers
/// a fixed box, Stage 2 a fixed mass.
fn model_server() -> Server {
    Server::start(|req, _| {
        let body: Value = serde_json::from_slice(&req.body).unwrap_or_default();
        let text: String = body["messages"][0]["content"]
            .as_array()
            .map(|p| p.iter().filter_map(|p| p["text"].as_str()).collect())
            .unwrap_or_default();
        let content = if body["response_format"]["json_schema"]["name"] == "tool_selection" {
            r#"{"tools": ["object_detection", "scale_estimation", "cross_section"], "reason": "a mug"}"#
        } else if text.contains("bbox_2d") {
            r#"[{"bbox_2d": [281, 229, 719, 771], "label": "mug"}]"#
        } else {
            "Ceramic, about 8 cm across.\n\nAnswer: 0.35 kg"
        };
        Response::json(chat_completion("Qwen/Qwen3-VL-8B-Instruct", content, None))
    })
}

/// Every case, by name.
fn cases() -> Vec<(String, Value)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let tmp = crate::common::TempDir::new("golden");
    let mut out = Vec::new();
    let mut case = |name: String, capture: &Path, extra: &[&str], env: &[(&str, &str)]| {
        let dir = tmp.join(&name);
        std::fs::create_dir_all(&dir).unwrap();
        out.push((name, replay(&dir, capture, extra, env)));
    };
    for r in ["box", "mug", "glass"] {
        case(
            format!("recording_{r}"),
            &root.join(format!("recordings/{r}.mcap")),
            &[],
            &[],
        );
    }
    let real = crate::common::fixtures().join("real_dev");
    let truth: Value =
        serde_json::from_slice(&std::fs::read(real.join("truth.json")).unwrap()).unwrap();
    for c in truth["captures"].as_array().unwrap() {
        let file = c["file"].as_str().unwrap();
        let roi: Vec<String> = c["roi"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.to_string())
            .collect();
        case(
            format!("real_{}", file.trim_end_matches(".mcap")),
            &real.join(file),
            &[
                "--roi",
                &roi.join(","),
                "--object",
                c["object"].as_str().unwrap(),
            ],
            &[],
        );
    }
    let suite = tmp.join("suite");
    let status = std::process::Command::new(crate::common::bin())
        .args(["synth", "--suite"])
        .arg(&suite)
        .output()
        .unwrap();
    assert!(status.status.success(), "synth --suite failed");
    let manifest = std::fs::read_to_string(suite.join("manifest.jsonl")).unwrap();
    for line in manifest.lines() {
        let entry: Value = serde_json::from_str(line).unwrap();
        let file = entry["capture"].as_str().unwrap();
        case(
            format!("suite_{}", file.trim_end_matches(".mcap")),
            &suite.join(file),
            &[],
            &[],
        );
    }
    let server = model_server();
    let base = format!("{}/v1", server.url());
    case(
        "model_mug".into(),
        &root.join("recordings/mug.mcap"),
        &[
            "--backend",
            "openai",
            "--base-url",
            &base,
            "--model",
            "Qwen/Qwen3-VL-8B-Instruct",
            "--num-ctx",
            "32768",
        ],
        &[],
    );
    out
}

/// The first place where two JSON values differ, as a path.
fn first_difference(a: &Value, b: &Value, at: &str) -> Option<String> {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            for k in x.keys().chain(y.keys()) {
                let (p, q) = (x.get(k), y.get(k));
                match (p, q) {
                    (Some(p), Some(q)) => {
                        if let Some(d) = first_difference(p, q, &format!("{at}.{k}")) {
                            return Some(d);
                        }
                    }
                    _ => return Some(format!("{at}.{k}: {p:?} vs {q:?}")),
                }
            }
            None
        }
        (Value::Array(x), Value::Array(y)) => {
            for (i, (p, q)) in x.iter().zip(y).enumerate() {
                if let Some(d) = first_difference(p, q, &format!("{at}[{i}]")) {
                    return Some(d);
                }
            }
            (x.len() != y.len()).then(|| format!("{at}: {} vs {} items", x.len(), y.len()))
        }
        _ => (a != b).then(|| format!("{at}: {a} vs {b}")),
    }
}

#[test]
fn replays_match_their_golden_outputs() {
    let mut failures = Vec::new();
    let cases = cases();
    assert!(cases.len() >= 30, "{} cases", cases.len());
    for (name, got) in &cases {
        let path = golden_dir().join(format!("{name}.json"));
        let Ok(text) = std::fs::read_to_string(&path) else {
            failures.push(format!("{name}: no golden file {}", path.display()));
            continue;
        };
        let want: Value = serde_json::from_str(&text).unwrap();
        if let Some(d) = first_difference(&want, got, name) {
            failures.push(format!("golden {} (want) vs now: {d}", path.display()));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
#[ignore = "writes tests/golden/: run it on purpose, after a deliberate change of behaviour"]
fn bless() {
    let dir = golden_dir();
    std::fs::create_dir_all(&dir).unwrap();
    for entry in std::fs::read_dir(&dir).unwrap() {
        std::fs::remove_file(entry.unwrap().path()).unwrap();
    }
    for (name, value) in cases() {
        let mut text = serde_json::to_string_pretty(&value).unwrap();
        text.push('\n');
        std::fs::write(dir.join(format!("{name}.json")), text).unwrap();
    }
}
