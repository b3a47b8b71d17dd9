//! Model-call overhead and prompt-image encoding, on a 12-frame 1920x1440 capture (made by
//! `synth`, cached), against a loopback OpenAI-compatible server that answers at once.
//!
//! `cargo bench --bench vlm`. Goals: client overhead under 5 ms per call excluding the
//! network; a prompt image encoded in under 50 ms at 1024 px.

mod common;
#[path = "../tests/common/server.rs"]
#[allow(dead_code)]
mod server;

use std::time::{Duration, Instant};

use physquant::capture::{Capture, CaptureOptions};
use physquant::contracts::model::{Image, Part, Request, Stage};
use physquant::contracts::Backend;
use physquant::pipeline::agent::{self, answers, prompts};
use physquant::synth::{self, ShapeKind, SynthSpec};
use physquant::vlm::openai::OpenAi;
use physquant::vlm::{ApiKey, Connection, HttpSettings, ModelConfig};

fn capture() -> std::path::PathBuf {
    let path = common::data_dir().join("orbit_12_1920x1440.mcap");
    if !path.exists() {
        std::fs::create_dir_all(common::data_dir()).unwrap();
        eprintln!("rendering {} (once)...", path.display());
        let spec = SynthSpec {
            frames: 12,
            color: (1920, 1440),
            depth: (256, 192),
            ..SynthSpec::new(ShapeKind::Mug)
        };
        synth::write_capture(&spec, &path, &mut |_, _| {}).expect("synth");
    }
    path
}

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn main() {
    let cap = Capture::open(capture(), &CaptureOptions::default()).expect("capture");
    let frames: Vec<_> = cap
        .load_frames(&(0..12).collect::<Vec<_>>())
        .into_iter()
        .map(|f| f.expect("frame"))
        .collect();
    // Decoded before the clock starts: what is timed below is the resizing and encoding.
    let colors: Vec<&image::RgbImage> = frames.iter().map(|f| f.color.pixels().unwrap()).collect();
    println!(
        "capture: {} frames of {}x{}",
        frames.len(),
        colors[0].width(),
        colors[0].height()
    );

    // Prompt images: a frame resized to 1024 px and JPEG-encoded, as every Stage 2 frame is;
    // the bounding-box image drawn and encoded.
    let mut encode = Vec::new();
    let mut images = Vec::new();
    for _ in 0..3 {
        for (f, color) in frames.iter().zip(&colors) {
            let t = Instant::now();
            let im = agent::frame_image(color, 1024, format!("frame {}", f.index)).unwrap();
            encode.push(t.elapsed());
            if images.len() < frames.len() {
                images.push(im);
            }
        }
    }
    let mut bbox = Vec::new();
    for color in &colors {
        let t = Instant::now();
        let img = physquant::pipeline::prompt::bbox_image(
            color,
            [700.0, 500.0, 1250.0, 1050.0],
            "mug",
            1024,
        );
        let bytes = physquant::draw::encode_jpeg(&img, 90).unwrap();
        bbox.push(t.elapsed());
        std::hint::black_box(bytes);
    }
    let kb =
        images.iter().map(|i| i.bytes.len()).sum::<usize>() as f64 / images.len() as f64 / 1024.0;
    println!(
        "prompt image, frame 1920x1440 -> 1024 px JPEG: median {:.1} ms, max {:.1} ms ({kb:.0} KiB each)",
        ms(median(encode.clone())),
        ms(*encode.iter().max().unwrap())
    );
    println!(
        "prompt image, bounding-box image at 1024 px: median {:.1} ms",
        ms(median(bbox))
    );

    // A Stage 2 request: 12 frames and two tool images.
    let mut parts = vec![Part::Text(prompts::MASS.into())];
    parts.extend(images.iter().cloned().map(Part::Image));
    parts.push(Part::Text(prompts::TOOL_CAVEAT.into()));
    parts.extend(images.iter().take(2).cloned().map(|i| {
        Part::Image(Image {
            label: "tool".into(),
            ..i
        })
    }));
    let req = Request::new(Stage::Mass, parts);
    let reply_json = server::chat_completion(
        "Qwen/Qwen3-VL-8B-Instruct",
        "The mug is ceramic, about 8 cm across.\n\nAnswer: 0.35 kg",
        Some(("reasoning", "A typical ceramic mug.")),
    );
    let reply = reply_json.clone();
    let srv = server::Server::start(move |_, _| server::Response::json(reply.clone()));
    let key = ApiKey::new("sk-bench-0123456789".into());
    let config = ModelConfig {
        backend: Backend::Openai,
        model: Some("Qwen/Qwen3-VL-8B-Instruct".into()),
        base_url: Some(format!("{}/v1", srv.url())),
        api_key_env: None,
        image_model: None,
        grounding_dino_url: None,
        http: HttpSettings::default(),
        concurrency: 4,
        temperature: None,
        num_ctx: None,
        recorded_from: None,
    };
    let connection = Connection::with_key(&config, key.clone()).expect("a connection");
    let openai = OpenAi {
        base_url: format!("{}/v1", srv.url()),
        model: "Qwen/Qwen3-VL-8B-Instruct".into(),
        key: key.clone(),
        http: physquant::vlm::http_client().unwrap(),
        settings: HttpSettings::default(),
        temperature: None,
        context: Default::default(),
        declared_context: None,
    };

    // The client's own work per call, no I/O: the body with its base64 images and its bytes,
    // the request digest (twice: the jitter seed and the record), reading the reply, the
    // record of the exchange (image digests, redaction) and parsing the answer.
    let mut cpu = Vec::new();
    let mut body_mb = 0.0;
    for _ in 0..20 {
        let t = Instant::now();
        let started = Instant::now();
        let body = openai.body(&req);
        let bytes = serde_json::to_vec(&body).unwrap();
        let digest = req.digest();
        let seed = physquant::vlm::seed_of(&req.digest());
        let parsed = physquant::vlm::openai::parse_reply(&reply_json).unwrap();
        let answer = answers::parse_mass(&parsed.text);
        let record = physquant::vlm::record(
            &req,
            digest,
            "openai",
            Some("Qwen/Qwen3-VL-8B-Instruct".into()),
            &Ok((parsed, 1)),
            Some(&key),
            started,
        );
        cpu.push(t.elapsed());
        body_mb = bytes.len() as f64 / 1e6;
        std::hint::black_box((seed, answer, record));
    }
    println!(
        "client overhead per Stage 2 call (14 images, {body_mb:.2} MB body), excluding the network: median {:.2} ms",
        ms(median(cpu))
    );

    // The whole exchange over loopback, for reference (includes the loopback transfer and the
    // test server reading the body).
    let mut wall = Vec::new();
    for _ in 0..20 {
        let t = Instant::now();
        let (reply, _) = connection.exchange(&req);
        wall.push(t.elapsed());
        assert!(reply.is_ok());
    }
    println!(
        "whole Stage 2 exchange over loopback: median {:.2} ms",
        ms(median(wall))
    );
    let small = Request::new(
        Stage::Ping,
        vec![Part::Text("Reply with the single word: pong".into())],
    );
    let mut tiny = Vec::new();
    for _ in 0..50 {
        let t = Instant::now();
        let _ = connection.exchange(&small);
        tiny.push(t.elapsed());
    }
    println!(
        "whole text-only exchange over loopback: median {:.2} ms",
        ms(median(tiny))
    );
    println!("peak RSS {:.0} MB", common::peak_rss_mb());
}
