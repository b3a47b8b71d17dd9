//! The model-answer parser: masses with units and ranges, `\boxed{}`, think blocks, the
//! Stage 1 tool JSON, and the first JSON value of a reply.
#![no_main]

use libfuzzer_sys::fuzz_target;
use physquant::pipeline::agent::answers;

fuzz_target!(|data: &[u8]| {
    let Ok(reply) = std::str::from_utf8(data) else {
        return;
    };
    if let Some(m) = answers::parse_mass(reply) {
        assert!(m.kg.is_finite() && m.kg > 0.0, "{reply:?} parsed as {m:?}");
    }
    let _ = answers::strip_thinking(reply);
    let _ = answers::extract_json(reply);
    let _ = answers::parse_tools(reply);
});
