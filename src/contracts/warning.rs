//! Warnings: data that was skipped, degraded or suspicious. A run keeps going and reports
//! them; any warning makes the process exit with code 3. Stages and codes are stable
//! identifiers, written in summaries and run files by their snake-case names.

use serde::{Deserialize, Serialize};

/// An enum whose variants are written by fixed names (serde, `name()`, `Display`), so that
/// the names a file holds and the names the code compares are one list.
macro_rules! named_enum {
    ($(#[$m:meta])* pub enum $t:ident { $($(#[$vm:meta])* $v:ident = $n:literal,)* }) => {
        $(#[$m])*
        #[derive(
            Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash,
            ::serde::Serialize, ::serde::Deserialize,
        )]
        pub enum $t {
            $($(#[$vm])* #[serde(rename = $n)] $v,)*
        }

        impl $t {
            pub const ALL: &'static [$t] = &[$($t::$v,)*];

            /// The name written in summaries and run files.
            pub fn name(self) -> &'static str {
                match self {
                    $($t::$v => $n,)*
                }
            }
        }

        impl std::fmt::Display for $t {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }
    };
}
pub(crate) use named_enum;

named_enum! {
    /// The stage that raised a warning.
    pub enum WarningStage {
        Read = "read",
        Decode = "decode",
        Sample = "sample",
        Detect = "detect",
        Scale = "scale",
        Fuse = "fuse",
        Mass = "mass",
        Prompt = "prompt",
        Vlm = "vlm",
        Import = "import",
    }
}

named_enum! {
    /// What happened.
    pub enum WarningCode {
        /// The file ends before its data or summary does.
        TruncatedFile = "truncated_file",
        UnclosedRecord = "unclosed_record",
        DamagedChunk = "damaged_chunk",
        DamagedRecord = "damaged_record",
        DamagedSummary = "damaged_summary",
        ConflictingRecord = "conflicting_record",
        UnknownChannel = "unknown_channel",
        BadMetadata = "bad_metadata",
        UnpairedFrames = "unpaired_frames",
        BadMessage = "bad_message",
        FrameUnreadable = "frame_unreadable",
        NoDepthPartner = "no_depth_partner",
        NoObject = "no_object",
        RoiFallback = "roi_fallback",
        ObjectPartiallyOutside = "object_partially_outside",
        GroundingFailed = "grounding_failed",
        /// A grounding model's box does not agree with the user's --roi or --point (which
        /// stays the target).
        GroundingDisagrees = "grounding_disagrees",
        /// The cut found an implausible mask (it fills the prompt box, or spills out of it).
        CutImplausible = "cut_implausible",
        /// A size was larger than the prompt box allows at the object's depth, and was
        /// bounded by it.
        SizeBounded = "size_bounded",

        DepthThroughObject = "depth_through_object",
        DepthHoles = "depth_holes",
        ScaleFailed = "scale_failed",
        /// The scale tool's image-plane lengths and the fused 3D size disagree by more
        /// than a factor of 1.5.
        ScaleImplausible = "scale_implausible",
        MaskInconsistent = "mask_inconsistent",
        FusionFailed = "fusion_failed",
        NoObjectLabel = "no_object_label",
        UnknownObjectLabel = "unknown_object_label",
        VlmFailed = "vlm_failed",
        /// The reply was cut off at the model's token limit.
        ReplyTruncated = "reply_truncated",
        /// The model refused to answer.
        ModelRefused = "model_refused",
        /// The server's safety filters blocked the reply or the prompt.
        ReplyBlocked = "reply_blocked",
        /// The requests need more context than a local OpenAI-compatible server may hold,
        /// and the API cannot say so.
        ContextUnknown = "context_unknown",
        ToolSelectionUnparsed = "tool_selection_unparsed",
        UnknownTool = "unknown_tool",
        ImageEncoding = "image_encoding",
        CrossSectionFailed = "cross_section_failed",
        MassUnparsed = "mass_unparsed",
        RecordedMismatch = "recorded_mismatch",
        BadFrame = "bad_frame",
        NoPose = "no_pose",
        ShortMetadata = "short_metadata",
        UnsafeEntry = "unsafe_entry",
    }
}

/// One thing a run skipped or could not do as asked.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Warning {
    pub stage: WarningStage,
    pub code: WarningCode,
    /// What happened, for a person.
    pub message: String,
    /// The frame it concerns, when it concerns one (its place on the viewer's timeline).
    #[serde(default)]
    pub frame: Option<usize>,
}

impl Warning {
    pub fn new(stage: WarningStage, code: WarningCode, message: impl Into<String>) -> Self {
        Self {
            stage,
            code,
            message: message.into(),
            frame: None,
        }
    }

    /// A warning about one frame.
    pub fn at_frame(mut self, frame: usize) -> Self {
        self.frame = Some(frame);
        self
    }
}

impl std::fmt::Display for Warning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "[{}/{}] {}", self.stage, self.code, self.message)
    }
}

/// Collects warnings as a run goes; passed down to the steps that can skip data.
#[derive(Debug, Default, Clone)]
pub struct Warnings {
    items: Vec<Warning>,
}

impl Warnings {
    pub fn new() -> Self {
        Self::default()
    }

    /// Starting with what came before (the source's own warnings), each logged once.
    pub fn starting_with(earlier: &[Warning]) -> Self {
        let mut w = Self::new();
        w.extend(earlier.iter().cloned());
        w
    }

    /// Records a warning and logs it once, on stderr through `tracing`.
    pub fn push(&mut self, warning: Warning) {
        tracing::warn!("{warning}");
        self.items.push(warning);
    }

    pub fn warn(&mut self, stage: WarningStage, code: WarningCode, message: impl Into<String>) {
        self.push(Warning::new(stage, code, message));
    }

    pub fn extend(&mut self, warnings: impl IntoIterator<Item = Warning>) {
        for w in warnings {
            self.push(w);
        }
    }

    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    pub fn len(&self) -> usize {
        self.items.len()
    }

    pub fn as_slice(&self) -> &[Warning] {
        &self.items
    }

    pub fn into_vec(self) -> Vec<Warning> {
        self.items
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_the_serde_names_and_unique() {
        let mut seen = std::collections::BTreeSet::new();
        for c in WarningCode::ALL {
            let json = serde_json::to_string(c).unwrap();
            assert_eq!(json, format!("\"{}\"", c.name()));
            assert!(seen.insert(c.name()), "{c} twice");
        }
        for s in WarningStage::ALL {
            assert_eq!(serde_json::to_string(s).unwrap(), format!("\"{s}\""));
        }
        let w = Warning::new(WarningStage::Scale, WarningCode::DepthHoles, "x");
        assert_eq!(w.to_string(), "[scale/depth_holes] x");
    }
}
