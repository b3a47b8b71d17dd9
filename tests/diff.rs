//! `physquant diff`: two replays that differ in their frame count; two model runs that differ
//! in a setting, the model's tool choice and reply, and a warning, each reported; and a model
//! run against its recorded replay (which must not differ).

use std::path::Path;
use std::process::Command;

use serde_json::Value;

use crate::common::server::{chat_completion, Response, Server};
use crate::common::TempDir;

fn mug() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/mug.mcap")
}

fn run(dir: &Path, args: &[&str]) -> std::process::Output {
    let out = Command::new(crate::common::bin())
        .args(args)
        .current_dir(dir)
        .env_remove("OPENAI_API_KEY")
        .output()
        .unwrap();
    assert!(
        out.status.code().is_some_and(|c| c == 0 || c == 3),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn diff(dir: &Path, a: &str, b: &str) -> Value {
    let out = run(dir, &["diff", a, b, "--json"]);
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The lines of a diff's `differences`.
fn differences(d: &Value) -> Vec<&str> {
    d["differences"]
        .as_array()
        .expect("differences")
        .iter()
        .map(|v| v.as_str().expect("a line"))
        .collect()
}

#[test]
fn two_frame_counts_differ_in_their_frames_and_what_follows_only() {
    let tmp = TempDir::new("diff-frames");
    let m = mug().display().to_string();
    run(
        tmp.path(),
        &[
            "replay",
            &m,
            "--frames",
            "5",
            "--results",
            "a.mcap",
            "--save",
            "a.rrd",
        ],
    );
    run(
        tmp.path(),
        &[
            "replay",
            &m,
            "--frames",
            "3",
            "--results",
            "b.mcap",
            "--save",
            "b.rrd",
        ],
    );
    let d = diff(tmp.path(), "a.mcap", "b.mcap");
    let lines = differences(&d);
    assert_eq!(d["frames_a"], serde_json::json!([0, 6, 12, 17, 23]));
    assert_eq!(d["frames_b"], serde_json::json!([0, 12, 23]));
    assert_eq!(
        lines[0], "frames used: [0, 6, 12, 17, 23] → [0, 12, 23]",
        "{lines:?}"
    );
    // The frames both used were detected and measured alike.
    for f in d["per_frame"].as_array().unwrap() {
        assert_eq!(f["mask_iou"], 1.0, "{f}");
        assert_eq!(f["box_shift_px"], 0.0, "{f}");
    }
    assert_eq!(d["per_frame"].as_array().unwrap().len(), 3);
    assert!(!lines.iter().any(|l| l.starts_with("frame ")), "{lines:?}");
    // What the fewer views change: the fused size and what follows from it.
    for l in &lines[1..] {
        assert!(
            [
                "size ",
                "volume",
                "estimate",
                "prompt image cross_section",
                "prompt image scale_estimation"
            ]
            .iter()
            .any(|p| l.starts_with(p)),
            "unexpected difference {l:?}"
        );
    }
    assert!(lines.iter().any(|l| l.starts_with("estimate")));
    // The same run against itself: nothing; the recording holds both sides.
    let same = run(tmp.path(), &["diff", "a.mcap", "a.mcap", "--save", "d.rrd"]);
    assert!(String::from_utf8_lossy(&same.stdout).contains("no differences"));
    let text = format!("{:?}", crate::common::decode_rrd(&tmp.join("d.rrd")));
    assert!(text.contains("a/camera/rgb") && text.contains("b/camera/rgb"));
}

#[test]
fn a_model_run_and_its_recorded_replay_do_not_differ() {
    let server = scripted("[\"scale_estimation\"]", "A glazed mug.\n\nAnswer: 0.33 kg");
    let tmp = TempDir::new("diff-recorded");
    model_replay(
        tmp.path(),
        &server,
        &["--results", "model.mcap", "--save", "model.rrd"],
    );
    let asked = server.requests().len();
    assert!(asked >= 2);
    run(
        tmp.path(),
        &[
            "replay",
            "model.mcap",
            "--results",
            "again.mcap",
            "--save",
            "again.rrd",
        ],
    );
    assert_eq!(
        server.requests().len(),
        asked,
        "the recorded replay asks no model"
    );
    let d = diff(tmp.path(), "model.mcap", "again.mcap");
    assert_eq!(d["differences"], serde_json::json!([]), "{d}");
    assert_eq!(d["sources"][0], "openai m");
    assert!(
        d["sources"][1].as_str().unwrap().starts_with("recorded"),
        "{d}"
    );
    assert!(d["exchanges"].as_array().unwrap().len() >= 2);
}

/// `physquant replay` of the mug against `server` as an OpenAI-compatible model, with `extra`.
fn model_replay(dir: &Path, server: &Server, extra: &[&str]) {
    let (m, url) = (mug().display().to_string(), format!("{}/v1", server.url()));
    let mut args = vec![
        "replay",
        &m,
        "--backend",
        "openai",
        "--base-url",
        &url,
        "--model",
        "m",
        "--num-ctx",
        "32768",
    ];
    args.extend_from_slice(extra);
    run(dir, &args);
}

/// A scripted model: `tools` as its Stage 1 choice, `answer` as its Stage 2 reply.
fn scripted(tools: &'static str, answer: &'static str) -> Server {
    Server::start(move |req, _| {
        let body: Value = serde_json::from_slice(&req.body).unwrap();
        let content = if body["response_format"]["json_schema"]["name"] == "tool_selection" {
            format!("{{\"tools\": {tools}, \"reason\": \"scripted\"}}")
        } else {
            answer.to_owned()
        };
        Response::json(chat_completion("m", &content, None))
    })
}

#[test]
fn a_changed_setting_tool_choice_warning_and_reply_are_each_reported() {
    let tmp = TempDir::new("diff-changes");
    let replay = |server: &Server, object: &str, out: &str| {
        let args = ["--frames", "3", "--object", object, "--results", out];
        model_replay(tmp.path(), server, &args);
    };
    let a = scripted("[\"scale_estimation\"]", "A glazed mug.\n\nAnswer: 0.33 kg");
    replay(&a, "coffee mug", "a.mcap");
    let b = scripted("[]", "A heavy stoneware mug.\n\nAnswer: 0.5 kg");
    replay(&b, "zorblax", "b.mcap");
    let d = diff(tmp.path(), "a.mcap", "b.mcap");
    let lines = differences(&d);
    let has = |prefix: &str| lines.iter().any(|l| l.starts_with(prefix));
    assert!(
        lines.contains(&"setting object: \"coffee mug\" → \"zorblax\""),
        "{lines:?}"
    );
    assert!(
        lines.contains(&"tools: [\"scale_estimation\"] → []"),
        "{lines:?}"
    );
    assert!(has("warning added: unknown_object_label"), "{lines:?}");
    for l in [
        "model exchange tool_selection: the reply changed",
        "model exchange mass: the request changed",
        "model exchange mass: the reply changed",
    ] {
        assert!(lines.contains(&l), "{l:?} missing: {lines:?}");
    }
    assert!(
        lines
            .iter()
            .any(|l| l.starts_with("prompt image scale_estimation: ") && l.ends_with(" → none")),
        "{lines:?}"
    );
    assert!(
        lines.contains(&"estimate: 0.3300 kg → 0.5000 kg"),
        "{lines:?}"
    );
    assert_eq!(d["tools"], serde_json::json!([["scale_estimation"], []]));
    assert_eq!(d["mass_kg"], serde_json::json!([0.33, 0.5]));
    assert!(!has("frames used"), "the same frames: {lines:?}");
}
