//! The `replay --json` summary, built from the stage outputs: the model's answer when a model
//! gave the mass, else the geometry backend's estimate (its answer text says how it was
//! reached). Unknown values are null, never absent.

use std::collections::BTreeMap;

use crate::contracts::stages::FrameTarget;
use crate::contracts::units::format_kg;
use crate::contracts::{
    Backend, CaptureMeta, Extent, FrameOutput, Fused, MassEstimate, PromptSet, RgbdFrame,
    ScaleResult, Size, Summary, Tool, Warning,
};
use crate::geometry::median;

use super::agent::Agent;
use super::model_stages::Answered;
use super::prompt::Prompts;
use super::{Replay, RunInfo};

/// What the stages gave, for the summary and the replay.
pub struct Outcome {
    pub outputs: Vec<FrameOutput>,
    pub fused: Option<Fused>,
    pub estimate: Option<MassEstimate>,
    pub tools_reason: Option<String>,
    pub warnings: Vec<Warning>,
}

/// The replay: the stages' outcome and the summary made from it.
pub fn replay(
    run: &RunInfo<'_>,
    frames: &[RgbdFrame],
    outcome: Outcome,
    prompts: &Prompts,
    answer: Option<&Answered>,
    agent: Option<&Agent<'_>>,
) -> Replay {
    let stages = Stages {
        file: &run.file,
        label: &run.label,
        meta: run.meta,
        outputs: &outcome.outputs,
        fused: outcome.fused.as_ref(),
        estimate: outcome.estimate.as_ref(),
        tools: prompts
            .images
            .iter()
            .filter_map(|p| p.kind.tool())
            .collect(),
        tools_reason: outcome.tools_reason,
        reference: prompts.reference,
        answer,
        backend: agent.map(|a| a.backend()),
        prompts: agent.map(|a| a.settings.prompts),
    };
    let mut summary = build(&stages);
    summary.warnings = outcome.warnings;
    Replay {
        summary,
        frames: outcome.outputs,
        fused: outcome.fused,
        estimate: outcome.estimate,
        reference_frame: prompts.reference.map(|r| frames[r].index),
    }
}

/// What the summary is made of.
pub struct Stages<'a> {
    /// The capture's name.
    pub file: &'a str,
    pub label: &'a Option<String>,
    pub meta: &'a CaptureMeta,
    pub outputs: &'a [FrameOutput],
    pub fused: Option<&'a Fused>,
    pub estimate: Option<&'a MassEstimate>,
    /// The tools whose images were made.
    pub tools: Vec<Tool>,
    pub tools_reason: Option<String>,
    /// The reference frame's position among the outputs.
    pub reference: Option<usize>,
    pub answer: Option<&'a Answered>,
    /// The model's backend, when one was asked.
    pub backend: Option<Backend>,
    /// The prompt set it was sent.
    pub prompts: Option<PromptSet>,
}

/// PhysQuantAgent's scale estimate of the run: the median over frames of each extent.
fn extent(outputs: &[FrameOutput]) -> Option<Extent> {
    let used: Vec<&ScaleResult> = outputs.iter().filter_map(|o| o.scale.as_ref()).collect();
    let med = |f: &dyn Fn(&ScaleResult) -> Option<f64>| {
        let mut v: Vec<f64> = used.iter().filter_map(|s| f(s)).collect();
        median(&mut v)
    };
    (!used.is_empty()).then(|| Extent {
        x: med(&|s: &ScaleResult| s.extent_x_m),
        y: med(&|s: &ScaleResult| s.extent_y_m),
    })
}

/// The geometry backend's answer, for a person: how the volume and the density were found.
pub fn geometry_answer(e: &MassEstimate, fused: Option<&Fused>) -> String {
    let views = fused.map(|f| f.views).unwrap_or(0);
    format!(
        "Geometry estimate: enclosed volume {:.3e} m³ ({}, {} view{}) × effective density {:.0} \
         kg/m³ ({} {:.0} kg/m³ × fill {:.2}, prior {}). Answer: {} kg",
        e.volume_m3,
        fused
            .map(|f| f.method.name().replace('_', " "))
            .unwrap_or_default(),
        views,
        if views == 1 { "" } else { "s" },
        e.effective_density_kg_m3,
        e.material,
        e.density_kg_m3,
        e.fill,
        e.prior_key
            .as_deref()
            .map(|k| format!("{k:?}"))
            .unwrap_or_else(|| "generic".into()),
        format_kg(e.mass_kg)
    )
}

/// min(m/m̂, m̂/m), when both are known and positive.
pub fn min_ratio(estimate: Option<f64>, truth: Option<f64>) -> Option<f64> {
    match (estimate, truth) {
        (Some(m), Some(t)) if m > 0.0 && t > 0.0 => Some((m / t).min(t / m)),
        _ => None,
    }
}

pub fn build(s: &Stages<'_>) -> Summary {
    let geometry_mass = s.estimate.map(|e| e.mass_kg);
    let (backend, model, mass_kg, interval, answer_text) = match (s.answer, s.backend) {
        (Some(a), Some(backend)) => {
            let ans = &a.answer;
            (
                backend,
                ans.model.clone(),
                ans.parsed.as_ref().map(|p| p.kg),
                ans.parsed
                    .as_ref()
                    .and_then(|p| p.range_kg)
                    .map(|(lo, hi)| [lo, hi]),
                ans.text.clone(),
            )
        }
        _ => (
            Backend::Geometry,
            None,
            geometry_mass,
            s.estimate.map(|e| e.interval_kg),
            s.estimate.map(|e| geometry_answer(e, s.fused)),
        ),
    };
    let true_mass = s.meta.mass_kg;
    Summary {
        capture: s.file.to_owned(),
        object: s.label.clone(),
        backend,
        model,
        prompts: s.prompts,
        frames_used: s
            .outputs
            .iter()
            .filter(|o| o.detection.is_some())
            .map(|o| o.index)
            .collect(),
        tools: s.tools.clone(),
        tools_reason: s.tools_reason.clone(),
        bbox_px: s
            .reference
            .and_then(|r| s.outputs[r].detection.as_ref().map(|d| d.bbox_px)),
        extent_m: extent(s.outputs),
        size_m: s.fused.map(|f| Size {
            length: f.length_m,
            width: f.width_m,
            height: f.height_m,
        }),
        primitive: s.fused.and_then(|f| f.primitive.clone()),
        volume_m3: s.fused.map(|f| f.volume_m3),
        mass_kg,
        mass_interval_kg: interval,
        answer_text,
        parsed: mass_kg.is_some(),
        true_mass_kg: true_mass,
        mnre: min_ratio(mass_kg, true_mass),
        geometry_mass_kg: geometry_mass,
        reasoning: s.answer.and_then(|a| a.answer.reasoning.clone()),
        warnings: Vec::new(),
        timings_ms: BTreeMap::new(),
        grasp: None,
        separation: s
            .reference
            .and_then(|r| s.outputs[r].detection.as_ref())
            .and_then(|d| d.separation.as_ref())
            .map(|sep| sep.describe()),
        detections: s
            .outputs
            .iter()
            .filter_map(|o| {
                let d = o.detection.as_ref()?;
                Some(FrameTarget {
                    frame: o.index,
                    box_from: d.target_from,
                    bbox_px: d.bbox_px,
                    prompt_box_px: d.prompt_box_px,
                    model_box_px: d.model_box_px,
                    separation: d.separation.as_ref().map(|sep| sep.describe()),
                })
            })
            .collect(),
    }
}
