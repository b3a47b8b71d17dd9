//! `physquant replay`: settings from the arguments (and, for a run file, from its record of
//! the earlier run), the recorders, the pipeline, and the summary on stdout.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context as _;

use crate::capture::{Capture, CaptureOptions, CAPTURE_METADATA};
use crate::cli::{parse_fixed, print, print_json, usage, Outcome, ReplayArgs};
use crate::pipeline::{self, Recorder, ReplaySettings, Summary, Tool, ToolsSetting};
use crate::results::{RunRecorder, RunWriter, RUN_METADATA};
use crate::viewer::{Sink, Viewer, ViewerRecorder};

/// Settings a run file records, so that replaying it repeats the run.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct RunSettings {
    pub capture: String,
    pub object: Option<String>,
    pub roi: Option<[f64; 4]>,
    pub point: Option<[f64; 2]>,
    pub frames: Option<usize>,
    pub tools: String,
    pub backend: String,
    pub prompt_max_side: u32,
    pub model: Option<String>,
    pub image_model: Option<String>,
    pub detector: Option<String>,
    pub box_format: Option<String>,
}

/// The model side of a replay: the flags over the profile, with what a run file recorded
/// filling the gaps when its answers are replayed.
fn model_profile(
    args: &ReplayArgs,
    capture: &Capture,
    earlier: &RunSettings,
) -> anyhow::Result<crate::vlm::config::Profile> {
    let mut p = args.model.profile()?;
    let earlier_used_a_model = !matches!(earlier.backend.as_str(), "" | "geometry");
    if p.backend.is_none() && capture.is_run_file && earlier_used_a_model {
        tracing::info!(
            "{} was made by the {} backend: its recorded answers are replayed (--backend \
             recorded); give --backend to ask a model again",
            args.file.display(),
            earlier.backend
        );
        p.backend = Some("recorded".into());
    }
    if p.backend.as_deref() == Some("recorded") {
        p.detector = p.detector.or(earlier.detector.clone());
        p.box_format = p.box_format.or(earlier.box_format.clone());
    }
    if p.backend.as_deref().unwrap_or("geometry") == "geometry" {
        if let Some(d) = p
            .detector
            .as_deref()
            .filter(|d| *d != "auto" && *d != "embedded")
        {
            return Err(usage(format!(
                "--detector {d} needs a model backend (--backend openai|gemini|ollama|recorded); \
                 the geometry backend uses the embedded depth detector"
            )));
        }
    }
    Ok(p)
}

pub fn parse_tools(s: &str) -> anyhow::Result<ToolsSetting> {
    match s.trim() {
        "auto" => Ok(ToolsSetting::Auto),
        "none" => Ok(ToolsSetting::None),
        list => {
            let mut tools = Vec::new();
            for name in list.split(',') {
                let t = Tool::parse(name).ok_or_else(|| {
                    usage(format!(
                        "--tools {s:?}: {name:?} is not a tool (object_detection, scale_estimation, \
                         cross_section; or auto, none)"
                    ))
                })?;
                if !tools.contains(&t) {
                    tools.push(t);
                }
            }
            Ok(ToolsSetting::List(tools))
        }
    }
}

fn default_rrd(capture: &Path) -> PathBuf {
    let stem = capture
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "replay".into());
    PathBuf::from(format!("{stem}.rrd"))
}

