//! A self-hosted Roboflow Inference server's Grounding DINO: `POST {url}/grounding_dino/infer`
//! with a base64 image and the text classes; predictions are centre-based boxes in pixels.
//! Thresholds are PhysQuantAgent's: box 0.35, text 0.25.

use std::time::Instant;

use serde_json::{json, Value};

use super::{post_json, record, seed_of, ApiKey, HttpSettings, ReplyError, VlmError};
use crate::contracts::model::{Exchange, Image, Reply, Request};

pub const BOX_THRESHOLD: f64 = 0.35;
pub const TEXT_THRESHOLD: f64 = 0.25;

#[derive(Debug)]
pub struct GroundingDino {
    pub url: String,
    /// ROBOFLOW_API_KEY, when the server wants one.
    pub key: ApiKey,
    pub http: reqwest::Client,
    pub settings: HttpSettings,
}

/// A detection in the image's pixels: x0, y0, x1, y1 and the confidence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DinoBox {
    pub bbox: [f64; 4],
    pub confidence: f64,
}

impl GroundingDino {
    pub fn endpoint(&self) -> String {
        format!("{}/grounding_dino/infer", self.url.trim_end_matches('/'))
    }

    pub fn body(&self, image: &Image, label: &str) -> Value {
        let mut b = json!({
            "image": {"type": "base64", "value": image.base64()},
            "text": [label],
            "box_threshold": BOX_THRESHOLD,
            "text_threshold": TEXT_THRESHOLD,
        });
        if !self.key.is_empty() {
            b["api_key"] = json!(self.key.expose());
        }
        b
    }

    /// The most confident box for `label`, if any, and the attempts the call took.
    pub async fn detect(
        &self,
        image: &Image,
        label: &str,
        seed: u64,
    ) -> Result<(Option<DinoBox>, u32), VlmError> {
        let url = self.endpoint();
        let (v, attempts) = post_json(
            &self.http,
            &url,
            &[],
            &self.body(image, label),
            &self.settings,
            &self.key,
            seed,
        )
        .await?;
        let best = best_prediction(&v).map_err(|e| e.at(url.clone(), attempts))?;
        Ok((best, attempts))
    }

    /// One grounding call answered by the detector and recorded like a model exchange: the
    /// reply is the best box as `[{"bbox_2d": [x0, y0, x1, y1], "label", "confidence"}]` in
    /// the sent image's pixels (or `[]`), under the digest of `req`.
    pub async fn exchange(&self, req: &Request) -> (Option<Reply>, Exchange) {
        let started = Instant::now();
        let digest = req.digest();
        let label = req.target.clone().unwrap_or_default();
        let im = req
            .images()
            .next()
            .cloned()
            .unwrap_or_else(|| Image::jpeg(Vec::new(), "none"));
        let (result, log) = super::logged(self.detect(&im, &label, seed_of(&digest))).await;
        let result = result.map(|(best, attempts)| {
            let text = match best {
                Some(b) => json!([{"bbox_2d": b.bbox, "label": label, "confidence": b.confidence}])
                    .to_string(),
                None => "[]".to_owned(),
            };
            let reply = Reply {
                stop: None,
                text,
                reasoning: None,
                images: Vec::new(),
                usage: Default::default(),
                model: None,
                raw_turn: None,
            };
            (reply, attempts)
        });
        let mut ex = record(
            req,
            digest,
            "grounding-dino",
            Some("grounding-dino".into()),
            &result,
            Some(&self.key),
            started,
        );
        ex.attempt_log = log;
        (result.ok().map(|(r, _)| r), ex)
    }
}

/// The most confident box of a Roboflow Inference reply (`predictions`: centre `x`, `y`,
/// `width`, `height`, `confidence`) above the threshold, in corner form; predictions that
/// lack a field or have no area are passed over.
pub fn best_prediction(v: &Value) -> Result<Option<DinoBox>, ReplyError> {
    let preds = v
        .get("predictions")
        .and_then(Value::as_array)
        .ok_or(ReplyError::Missing("`predictions` array"))?;
    let mut best: Option<DinoBox> = None;
    for p in preds {
        let f = |k: &str| p.get(k).and_then(Value::as_f64).filter(|x| x.is_finite());
        let (Some(x), Some(y), Some(w), Some(h)) = (f("x"), f("y"), f("width"), f("height")) else {
            continue;
        };
        let c = f("confidence").unwrap_or(0.0);
        if c < BOX_THRESHOLD || w <= 0.0 || h <= 0.0 {
            continue;
        }
        let b = DinoBox {
            bbox: [x - w / 2.0, y - h / 2.0, x + w / 2.0, y + h / 2.0],
            confidence: c,
        };
        if best.is_none_or(|o| c > o.confidence) {
            best = Some(b);
        }
    }
    Ok(best)
}
