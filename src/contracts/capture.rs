//! The `physquant.capture` metadata record: what a capture shows and, for evaluation, its
//! ground truth. MCAP metadata values are strings; numbers are parsed here.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::warning::{Warning, WarningCode, WarningStage};

pub const CAPTURE_METADATA: &str = "physquant.capture";

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CaptureMeta {
    /// Object label, e.g. "mug".
    pub object: Option<String>,
    /// Ground-truth mass.
    pub mass_kg: Option<f64>,
    pub category: Option<String>,
    pub device: Option<String>,
    pub notes: Option<String>,
    /// Synthetic captures: box, cylinder, sphere, mug, bottle, glass.
    pub shape: Option<String>,
    /// "W,D,H" for a box, "D,H" for round shapes, "D" for a sphere.
    pub size_m: Option<Vec<f64>>,
    /// Material volume (not the enclosed volume of hollow things).
    pub volume_m3: Option<f64>,
    pub material: Option<String>,
    /// Keys this version does not know, kept as they are.
    pub extra: BTreeMap<String, String>,
}

impl CaptureMeta {
    /// Parses the record's string map; values that do not parse are dropped with a warning.
    pub fn from_map(map: &BTreeMap<String, String>, warnings: &mut Vec<Warning>) -> Self {
        let mut meta = CaptureMeta::default();
        let number = |key: &str, value: &str, warnings: &mut Vec<Warning>| -> Option<f64> {
            match value.trim().parse::<f64>() {
                Ok(v) if v.is_finite() && v > 0.0 => Some(v),
                _ => {
                    warnings.push(Warning::new(
                        WarningStage::Read,
                        WarningCode::BadMetadata,
                        format!(
                            "{CAPTURE_METADATA} field `{key}` = {value:?} is not a positive \
                             number; ignored"
                        ),
                    ));
                    None
                }
            }
        };
        for (k, v) in map {
            let text = || Some(v.clone()).filter(|s| !s.trim().is_empty());
            match k.as_str() {
                "object" => meta.object = text(),
                "mass_kg" => meta.mass_kg = number(k, v, warnings),
                "category" => meta.category = text(),
                "device" => meta.device = text(),
                "notes" => meta.notes = text(),
                "shape" => meta.shape = text(),
                "material" => meta.material = text(),
                "volume_m3" => meta.volume_m3 = number(k, v, warnings),
                "size_m" => {
                    let parts: Vec<Option<f64>> =
                        v.split(',').map(|p| number(k, p, warnings)).collect();
                    if parts.iter().all(Option::is_some) && !parts.is_empty() {
                        meta.size_m = Some(parts.into_iter().flatten().collect());
                    }
                }
                _ => {
                    meta.extra.insert(k.clone(), v.clone());
                }
            }
        }
        meta
    }

    pub fn to_map(&self) -> BTreeMap<String, String> {
        let mut m = self.extra.clone();
        let mut put = |k: &str, v: Option<String>| {
            if let Some(v) = v {
                m.insert(k.to_owned(), v);
            }
        };
        put("object", self.object.clone());
        put("mass_kg", self.mass_kg.map(fmt_num));
        put("category", self.category.clone());
        put("device", self.device.clone());
        put("notes", self.notes.clone());
        put("shape", self.shape.clone());
        put(
            "size_m",
            self.size_m
                .as_ref()
                .map(|s| s.iter().map(|v| fmt_num(*v)).collect::<Vec<_>>().join(",")),
        );
        put("volume_m3", self.volume_m3.map(fmt_num));
        put("material", self.material.clone());
        m
    }
}

/// Shortest decimal that round-trips.
fn fmt_num(v: f64) -> String {
    format!("{v}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_bad_numbers() {
        let mut map = BTreeMap::new();
        map.insert("object".into(), "mug".into());
        map.insert("mass_kg".into(), "0.35".into());
        map.insert("size_m".into(), "0.08,0.1".into());
        map.insert("volume_m3".into(), "lots".into());
        map.insert("rig".into(), "A".into());
        let mut w = Vec::new();
        let meta = CaptureMeta::from_map(&map, &mut w);
        assert_eq!(meta.object.as_deref(), Some("mug"));
        assert_eq!(meta.mass_kg, Some(0.35));
        assert_eq!(meta.size_m, Some(vec![0.08, 0.1]));
        assert_eq!(meta.volume_m3, None);
        assert_eq!(w.len(), 1);
        assert!(w[0].message.contains("volume_m3"));
        let back = CaptureMeta::from_map(&meta.to_map(), &mut Vec::new());
        assert_eq!(back, meta);
    }
}
