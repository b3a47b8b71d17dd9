//! `physquant synth OUT.mcap --shape ...` and `physquant synth --suite DIR`.

use std::path::PathBuf;

use clap::builder::PossibleValue;
use clap::{Args, ValueEnum};

use super::progress::Progress;
use super::{args, print, print_json, usage, Outcome};
use crate::synth::{self, ShapeKind, SynthSpec};

#[derive(Debug, Args)]
pub struct SynthArgs {
    /// Output MCAP file.
    #[arg(required_unless_present = "suite", conflicts_with = "suite")]
    pub out: Option<PathBuf>,
    /// Write the benchmark suite (15 objects and manifest.jsonl) into DIR.
    #[arg(long, value_name = "DIR")]
    pub suite: Option<PathBuf>,
    #[arg(long, value_enum, default_value = "box")]
    pub shape: ShapeKind,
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
    #[arg(long, value_parser = args::frame_count)]
    pub frames: Option<usize>,
    /// Color resolution.
    #[arg(long, value_name = "WxH", default_value = "640x480", value_parser = args::size)]
    pub color: (u32, u32),
    /// Depth resolution.
    #[arg(long, value_name = "WxH", default_value = "256x192", value_parser = args::size)]
    pub depth: (u32, u32),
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

impl ValueEnum for ShapeKind {
    fn value_variants<'a>() -> &'a [Self] {
        &ShapeKind::ALL
    }

    fn to_possible_value(&self) -> Option<PossibleValue> {
        Some(PossibleValue::new(self.name()))
    }
}

/// The capture's spec from the flags (`--size-m` takes as many numbers as the shape needs).
fn spec(args: &SynthArgs) -> anyhow::Result<SynthSpec> {
    let shape = args.shape;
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
        spec.size_m = args::floats(s).map_err(|e| usage(format!("--size-m {s:?}: {e}")))?;
        if spec.size_m.len() != shape.size_arity() {
            return Err(usage(format!(
                "--size-m {s:?}: a {} takes {} numbers",
                shape.name(),
                shape.size_arity()
            )));
        }
    }
    spec.object = args.object.clone();
    spec.color = args.color;
    spec.depth = args.depth;
    spec.seed = args.seed;
    spec.distance_m = args.distance_m;
    spec.fps = args.fps;
    spec.jpeg_quality = args.jpeg_quality;
    Ok(spec)
}

pub fn run(args: SynthArgs) -> anyhow::Result<Outcome> {
    let mut spec = spec(&args)?;
    let progress = Progress::new("rendering");
    if let Some(dir) = &args.suite {
        let frames = args.frames.unwrap_or(45);
        let manifest = synth::write_suite(dir, frames, &spec, &mut |name, k, n| {
            progress.set_label(&format!("{name:>16}"));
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
