//! Command-line interface: clap types, validated once into settings, dispatched to the library.
//! Results go to stdout, diagnostics to stderr.

use std::io::Write as _;
use std::path::PathBuf;

use anyhow::Context as _;
use clap::{Args, Parser, Subcommand};

use crate::capture::roles::TopicOverrides;
use crate::warnings::Warning;

#[derive(Debug, Parser)]
#[command(
    name = "physquant",
    version,
    about = "Replay RGB-D captures stored as MCAP through the PhysQuantAgent mass-estimation \
             pipeline and inspect every stage in Rerun"
)]
pub struct Cli {
    /// More diagnostics on stderr (-v info, -vv debug). RUST_LOG overrides.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,
    /// Only errors on stderr.
    #[arg(short, long, global = true)]
    pub quiet: bool,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Topics, schemas, counts, time span, detected roles and capture metadata of an MCAP file.
    Inspect(InspectArgs),
    /// Deterministic rendered captures with ground truth: one object, or a benchmark suite.
    Synth(SynthArgs),
    /// Replay a capture through the pipeline: viewer recording, run file, summary.
    Replay(Box<ReplayArgs>),
    /// Write the viewer layouts (.rbl) into a folder.
    Layout(LayoutArgs),
    /// Bring captures from other formats into a capture MCAP.
    #[command(subcommand)]
    Import(ImportCommand),
    /// Model backends: check that one answers.
    #[command(subcommand)]
    Vlm(VlmCommand),
}

#[derive(Debug, Subcommand)]
pub enum VlmCommand {
    /// Send one tiny request to the backend of a profile (or of the flags) and print the reply.
    Ping(PingArgs),
}

#[derive(Debug, Args)]
pub struct PingArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Print the exchange as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Which model answers, and how it is called. Flags win over the `--profile` of
/// `physquant.toml`; API keys come only from the environment.
#[derive(Debug, Args, Clone, Default)]
pub struct ModelArgs {
    /// Where the mass comes from: `geometry` (embedded, no network), `openai` (any
    /// OpenAI-compatible server), `gemini`, `ollama`, or `recorded` (the answers of an earlier
    /// run file). Default: the profile's, else geometry (recorded when replaying a run file
    /// of a model backend).
    #[arg(long, value_enum)]
    pub backend: Option<Backend>,
    /// The model, e.g. Qwen/Qwen3-VL-8B-Instruct or gemini-2.5-pro.
    #[arg(long)]
    pub model: Option<String>,
    /// The server, e.g. http://127.0.0.1:8000/v1 for vLLM (default: the backend's public API;
    /// http://127.0.0.1:11434 for ollama).
    #[arg(long, value_name = "URL")]
    pub base_url: Option<String>,
    /// A named profile of physquant.toml.
    #[arg(long)]
    pub profile: Option<String>,
    /// The config file (default: ./physquant.toml, then $XDG_CONFIG_HOME/physquant/physquant.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// The environment variable holding the API key (default OPENAI_API_KEY or GEMINI_API_KEY).
    #[arg(long, value_name = "VAR")]
    pub api_key_env: Option<String>,
    /// The image-editing model for cross-section sheets (gemini backend), e.g.
    /// gemini-2.5-flash-image.
    #[arg(long)]
    pub image_model: Option<String>,
    /// Who proposes the target's box: auto (the model, when it chooses object detection),
    /// embedded (depth only), vlm, grounding-dino.
    #[arg(long)]
    pub detector: Option<String>,
    /// The Roboflow Inference server for --detector grounding-dino.
    #[arg(long, value_name = "URL")]
    pub detector_url: Option<String>,
    /// The model's box convention: qwen3 (0–1000), qwen2.5 (pixels), gemini ([y,x,y,x] on
    /// 0–1000). Default: guessed from the model name.
    #[arg(long)]
    pub box_format: Option<String>,
    /// Timeout of one HTTP request.
    #[arg(long, value_name = "SECONDS")]
    pub timeout_s: Option<f64>,
    /// Retries of one call on 429, 5xx and connection errors.
    #[arg(long)]
    pub max_retries: Option<u32>,
    /// Concurrent model calls (grounding per frame).
    #[arg(long)]
    pub concurrency: Option<usize>,
    /// The run file whose answers `--backend recorded` replays (default: the replayed file).
    #[arg(long, value_name = "RUN.mcap")]
    pub recorded: Option<PathBuf>,
}

