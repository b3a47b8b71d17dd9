//! The viewer's text: each model exchange and the estimate explained, as markdown.

use crate::contracts::model::{Exchange, Stage};
use crate::contracts::units::{format_kg, length_text, truncate};
use crate::contracts::{FuseMethod, Primitive};
use crate::pipeline::agent::answers;
use crate::pipeline::summary::{geometry_answer, min_ratio};
use crate::pipeline::Replay;

/// One exchange for a person: what was asked, with which images, what came back.
pub fn exchange_markdown(ex: &Exchange) -> String {
    let mut md = format!(
        "## {}{}\n\n`{}` · model `{}` · {} ms · {} attempt(s) · request `{}`\n\n",
        ex.stage.name().replace('_', " "),
        ex.frame
            .map(|f| format!(" — frame {f}"))
            .unwrap_or_default(),
        ex.backend,
        ex.model.as_deref().unwrap_or("?"),
        ex.latency_ms,
        ex.attempts,
        &ex.request_digest[..ex.request_digest.len().min(12)]
    );
    md.push_str("**Prompt**\n\n");
    for line in ex.prompt_text.lines() {
        md.push_str(&format!("> {line}\n"));
    }
    if !ex.image_labels.is_empty() {
        md.push_str(&format!(
            "\n**Images** ({}): {}\n",
            ex.image_labels.len(),
            ex.image_labels.join(", ")
        ));
    }
    if let Some(r) = &ex.reasoning {
        md.push_str(&format!("\n**Reasoning**\n\n{}\n", truncate(r, 4000)));
    }
    match (&ex.reply_text, &ex.error) {
        (_, Some(e)) => md.push_str(&format!("\n**Error**: {e}\n")),
        (Some(t), None) => md.push_str(&format!("\n**Reply**\n\n{}\n", truncate(t, 6000))),
        _ => {}
    }
    if !ex.reply_images.is_empty() {
        md.push_str(&format!(
            "\n({} image(s) returned)\n",
            ex.reply_images.len()
        ));
    }
    if let (Some(t), None) = (&ex.reply_text, &ex.error) {
        let parsed = match ex.stage {
            Stage::Mass | Stage::MassReask => Some(match answers::parse_mass(t) {
                Some(p) => format!("{} kg (from {:?})", format_kg(p.kg), p.snippet),
                None => "no \"Answer: X kg\" found".to_owned(),
            }),
            Stage::ToolSelection => Some(match answers::parse_tools(t) {
                Some((tools, _, unknown)) => {
                    let mut names: Vec<&str> = tools.iter().map(|t| t.name()).collect();
                    if names.is_empty() {
                        names.push("none");
                    }
                    let mut s = names.join(", ");
                    if !unknown.is_empty() {
                        s.push_str(&format!(" (unknown: {})", unknown.join(", ")));
                    }
                    s
                }
                None => "not the JSON asked for: scale estimation is used".to_owned(),
            }),
            _ => None,
        };
        if let Some(p) = parsed {
            md.push_str(&format!("\n**Parsed**: {p}\n"));
        }
    }
    if let (Some(u), Some(c)) = (ex.usage.prompt_tokens, ex.usage.completion_tokens) {
        md.push_str(&format!("\nTokens: {u} in, {c} out\n"));
    }
    md.push_str("\n---\n\n");
    md
}

