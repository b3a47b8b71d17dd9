//! `physquant eval` against a busy server: `cargo bench --bench flaky`.
//!
//! The 15-capture synthetic suite (`--frames 3 --concurrency 4 --timeout-s 4`, Stage 1 tool
//! selection and Stage 2) against a loopback OpenAI-compatible server that fails as busy
//! servers do, seeded per request: 10% HTTP 500, 8% HTTP 429 with `Retry-After: 1`, 5%
//! connections closed without a reply, 5% replies later than the timeout. Three runs: without
//! faults (the reference), with faults and the default retries (every sample must be
//! answered), and with faults and `--max-retries 0` followed by `--resume` with the default retries (the
//! lost samples asked again, the summary equal to the reference). Prints requests, faults by kind,
//! samples answered, lost and redone, and each run's wall time. Exits 1 when a goal is missed.

#[allow(dead_code)]
#[path = "../tests/common/server.rs"]
mod server;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use server::{chat_completion, Response, Server};

const KINDS: [&str; 4] = ["HTTP 500", "HTTP 429", "dropped", "slow"];

/// Per-request fault: the first `rates` that a seeded draw falls under.
fn fault(seed: u64, n: usize, rates: &[f64; 4]) -> Option<usize> {
    let mut x = seed ^ (n as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    x ^= x >> 33;
    x = x.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    x ^= x >> 33;
    let u = (x >> 11) as f64 / (1u64 << 53) as f64;
    let mut acc = 0.0;
    for (k, r) in rates.iter().enumerate() {
        acc += r;
        if u < acc {
            return Some(k);
        }
    }
    None
}

struct Busy {
    server: Server,
    faults: Arc<[AtomicUsize; 4]>,
}

fn busy(seed: u64, rates: [f64; 4]) -> Busy {
    let faults: Arc<[AtomicUsize; 4]> = Arc::new(Default::default());
    let counted = faults.clone();
    let server = Server::start(move |req, n| {
        let text = String::from_utf8_lossy(&req.body);
        let content = if text.contains("tool_selection") {
            r#"{"tools": ["scale_estimation"], "reason": "the size sets the volume"}"#.to_owned()
        } else {
            "A small object on a table.\n\nAnswer: 0.2 kg".to_owned()
        };
        let reply = Response::json(chat_completion("m", &content, None));
        let Some(k) = fault(seed, n, &rates) else {
            return reply;
        };
        counted[k].fetch_add(1, Ordering::Relaxed);
        match k {
            0 => Response::json_status(
                500,
                serde_json::json!({"error": {"message": "internal error", "type": "server_error"}}),
            ),
            1 => Response::json_status(
                429,
                serde_json::json!({"error": {"message": "rate limited", "type": "rate_limit_error"}}),
            )
            .with_header("retry-after", "1"),
            2 => Response::hang_up(),
            _ => reply.delayed(Duration::from_secs(5)),
        }
    });
    Busy { server, faults }
}

struct Run {
    code: Option<i32>,
    wall: Duration,
    requests: usize,
}

fn eval(dir: &Path, manifest: &Path, url: &str, out: &str, extra: &[&str]) -> Run {
    let started = Instant::now();
    let status = Command::new(env!("CARGO_BIN_EXE_physquant"))
        .args(["-q", "eval"])
        .arg(manifest)
        .args(["--backend", "openai", "--base-url", url, "--model", "m"])
        .args(["--frames", "3", "--tools", "auto", "--concurrency", "4"])
        .args(["--timeout-s", "4", "--worst", "0", "--out", out])
        .args(extra)
        .current_dir(dir)
        .env_remove("OPENAI_API_KEY")
        .stdout(std::process::Stdio::null())
        .status()
        .expect("run physquant eval");
    Run {
        code: status.code(),
        wall: started.elapsed(),
        requests: 0,
    }
}

fn lines(dir: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("results.jsonl"))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

fn main() {
    let dir = std::env::temp_dir().join(format!("physquant-bench-flaky-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let base = physquant::synth::SynthSpec {
        color: (320, 240),
        ..physquant::synth::SynthSpec::new(physquant::synth::ShapeKind::Box)
    };
    let suite = dir.join("suite");
    physquant::synth::write_suite(&suite, 12, &base, &mut |_, _, _| {}).unwrap();
    let manifest: PathBuf = suite.join("manifest.jsonl");
    let samples = std::fs::read_to_string(&manifest).unwrap().lines().count();
    let rates = [0.10, 0.08, 0.05, 0.05];
    let mut missed = Vec::new();

    let calm = busy(1, [0.0; 4]);
    let mut reference = eval(
        &dir,
        &manifest,
        &format!("{}/v1", calm.server.url()),
        "calm",
        &[],
    );
    reference.requests = calm.server.requests().len();

    let flaky = busy(7, rates);
    let mut retried = eval(
        &dir,
        &manifest,
        &format!("{}/v1", flaky.server.url()),
        "retried",
        &[],
    );
    retried.requests = flaky.server.requests().len();
    let faults: Vec<usize> = flaky
        .faults
        .iter()
        .map(|f| f.load(Ordering::Relaxed))
        .collect();
    let retried_lost = lines(&dir.join("retried"))
        .iter()
        .filter(|l| l["lost"] == true)
        .count();

    let lossy = busy(7, rates);
    let url = format!("{}/v1", lossy.server.url());
    let mut first = eval(&dir, &manifest, &url, "lossy", &["--max-retries", "0"]);
    first.requests = lossy.server.requests().len();
    let lost = lines(&dir.join("lossy"))
        .iter()
        .filter(|l| l["lost"] == true)
        .count();
    let lossy_faults: Vec<usize> = lossy
        .faults
        .iter()
        .map(|f| f.load(Ordering::Relaxed))
        .collect();
    let mut resumed = eval(&dir, &manifest, &url, "lossy", &["--resume"]);
    resumed.requests = lossy.server.requests().len() - first.requests;
    let still = physquant::eval::report::canonical(
        physquant::eval::run::read_results(&dir.join("lossy/results.jsonl"), false).unwrap(),
    )
    .iter()
    .filter(|l| l.lost)
    .count();

    let show = |name: &str, r: &Run| {
        println!(
            "{name:<28} {:>4} requests  {:>6.1} s  exit {}",
            r.requests,
            r.wall.as_secs_f64(),
            r.code.map_or("signal".into(), |c| c.to_string())
        )
    };
    println!("{samples} samples, faults per request: 500 10%, 429 8%, dropped 5%, slow 5%");
    show("without faults", &reference);
    show("faults, default retries", &retried);
    println!(
        "  faults met: {}; samples answered {}, lost {retried_lost}",
        KINDS
            .iter()
            .zip(&faults)
            .map(|(k, n)| format!("{k} {n}"))
            .collect::<Vec<_>>()
            .join(", "),
        samples - retried_lost
    );
    show("faults, --max-retries 0", &first);
    println!(
        "  faults met: {}; samples lost {lost}",
        KINDS
            .iter()
            .zip(&lossy_faults)
            .map(|(k, n)| format!("{k} {n}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    show("  then --resume", &resumed);
    println!("  lost after the resume: {still}");
    println!(
        "wall time with faults and retries: {:.2}x the run without faults",
        retried.wall.as_secs_f64() / reference.wall.as_secs_f64()
    );

    if reference.code != Some(0) {
        missed.push("the run without faults did not exit 0".to_owned());
    }
    if retried_lost > 0 || retried.code != Some(0) {
        missed.push(format!(
            "{retried_lost} sample(s) lost with the default retries"
        ));
    }
    if lost == 0 || first.code != Some(3) {
        missed.push(format!(
            "--max-retries 0 lost {lost} sample(s) and exited {:?} (want some, and 3)",
            first.code
        ));
    }
    let same = std::fs::read(dir.join("calm/summary.json")).ok()
        == std::fs::read(dir.join("lossy/summary.json")).ok();
    let sampled = resumed.requests <= 3 * lost;
    println!(
        "resumed summary equals the one without faults: {same}; requests of the resume: {} for \
         {lost} lost samples",
        resumed.requests
    );
    if !same || still > 0 {
        missed.push("the resumed summary differs from the one without faults".to_owned());
    }
    if !sampled {
        missed.push("the resume asked for more than the lost samples".to_owned());
    }
    std::fs::remove_dir_all(&dir).ok();
    if !missed.is_empty() {
        for m in &missed {
            eprintln!("goal missed: {m}");
        }
        std::process::exit(1);
    }
}