impl ModelArgs {
    /// The flags as a profile, over the named profile of the config file.
    pub fn profile(&self) -> anyhow::Result<crate::vlm::config::Profile> {
        use crate::vlm::config::{load_config, Profile};
        let flags = Profile {
            backend: self.backend.map(|b| b.name().to_owned()),
            model: self.model.clone(),
            base_url: self.base_url.clone(),
            api_key_env: self.api_key_env.clone(),
            image_model: self.image_model.clone(),
            detector: self.detector.clone(),
            detector_url: self.detector_url.clone(),
            box_format: self.box_format.clone(),
            timeout_s: self.timeout_s,
            max_retries: self.max_retries,
            max_image_side: None,
            concurrency: self.concurrency,
        };
        let Some(name) = &self.profile else {
            return Ok(flags);
        };
        let config = load_config(self.config.as_deref())?;
        let named = config.profiles.get(name).cloned().ok_or_else(|| {
            let known: Vec<&str> = config.profiles.keys().map(String::as_str).collect();
            usage(format!(
                "no profile {name:?} in the config file (profiles: {})",
                if known.is_empty() {
                    "none".to_owned()
                } else {
                    known.join(", ")
                }
            ))
        })?;
        Ok(flags.over(named))
    }
}

#[derive(Debug, Subcommand)]
pub enum ImportCommand {
    /// A Record3D export (.r3d).
    R3d(ImportR3dArgs),
    /// A folder of color/depth image pairs (or one pair with --color/--depth).
    Frames(ImportFramesArgs),
}