/// The estimate explained, for the viewer's reasoning panel.
pub fn estimate_markdown(replay: &Replay) -> String {
    let s = &replay.summary;
    let mut md = String::new();
    let model_run = s.backend.is_model();
    if model_run {
        md.push_str(&format!(
            "# Geometry estimate (beside the {} model)\n\n",
            s.backend
        ));
        md.push_str(&format!(
            "The {} model{} gave the mass (see the mass panel). The embedded estimator computed \
             this beside it: the fused volume times a density prior.\n\n",
            s.backend,
            s.model
                .as_deref()
                .map(|m| format!(" `{m}`"))
                .unwrap_or_default()
        ));
    } else {
        md.push_str("# Mass estimate (geometry backend)\n\n");
        md.push_str("No model was asked: the embedded estimator multiplies the fused volume by a density prior.\n\n");
    }
    if let Some(f) = &replay.fused {
        md.push_str(&format!(
            "- **Volume**: {:.3e} m³ enclosed ({}; {} view(s){}).\n- **Size**: {} × {} × {} (length × width × height on the support plane).\n",
            f.volume_m3,
            f.method.name().replace('_', " "),
            f.views,
            f.primitive
                .as_ref()
                .map(|p| if f.method == FuseMethod::SilhouetteOnPlane {
                    format!(
                        ", {} from its silhouette on the plane: the depth passes through it",
                        p.kind.name().replace('_', " ")
                    )
                } else {
                    format!(
                        ", fitted {} with a residual of {:.1} mm",
                        p.kind.name().replace('_', " "),
                        p.residual_m * 1000.0
                    )
                })
                .unwrap_or_default(),
            length_text(f.length_m),
            length_text(f.width_m),
            length_text(f.height_m),
        ));
    }
    if let Some(sep) = &s.separation {
        md.push_str(&format!("- **Target**: {sep}.\n"));
    }
    if let Some(p) = replay.fused.as_ref().and_then(|f| f.primitive.as_ref()) {
        primitive_lines(&mut md, p);
    }
    if let Some(e) = &replay.estimate {
        md.push_str(&format!(
            "- **Density prior**: {} — {} at {:.0} kg/m³ × fill {:.2} = {:.0} kg/m³.\n",
            e.prior_key
                .as_deref()
                .map(|k| format!("\"{k}\""))
                .unwrap_or_else(|| "generic (no label matched)".into()),
            e.material,
            e.density_kg_m3,
            e.fill,
            e.effective_density_kg_m3
        ));
        md.push_str(&format!(
            "- **Mass**: **{} kg** (interval {}–{} kg).\n",
            format_kg(e.mass_kg),
            format_kg(e.interval_kg[0]),
            format_kg(e.interval_kg[1])
        ));
    }
    // The ratio of the estimate this panel shows (the geometry one, next to a model).
    let ratio = if model_run {
        min_ratio(s.geometry_mass_kg, s.true_mass_kg)
    } else {
        s.mnre
    };
    if let (Some(t), Some(r)) = (s.true_mass_kg, ratio) {
        md.push_str(&format!(
            "- **Ground truth**: {} kg (min ratio {:.3}).\n",
            format_kg(t),
            r
        ));
    }
    if let Some(x) = &s.extent_m {
        md.push_str(&format!(
            "- **Paper scale estimate** (median over frames): X {}, Y {}.\n",
            x.x.map(length_text).unwrap_or_else(|| "?".into()),
            x.y.map(length_text).unwrap_or_else(|| "?".into()),
        ));
    }
    if !s.warnings.is_empty() {
        md.push_str(&format!(
            "\n**{} warning(s)** — see the warnings panel.\n",
            s.warnings.len()
        ));
    }
    let answer = if model_run {
        replay
            .estimate
            .as_ref()
            .map(|e| geometry_answer(e, replay.fused.as_ref()))
    } else {
        s.answer_text.clone()
    };
    if let Some(a) = answer {
        md.push_str(&format!("\n> {a}\n"));
    }
    md
}

