//! Throughput and memory of `physquant eval`: `cargo bench --bench eval`.
//!
//! A loopback OpenAI-compatible server answers every request after 1 s. 40 captures, two
//! model calls each (Stage 1 chooses the scale tool, Stage 2 answers), 8 samples in flight:
//! the ideal wall time is 80 calls / 8 = 10 s; the goal is a ratio under 1.15. Then peak
//! memory (VmHWM) after 40 and after 160 captures: the goal is within 10% of each other.
//! Exits 1 when a goal is missed.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use physquant::contracts::{Backend, DetectorKind, PromptSet};
use physquant::eval::run::{execute, ConfigRun, Plan};
use physquant::eval::{ConfigSpec, Sample};
use physquant::pipeline::agent::AgentSettings;
use physquant::vlm::{ApiKey, Connection, HttpSettings, ModelConfig};

/// A server that answers each request after `delay`, one thread per connection.
fn serve(delay: Duration) -> String {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}/v1", listener.local_addr().unwrap());
    std::thread::spawn(move || {
        for stream in listener.incoming().flatten() {
            std::thread::spawn(move || {
                let mut r = BufReader::new(stream);
                loop {
                    let mut len = 0usize;
                    let mut line = String::new();
                    loop {
                        line.clear();
                        if r.read_line(&mut line).unwrap_or(0) == 0 {
                            return;
                        }
                        let l = line.trim_end().to_ascii_lowercase();
                        if l.is_empty() {
                            break;
                        }
                        if let Some(v) = l.strip_prefix("content-length:") {
                            len = v.trim().parse().unwrap_or(0);
                        }
                    }
                    let mut body = vec![0; len];
                    if r.read_exact(&mut body).is_err() {
                        return;
                    }
                    std::thread::sleep(delay);
                    let text = String::from_utf8_lossy(&body);
                    let content = if text.contains("tool_selection") {
                        r#"{\"tools\": [\"scale_estimation\"], \"reason\": \"size matters\"}"#
                    } else {
                        "A small box.\n\nAnswer: 0.2 kg"
                    };
                    let reply = format!(
                        r#"{{"id":"x","object":"chat.completion","model":"m","choices":[{{"index":0,"message":{{"role":"assistant","content":"{content}","refusal":null}},"finish_reason":"stop"}}],"usage":{{"prompt_tokens":10,"completion_tokens":5,"total_tokens":15}}}}"#
                    );
                    let resp = format!(
                        "HTTP/1.1 200 OK\r\ncontent-type: application/json\r\ncontent-length: {}\r\n\r\n{reply}",
                        reply.len()
                    );
                    if r.get_mut().write_all(resp.as_bytes()).is_err() {
                        return;
                    }
                }
            });
        }
    });
    url
}

fn peak_rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map(|kb| kb / 1024.0)
        .unwrap_or(f64::NAN)
}

fn samples(dir: &Path, capture: &Path, n: usize) -> Vec<Sample> {
    (0..n)
        .map(|i| {
            let p = dir.join(format!("c{i:03}.mcap"));
            if !p.exists() {
                std::fs::hard_link(capture, &p)
                    .or_else(|_| std::fs::copy(capture, &p).map(drop))
                    .unwrap();
            }
            Sample {
                capture: format!("c{i:03}.mcap"),
                path: p,
                object: Some("small box".into()),
                mass_kg: 0.2,
                roi: None,
                point: None,
                category: None,
                size_m: None,
            }
        })
        .collect()
}

fn plan(url: &str, samples: Vec<Sample>, out: PathBuf) -> Plan {
    let cfg = ModelConfig {
        backend: Backend::Openai,
        model: Some("m".into()),
        base_url: Some(url.into()),
        api_key_env: None,
        image_model: None,
        grounding_dino_url: None,
        http: HttpSettings::default(),
        concurrency: 8,
        temperature: None,
        num_ctx: Some(32768),
        recorded_from: None,
    };
    let conn = Connection::with_key(&cfg, ApiKey::new(String::new())).unwrap();
    let agent = AgentSettings {
        detector: DetectorKind::Embedded,
        box_format: None,
        max_image_side: 512,
        prompts: PromptSet::Paper,
    };
    Plan {
        samples,
        configs: vec![ConfigRun {
            spec: ConfigSpec {
                source: "openai".into(),
                backend: Backend::Openai,
                model: Some("m".into()),
                tools: "auto".into(),
                frames: Some(3),
                prompts: Some(PromptSet::Paper),
            },
            model: Some((Box::new(conn), agent)),
        }],
        out,
        resume: false,
        keep_lost: false,
        shard: None,
        concurrency: 8,
    }
}

/// One measurement in this process: `n` captures; prints the wall time and the peak.
fn measure(n: usize) {
    let dir = std::env::temp_dir().join(format!("physquant-bench-eval-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let capture = dir.join("box.mcap");
    let spec = physquant::synth::SynthSpec {
        frames: 6,
        color: (320, 240),
        ..physquant::synth::SynthSpec::new(physquant::synth::ShapeKind::Box)
    };
    physquant::synth::write_capture(&spec, &capture, &mut |_, _| {}).unwrap();
    let url = serve(Duration::from_secs(1));
    let started = Instant::now();
    let stats = execute(
        &plan(&url, samples(&dir, &capture, n), dir.join("out")),
        &|_, _, _| {},
    )
    .unwrap();
    let wall = started.elapsed().as_secs_f64();
    assert_eq!(stats.ran, n);
    println!("{wall} {}", peak_rss_mb());
    std::fs::remove_dir_all(&dir).ok();
}

/// Runs one measurement in a fresh process, so each peak is its own.
fn child(n: usize) -> (f64, f64) {
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .env("PHYSQUANT_BENCH_EVAL_N", n.to_string())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let v: Vec<f64> = text
        .split_whitespace()
        .filter_map(|x| x.parse().ok())
        .collect();
    assert!(
        v.len() == 2,
        "the measurement of {n} failed: {text} {}",
        String::from_utf8_lossy(&out.stderr)
    );
    (v[0], v[1])
}

fn main() {
    if let Some(n) = std::env::var("PHYSQUANT_BENCH_EVAL_N")
        .ok()
        .and_then(|n| n.parse().ok())
    {
        measure(n);
        return;
    }
    let (wall, mem40) = child(40);
    let ideal = 80.0 / 8.0;
    let ratio = wall / ideal;
    println!("40 captures, 2 calls each at 1 s, concurrency 8: {wall:.2} s (ideal {ideal:.0} s), ratio {ratio:.3}; peak {mem40:.1} MB");
    let (wall160, mem160) = child(160);
    let growth = mem160 / mem40 - 1.0;
    println!("160 captures: {wall160:.2} s (ideal 40 s, ratio {:.3}); peak {mem160:.1} MB ({:+.1}% over 40)", wall160 / 40.0, 100.0 * growth);
    let ok_ratio = ratio < 1.15;
    let ok_mem = growth.abs() <= 0.10;
    println!(
        "goals: wall/ideal < 1.15: {}; peak memory of 160 within 10% of 40: {}",
        if ok_ratio { "met" } else { "MISSED" },
        if ok_mem { "met" } else { "MISSED" }
    );
    if !(ok_ratio && ok_mem) {
        std::process::exit(1);
    }
}
