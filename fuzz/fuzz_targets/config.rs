//! The `physquant.toml` loader: parse, then resolve every profile into connection settings.
#![no_main]

use libfuzzer_sys::fuzz_target;
use physquant::settings;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(config) = settings::parse_config(text) else {
        return;
    };
    for p in config.profiles.values() {
        let _ = settings::resolve(p, None);
        let _ = p.clone().over(settings::Profile::default());
    }
});
