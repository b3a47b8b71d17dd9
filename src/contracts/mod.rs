//! The data contracts, at the bottom of the house: types only (serde, no I/O). What the
//! pipeline's stages take and give, what the run file and the summary hold, the names of
//! topics and metadata records, warnings. Every contract that is written somewhere is an enum
//! or a struct here, never a string compared by value; docs/contracts.md lists them for users.

pub mod capture;
pub mod frame;
pub mod grasp;
pub mod model;
pub mod run;
pub mod stages;
pub mod units;
pub mod warning;

use serde::{Deserialize, Serialize};

pub use capture::CaptureMeta;
pub use frame::{
    ColorError, EncodedImage, FrameColor, FrameError, ImageFormat, RgbdFrame, SourceMessage,
};
pub use stages::{
    DepthSource, Detection, DetectionSource, Extent, ExtremePoint, FrameOutput, FuseMethod, Fused,
    MassEstimate, Primitive, PrimitiveKind, ScaleMethod, ScaleResult, Size, Summary,
};
pub use warning::{Warning, WarningCode, WarningStage, Warnings};

use warning::named_enum;

named_enum! {
    /// PhysQuantAgent's three visual-prompting tools.
    pub enum Tool {
        ObjectDetection = "object_detection",
        ScaleEstimation = "scale_estimation",
        CrossSection = "cross_section",
    }
}

impl Tool {
    /// Accepts the snake-case names and a few spellings people and models write.
    pub fn parse(s: &str) -> Option<Tool> {
        match s
            .trim()
            .to_ascii_lowercase()
            .replace(['-', ' '], "_")
            .as_str()
        {
            "object_detection" | "detection" | "bbox" => Some(Tool::ObjectDetection),
            "scale_estimation" | "scale" => Some(Tool::ScaleEstimation),
            "cross_section" | "cross_sectional_image" | "cross_sectional" => {
                Some(Tool::CrossSection)
            }
            _ => None,
        }
    }
}

/// `--tools auto|none|LIST`: written as that text (`auto`, `none`, `a,b`).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum ToolsSetting {
    /// The model chooses (Stage 1); without a model every tool's image is made.
    #[default]
    Auto,
    /// Frames only: PhysQuantAgent's baseline.
    None,
    List(Vec<Tool>),
}

/// A part of a tools setting that names no tool.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0:?} is not a tool (object_detection, scale_estimation, cross_section; or auto, none)")]
pub struct NotATool(pub String);

impl ToolsSetting {
    /// Parses `auto`, `none` or a comma list of tools (duplicates dropped); the error names
    /// the part that is not a tool.
    pub fn parse(s: &str) -> Result<Self, NotATool> {
        match s.trim() {
            "auto" => Ok(Self::Auto),
            "none" => Ok(Self::None),
            list => {
                let mut tools = Vec::new();
                for name in list.split(',') {
                    let t = Tool::parse(name).ok_or_else(|| NotATool(name.to_owned()))?;
                    if !tools.contains(&t) {
                        tools.push(t);
                    }
                }
                Ok(Self::List(tools))
            }
        }
    }
}

impl std::fmt::Display for ToolsSetting {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Auto => f.write_str("auto"),
            Self::None => f.write_str("none"),
            Self::List(l) => {
                let names: Vec<&str> = l.iter().map(|t| t.name()).collect();
                f.write_str(&names.join(","))
            }
        }
    }
}

impl Serialize for ToolsSetting {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.to_string())
    }
}

impl<'de> Deserialize<'de> for ToolsSetting {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        Self::parse(&s).map_err(serde::de::Error::custom)
    }
}

named_enum! {
    /// Where the mass comes from.
    #[derive(Default)]
    pub enum Backend {
        /// The embedded estimator: fused volume × density prior; no network.
        #[default]
        Geometry = "geometry",
        /// Any OpenAI-compatible chat-completions server.
        Openai = "openai",
        /// Google's generateContent API.
        Gemini = "gemini",
        /// Ollama's native /api/chat.
        Ollama = "ollama",
        /// The answers recorded in an earlier run file.
        Recorded = "recorded",
    }
}

impl Backend {
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|b| b.name() == s)
    }

    /// A model answers (every backend but `geometry`).
    pub fn is_model(self) -> bool {
        self != Self::Geometry
    }
}

