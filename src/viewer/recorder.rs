//! The viewer as a pipeline recorder: each stage's output logged as it comes.

use super::{estimate_markdown, exchange_markdown, paths, DepthShown, Viewer};
use crate::contracts::model::{Exchange, Stage};
use crate::contracts::stages::{PromptImage, PromptKind};
use crate::contracts::units::length_text;
use crate::contracts::{
    Backend, Detection, FrameOutput, FuseMethod, Fused, RgbdFrame, ScaleResult, Tool, Warning,
};
use crate::pipeline::{RecordResult, Recorder, Replay};

/// The viewer as a pipeline recorder.
pub struct ViewerRecorder {
    pub viewer: Viewer,
    /// Markdown of each stage's exchanges so far.
    pub stage_docs: std::collections::BTreeMap<String, String>,
}

impl ViewerRecorder {
    pub fn new(viewer: Viewer) -> Self {
        Self {
            viewer,
            stage_docs: Default::default(),
        }
    }
}

impl Recorder for ViewerRecorder {
    fn frame(&mut self, frame: &RgbdFrame) -> RecordResult {
        // JPEG and PNG frames go in as they are; raw frames as pixels.
        let encoded = frame.color.encoded_image().map(|e| e.bytes.as_slice());
        Ok(self.viewer.frame(frame, encoded, DepthShown::of(frame))?)
    }

    fn detection(&mut self, frame: &RgbdFrame, det: &Detection, label: &str) -> RecordResult {
        let text = format!("{label} ({})", det.source.name().replace('_', " "));
        self.viewer.detection(
            frame.index,
            frame.log_time_ns,
            det.bbox_px,
            &text,
            det.model_box_px,
        )?;
        Ok(self
            .viewer
            .mask(frame.index, frame.log_time_ns, &det.mask_color)?)
    }

    fn scale(&mut self, frame: &RgbdFrame, s: &ScaleResult) -> RecordResult {
        Ok(self.viewer.scale(frame.index, frame.log_time_ns, s)?)
    }

    fn single_view_mass(&mut self, frame: &FrameOutput) -> RecordResult {
        match frame.single_view_mass_kg {
            Some(kg) => {
                Ok(self
                    .viewer
                    .mass(paths::MASS_PER_FRAME, frame.index, frame.log_time_ns, kg)?)
            }
            None => Ok(()),
        }
    }

    fn fused(&mut self, fused: &Fused) -> RecordResult {
        self.viewer.object_points(&fused.points)?;
        if let Some(p) = &fused.primitive {
            let fit = if fused.method == FuseMethod::SilhouetteOnPlane {
                "from its silhouette".to_owned()
            } else {
                format!("residual {:.1} mm", p.residual_m * 1000.0)
            };
            self.viewer.object_primitive(p, &fit)?;
            self.viewer.object_free_space(p)?;
        }
        // Carving's points and grid are in the world frame; a primitive's in its view's.
        let posed = matches!(
            fused.method,
            FuseMethod::VoxelCarving | FuseMethod::SilhouetteCarving
        );
        self.viewer.world_axes(posed)?;
        if let (Some(grid), true) = (&fused.grid, posed) {
            let label = format!(
                "{} x {} x {}",
                length_text(fused.length_m),
                length_text(fused.width_m),
                length_text(fused.height_m)
            );
            self.viewer.object_box(
                grid,
                [fused.length_m, fused.width_m, fused.height_m],
                &label,
            )?;
        }
        Ok(())
    }

    fn prompt_image(&mut self, p: &PromptImage) -> RecordResult {
        let PromptKind::Tool(tool) = p.kind else {
            // The frames a model sees are the camera frames, resized: not logged twice.
            return Ok(());
        };
        if tool == Tool::CrossSection {
            self.viewer
                .image_png(paths::CROSS_SECTION, &p.image.bytes)?;
        }
        Ok(self.viewer.image_png(
            &format!("{}/{}", paths::PROMPT, tool.name()),
            &p.image.bytes,
        )?)
    }

    fn exchange(&mut self, ex: &Exchange, _log_time_ns: u64) -> RecordResult {
        // Gathered per stage, logged once with the estimate.
        let stage = match ex.stage {
            Stage::MassReask => Stage::Mass,
            s => s,
        };
        let doc = self.stage_docs.entry(stage.name().to_owned()).or_default();
        doc.push_str(&exchange_markdown(ex));
        Ok(())
    }

    fn estimate(&mut self, replay: &Replay) -> RecordResult {
        // The geometry backend's reasoning is the mass panel; next to a model it is its own.
        let path = if replay.summary.backend == Backend::Geometry {
            format!("{}/mass", paths::VLM)
        } else {
            paths::GEOMETRY.to_owned()
        };
        self.viewer.markdown(&path, &estimate_markdown(replay))?;
        if let Some(plan) = &replay.summary.grasp {
            self.viewer
                .markdown(paths::GRASP, &crate::gripper::describe(plan))?;
        }
        for (stage, doc) in std::mem::take(&mut self.stage_docs) {
            self.viewer
                .markdown(&format!("{}/{stage}", paths::VLM), &doc)?;
        }
        if let Some(kg) = replay.summary.mass_kg {
            // A flat line over the sampled frames: the fused estimate next to the single views.
            for f in &replay.frames {
                self.viewer.mass(paths::MASS, f.index, f.log_time_ns, kg)?;
            }
        }
        Ok(())
    }

    fn warning(&mut self, w: &Warning, at: (usize, u64)) -> RecordResult {
        Ok(self.viewer.warning(at, w)?)
    }

    fn finish(self: Box<Self>) -> RecordResult {
        Ok(self.viewer.finish()?)
    }
}
