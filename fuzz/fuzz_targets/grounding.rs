//! The grounding parsers: a model's box reply in each convention (Qwen3-VL 0-1000, Qwen2.5-VL
//! pixels, Gemini's [ymin, xmin, ymax, xmax]), and Grounding DINO's predictions JSON.
#![no_main]

use libfuzzer_sys::fuzz_target;
use physquant::contracts::BoxFormat;
use physquant::pipeline::agent::answers;

fuzz_target!(|data: &[u8]| {
    let Ok(reply) = std::str::from_utf8(data) else {
        return;
    };
    for f in BoxFormat::ALL {
        if let Some(b) = answers::parse_box(reply, *f, 640.0, 480.0) {
            assert!(b.iter().all(|v| v.is_finite()), "{reply:?} gave {b:?}");
            assert!(b[0] < b[2] && b[1] < b[3], "{reply:?} gave {b:?}");
        }
    }
    if let Ok(v) = serde_json::from_str::<serde_json::Value>(reply) {
        if let Ok(Some(b)) = physquant::vlm::grounding_dino::best_prediction(&v) {
            assert!(b.bbox.iter().all(|v| v.is_finite()), "{reply:?} gave {b:?}");
        }
    }
});
