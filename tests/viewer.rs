//! What the viewer receives: the entity paths and timelines of the viewer contract, logged
//! into an in-memory recording.

use std::collections::BTreeSet;
use std::path::Path;

use physquant::capture::{Capture, CaptureOptions};
use physquant::pipeline::{self, Recorder, ReplaySettings};
use physquant::viewer::{paths, Viewer, ViewerRecorder};
use rerun::log::{Chunk, LogMsg};

/// What a replay logged: entity paths (each with the components logged to it), timeline
/// names, the number of blueprint messages, and every value on the `log_time` timeline.
type Logged = (
    std::collections::BTreeMap<String, BTreeSet<String>>,
    BTreeSet<String>,
    usize,
    Vec<i64>,
);

fn record(capture: &Path) -> Logged {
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
    let mut entities = std::collections::BTreeMap::<String, BTreeSet<String>>::new();
    let mut timelines = BTreeSet::new();
    let mut blueprints = 0;
    let mut log_times = Vec::new();
    for msg in storage.take() {
        if let LogMsg::ArrowMsg(store, arrow) = &msg {
            if store.kind() == rerun::StoreKind::Blueprint {
                blueprints += 1;
                continue;
            }
            let chunk = Chunk::from_arrow_msg(arrow).unwrap();
            let components = entities.entry(chunk.entity_path().to_string()).or_default();
            for d in chunk.component_descriptors() {
                components.insert(d.to_string());
            }
            for (t, col) in chunk.timelines() {
                timelines.insert(t.as_str().to_owned());
                if t.as_str() == "log_time" {
                    log_times.extend_from_slice(col.times_raw());
                }
            }
        }
    }
    (entities, timelines, blueprints, log_times)
}

#[test]
fn a_replay_logs_every_entity_of_the_contract_on_frame_and_log_time() {
    let glass = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/glass.mcap");
    let (entities, timelines, blueprints, log_times) = record(&glass);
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
            entities.contains_key(&format!("/{path}")),
            "{path} is not logged; logged: {:?}",
            entities.keys()
        );
    }
    // Each entity holds the archetype the viewer contract names for it (not merely something).
    let kinds: [(&str, &[&str]); 13] = [
        (
            paths::CAMERA,
            &[
                "Pinhole:image_from_camera",
                "Pinhole:resolution",
                "Transform3D:translation",
            ],
        ),
        (paths::RGB, &["EncodedImage:blob"]),
        // At the sensor's own resolution, placed on the color image by a scale.
        (
            paths::DEPTH,
            &[
                "DepthImage:buffer",
                "DepthImage:format",
                "DepthImage:meter",
                "Transform3D:scale",
                "Transform3D:translation",
            ],
        ),
        // The mask's bounding box, placed on the color image by a translation.
        (
            paths::MASK,
            &["SegmentationImage:buffer", "Transform3D:translation"],
        ),
        (paths::DETECTION, &["Boxes2D:half_sizes", "Boxes2D:labels"]),
        (
            paths::SCALE_AXES,
            // The lengths label points at the axes' ends (a strip's label sits where the
            // two cross).
            &[
                "LineStrips2D:strips",
                "Points2D:positions",
                "Points2D:labels",
            ],
        ),
        (paths::OBJECT_POINTS, &["Points3D:positions"]),
        (paths::OBJECT_BOX, &["Boxes3D:half_sizes", "Boxes3D:labels"]),
        (paths::CROSS_SECTION, &["EncodedImage:blob"]),
        ("stages/prompt/scale_estimation", &["EncodedImage:blob"]),
        ("stages/vlm/mass", &["TextDocument:text"]),
        (paths::MASS, &["Scalars:scalars"]),
        (paths::WARNINGS, &["TextLog:text", "TextLog:level"]),
    ];
    for (path, want) in kinds {
        let got = entities
            .get(&format!("/{path}"))
            .unwrap_or_else(|| panic!("{path} is not logged"));
        for c in want {
            assert!(got.contains(*c), "{path} has no {c}: {got:?}");
        }
    }
    // Only the two timelines of the contract: no wall clock, no tick counter.
    assert_eq!(
        timelines,
        BTreeSet::from(["frame".to_owned(), "log_time".to_owned()]),
        "timelines"
    );
    // `log_time` is the capture's own (the SDK's wall-clock timeline has the same name): every
    // value lies inside the capture's time span, not at the time the test ran.
    let src = physquant::mcapio::McapSource::open(&glass).unwrap();
    let (start, end) = src.time_span().unwrap();
    assert!(!log_times.is_empty(), "nothing on log_time");
    for t in &log_times {
        assert!(
            (start as i64..=end as i64).contains(t),
            "log_time {t} is outside the capture's {start}..{end}"
        );
    }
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
        let fresh = blueprint_contents(&tmp.join(&name));
        let old = blueprint_contents(&committed.join(&name));
        for part in [
            "\"camera\"",
            "\"world\"",
            "\"mass\"",
            "\"warnings\"",
            "world/camera/rgb/**",
        ] {
            assert!(fresh.contains(part), "{name}: no {part} in {fresh}");
        }
        // The same views, containers, origins, contents and panel states; only the random ids
        // of views and containers differ between two writes.
        assert_eq!(
            fresh, old,
            "{name}: the committed layout differs from `physquant layout`"
        );
    }
}

