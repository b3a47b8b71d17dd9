//! The official MCAP conformance suite: for every file, the schemas, channels, messages,
//! attachments and metadata physquant's reader finds equal what the suite's .json lists.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use physquant::mcapio::McapSource;
use serde_json::Value;

fn suite_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/fixtures/mcap_conformance")
}

/// Every .mcap of the suite, sorted.
fn suite_files() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(suite_dir())
        .expect("the conformance suite is at ../shared/fixtures/mcap_conformance")
        .flat_map(|d| std::fs::read_dir(d.unwrap().path()).into_iter().flatten())
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    files.sort();
    files
}

fn field<'a>(rec: &'a Value, name: &str) -> &'a Value {
    rec["fields"]
        .as_array()
        .and_then(|f| f.iter().find(|kv| kv[0] == name))
        .map(|kv| &kv[1])
        .unwrap_or_else(|| panic!("record {rec} has no field {name}"))
}

fn num(v: &Value) -> u64 {
    v.as_str()
        .expect("integers are strings")
        .parse()
        .expect("integer")
}

fn bytes(v: &Value) -> Vec<u8> {
    v.as_array()
        .expect("bytes are arrays")
        .iter()
        .map(|b| num(b) as u8)
        .collect()
}

fn string_map(v: &Value) -> BTreeMap<String, String> {
    v.as_object()
        .expect("maps are objects")
        .iter()
        .map(|(k, v)| (k.clone(), v.as_str().expect("string value").to_owned()))
        .collect()
}

#[derive(Debug, Default, PartialEq)]
struct Found {
    schemas: BTreeMap<u16, (String, String, Vec<u8>)>,
    channels: BTreeMap<u16, (u16, String, String, BTreeMap<String, String>)>,
    messages: Vec<(u16, u32, u64, u64, Vec<u8>)>,
    attachments: Vec<(String, String, u64, u64, Vec<u8>)>,
    metadata: Vec<(String, BTreeMap<String, String>)>,
}

fn expected(json: &Value) -> Found {
    let mut f = Found::default();
    for rec in json["records"].as_array().expect("records") {
        match rec["type"].as_str().expect("type") {
            "Schema" => {
                let id = num(field(rec, "id")) as u16;
                f.schemas.insert(
                    id,
                    (
                        field(rec, "name").as_str().unwrap().to_owned(),
                        field(rec, "encoding").as_str().unwrap().to_owned(),
                        bytes(field(rec, "data")),
                    ),
                );
            }
            "Channel" => {
                let id = num(field(rec, "id")) as u16;
                f.channels.insert(
                    id,
                    (
                        num(field(rec, "schema_id")) as u16,
                        field(rec, "topic").as_str().unwrap().to_owned(),
                        field(rec, "message_encoding").as_str().unwrap().to_owned(),
                        string_map(field(rec, "metadata")),
                    ),
                );
            }
            "Message" => f.messages.push((
                num(field(rec, "channel_id")) as u16,
                num(field(rec, "sequence")) as u32,
                num(field(rec, "log_time")),
                num(field(rec, "publish_time")),
                bytes(field(rec, "data")),
            )),
            "Attachment" => f.attachments.push((
                field(rec, "name").as_str().unwrap().to_owned(),
                field(rec, "media_type").as_str().unwrap().to_owned(),
                num(field(rec, "log_time")),
                num(field(rec, "create_time")),
                bytes(field(rec, "data")),
            )),
            "Metadata" => f.metadata.push((
                field(rec, "name").as_str().unwrap().to_owned(),
                string_map(field(rec, "metadata")),
            )),
            _ => {}
        }
    }
    f
}

fn found(src: &McapSource) -> Found {
    let mut f = Found::default();
    for s in src.schemas() {
        f.schemas
            .insert(s.id, (s.name.clone(), s.encoding.clone(), s.data.clone()));
    }
    for c in src.channels() {
        f.channels.insert(
            c.id,
            (
                c.schema_id,
                c.topic.clone(),
                c.message_encoding.clone(),
                c.metadata.clone(),
            ),
        );
    }
    for loc in src.messages() {
        let m = src.read(loc).expect("message reads");
        f.messages.push((
            m.channel.id,
            m.sequence,
            m.log_time,
            m.publish_time,
            m.data.to_vec(),
        ));
    }
    for a in src.attachments() {
        f.attachments.push((
            a.name.clone(),
            a.media_type.clone(),
            a.log_time,
            a.create_time,
            src.read_attachment(a).expect("attachment reads").to_vec(),
        ));
    }
    for m in src.metadata() {
        f.metadata.push((m.name.clone(), m.metadata.clone()));
    }
    f
}

#[test]
fn every_conformance_file_reads_exactly_as_listed() {
    let files = suite_files();
    assert_eq!(files.len(), 416, "the suite has 416 files");
    let mut failures = Vec::new();
    for mcap in &files {
        let json: Value =
            serde_json::from_slice(&std::fs::read(mcap.with_extension("json")).unwrap()).unwrap();
        let want = expected(&json);
        match McapSource::open(mcap) {
            Err(e) => failures.push(format!("{}: {e}", mcap.display())),
            Ok(src) => {
                if !src.warnings().is_empty() {
                    failures.push(format!("{}: warnings {:?}", mcap.display(), src.warnings()));
                }
                let got = found(&src);
                if got != want {
                    failures.push(format!(
                        "{}:\n  want {want:?}\n  got  {got:?}",
                        mcap.display()
                    ));
                }
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} files differ:\n{}",
        failures.len(),
        files.len(),
        failures.join("\n")
    );
}

#[test]
fn a_messages_length_read_from_the_index_is_its_length() {
    // Every layout of the suite (chunked or not, with and without indexes, padding, ...):
    // the length from the catalog alone is the message's data length, or an upper bound for
    // the message before a schema or channel record inside a chunk (at most one per record).
    let files = suite_files();
    let (mut exact, mut over) = (0usize, 0usize);
    for mcap in &files {
        let src = McapSource::open(mcap).unwrap();
        let records = src.channels().count() + src.channels().filter(|c| c.schema_id != 0).count();
        let mut over_here = 0;
        for loc in src.messages() {
            let got = src.data_len(loc).expect("a length");
            let want = src.read(loc).unwrap().data.len() as u64;
            assert!(got >= want, "{}: {got} < {want}", mcap.display());
            if got == want {
                exact += 1;
            } else {
                over_here += 1;
            }
        }
        assert!(
            over_here <= records,
            "{}: {over_here} lengths over",
            mcap.display()
        );
        over += over_here;
    }
    assert!(
        exact > 1000 && over < exact / 10,
        "{exact} exact, {over} over"
    );
}
