//! Warnings: data that was skipped, degraded or suspicious. A run keeps going and reports them;
//! any warning makes the process exit with code 3.

use serde::{Deserialize, Serialize};

/// One thing a run skipped or could not do as asked.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Warning {
    /// The stage that raised it: `read`, `decode`, `sample`, `detect`, `scale`, `fuse`, `mass`,
    /// `vlm`, `import`, ...
    pub stage: String,
    /// A stable machine-readable code such as `depth_through_object` or `truncated_file`.
    pub code: String,
    /// What happened, for a person.
    pub message: String,
}

impl Warning {
    pub fn new(stage: &str, code: &str, message: impl Into<String>) -> Self {
        Self {
            stage: stage.to_owned(),
            code: code.to_owned(),
            message: message.into(),
        }
    }
}

impl std::fmt::Display for Warning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "[{}/{}] {}", self.stage, self.code, self.message)
    }
}

/// Collects warnings as a run goes; passed down to the stages that can skip data.
#[derive(Debug, Default, Clone)]
pub struct Warnings {
    items: Vec<Warning>,
}

impl Warnings {
    pub fn new() -> Self {
        Self::default()
    }

    /// Records a warning and logs it once, on stderr through `tracing`.
    pub fn push(&mut self, warning: Warning) {
        tracing::warn!("{warning}");
        self.items.push(warning);
    }

    pub fn warn(&mut self, stage: &str, code: &str, message: impl Into<String>) {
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
