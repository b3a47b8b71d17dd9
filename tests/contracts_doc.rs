//! docs/contracts.md names every contract the code keeps: each warning code and stage, each
//! key of the summary, each result channel, each viewer entity path.

use physquant::contracts::run::topics;
use physquant::contracts::{Summary, WarningCode, WarningStage};
use physquant::viewer::paths;

fn doc() -> String {
    std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/contracts.md"),
    )
    .expect("docs/contracts.md")
}

fn missing<'a>(doc: &str, names: impl IntoIterator<Item = &'a str>) -> Vec<&'a str> {
    names
        .into_iter()
        .filter(|n| !doc.contains(&format!("`{n}`")) && !doc.contains(&format!("`{n}/")))
        .collect()
}

#[test]
fn the_contracts_page_names_every_warning_summary_key_channel_and_entity() {
    let d = doc();
    let codes = missing(&d, WarningCode::ALL.iter().map(|c| c.name()));
    assert!(
        codes.is_empty(),
        "warning codes not in docs/contracts.md: {codes:?}"
    );
    let stages = missing(&d, WarningStage::ALL.iter().map(|s| s.name()));
    assert!(
        stages.is_empty(),
        "warning stages not in docs/contracts.md: {stages:?}"
    );
    let summary: Summary = serde_json::from_value(serde_json::json!({
        "capture": "c", "backend": "geometry", "frames_used": [], "tools": [],
        "parsed": false, "warnings": [], "timings_ms": {}
    }))
    .unwrap();
    let value = serde_json::to_value(&summary).unwrap();
    let keys: Vec<&str> = value
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .collect();
    assert!(keys.len() >= 20, "{keys:?}");
    let keys = missing(&d, keys);
    assert!(
        keys.is_empty(),
        "summary keys not in docs/contracts.md: {keys:?}"
    );
    let channels = missing(
        &d,
        [
            topics::DETECTION,
            topics::DETECTION_INFO,
            topics::MASK,
            topics::SCALE,
            topics::PROMPT_IMAGE,
            topics::CROSS_SECTION,
            topics::VLM,
            topics::ESTIMATE,
            topics::WARNINGS,
            topics::GRASP,
            physquant::trial::topics::RECORD,
            physquant::trial::topics::TELEMETRY,
            physquant::trial::topics::JOINT_STATES,
            physquant::trial::topics::CURRENT,
            physquant::trial::topics::EVENTS,
        ],
    );
    assert!(
        channels.is_empty(),
        "result channels not in docs/contracts.md: {channels:?}"
    );
    let entities = missing(
        &d,
        [
            paths::CAMERA,
            paths::RGB,
            paths::DEPTH,
            paths::MASK,
            paths::DETECTION,
            paths::SCALE_AXES,
            paths::OBJECT_POINTS,
            paths::OBJECT_BOX,
            paths::CROSS_SECTION,
            paths::VLM,
            paths::GEOMETRY,
            paths::PROMPT,
            paths::MASS,
            paths::MASS_PER_FRAME,
            paths::WARNINGS,
            paths::GRASP,
            paths::OBJECT_PRIMITIVE,
            paths::OBJECT_FREE_SPACE,
        ],
    );
    assert!(
        entities.is_empty(),
        "entity paths not in docs/contracts.md: {entities:?}"
    );
}