#[derive(Debug, Args)]
pub struct ImportR3dArgs {
    pub file: PathBuf,
    pub out: PathBuf,
    #[arg(long)]
    pub object: Option<String>,
    /// Ground-truth mass, stored in the capture's metadata.
    #[arg(long)]
    pub mass_kg: Option<f64>,
    /// Depth pixels with a lower Record3D confidence (0, 1, 2) are marked invalid.
    #[arg(long, default_value_t = 1)]
    pub min_confidence: u8,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct ImportFramesArgs {
    /// DIR OUT.mcap, or just OUT.mcap with --color and --depth.
    #[arg(num_args = 1..=2, required = true)]
    pub paths: Vec<PathBuf>,
    /// One color image (with --depth).
    #[arg(long, value_name = "FILE")]
    pub color: Option<PathBuf>,
    /// One 16-bit depth PNG (with --color).
    #[arg(long, value_name = "FILE")]
    pub depth: Option<PathBuf>,
    #[arg(long)]
    pub fx: Option<f64>,
    #[arg(long)]
    pub fy: Option<f64>,
    #[arg(long)]
    pub cx: Option<f64>,
    #[arg(long)]
    pub cy: Option<f64>,
    /// Depth units per metre: 1000 for millimetres (default), 5000 for TUM.
    #[arg(long)]
    pub depth_scale: Option<f64>,
    /// Frame rate for folders without timestamps.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    #[arg(long)]
    pub object: Option<String>,
    #[arg(long)]
    pub mass_kg: Option<f64>,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The capture (or a run file of an earlier replay).
    pub file: PathBuf,
    /// Object label for the density prior and the prompts (default: the capture's metadata).
    #[arg(long)]
    pub object: Option<String>,
    /// Target box in color pixels.
    #[arg(long, value_name = "X0,Y0,X1,Y1")]
    pub roi: Option<String>,
    /// Target point in color pixels.
    #[arg(long, value_name = "U,V")]
    pub point: Option<String>,
    /// Use N evenly spaced frames (default: one per second of capture, at most 15).
    #[arg(long, value_name = "N")]
    pub frames: Option<usize>,
    /// Prompt tools: auto, none, or a comma list of object_detection, scale_estimation,
    /// cross_section.
    /// Default: auto (or the run file's setting).
    #[arg(long)]
    pub tools: Option<String>,
    #[command(flatten)]
    pub model: ModelArgs,
    /// Write the viewer recording here (default: <capture stem>.rrd in the working directory).
    #[arg(long, value_name = "RUN.rrd", conflicts_with_all = ["spawn", "connect"])]
    pub save: Option<PathBuf>,
    /// Spawn a Rerun viewer (`rerun` on PATH) and stream to it.
    #[arg(long, conflicts_with = "connect")]
    pub spawn: bool,
    /// Stream to a running Rerun viewer, e.g. rerun+http://127.0.0.1:9876/proxy.
    #[arg(long, value_name = "URL")]
    pub connect: Option<String>,
    /// Write every stage's output to this run MCAP.
    #[arg(long, value_name = "RUN.mcap")]
    pub results: Option<PathBuf>,
    /// Print the summary as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Longest side of the images a model is shown (frames and tool images), in pixels
    /// (default 1024, or the profile's max_image_side).
    #[arg(long, value_name = "PX")]
    pub prompt_max_side: Option<u32>,
    /// Largest color–depth time difference for a frame pair, in milliseconds.
    #[arg(long, default_value_t = 100.0)]
    pub pair_tolerance_ms: f64,
    #[command(flatten)]
    pub topics: TopicArgs,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Backend {
    /// The embedded estimator: fused volume × density prior.
    Geometry,
    /// Any OpenAI-compatible chat completions server.
    Openai,
    /// Google's generateContent API.
    Gemini,
    /// Ollama's native /api/chat.
    Ollama,
    /// The answers recorded in an earlier run file.
    Recorded,
}

impl Backend {
    pub fn name(self) -> &'static str {
        match self {
            Backend::Geometry => "geometry",
            Backend::Openai => "openai",
            Backend::Gemini => "gemini",
            Backend::Ollama => "ollama",
            Backend::Recorded => "recorded",
        }
    }
}

#[derive(Debug, Args)]
pub struct LayoutArgs {
    /// Folder to write the .rbl files into.
    pub out_dir: PathBuf,
}

#[derive(Debug, Args)]
pub struct SynthArgs {
    /// Output MCAP file.
    #[arg(required_unless_present = "suite", conflicts_with = "suite")]
    pub out: Option<PathBuf>,
    /// Write the benchmark suite (15 objects and manifest.jsonl) into DIR.
    #[arg(long, value_name = "DIR")]
    pub suite: Option<PathBuf>,
    /// box, cylinder, sphere, mug, bottle or glass.
    #[arg(long, default_value = "box")]
    pub shape: String,
    /// W,D,H for a box; D,H for cylinder, mug, bottle and glass; D for a sphere (metres).
    #[arg(long, value_name = "SIZES")]
    pub size_m: Option<String>,
    /// Material, which sets density, wall thickness and look: pine, oak, beech, foam,
    /// celluloid, pp, pet, hdpe, abs, ceramic, glass, steel, aluminium, rubber, fruit,
    /// canned_food, packaged_food, cardboard.
    #[arg(long)]
    pub material: Option<String>,
    /// Label written as the capture's `object`.
    #[arg(long)]
    pub object: Option<String>,
    /// Number of frames (30 per second of orbit).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Color resolution.
    #[arg(long, value_name = "WxH", default_value = "640x480")]
    pub color: String,
    /// Depth resolution.
    #[arg(long, value_name = "WxH", default_value = "256x192")]
    pub depth: String,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Orbit distance from the object (default 0.3–0.5 m from its size).
    #[arg(long)]
    pub distance_m: Option<f64>,
    /// Frame rate: 30 like a phone video, 1 for a keyframe capture.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// JPEG quality of the color frames.
    #[arg(long, default_value_t = 90)]
    pub jpeg_quality: u8,
    /// Print the ground truth as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args, Clone, Default)]
pub struct TopicArgs {
    /// Color image topic (default: found from schemas and encodings).
    #[arg(long, value_name = "TOPIC")]
    pub color_topic: Option<String>,
    /// Depth image topic.
    #[arg(long, value_name = "TOPIC")]
    pub depth_topic: Option<String>,
    /// Camera model topic of the color camera.
    #[arg(long, value_name = "TOPIC")]
    pub info_topic: Option<String>,
    /// Camera model topic of the depth camera (default: matched by frame id or topic prefix).
    #[arg(long, value_name = "TOPIC")]
    pub depth_info_topic: Option<String>,
}

impl TopicArgs {
    pub fn overrides(&self) -> TopicOverrides {
        TopicOverrides {
            color: self.color_topic.clone(),
            depth: self.depth_topic.clone(),
            color_info: self.info_topic.clone(),
            depth_info: self.depth_info_topic.clone(),
        }
    }
}

#[derive(Debug, Args)]
pub struct InspectArgs {
    /// The MCAP file.
    pub file: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Also decode every image, camera model, transform and joint-state message and report
    /// each one that fails.
    #[arg(long)]
    pub check: bool,
    #[command(flatten)]
    pub topics: TopicArgs,
}

/// How a command ended when it did not fail.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    Clean,
    /// Finished, but data was skipped or degraded (exit code 3).
    Warnings(usize),
}

impl Outcome {
    pub fn from_warnings(w: &[Warning]) -> Self {
        if w.is_empty() {
            Outcome::Clean
        } else {
            Outcome::Warnings(w.len())
        }
    }
}

/// An error in the arguments (exit code 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

pub fn usage(msg: impl Into<String>) -> anyhow::Error {
    UsageError(msg.into()).into()
}

pub fn is_usage_error(err: &anyhow::Error) -> bool {
    err.downcast_ref::<UsageError>().is_some()
}

pub fn is_broken_pipe(err: &anyhow::Error) -> bool {
    err.chain().any(|e| {
        e.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

pub fn init_tracing(verbose: u8, quiet: bool) {
    let default = match (quiet, verbose) {
        (true, _) => "error",
        (false, 0) => "warn",
        (false, 1) => "info",
        _ => "debug",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
        tracing_subscriber::EnvFilter::new(format!("physquant={default},warn"))
    });
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .without_time()
        .with_target(false)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
}

/// Writes to stdout; a closed pipe ends the program quietly (see `main`).
pub fn print(text: &str) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())?;
    out.flush()?;
    Ok(())
}

pub fn print_json<T: serde::Serialize>(value: &T) -> anyhow::Result<()> {
    let mut s = serde_json::to_string_pretty(value)?;
    s.push('\n');
    print(&s)
}

/// Logs warnings the library collected (those it did not log itself).
fn report_warnings(warnings: &[Warning]) {
    for w in warnings {
        tracing::warn!("{w}");
    }
}

pub fn run(cli: Cli) -> anyhow::Result<Outcome> {
    match cli.command {
        Command::Inspect(args) => {
            let report = crate::inspect::inspect(&args.file, &args.topics.overrides(), args.check)
                .context("inspect failed")?;
            report_warnings(&report.warnings);
            if args.json {
                print_json(&report)?;
            } else {
                print(&crate::inspect::render(&report))?;
            }
            Ok(Outcome::from_warnings(&report.warnings))
        }
        Command::Synth(args) => run_synth(args),
        Command::Replay(args) => crate::replay::run(*args),
        Command::Vlm(VlmCommand::Ping(args)) => run_ping(args),
        Command::Import(ImportCommand::R3d(args)) => {
            let mut warnings = crate::warnings::Warnings::new();
            if args.mass_kg.is_some_and(|m| !(m.is_finite() && m > 0.0)) {
                return Err(usage("--mass-kg must be a positive number"));
            }
            let opts = crate::import::r3d::R3dOptions {
                object: args.object.clone(),
                mass_kg: args.mass_kg,
                min_confidence: args.min_confidence,
            };
            let report = crate::import::r3d::import(&args.file, &args.out, &opts, &mut warnings)
                .with_context(|| format!("cannot import {}", args.file.display()))?;
            if args.json {
                print_json(&report)?;
            } else {
                print(&format!(
                    "{}: {} frames ({} skipped), color {}x{}, depth {}x{}, {}, {}\n",
                    report.out,
                    report.frames,
                    report.skipped,
                    report.color.0,
                    report.color.1,
                    report.depth.0,
                    report.depth.1,
                    if report.per_frame_intrinsics {
                        "per-frame intrinsics"
                    } else {
                        "one K"
                    },
                    if report.poses {
                        "with poses"
                    } else {
                        "no poses"
                    }
                ))?;
            }
            Ok(Outcome::from_warnings(warnings.as_slice()))
        }
        Command::Import(ImportCommand::Frames(args)) => {
            let (dir, out) =
                match (args.paths.as_slice(), &args.color) {
                    ([out], Some(_)) => (None, out.clone()),
                    ([dir, out], None) => (Some(dir.clone()), out.clone()),
                    ([_], None) => return Err(usage(
                        "import frames needs DIR OUT.mcap (or --color FILE --depth FILE OUT.mcap)",
                    )),
                    _ => return Err(usage("with --color/--depth give only OUT.mcap")),
                };
            if args.fps <= 0.0 || !args.fps.is_finite() {
                return Err(usage("--fps must be positive"));
            }
            let opts = crate::import::frames::FramesOptions {
                color: args.color.clone(),
                depth: args.depth.clone(),
                fx: args.fx,
                fy: args.fy,
                cx: args.cx,
                cy: args.cy,
                depth_scale: args.depth_scale,
                fps: args.fps,
                object: args.object.clone(),
                mass_kg: args.mass_kg,
            };
            let mut warnings = crate::warnings::Warnings::new();
            let report = crate::import::frames::import(dir.as_deref(), &out, &opts, &mut warnings)
                .context("cannot import the frames")?;
            if args.json {
                print_json(&report)?;
            } else {
                let k = &report.intrinsics;
                print(&format!(
                    "{}: {} frames ({:?} layout), {}x{} fx {:.2} fy {:.2} cx {:.2} cy {:.2}, depth {} units/m{}\n",
                    report.out,
                    report.frames,
                    report.layout,
                    k.width,
                    k.height,
                    k.fx,
                    k.fy,
                    k.cx,
                    k.cy,
                    report.depth_scale,
                    if report.poses { ", with poses" } else { "" }
                ))?;
            }
            Ok(Outcome::from_warnings(warnings.as_slice()))
        }
        Command::Layout(args) => {
            for path in crate::viewer::write_layouts(&args.out_dir)? {
                print(&format!("{}\n", path.display()))?;
            }
            Ok(Outcome::Clean)
        }
    }
}

/// Parses "a,b,c,d" into exactly `N` numbers.
pub fn parse_fixed<const N: usize>(s: &str, flag: &str, what: &str) -> anyhow::Result<[f64; N]> {
    let v = parse_floats(s, flag)?;
    <[f64; N]>::try_from(v.as_slice()).map_err(|_| usage(format!("{flag} {s:?}: expected {what}")))
}

/// Parses "WxH".
pub fn parse_size(s: &str, flag: &str) -> anyhow::Result<(u32, u32)> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| usage(format!("{flag} {s:?}: expected WIDTHxHEIGHT, e.g. 640x480")))?;
    let parse = |v: &str| {
        v.trim()
            .parse::<u32>()
            .map_err(|_| usage(format!("{flag} {s:?}: expected WIDTHxHEIGHT, e.g. 640x480")))
    };
    Ok((parse(w)?, parse(h)?))
}

