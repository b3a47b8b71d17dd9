//! The capture reader over arbitrary bytes: catalog the file, read every message, then see
//! it as a capture and load its first frames.
#![no_main]

use libfuzzer_sys::fuzz_target;
use physquant::capture::{Capture, CaptureOptions};
use physquant::mcapio::McapSource;

fuzz_target!(|data: &[u8]| {
    let Ok(src) = McapSource::from_bytes("fuzz.mcap", data.to_vec()) else {
        return;
    };
    for loc in src.messages().iter().take(2000) {
        let _ = src.read(loc);
    }
    for a in src.attachments().iter().take(16) {
        let _ = src.read_attachment(a);
    }
    let Ok(cap) = Capture::from_source(src, &CaptureOptions::default()) else {
        return;
    };
    for i in 0..cap.frame_count().min(3) {
        let _ = cap.load_frame(i);
    }
});
