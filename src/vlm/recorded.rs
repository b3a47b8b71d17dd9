//! The `recorded` backend: every model call is answered from the `/physquant/vlm` records of
//! an earlier run file, so a run can be re-examined offline (after a change to the geometry
//! stages, say). A call is matched by stage and request digest; when the request has changed
//! since, the next unused record of the same stage (and frame) answers it, and the mismatch
//! is reported.

use std::path::Path;
use std::sync::Mutex;

use base64::Engine as _;

use super::VlmError;
use crate::contracts::model::{Exchange, Image, Reply, Request, Stage};
use crate::contracts::run::topics::VLM;
use crate::mcapio::McapSource;

#[derive(Debug)]
pub struct Recorded {
    source: String,
    records: Vec<Exchange>,
    used: Mutex<Vec<bool>>,
    mismatches: Mutex<Vec<String>>,
}

impl Recorded {
    pub fn open(path: &Path) -> Result<Self, VlmError> {
        let src = McapSource::open(path).map_err(|e| VlmError::Recorded(e.to_string()))?;
        let ch = src.channel_by_topic(VLM).ok_or_else(|| {
            VlmError::Recorded(format!(
                "{} has no {VLM} channel: it is not a run file of a VLM replay (record one with \
                 --results RUN.mcap and a model backend)",
                path.display()
            ))
        })?;
        let mut records = Vec::new();
        for loc in src.channel_messages(ch.id) {
            let m = src
                .read(loc)
                .map_err(|e| VlmError::Recorded(e.to_string()))?;
            let ex: Exchange = serde_json::from_slice(&m.data).map_err(|e| {
                VlmError::Recorded(format!(
                    "a {VLM} record of {} is not readable: {e}",
                    path.display()
                ))
            })?;
            records.push(ex);
        }
        Ok(Self {
            source: path.display().to_string(),
            used: Mutex::new(vec![false; records.len()]),
            records,
            mismatches: Mutex::new(Vec::new()),
        })
    }

    pub fn from_records(source: &str, records: Vec<Exchange>) -> Self {
        Self {
            source: source.to_owned(),
            used: Mutex::new(vec![false; records.len()]),
            records,
            mismatches: Mutex::new(Vec::new()),
        }
    }

    pub fn model(&self) -> Option<String> {
        self.records.iter().find_map(|r| r.model.clone())
    }

    pub fn has_stage(&self, stage: Stage) -> bool {
        self.records
            .iter()
            .any(|r| r.stage == stage && r.error.is_none())
    }

    /// Mismatch notes since the last call (for warnings).
    pub fn take_mismatches(&self) -> Vec<String> {
        std::mem::take(&mut *self.mismatches.lock().unwrap_or_else(|e| e.into_inner()))
    }

    pub fn complete(&self, req: &Request) -> Result<Reply, VlmError> {
        let digest = req.digest();
        let mut used = self.used.lock().unwrap_or_else(|e| e.into_inner());
        let pick = |pred: &dyn Fn(&Exchange) -> bool| {
            self.records
                .iter()
                .enumerate()
                .position(|(i, r)| !used[i] && pred(r))
        };
        let exact = pick(&|r| r.stage == req.stage && r.request_digest == digest);
        let i = match exact {
            Some(i) => i,
            None => {
                let near = pick(&|r| r.stage == req.stage && r.frame == req.frame)
                    .or_else(|| pick(&|r| r.stage == req.stage));
                let Some(i) = near else {
                    return Err(VlmError::Recorded(format!(
                        "no recorded {} exchange{} is left in {}",
                        req.stage.name(),
                        req.frame
                            .map(|f| format!(" for frame {f}"))
                            .unwrap_or_default(),
                        self.source
                    )));
                };
                self.mismatches
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .push(format!(
                    "the {} request{} no longer matches the recording in {} (digest {} now, {} \
                     then): answered with the recorded reply anyway",
                    req.stage.name(),
                    req.frame.map(|f| format!(" for frame {f}")).unwrap_or_default(),
                    self.source,
                    &digest[..12],
                    &self.records[i].request_digest[..self.records[i].request_digest.len().min(12)]
                ));
                i
            }
        };
        used[i] = true;
        let r = &self.records[i];
        if let Some(e) = &r.error {
            // The failure as it was then, word for word, so that the replayed summary repeats it.
            return Err(VlmError::Recorded(e.clone()));
        }
        let images = r
            .reply_images
            .iter()
            .map(|im| {
                base64::engine::general_purpose::STANDARD
                    .decode(&im.base64)
                    .map(|bytes| Image {
                        mime: im.mime.clone(),
                        bytes,
                        label: "recorded".into(),
                    })
                    .map_err(|e| VlmError::Recorded(format!("a recorded image is not base64: {e}")))
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Reply {
            text: r.reply_text.clone().unwrap_or_default(),
            stop: r.stop.clone(),
            reasoning: r.reasoning.clone(),
            images,
            usage: r.usage.clone(),
            model: r.model.clone(),
            raw_turn: r.raw_turn.clone(),
        })
    }
}
