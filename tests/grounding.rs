//! The user's prompt is the target: a model's grounding box is compared with `--roi`, never
//! put in its place. On a real cluttered RealSense frame (../shared/fixtures/rgbd_frames/
//! uoc_tabletop, frame 3: a drill among cans, bowls and a mug) against a loopback
//! OpenAI-compatible server whose grounding reply points elsewhere or at the drill.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common::server::{chat_completion, Captured, Response, Server};
use serde_json::Value;

const MODEL: &str = "Qwen/Qwen3-VL-8B-Instruct";
/// The drill, in color pixels of the 640x480 frame.
const DRILL: [f64; 4] = [335.0, 99.0, 440.0, 200.0];
/// Where the scripted model grounds "power drill" instead: over the bowl and the cans.
const ELSEWHERE: [f64; 4] = [250.0, 160.0, 430.0, 246.0];

fn tabletop(dir: &Path) -> PathBuf {
    let src = crate::common::fixtures().join("rgbd_frames/uoc_tabletop");
    let out = dir.join("tabletop.mcap");
    let opts = physquant::import::frames::FramesOptions {
        color: Some(src.join("000003-color.png")),
        depth: Some(src.join("000003-depth.png")),
        fx: Some(612.937),
        fy: Some(613.173),
        cx: Some(322.549),
        cy: Some(248.158),
        fps: 30.0,
        ..Default::default()
    };
    physquant::import::frames::import(
        None,
        &out,
        &opts,
        &mut physquant::contracts::Warnings::new(),
        &mut |_, _| {},
    )
    .unwrap();
    out
}

/// A Qwen3-VL server grounding the target at `grounded` (pixels; sent on its 0–1000 scale).
fn server(grounded: [f64; 4]) -> Server {
    Server::start(move |req: &Captured, _| {
        let body: Value = serde_json::from_slice(&req.body).unwrap();
        let schema = body["response_format"]["json_schema"]["name"].as_str();
        let text: String = body["messages"]
            .as_array()
            .into_iter()
            .flatten()
            .flat_map(|m| m["content"].as_array().cloned().unwrap_or_default())
            .filter_map(|p| p["text"].as_str().map(str::to_owned))
            .collect();
        let content = if schema == Some("tool_selection") {
            "{\"tools\": [\"object_detection\", \"scale_estimation\"], \"reason\": \"find it, then measure it\"}".to_owned()
        } else if text.contains("bbox_2d") {
            let s = |v: f64, side: f64| (v / side * 1000.0).round();
            format!(
                "[{{\"bbox_2d\": [{}, {}, {}, {}], \"label\": \"power drill\"}}]",
                s(grounded[0], 640.0),
                s(grounded[1], 480.0),
                s(grounded[2], 640.0),
                s(grounded[3], 480.0)
            )
        } else {
            "A cordless drill.\n\nAnswer: 1.1 kg".to_owned()
        };
        Response::json(chat_completion(MODEL, &content, None))
    })
}

