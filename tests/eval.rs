//! `physquant eval` end to end: metrics against hand computations (a loopback model scripted
//! per sample, and the geometry backend), an interrupted run resumed, shards merged.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::common::server::{chat_completion, Captured, Response, Server};
use crate::common::TempDir;

const MODEL: &str = "Qwen/Qwen3-VL-8B-Instruct";

/// Four objects of the synthetic suite, small and short, with a manifest of their truth.
fn suite(dir: &Path) -> PathBuf {
    let base = physquant::synth::SynthSpec {
        color: (320, 240),
        ..physquant::synth::SynthSpec::new(physquant::synth::ShapeKind::Box)
    };
    let suite = dir.join("suite");
    physquant::synth::write_suite(&suite, 6, &base, &mut |_, _, _| {}).unwrap();
    let text = std::fs::read_to_string(suite.join("manifest.jsonl")).unwrap();
    let keep = ["ping pong ball", "foam cube", "can of soup", "mug"];
    let lines: Vec<&str> = text
        .lines()
        .filter(|l| {
            keep.iter()
                .any(|k| l.contains(&format!("\"object\":\"{k}\"")))
        })
        .collect();
    assert_eq!(lines.len(), 4);
    let manifest = suite.join("four.jsonl");
    std::fs::write(&manifest, lines.join("\n") + "\n").unwrap();
    manifest
}

/// The manifest's truths by object.
fn truths(manifest: &Path) -> Vec<(String, f64)> {
    std::fs::read_to_string(manifest)
        .unwrap()
        .lines()
        .map(|l| {
            let v: Value = serde_json::from_str(l).unwrap();
            (
                v["object"].as_str().unwrap().to_owned(),
                v["mass_kg"].as_f64().unwrap(),
            )
        })
        .collect()
}

/// The object a request is about (the physquant prompt set names it).
fn object_of(req: &Captured) -> Option<String> {
    let text = req.raw_text();
    let at = text.find("The object is: ")?;
    let rest = &text[at + "The object is: ".len()..];
    Some(rest[..rest.find('.')?].to_owned())
}

/// The scripted answers: (object, factor on the truth), None: no mass in the reply.
const SCRIPT: [(&str, Option<f64>); 4] = [
    ("ping pong ball", Some(2.0)),
    ("foam cube", None),
    ("can of soup", Some(0.8)),
    ("mug", Some(1.25)),
];

fn scripted(truths: Vec<(String, f64)>, delay: Duration) -> Server {
    Server::start(move |req, _| {
        let object = object_of(req).unwrap_or_default();
        let truth = truths.iter().find(|t| t.0 == object).map(|t| t.1);
        let factor = SCRIPT.iter().find(|s| s.0 == object).and_then(|s| s.1);
        let content = match (truth, factor) {
            (Some(t), Some(f)) => format!("It looks like {object}.\n\nAnswer: {} kg", t * f),
            _ => "I cannot tell the weight from these images.".to_owned(),
        };
        Response::json(chat_completion(MODEL, &content, None)).delayed(delay)
    })
}

fn eval(dir: &Path, args: &[&str]) -> std::process::Output {
    Command::new(crate::common::bin())
        .arg("eval")
        .args(args)
        .current_dir(dir)
        .env_remove("OPENAI_API_KEY")
        .output()
        .expect("run physquant eval")
}

fn summary(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

fn config<'a>(s: &'a Value, source: &str) -> &'a Value {
    s["configs"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["config"]["source"] == source)
        .unwrap_or_else(|| panic!("no {source} configuration in {s}"))
}

fn close(got: &Value, want: f64) {
    let g = got
        .as_f64()
        .unwrap_or_else(|| panic!("{got} is not a number"));
    assert!((g - want).abs() < 1e-9, "{g} vs {want}");
}

