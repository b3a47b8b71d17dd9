//! Writes the seed corpora of the fuzz targets (fuzz/corpus/<target>/) from the real
//! fixtures beside the project (../shared/fixtures by default, or the folder given):
//! every ROS 2 and Foxglove message of the fixtures' captures and of recordings/, the
//! MCAP files themselves, Record3D archives, and typical model replies and settings files.
//!
//! cargo run --release --example fuzz_seeds [FIXTURES]

#[path = "../tests/common/r3d.rs"]
mod r3d;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use physquant::capture::decode::MessageKind;
use physquant::mcapio::McapSource;

/// Seeds larger than this are cut (libFuzzer reads only `-max_len` bytes of each anyway).
const MAX_SEED: usize = 256 * 1024;

fn mcaps(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            mcaps(&p, out);
        } else if p.extension().is_some_and(|e| e == "mcap") {
            out.push(p);
        }
    }
}

struct Corpus {
    root: PathBuf,
    counts: BTreeMap<&'static str, usize>,
}

impl Corpus {
    fn put(&mut self, target: &'static str, bytes: &[u8]) {
        let dir = self.root.join(target);
        std::fs::create_dir_all(&dir).expect("create the corpus folder");
        let n = self.counts.entry(target).or_default();
        let cut = &bytes[..bytes.len().min(MAX_SEED)];
        std::fs::write(dir.join(format!("seed-{n:05}")), cut).expect("write a seed");
        *n += 1;
    }
}

/// The fuzz targets' first byte: which message type the rest is.
fn pick(kind: MessageKind) -> Option<(&'static str, u8)> {
    Some(match kind {
        MessageKind::RosImage => ("cdr", 0),
        MessageKind::RosCompressedImage => ("cdr", 1),
        MessageKind::RosCameraInfo => ("cdr", 2),
        MessageKind::RosTfMessage => ("cdr", 3),
        MessageKind::RosPoseStamped => ("cdr", 4),
        MessageKind::RosJointState => ("cdr", 5),
        MessageKind::FoxgloveRawImage { json } => ("foxglove", json as u8),
        MessageKind::FoxgloveCompressedImage { json } => ("foxglove", 2 | json as u8),
        MessageKind::FoxgloveCameraCalibration { json } => ("foxglove", 4 | json as u8),
        MessageKind::FoxgloveFrameTransform { json } => ("foxglove", 6 | json as u8),
        MessageKind::FoxgloveFrameTransforms { json } => ("foxglove", 8 | json as u8),
        MessageKind::FoxglovePoseInFrame { json } => ("foxglove", 10 | json as u8),
        _ => return None,
    })
}

/// Up to `per_channel` messages of each channel physquant decodes.
fn messages(path: &Path, corpus: &mut Corpus, per_channel: usize) {
    let Ok(src) = McapSource::open(path) else {
        return;
    };
    let mut taken: BTreeMap<u16, usize> = BTreeMap::new();
    for loc in src.messages() {
        let Some(ch) = src.channel(loc.channel_id) else {
            continue;
        };
        let schema = src
            .schema(ch.schema_id)
            .map(|s| s.name.clone())
            .unwrap_or_default();
        let Some((target, byte)) = pick(MessageKind::classify(&schema, &ch.message_encoding))
        else {
            continue;
        };
        let n = taken.entry(loc.channel_id).or_default();
        if *n >= per_channel {
            continue;
        }
        if let Ok(m) = src.read(loc) {
            let mut seed = vec![byte];
            seed.extend_from_slice(&m.data);
            corpus.put(target, &seed);
            *n += 1;
        }
    }
}