fn replay(dir: &Path, capture: &Path, url: &str, roi: Option<[f64; 4]>) -> Value {
    let mut args: Vec<String> = [
        "replay",
        capture.to_str().unwrap(),
        "--object",
        "power drill",
        "--backend",
        "openai",
        "--base-url",
        url,
        "--model",
        MODEL,
        "--box-format",
        "qwen3",
        "--json",
        "--save",
        dir.join("run.rrd").to_str().unwrap(),
        "--results",
        dir.join("run.mcap").to_str().unwrap(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    if let Some(r) = roi {
        args.push("--roi".into());
        args.push(format!("{},{},{},{}", r[0], r[1], r[2], r[3]));
    }
    let out = Command::new(crate::common::bin())
        .args(&args)
        .current_dir(dir)
        .env_remove("OPENAI_API_KEY")
        .output()
        .unwrap();
    assert!(
        matches!(out.status.code(), Some(0 | 3)),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn codes(s: &Value) -> Vec<String> {
    s["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w["code"].as_str().unwrap().to_owned())
        .collect()
}

fn boxed(v: &Value) -> [f64; 4] {
    let a: Vec<f64> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    [a[0], a[1], a[2], a[3]]
}

/// Within `outer` grown by the cut's margin (3% of its longer side, at least 3 px) and a
/// pixel of rounding.
fn inside(b: [f64; 4], outer: [f64; 4]) -> bool {
    let m = (0.03 * (outer[2] - outer[0]).max(outer[3] - outer[1])).max(3.0) + 1.0;
    b[0] >= outer[0] - m && b[1] >= outer[1] - m && b[2] <= outer[2] + m && b[3] <= outer[3] + m
}

#[test]
fn a_model_box_elsewhere_is_kept_beside_the_users_box_and_warned_about() {
    let tmp = crate::common::TempDir::new("grounding-elsewhere");
    let cap = tabletop(tmp.path());
    let srv = server(ELSEWHERE);
    let s = replay(tmp.path(), &cap, &srv.url(), Some(DRILL));
    let bbox = boxed(&s["bbox_px"]);
    assert!(
        inside(bbox, DRILL),
        "the target's box {bbox:?} left the --roi"
    );
    let w: Vec<&Value> = s["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|w| w["code"] == "grounding_disagrees")
        .collect();
    assert_eq!(w.len(), 1, "{:?}", codes(&s));
    let msg = w[0]["message"].as_str().unwrap();
    // Both boxes are named (the model's as read back from its 0–1000 scale).
    assert!(msg.contains("[335, 99, 440, 200]"), "{msg}");
    assert!(msg.contains("[250, 160, 430, 246]"), "{msg}");
    assert_eq!(w[0]["frame"], 0);
    let d = &s["detections"][0];
    assert_eq!(d["box_from"], "user_roi");
    let model = boxed(&d["model_box_px"]);
    for (a, b) in model.iter().zip(ELSEWHERE) {
        assert!((a - b).abs() <= 1.0, "{model:?}");
    }
    // The geometry estimate is the drill's, not the bowl's: within a factor of 2 of the
    // estimate without any model.
    let geometry = s["geometry_mass_kg"].as_f64().unwrap();
    let alone = physquant::pipeline::run(
        &physquant::capture::Capture::open(&cap, &Default::default()).unwrap(),
        &physquant::pipeline::ReplaySettings {
            object: Some("power drill".into()),
            hint: physquant::contracts::TargetHint {
                roi: Some(DRILL),
                point: None,
            },
            ..Default::default()
        },
        None,
        &mut [],
    )
    .unwrap();
    let base = alone.summary.mass_kg.unwrap();
    assert!(
        (geometry / base - 1.0).abs() < 0.05,
        "{geometry} against {base} without a model"
    );
    // The run file keeps the model's box beside the user's in its detection record.
    let run = physquant::diff::read(&tmp.join("run.mcap")).unwrap();
    let f0 = run.frames.values().next().unwrap();
    assert_eq!(f0.box_from.as_deref(), Some("user_roi"));
    assert!(f0.model_box.is_some(), "no model box in the run file");
}

#[test]
fn a_model_box_on_the_users_object_raises_nothing() {
    let tmp = crate::common::TempDir::new("grounding-agrees");
    let cap = tabletop(tmp.path());
    let srv = server([338.0, 101.0, 436.0, 197.0]);
    let s = replay(tmp.path(), &cap, &srv.url(), Some(DRILL));
    assert!(
        !codes(&s).iter().any(|c| c == "grounding_disagrees"),
        "{:?}",
        codes(&s)
    );
    assert!(inside(boxed(&s["bbox_px"]), DRILL));
}

#[test]
fn without_a_user_prompt_the_models_box_is_the_target() {
    let tmp = crate::common::TempDir::new("grounding-model");
    let cap = tabletop(tmp.path());
    let srv = server(ELSEWHERE);
    let s = replay(tmp.path(), &cap, &srv.url(), None);
    assert!(!codes(&s).iter().any(|c| c == "grounding_disagrees"));
    assert_eq!(s["detections"][0]["box_from"], "model");
    assert!(inside(boxed(&s["bbox_px"]), ELSEWHERE), "{}", s["bbox_px"]);
}