fn model_args(url: &str) -> Vec<String> {
    [
        "--base-url",
        &format!("{url}/v1"),
        "--model",
        MODEL,
        "--prompts",
        "physquant",
        "--tools",
        "none",
        "--frames",
        "3",
        "--num-ctx",
        "32768",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

#[test]
fn every_metric_equals_its_hand_computation() {
    let tmp = TempDir::new("eval-metrics");
    let manifest = suite(tmp.path());
    let server = scripted(truths(&manifest), Duration::ZERO);
    let m = manifest.display().to_string();
    let mut args = vec![
        m.as_str(),
        "--backend",
        "geometry,openai",
        "--out",
        "out",
        "--worst",
        "2",
    ];
    let extra = model_args(&server.url());
    args.extend(extra.iter().map(String::as_str));
    let out = eval(tmp.path(), &args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = summary(&tmp.join("out"));

    // The model: ping pong ball 2x (ratio 0.5), foam cube unparsed, can of soup 0.8x (0.8),
    // mug 1.25x (0.8).
    let c = config(&s, "openai");
    close(&c["n"], 4.0);
    close(&c["parsed"], 3.0);
    close(&c["mnre"]["value"], (0.5 + 0.8 + 0.8) / 3.0);
    close(
        &c["mnre_with_failures"]["value"],
        (0.5 + 0.8 + 0.8 + 0.0) / 4.0,
    );
    close(&c["coverage"]["value"], 0.75);
    close(
        &c["alde"]["value"],
        (2f64.ln() + 0.8f64.ln().abs() + 1.25f64.ln()) / 3.0,
    );
    close(&c["ape"]["value"], (1.0 + 0.2 + 0.25) / 3.0);
    let t: std::collections::BTreeMap<String, f64> = truths(&manifest).into_iter().collect();
    let ade = (t["ping pong ball"] * 1.0 + t["can of soup"] * 0.2 + t["mug"] * 0.25) / 3.0;
    assert!((c["ade"]["value"].as_f64().unwrap() - ade).abs() < 1e-6);
    close(&c["q2"]["value"], 1.0); // 2x is within a factor of 2
    let (lo, hi) = (
        c["mnre"]["lo"].as_f64().unwrap(),
        c["mnre"]["hi"].as_f64().unwrap(),
    );
    assert!(
        lo >= 0.5 - 1e-9 && hi <= 0.8 + 1e-9 && lo < hi,
        "bootstrap interval {lo}..{hi}"
    );

    // The geometry backend: recomputed from its lines.
    let lines: Vec<Value> = std::fs::read_to_string(tmp.join("out/results.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 8);
    let geo: Vec<(f64, f64)> = lines
        .iter()
        .filter(|l| l["config"]["backend"] == "geometry")
        .map(|l| {
            (
                l["mass_kg"].as_f64().unwrap(),
                l["true_mass_kg"].as_f64().unwrap(),
            )
        })
        .collect();
    assert_eq!(geo.len(), 4);
    let g = config(&s, "geometry");
    let mean = |f: &dyn Fn(f64, f64) -> f64| geo.iter().map(|(e, t)| f(*e, *t)).sum::<f64>() / 4.0;
    close(&g["mnre"]["value"], mean(&|e, t| (e / t).min(t / e)));
    close(&g["alde"]["value"], mean(&|e, t| (e.ln() - t.ln()).abs()));
    close(&g["ape"]["value"], mean(&|e, t| (e - t).abs() / t));
    close(
        &g["q2"]["value"],
        mean(&|e, t| f64::from((e / t).max(t / e) <= 2.0)),
    );
    assert!(g["size_error"]["n"].as_u64().unwrap() == 4, "{g}");
    // The report names the worst samples' files, and they exist.
    let report = std::fs::read_to_string(tmp.join("out/report.md")).unwrap();
    assert!(
        report.contains("foam cube") || report.contains("foam_cube"),
        "{report}"
    );
    let rrds: Vec<_> = std::fs::read_dir(tmp.join("out/worst"))
        .unwrap()
        .flatten()
        .filter(|e| e.path().extension().is_some_and(|x| x == "rrd"))
        .collect();
    assert_eq!(rrds.len(), 2);
    for r in rrds {
        let name = r.file_name().to_string_lossy().into_owned();
        assert!(
            report.contains(&format!("worst/{name}")),
            "{name} not in the report"
        );
    }
    for png in ["ablation.png", "pred_vs_true.png", "category.png"] {
        assert!(image::open(tmp.join("out").join(png)).is_ok(), "{png}");
    }
}

#[test]
fn a_killed_evaluation_resumes_without_asking_again() {
    let tmp = TempDir::new("eval-resume");
    let manifest = suite(tmp.path());
    let server = scripted(truths(&manifest), Duration::from_millis(400));
    let m = manifest.display().to_string();
    let extra = model_args(&server.url());
    let base: Vec<&str> = [
        m.as_str(),
        "--backend",
        "openai",
        "--concurrency",
        "1",
        "--worst",
        "0",
    ]
    .into_iter()
    .chain(extra.iter().map(String::as_str))
    .collect();

    // Uninterrupted.
    let mut full = base.clone();
    full.extend(["--out", "full"]);
    assert!(eval(tmp.path(), &full).status.success());

    // Killed after two lines.
    let mut part = base.clone();
    part.extend(["--out", "part"]);
    let mut child = Command::new(crate::common::bin())
        .arg("eval")
        .args(&part)
        .current_dir(tmp.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let results = tmp.join("part/results.jsonl");
    let started = Instant::now();
    let count = || {
        std::fs::read_to_string(&results)
            .map(|t| t.lines().count())
            .unwrap_or(0)
    };
    while count() < 2 {
        assert!(started.elapsed() < Duration::from_secs(60), "no progress");
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let kept = std::fs::read_to_string(&results).unwrap();
    let finished: Vec<String> = kept
        .lines()
        .map(|l| {
            serde_json::from_str::<Value>(l).unwrap()["object"]
                .as_str()
                .unwrap()
                .to_owned()
        })
        .collect();
    assert!(finished.len() >= 2 && finished.len() < 4, "{finished:?}");
    let before = server.requests().len();

    // Resumed: nothing finished is asked again, and the summary is the uninterrupted one.
    let mut resume = part.clone();
    resume.push("--resume");
    let out = eval(tmp.path(), &resume);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let asked: Vec<String> = server.requests()[before..]
        .iter()
        .filter_map(object_of)
        .collect();
    assert!(!asked.is_empty());
    for o in &asked {
        assert!(!finished.contains(o), "{o} was finished and asked again");
    }
    assert_eq!(
        std::fs::read(tmp.join("full/summary.json")).unwrap(),
        std::fs::read(tmp.join("part/summary.json")).unwrap()
    );
    // Without --resume the folder is not overwritten.
    let again = eval(tmp.path(), &part);
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("--resume"));
}

#[test]
fn three_shards_merged_equal_one_run_byte_for_byte() {
    let tmp = TempDir::new("eval-shards");
    let manifest = suite(tmp.path());
    let m = manifest.display().to_string();
    let common = [m.as_str(), "--frames", "2,4", "--worst", "0"];
    let mut jobs = 0;
    for i in 0..3 {
        let (shard, out) = (format!("{i}/3"), format!("s{i}"));
        let mut args = common.to_vec();
        args.extend(["--shard", &shard, "--out", &out]);
        let o = eval(tmp.path(), &args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        jobs += std::fs::read_to_string(tmp.join(&out).join("results.jsonl"))
            .unwrap()
            .lines()
            .count();
    }
    assert_eq!(jobs, 8, "the shards partition the 4 x 2 jobs");
    let o = eval(
        tmp.path(),
        &["merge", "s0", "s1", "s2", "--out", "merged", "--worst", "0"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut args = common.to_vec();
    args.extend(["--out", "one"]);
    assert!(eval(tmp.path(), &args).status.success());
    assert_eq!(
        std::fs::read(tmp.join("one/summary.json")).unwrap(),
        std::fs::read(tmp.join("merged/summary.json")).unwrap()
    );
}