/// The estimate panel's lines on how a single view's primitive was completed: what it stands
/// on, its unseen depth, its width, thickness and profile, and the fits refused.
fn primitive_lines(md: &mut String, p: &Primitive) {
    if p.base_height_m > 0.0 {
        md.push_str(&format!(
            "- **Support**: it stands on another object, {} above the plane; measured from there.\n",
            length_text(p.base_height_m)
        ));
    }
    if let Some(h) = &p.hidden {
        md.push_str(&format!(
            "- **Unseen depth**: {} used ({}); {} seen, at most {} by free space (grey wireframe).\n",
            length_text(h.chosen_m),
            h.from.name().replace('_', " "),
            length_text(h.seen_m),
            h.bound_m.map(length_text).unwrap_or_else(|| "unbounded".into()),
        ));
    }
    if let Some(w) = &p.widened {
        md.push_str(&format!(
            "- **Width**: {} from the rays grazing its sides (the fit to its visible arc: {}).\n",
            length_text(w.silhouette_m),
            length_text(w.fitted_m),
        ));
    }
    if let Some(t) = &p.flat {
        md.push_str(&format!(
            "- **Thickness**: {}, between {} and {}: its points lie within the support plane's noise (a flat thing), so it is the geometric middle of their median height and how high the noise carries them.\n",
            length_text(t.thickness_m),
            length_text(t.low_m),
            length_text(t.high_m),
        ));
    }
    if let Some(share) = p.profile_fill.filter(|s| *s < 0.995) {
        md.push_str(&format!(
            "- **Profile**: it narrows beyond its body (a shoulder, a neck, a cap): it fills {:.0}% of its cylinder.\n",
            100.0 * share
        ));
    }
    for r in &p.refused {
        md.push_str(&format!(
            "- **Refused fit**: {} — {}.\n",
            r.kind.name().replace('_', " "),
            r.reason
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contracts::model::{Attempt, Usage};

    fn exchange(stage: Stage, reply: Option<&str>, error: Option<&str>) -> Exchange {
        Exchange {
            stage,
            frame: Some(3),
            backend: "openai".into(),
            model: Some("qwen2.5-vl".into()),
            request_digest: "0123456789abcdef0123".into(),
            prompt_text: "How heavy is it?\nAnswer in kg.".into(),
            image_digests: vec!["d1".into(), "d2".into()],
            image_labels: vec!["frame 3".into(), "scale_estimation".into()],
            reply_text: reply.map(str::to_owned),
            reasoning: Some("It looks like a mug.".into()),
            reply_images: Vec::new(),
            raw_turn: None,
            latency_ms: 812,
            attempts: 2,
            usage: Usage {
                prompt_tokens: Some(900),
                completion_tokens: Some(40),
                total_tokens: Some(940),
            },
            error: error.map(str::to_owned),
            stop: None,
            attempt_log: vec![Attempt {
                attempt: 1,
                outcome: "HTTP 500".into(),
                latency_ms: 10,
                wait_ms: 500,
            }],
        }
    }

    #[test]
    fn an_exchange_shows_its_prompt_images_reply_and_what_was_read_from_it() {
        let md = exchange_markdown(&exchange(Stage::Mass, Some("Answer: 0.35 kg"), None));
        assert!(
            md.starts_with(
                "## mass — frame 3\n\n`openai` · model `qwen2.5-vl` · 812 ms · 2 attempt(s) · \
                 request `0123456789ab`\n\n"
            ),
            "{md}"
        );
        // Every prompt line quoted, in order.
        assert!(md.contains("> How heavy is it?\n> Answer in kg.\n"), "{md}");
        assert!(
            md.contains("**Images** (2): frame 3, scale_estimation"),
            "{md}"
        );
        assert!(md.contains("**Reasoning**\n\nIt looks like a mug."), "{md}");
        assert!(md.contains("**Reply**\n\nAnswer: 0.35 kg"), "{md}");
        assert!(md.contains("**Parsed**: 0.350 kg"), "{md}");
        assert!(md.contains("Tokens: 900 in, 40 out"), "{md}");
        assert!(md.ends_with("\n---\n\n"), "{md}");

        // A mass reply without an answer says so; a failed call shows its error, no reply.
        let md = exchange_markdown(&exchange(Stage::Mass, Some("hard to say"), None));
        assert!(md.contains("**Parsed**: no \"Answer: X kg\" found"), "{md}");
        let md = exchange_markdown(&exchange(Stage::Mass, Some("late"), Some("timed out")));
        assert!(md.contains("**Error**: timed out"), "{md}");
        assert!(
            !md.contains("**Reply**") && !md.contains("**Parsed**"),
            "{md}"
        );

        // Stage 1: the tools read, and the names it did not know.
        let md = exchange_markdown(&exchange(
            Stage::ToolSelection,
            Some(r#"{"tools": ["scale_estimation", "telepathy"]}"#),
            None,
        ));
        assert!(
            md.contains("**Parsed**: scale_estimation (unknown: telepathy)"),
            "{md}"
        );
        let md = exchange_markdown(&exchange(Stage::ToolSelection, Some("no idea"), None));
        assert!(
            md.contains("**Parsed**: not the JSON asked for: scale estimation is used"),
            "{md}"
        );
        // Other stages are shown without a parse.
        let md = exchange_markdown(&exchange(Stage::Grounding, Some("[1, 2, 3, 4]"), None));
        assert!(!md.contains("**Parsed**"), "{md}");
    }

    #[test]
    fn the_estimate_panel_explains_the_geometry_mass_and_says_beside_which_model() {
        use crate::capture::{Capture, CaptureOptions};
        use crate::synth::{self, ShapeKind, SynthSpec};
        let dir = std::env::temp_dir().join(format!("physquant-text-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("box.mcap");
        let spec = SynthSpec {
            frames: 6,
            color: (320, 240),
            depth: (160, 120),
            ..SynthSpec::new(ShapeKind::Box)
        };
        let truth = synth::write_capture(&spec, &path, &mut |_, _| {}).unwrap();
        let cap = Capture::open(&path, &CaptureOptions::default()).unwrap();
        let settings = crate::pipeline::ReplaySettings {
            frames: Some(6),
            ..crate::pipeline::ReplaySettings::default()
        };
        let mut replay = crate::pipeline::run(&cap, &settings, None, &mut []).unwrap();
        std::fs::remove_dir_all(&dir).ok();

        let md = estimate_markdown(&replay);
        let e = replay.estimate.clone().expect("a geometry estimate");
        let f = replay.fused.clone().expect("a fused shape");
        assert!(
            md.starts_with("# Mass estimate (geometry backend)\n"),
            "{md}"
        );
        assert!(
            md.contains(&format!("- **Volume**: {:.3e} m³ enclosed", f.volume_m3)),
            "{md}"
        );
        assert!(md.contains(&format!("{} view(s)", f.views)), "{md}");
        assert!(
            md.contains(&format!(
                "- **Size**: {} × {} × {}",
                length_text(f.length_m),
                length_text(f.width_m),
                length_text(f.height_m)
            )),
            "{md}"
        );
        assert!(
            md.contains(&format!("**{} kg**", format_kg(e.mass_kg))),
            "{md}"
        );
        assert!(
            md.contains(&format!("= {:.0} kg/m³", e.effective_density_kg_m3)),
            "{md}"
        );
        // The capture knows its true mass: the panel gives it and the ratio.
        let ratio = (e.mass_kg / truth.mass_kg).min(truth.mass_kg / e.mass_kg);
        assert!(
            md.contains(&format!(
                "- **Ground truth**: {} kg (min ratio {:.3})",
                format_kg(truth.mass_kg),
                ratio
            )),
            "{md}"
        );

        // Next to a model's answer the same panel is the geometry estimate beside it.
        replay.summary.backend = crate::contracts::Backend::Openai;
        replay.summary.model = Some("qwen2.5-vl".into());
        let md = estimate_markdown(&replay);
        assert!(
            md.starts_with("# Geometry estimate (beside the openai model)\n\nThe openai model `qwen2.5-vl` gave the mass"),
            "{md}"
        );
    }
}