/// A person-readable summary.
pub fn render(s: &Summary, rrd: Option<&Path>, results: Option<&Path>) -> String {
    let mut out = String::new();
    let object = s.object.as_deref().unwrap_or("object");
    let backend = match &s.model {
        Some(m) => format!("{} ({m})", s.backend),
        None => s.backend.clone(),
    };
    let kg = pipeline::format_kg;
    match (s.mass_kg, s.mass_interval_kg) {
        (Some(m), Some([lo, hi])) => out.push_str(&format!(
            "{object}: {} kg ({}–{} kg), backend {backend}\n",
            kg(m),
            kg(lo),
            kg(hi)
        )),
        (Some(m), None) => out.push_str(&format!("{object}: {} kg, backend {backend}\n", kg(m))),
        (None, _) => out.push_str(&format!(
            "{object}: no mass estimate{}, backend {backend}\n",
            if s.answer_text.is_some() {
                " (the answer did not parse)"
            } else {
                ""
            }
        )),
    }
    if s.backend != "geometry" {
        if let Some(g) = s.geometry_mass_kg {
            out.push_str(&format!("  geometry estimate beside it: {} kg\n", kg(g)));
        }
    }
    if let Some(z) = &s.size_m {
        out.push_str(&format!(
            "  size {} x {} x {} (length x width x height)",
            pipeline::prompt::length_text(z.length),
            pipeline::prompt::length_text(z.width),
            pipeline::prompt::length_text(z.height)
        ));
        if let Some(v) = s.volume_m3 {
            out.push_str(&format!(", volume {v:.3e} m³"));
        }
        out.push('\n');
    }
    if let Some(e) = &s.extent_m {
        let f = |v: Option<f64>| {
            v.map(pipeline::prompt::length_text)
                .unwrap_or_else(|| "?".into())
        };
        out.push_str(&format!(
            "  paper scale estimate: X {}, Y {}\n",
            f(e.x),
            f(e.y)
        ));
    }
    if let (Some(t), Some(r)) = (s.true_mass_kg, s.mnre) {
        out.push_str(&format!(
            "  ground truth {} kg (min ratio {r:.3})\n",
            pipeline::format_kg(t)
        ));
    }
    out.push_str(&format!(
        "  frames {:?}; tools {}\n",
        s.frames_used,
        if s.tools.is_empty() {
            "none".to_owned()
        } else {
            s.tools
                .iter()
                .map(|t| t.name())
                .collect::<Vec<_>>()
                .join(", ")
        }
    ));
    if s.backend != "geometry" {
        if let Some(r) = s.tools_reason.as_deref().filter(|r| !r.is_empty()) {
            out.push_str(&format!("  why these tools: {r}\n"));
        }
    }
    if let Some(p) = rrd {
        out.push_str(&format!("  viewer recording: {}\n", p.display()));
    }
    if let Some(p) = results {
        out.push_str(&format!("  run file: {}\n", p.display()));
    }
    if !s.warnings.is_empty() {
        out.push_str(&format!("  {} warning(s):\n", s.warnings.len()));
        for w in &s.warnings {
            out.push_str(&format!("    {w}\n"));
        }
    }
    if let Some(total) = s.timings_ms.get("total") {
        out.push_str(&format!("  {total} ms\n"));
    }
    out
}

