//! What the viewer receives: the entity paths and timelines of the viewer contract, logged
//! into an in-memory recording.

use std::collections::BTreeSet;
use std::path::Path;

use physquant::capture::{Capture, CaptureOptions};
use physquant::pipeline::{self, Recorder, ReplaySettings};
use physquant::viewer::{paths, Viewer, ViewerRecorder};
use rerun::log::{Chunk, LogMsg};

fn record(capture: &Path) -> (BTreeSet<String>, BTreeSet<String>, usize) {
    let (rec, storage) = rerun::RecordingStreamBuilder::new(physquant::viewer::APP_ID)
        .memory()
        .unwrap();
    let viewer = Viewer::with_recording(rec, "test").unwrap();
    let cap = Capture::open(capture, &CaptureOptions::default()).unwrap();
    let mut recorders: Vec<Box<dyn Recorder>> = vec![Box::new(ViewerRecorder::new(viewer))];
    pipeline::run(&cap, &ReplaySettings::default(), None, &mut recorders).unwrap();
    for r in recorders {
        r.finish().unwrap();
    }
    let mut entities = BTreeSet::new();
    let mut timelines = BTreeSet::new();
    let mut blueprints = 0;
    for msg in storage.take() {
        if let LogMsg::ArrowMsg(store, arrow) = &msg {
            if store.kind() == rerun::StoreKind::Blueprint {
                blueprints += 1;
                continue;
            }
            let chunk = Chunk::from_arrow_msg(arrow).unwrap();
            entities.insert(chunk.entity_path().to_string());
            for t in chunk.timelines().keys() {
                timelines.insert(t.as_str().to_owned());
            }
        }
    }
    (entities, timelines, blueprints)
}

#[test]
fn a_replay_logs_every_entity_of_the_contract_on_frame_and_log_time() {
    let glass = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/glass.mcap");
    let (entities, timelines, blueprints) = record(&glass);
    let want = [
        paths::CAMERA,
        paths::RGB,
        paths::DEPTH,
        paths::MASK,
        paths::DETECTION,
        paths::SCALE_AXES,
        paths::OBJECT_POINTS,
        paths::CROSS_SECTION,
        "stages/vlm/mass",
        paths::MASS,
        paths::WARNINGS,
    ];
    for path in want {
        assert!(
            entities.contains(&format!("/{path}")),
            "{path} is not logged; logged: {entities:?}"
        );
    }
    // Only the two timelines of the contract: no wall clock, no tick counter.
    assert_eq!(
        timelines,
        BTreeSet::from(["frame".to_owned(), "log_time".to_owned()]),
        "timelines"
    );
    // The layout travels with the recording.
    assert!(blueprints > 0, "no blueprint in the recording");
}

#[test]
fn layouts_are_written_by_the_layout_command() {
    let tmp = crate::common::TempDir::new("layouts");
    let out = std::process::Command::new(crate::common::bin())
        .args(["layout"])
        .arg(tmp.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let committed = Path::new(env!("CARGO_MANIFEST_DIR")).join("viewer_layouts");
    let names = |dir: &Path| -> BTreeSet<String> {
        std::fs::read_dir(dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".rbl"))
            .collect()
    };
    assert_eq!(
        names(tmp.path()),
        names(&committed),
        "viewer_layouts/ differs from `physquant layout`"
    );
    for name in names(&committed) {
        let fresh = std::fs::read(tmp.join(&name)).unwrap();
        let old = std::fs::read(committed.join(&name)).unwrap();
        // Rerun files start with the same magic; blueprint ids are random, so sizes differ a
        // little between runs but not by much.
        assert_eq!(&fresh[..4], &old[..4], "{name}");
        let ratio = fresh.len() as f64 / old.len() as f64;
        assert!(
            (0.8..1.25).contains(&ratio),
            "{name}: {} vs {} bytes",
            fresh.len(),
            old.len()
        );
    }
}
