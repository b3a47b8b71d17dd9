//! The Record3D importer over arbitrary bytes as a `.r3d` file (a zip of metadata, RGB,
//! depth and confidence), written to a capture in a scratch folder.
#![no_main]

use libfuzzer_sys::fuzz_target;
use physquant::contracts::Warnings;
use physquant::import::r3d::{import, R3dOptions};

fuzz_target!(|data: &[u8]| {
    let dir = std::env::temp_dir().join(format!("physquant-fuzz-r3d-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let input = dir.join("in.r3d");
    std::fs::write(&input, data).unwrap();
    let out = dir.join("out.mcap");
    let mut warnings = Warnings::new();
    let _ = import(&input, &out, &R3dOptions::default(), &mut warnings, &mut |_, _| {});
});