/// A layout file's blueprint as a tree, ids aside: from the viewport's root container down,
/// each container's kind, shares and children in order, each view's class, name, origin and
/// contents; and the panels' states.
fn blueprint_contents(path: &Path) -> String {
    use std::collections::BTreeMap;
    // Entity path -> component -> the debug text of its values.
    let mut entities: BTreeMap<String, BTreeMap<String, String>> = BTreeMap::new();
    for msg in crate::common::decode_rrd(path) {
        let LogMsg::ArrowMsg(store, arrow) = &msg else {
            continue;
        };
        assert_eq!(
            store.kind(),
            rerun::StoreKind::Blueprint,
            "{}",
            path.display()
        );
        let chunk = Chunk::from_arrow_msg(arrow).unwrap();
        let entry = entities.entry(chunk.entity_path().to_string()).or_default();
        for (descr, list) in chunk.components().iter() {
            entry.insert(descr.to_string(), format!("{:?}", list.list_array));
        }
    }
    let strings =
        |v: &str| -> Vec<String> { v.split('"').skip(1).step_by(2).map(str::to_owned).collect() };
    // The values of an array's debug text: one per line.
    let numbers = |v: &str| -> Vec<String> {
        v.lines()
            .map(|l| l.trim().trim_end_matches(','))
            .filter(|t| t.parse::<f64>().is_ok())
            .map(str::to_owned)
            .collect()
    };
    fn describe(
        path: &str,
        e: &BTreeMap<String, BTreeMap<String, String>>,
        strings: &dyn Fn(&str) -> Vec<String>,
        numbers: &dyn Fn(&str) -> Vec<String>,
    ) -> String {
        let Some(c) = e.get(path) else {
            return format!("missing {path}");
        };
        let get = |k: &str| c.get(k).cloned().unwrap_or_default();
        if path.starts_with("/container/") {
            let children: Vec<String> = strings(&get("ContainerBlueprint:contents"))
                .iter()
                .map(|p| describe(p, e, strings, numbers))
                .collect();
            format!(
                "container(kind {:?}, columns {:?}, rows {:?}, [{}])",
                numbers(&get("ContainerBlueprint:container_kind")),
                numbers(&get("ContainerBlueprint:col_shares")),
                numbers(&get("ContainerBlueprint:row_shares")),
                children.join(", ")
            )
        } else {
            let query = e
                .get(&format!("{path}/ViewContents"))
                .and_then(|q| q.get("ViewContents:query"))
                .map(|q| strings(q))
                .unwrap_or_default();
            format!(
                "view({:?} {:?} at {:?}, {query:?})",
                strings(&get("ViewBlueprint:class_identifier")),
                strings(&get("ViewBlueprint:display_name")),
                strings(&get("ViewBlueprint:space_origin")),
            )
        }
    }
    let root = entities
        .get("/viewport")
        .and_then(|v| v.get("ViewportBlueprint:root_container"))
        .expect("a viewport with a root container");
    let bytes: Vec<u8> = numbers(root)
        .iter()
        .filter_map(|n| n.parse().ok())
        .collect();
    assert_eq!(bytes.len(), 16, "{root}");
    let hex: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
    let uuid = format!(
        "{}-{}-{}-{}-{}",
        &hex[..8],
        &hex[8..12],
        &hex[12..16],
        &hex[16..20],
        &hex[20..]
    );
    let mut out = describe(&format!("/container/{uuid}"), &entities, &strings, &numbers);
    for panel in ["/blueprint_panel", "/selection_panel", "/time_panel"] {
        let state = entities
            .get(panel)
            .map(|c| c.values().cloned().collect::<Vec<_>>().join(","));
        out.push_str(&format!("; {panel} {:?}", state.map(|s| numbers(&s))));
    }
    out
}
