//! The model's stages: Stage 1 (which tools), grounding (a box per frame that the depth
//! detector refines) and Stage 2 (the mass from the frames and the tools' images). Without a
//! model these are the geometry backend's fixed choices.

use crate::contracts::model::Image;
use crate::contracts::stages::PromptImage;
use crate::contracts::{DetectionSource, DetectorKind, RgbdFrame, TargetHint, Tool, ToolsSetting};

use super::agent::{self, Agent, MassAnswer, Trace};
use super::detect::FrameHint;

/// Stage 1: the tools whose images are made, and why.
pub fn choose(
    setting: &ToolsSetting,
    agent: Option<&Agent<'_>>,
    frames: &[RgbdFrame],
    label: &Option<String>,
    trace: &mut Trace,
) -> (Vec<Tool>, Option<String>) {
    match (setting, agent) {
        (ToolsSetting::Auto, Some(a)) => {
            let colors: Vec<&image::RgbImage> = frames.iter().map(|f| &f.color).collect();
            let (t, r) = a.select_tools(&colors, label.as_deref(), trace);
            (t, Some(r))
        }
        (ToolsSetting::Auto, None) => (
            Tool::ALL.to_vec(),
            Some(
                "geometry backend: no model chooses tools, so every tool's image is made for \
                 inspection"
                    .to_owned(),
            ),
        ),
        (ToolsSetting::None, _) => (
            Vec::new(),
            Some("--tools none: frames only (the paper's baseline)".to_owned()),
        ),
        (ToolsSetting::List(l), _) => (l.clone(), Some("fixed by --tools".to_owned())),
    }
}

/// What is known of the target in each frame: the model's (or Grounding DINO's) box when one
/// grounds it, else the user's box; the user's point.
pub fn frame_hints(
    agent: Option<&Agent<'_>>,
    tools: &[Tool],
    frames: &[RgbdFrame],
    user: &TargetHint,
    label: &Option<String>,
    trace: &mut Trace,
) -> Vec<FrameHint> {
    let grounder = agent.filter(|a| a.grounds(tools));
    let boxes: Vec<Option<[f64; 4]>> = match grounder {
        Some(a) => {
            let views: Vec<(usize, &image::RgbImage)> =
                frames.iter().map(|f| (f.index, &f.color)).collect();
            a.ground(&views, label.as_deref().unwrap_or("object"), trace)
        }
        None => vec![None; frames.len()],
    };
    let source = match grounder.map(|a| a.settings.detector) {
        Some(DetectorKind::GroundingDino) => DetectionSource::GroundingDinoBox,
        _ => DetectionSource::VlmBox,
    };
    boxes
        .iter()
        .map(|b| FrameHint {
            hint: TargetHint {
                roi: b.or(user.roi),
                point: user.point,
            },
            box_from: b.map(|_| source),
        })
        .collect()
}

/// Stage 2's answer, and the frames exactly as the model was shown them.
pub struct Answered {
    pub answer: MassAnswer,
    pub frame_images: Vec<Image>,
}

/// Stage 2 (with a model): the mass from the frames and the tools' images.
pub fn ask_mass(
    agent: Option<&Agent<'_>>,
    frames: &[RgbdFrame],
    tool_images: &[PromptImage],
    label: &Option<String>,
    trace: &mut Trace,
) -> anyhow::Result<Option<Answered>> {
    let Some(a) = agent else {
        return Ok(None);
    };
    let mut frame_images = Vec::with_capacity(frames.len());
    for f in frames {
        frame_images.push(agent::frame_image(
            &f.color,
            a.settings.max_image_side,
            format!("frame {}", f.index),
        )?);
    }
    let tools: Vec<Image> = tool_images
        .iter()
        .map(|p| Image {
            mime: p.image.format.mime().to_owned(),
            bytes: p.image.bytes.clone(),
            label: p.kind.name(),
        })
        .collect();
    let answer = a.mass(&frame_images, &tools, label.as_deref(), trace);
    Ok(Some(Answered {
        answer,
        frame_images,
    }))
}