pub fn run(args: ReplayArgs) -> anyhow::Result<Outcome> {
    let opts = CaptureOptions {
        topics: args.topics.overrides(),
        pair_tolerance_ns: (args.pair_tolerance_ms.max(0.0) * 1e6) as u64,
    };
    let capture = Capture::open(&args.file, &opts).context("cannot replay")?;
    // A run file brings the settings of the run that made it; flags still win.
    let earlier: RunSettings = capture
        .source
        .metadata_named(RUN_METADATA)
        .and_then(|m| m.metadata.get("settings"))
        .and_then(|s| serde_json::from_str(s).ok())
        .unwrap_or_default();
    let roi = match &args.roi {
        Some(r) => {
            let r = parse_fixed::<4>(r, "--roi", "X0,Y0,X1,Y1")?;
            if r[2] <= r[0] || r[3] <= r[1] {
                return Err(usage(format!(
                    "--roi {r:?}: X1 must exceed X0 and Y1 must exceed Y0"
                )));
            }
            Some(r)
        }
        None => earlier.roi,
    };
    let point = match &args.point {
        Some(p) => Some(parse_fixed::<2>(p, "--point", "U,V")?),
        None => earlier.point,
    };
    if args.frames == Some(0) {
        return Err(usage("--frames must be at least 1"));
    }
    let profile = model_profile(&args, &capture, &earlier)?;
    let max_side = args
        .prompt_max_side
        .or(profile.max_image_side)
        .or((capture.is_run_file && earlier.prompt_max_side > 0).then_some(earlier.prompt_max_side))
        .unwrap_or(1024);
    if !(64..=4096).contains(&max_side) {
        return Err(usage("--prompt-max-side must be between 64 and 4096"));
    }
    let tools_text = args
        .tools
        .clone()
        .or((capture.is_run_file && !earlier.tools.is_empty()).then(|| earlier.tools.clone()))
        .unwrap_or_else(|| "auto".into());
    let tools = parse_tools(&tools_text)?;
    // The model backend, checked (keys, model, detector) before any work starts.
    let agent = match profile.backend.as_deref().unwrap_or("geometry") {
        "geometry" => None,
        _ => {
            let recorded_from = args
                .model
                .recorded
                .clone()
                .or_else(|| capture.is_run_file.then(|| args.file.clone()));
            let mut model = crate::vlm::config::resolve(&profile, recorded_from)
                .map_err(|e| usage(e.to_string()))?;
            model.max_image_side = max_side;
            Some(crate::pipeline::agent::Agent::new(model)?)
        }
    };
    let object = args.object.clone().or(earlier.object.clone());
    let settings = ReplaySettings {
        object: object.clone(),
        hint: pipeline::detect::TargetHint { roi, point },
        frames: args.frames,
        fixed_frames: (capture.is_run_file && args.frames.is_none())
            .then(|| (0..capture.frame_count()).collect()),
        tools,
        prompt_max_side: max_side,
        ..ReplaySettings::default()
    };
    let run_settings = RunSettings {
        capture: if capture.is_run_file && !earlier.capture.is_empty() {
            earlier.capture.clone()
        } else {
            args.file.display().to_string()
        },
        object,
        roi,
        point,
        frames: args.frames,
        tools: tools_text,
        backend: agent
            .as_ref()
            .map(|a| a.backend().to_owned())
            .unwrap_or_else(|| "geometry".into()),
        prompt_max_side: max_side,
        model: agent.as_ref().and_then(|a| a.model()),
        image_model: agent.as_ref().and_then(|a| a.client.image_model()),
        detector: agent
            .as_ref()
            .map(|a| a.settings.detector.name().to_owned()),
        box_format: agent.as_ref().map(|a| a.box_format().name().to_owned()),
    };

    let sink = if args.spawn {
        Sink::Spawn
    } else if let Some(url) = &args.connect {
        Sink::Connect(url.clone())
    } else {
        Sink::Save(args.save.clone().unwrap_or_else(|| default_rrd(&args.file)))
    };
    let name = args
        .file
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut recorders: Vec<Box<dyn Recorder>> =
        vec![Box::new(ViewerRecorder::new(Viewer::open(&sink, &name)?))];
    if let Some(path) = &args.results {
        let mut writer = RunWriter::create(path)?;
        if let Some(m) = capture.source.metadata_named(CAPTURE_METADATA) {
            writer.metadata(CAPTURE_METADATA, m.metadata.clone())?;
        }
        recorders.push(Box::new(RunRecorder::new(writer, &run_settings)?));
    }
    let replay = pipeline::run(&capture, &settings, agent.as_ref(), &mut recorders)?;
    for r in recorders {
        r.finish()?;
    }
    let rrd = match &sink {
        Sink::Save(p) => Some(p.as_path()),
        _ => None,
    };
    if args.json {
        if let Some(p) = rrd {
            eprintln!("viewer recording: {}", p.display());
        }
        print_json(&replay.summary)?;
    } else {
        print(&render(&replay.summary, rrd, args.results.as_deref()))?;
    }
    Ok(Outcome::from_warnings(&replay.summary.warnings))
}

/// The `physquant.run` record: settings and the numbers of the copied frames.
pub fn run_metadata(
    settings: &RunSettings,
    frames: &[usize],
) -> anyhow::Result<BTreeMap<String, String>> {
    Ok(BTreeMap::from([
        ("version".to_owned(), env!("CARGO_PKG_VERSION").to_owned()),
        ("settings".to_owned(), serde_json::to_string(settings)?),
        (
            "frames".to_owned(),
            frames
                .iter()
                .map(|f| f.to_string())
                .collect::<Vec<_>>()
                .join(","),
        ),
    ]))
}