/// Parses comma-separated numbers.
pub fn parse_floats(s: &str, flag: &str) -> anyhow::Result<Vec<f64>> {
    s.split(',')
        .map(|v| {
            v.trim()
                .parse::<f64>()
                .map_err(|_| usage(format!("{flag} {s:?}: {v:?} is not a number")))
        })
        .collect()
}

fn run_synth(args: SynthArgs) -> anyhow::Result<Outcome> {
    use crate::synth::{self, ShapeKind, SynthSpec};
    let shape = ShapeKind::parse(&args.shape).ok_or_else(|| {
        usage(format!(
            "--shape {:?}: expected one of box, cylinder, sphere, mug, bottle, glass",
            args.shape
        ))
    })?;
    let mut spec = SynthSpec::new(shape);
    if let Some(m) = &args.material {
        if synth::materials::material(m).is_none() {
            return Err(usage(format!(
                "--material {m:?}: expected one of {}",
                synth::materials::names().join(", ")
            )));
        }
        spec.material = m.clone();
    }
    if let Some(s) = &args.size_m {
        spec.size_m = parse_floats(s, "--size-m")?;
        if spec.size_m.len() != shape.size_arity() {
            return Err(usage(format!(
                "--size-m {s:?}: a {} takes {} numbers",
                shape.name(),
                shape.size_arity()
            )));
        }
    }
    spec.object = args.object.clone();
    spec.color = parse_size(&args.color, "--color")?;
    spec.depth = parse_size(&args.depth, "--depth")?;
    spec.seed = args.seed;
    spec.distance_m = args.distance_m;
    spec.fps = args.fps;
    spec.jpeg_quality = args.jpeg_quality;
    let mut progress = crate::progress::Progress::new("rendering");
    if let Some(dir) = &args.suite {
        let frames = args.frames.unwrap_or(45);
        let manifest = synth::write_suite(dir, frames, &spec, &mut |name, k, n| {
            progress.set_label(format!("{name:>16}"));
            progress.update(k, n);
        })?;
        print(&format!("{}\n", manifest.display()))?;
        return Ok(Outcome::Clean);
    }
    let out = args
        .out
        .ok_or_else(|| usage("synth needs OUT.mcap (or --suite DIR)"))?;
    if let Some(f) = args.frames {
        spec.frames = f;
    }
    let truth = synth::write_capture(&spec, &out, &mut |k, n| progress.update(k, n))?;
    if args.json {
        print_json(&truth)?;
    } else {
        print(&format!(
            "{}: {} frames of {:?} ({} {}), mass {:.4} kg, material volume {:.3e} m³\n",
            out.display(),
            spec.frames,
            truth.object,
            truth.material,
            truth.shape,
            truth.mass_kg,
            truth.volume_m3
        ))?;
    }
    Ok(Outcome::Clean)
}

fn run_ping(args: PingArgs) -> anyhow::Result<Outcome> {
    let profile = args.model.profile()?;
    if profile.backend.as_deref().unwrap_or("geometry") == "geometry" {
        return Err(usage(
            "vlm ping needs a model backend: --backend openai|gemini|ollama, or a --profile that names one",
        ));
    }
    let settings = crate::vlm::config::resolve(&profile, args.model.recorded.clone())
        .map_err(|e| usage(e.to_string()))?;
    let agent = crate::pipeline::agent::Agent::new(settings)?;
    let ex = agent.ping();
    if args.json {
        print_json(&ex)?;
    } else {
        if let (None, Some(reply)) = (&ex.error, &ex.reply_text) {
            print(&format!(
                "{} {}: {:?} in {} ms ({} attempt{})\n",
                ex.backend,
                ex.model.as_deref().unwrap_or("?"),
                crate::vlm::truncate(reply.trim(), 200),
                ex.latency_ms,
                ex.attempts,
                if ex.attempts == 1 { "" } else { "s" }
            ))?;
        }
    }
    match ex.error {
        Some(e) => Err(anyhow::anyhow!("{} did not answer: {e}", ex.backend)),
        None => Ok(Outcome::Clean),
    }
}