named_enum! {
    /// Who proposes the target's box.
    pub enum DetectorKind {
        /// The model grounds the target when it chooses the object-detection tool; else the
        /// embedded depth detector.
        Auto = "auto",
        /// The depth detector alone.
        #[serde(alias = "depth")]
        Embedded = "embedded",
        /// The model grounds the label in each frame; the depth mask refines its box.
        Vlm = "vlm",
        /// A self-hosted Roboflow Inference server's Grounding DINO.
        #[serde(alias = "grounding_dino")]
        GroundingDino = "grounding-dino",
    }
}

named_enum! {
    /// Which prompts the model is sent.
    #[derive(Default)]
    pub enum PromptSet {
        /// PhysQuantAgent's Stage 1 and Stage 2 texts verbatim, the tool images after the frames,
        /// no object line and no re-ask: what PhysQuantAgent measured.
        #[default]
        Paper = "paper",
        /// The project's own: the object's label, a caveat before the tool images, a JSON
        /// format line for Stage 1, one re-ask when Stage 2 states no answer.
        Physquant = "physquant",
    }
}

impl DetectorKind {
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "auto" => Some(Self::Auto),
            "embedded" | "depth" => Some(Self::Embedded),
            "vlm" => Some(Self::Vlm),
            "grounding-dino" | "grounding_dino" => Some(Self::GroundingDino),
            _ => None,
        }
    }
}

named_enum! {
    /// How a model states boxes.
    pub enum BoxFormat {
        /// Qwen3-VL: `bbox_2d` [x1, y1, x2, y2] on 0–1000.
        #[serde(alias = "qwen3-vl", alias = "normalized")]
        Qwen3 = "qwen3",
        /// Qwen2.5-VL: `bbox_2d` in absolute pixels of the image it was sent.
        #[serde(alias = "qwen25", alias = "qwen2_5", alias = "qwen2.5-vl", alias = "absolute")]
        Qwen25 = "qwen2.5",
        /// Gemini: `box_2d` [ymin, xmin, ymax, xmax] on 0–1000.
        Gemini = "gemini",
    }
}

impl BoxFormat {
    pub fn parse(s: &str) -> Option<Self> {
        match s.to_ascii_lowercase().replace(['-', '_', '.'], "").as_str() {
            "qwen3" | "qwen3vl" | "normalized" => Some(Self::Qwen3),
            "qwen25" | "qwen25vl" | "absolute" => Some(Self::Qwen25),
            "gemini" => Some(Self::Gemini),
            _ => None,
        }
    }

    /// The convention a model most likely uses, from its backend and name.
    pub fn guess(backend: Backend, model: &str) -> Self {
        let m = model.to_ascii_lowercase();
        if backend == Backend::Gemini || m.contains("gemini") {
            Self::Gemini
        } else if m.contains("qwen2.5") || m.contains("qwen2_5") || m.contains("qwen25") {
            Self::Qwen25
        } else {
            Self::Qwen3
        }
    }
}

/// What the user (or a model) said about the target.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TargetHint {
    /// Color pixels x0, y0, x1, y1.
    pub roi: Option<[f64; 4]>,
    /// Color pixel u, v.
    pub point: Option<[f64; 2]>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tool_names_round_trip() {
        for t in Tool::ALL {
            assert_eq!(Tool::parse(t.name()), Some(*t));
        }
        assert_eq!(
            Tool::parse("Cross-sectional Image"),
            Some(Tool::CrossSection)
        );
        assert_eq!(Tool::parse("magic"), None);
    }

    #[test]
    fn tools_settings_are_written_as_typed() {
        for text in ["auto", "none", "scale_estimation,cross_section"] {
            let t = ToolsSetting::parse(text).unwrap();
            assert_eq!(t.to_string(), text);
            assert_eq!(serde_json::to_string(&t).unwrap(), format!("\"{text}\""));
        }
        let t = ToolsSetting::parse("scale,scale,bbox").unwrap();
        assert_eq!(
            t,
            ToolsSetting::List(vec![Tool::ScaleEstimation, Tool::ObjectDetection])
        );
        let e = ToolsSetting::parse("scale,magic").unwrap_err();
        assert_eq!(e, NotATool("magic".into()));
        assert!(e.to_string().starts_with("\"magic\" is not a tool"), "{e}");
    }

    #[test]
    fn enum_names_are_their_serde_names() {
        for b in Backend::ALL {
            assert_eq!(Backend::parse(b.name()), Some(*b));
            assert_eq!(serde_json::to_string(b).unwrap(), format!("\"{b}\""));
        }
        for d in DetectorKind::ALL {
            assert_eq!(DetectorKind::parse(d.name()), Some(*d));
        }
        for f in BoxFormat::ALL {
            assert_eq!(BoxFormat::parse(f.name()), Some(*f));
        }
    }
}