fn r3d_archives(corpus: &mut Corpus) {
    let dir = std::env::temp_dir().join(format!("physquant-seeds-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch folder");
    for (i, (w, h, dw, dh)) in [(32u32, 24u32, 16u32, 12u32), (64, 48, 8, 6)]
        .into_iter()
        .enumerate()
    {
        let n = (dw * dh) as usize;
        let img = image::RgbImage::from_fn(w, h, |x, y| {
            image::Rgb([(x * 7 % 256) as u8, (y * 9 % 256) as u8, 90])
        });
        let jpeg = physquant::synth::jpeg(&img, 80).expect("jpeg");
        let frames = (0..2)
            .map(|f| r3d::R3dFrame {
                jpeg: jpeg.clone(),
                depth: (0..n).map(|j| 0.5 + 0.001 * j as f32).collect(),
                conf: Some(vec![2; n]),
                pose: Some([0.0, 0.0, 0.0, 1.0, 0.1 * f as f64, 0.0, 0.0]),
                coeffs: (i == 0).then_some([40.0, 40.0, w as f64 / 2.0, h as f64 / 2.0]),
                timestamp: f as f64 / 30.0,
                depth_blob: None,
            })
            .collect();
        let spec = r3d::R3dSpec {
            w,
            h,
            dw,
            dh,
            k: [
                40.0,
                0.0,
                0.0,
                0.0,
                40.0,
                0.0,
                w as f64 / 2.0,
                h as f64 / 2.0,
                1.0,
            ],
            fps: 30.0,
            frames,
            extra: Vec::new(),
            metadata: None,
        };
        let p = dir.join(format!("{i}.r3d"));
        r3d::write_r3d(&p, &spec);
        corpus.put("r3d", &std::fs::read(&p).expect("read the archive back"));
    }
    std::fs::remove_dir_all(&dir).ok();
}

const REPLIES: &[&str] = &[
    "Answer: 0.35 kg",
    "The mug is ceramic, about 9 cm tall.\n\nAnswer: 350 g",
    "<think>volume 3.4e-4 m^3 times 1.2 g/cm^3</think>\nAnswer: 0.3-0.4 kg",
    "\\boxed{0.52\\,\\text{kg}}",
    "Estimated mass: ~1.2 lb",
    "{\"mass_kg\": 0.25, \"reasoning\": \"a full can\"}",
    "```json\n{\"tools\": [\"object_detection\", \"scale_estimation\"], \"reasoning\": \"size matters\"}\n```",
    "{\"tools\": [], \"reasoning\": \"the frames suffice\", \"notes\": [\"glass\"]}",
    "I cannot tell.",
];

const BOXES: &[&str] = &[
    "[{\"bbox_2d\": [120, 80, 460, 400], \"label\": \"mug\"}]",
    "```json\n[{\"bbox_2d\": [12.5, 30, 300.5, 200]}]\n```",
    "[{\"box_2d\": [100, 200, 700, 800], \"label\": \"bottle\"}]",
    "{\"bbox_2d\": [0, 0, 1000, 1000]}",
    "{\"predictions\": [{\"x\": 320, \"y\": 240, \"width\": 100, \"height\": 80, \"confidence\": 0.8, \"class\": \"mug\"}]}",
    "{\"predictions\": []}",
];

const CONFIGS: &[&str] = &[
    "[profiles.qwen-local]\nbackend = \"openai\"\nbase_url = \"http://127.0.0.1:8000/v1\"\nmodel = \"Qwen/Qwen3-VL-8B-Instruct\"\n",
    "[profiles.gemini]\nbackend = \"gemini\"\nmodel = \"gemini-2.5-pro\"\nimage_model = \"gemini-2.5-flash-image\"\ntimeout_s = 90\n",
    "[profiles.o]\nbackend = \"ollama\"\nmodel = \"qwen2.5vl:7b\"\nnum_ctx = 32768\ntemperature = 0.7\nconcurrency = 2\nmax_retries = 3\n",
    "[profiles.dino]\nbackend = \"openai\"\nmodel = \"m\"\ndetector = \"grounding-dino\"\ndetector_url = \"http://127.0.0.1:9001\"\nbox_format = \"qwen2.5\"\nprompts = \"physquant\"\nmax_image_side = 768\n",
];

fn main() {
    let fixtures = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("../shared/fixtures"));
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut corpus = Corpus {
        root: here.join("fuzz/corpus"),
        counts: BTreeMap::new(),
    };
    let mut files = Vec::new();
    mcaps(&fixtures, &mut files);
    mcaps(&here.join("recordings"), &mut files);
    if files.is_empty() {
        eprintln!("no MCAP files under {}", fixtures.display());
        std::process::exit(1);
    }
    for f in &files {
        messages(f, &mut corpus, 3);
        let bytes = std::fs::read(f).expect("read a fixture");
        corpus.put("mcap_capture", &bytes);
    }
    r3d_archives(&mut corpus);
    for r in REPLIES {
        corpus.put("answers", r.as_bytes());
    }
    for b in BOXES {
        corpus.put("grounding", b.as_bytes());
    }
    for c in CONFIGS {
        corpus.put("config", c.as_bytes());
    }
    for (target, n) in &corpus.counts {
        println!("{target}: {n} seeds");
    }
}
