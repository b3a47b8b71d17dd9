//! `physquant eval`: PhysQuantAgent's evaluation over a set of captures with ground truth, for
//! every configuration of a cross product (backends or profiles × tools × frame counts ×
//! prompt sets).
//!
//! Each (sample, configuration) is one job; its result is one line of `results.jsonl`,
//! written and flushed as it finishes, so an interrupted evaluation keeps every finished line
//! and `--resume` redoes none of them. `--shard I/N` keeps the jobs whose hash falls in shard
//! I; `merge` reads the lines of many folders. The summary, the report and the plots are
//! computed from the lines alone, sorted, so a merged evaluation gives the same summary as an
//! unsharded one.

pub mod metrics;
pub mod report;
pub mod run;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::contracts::model::Exchange;
use crate::contracts::{Backend, PromptSet, ToolsSetting};

/// One capture with its truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    /// The capture, as the manifest names it (relative to the manifest).
    pub capture: String,
    /// Where it is on disk.
    #[serde(skip)]
    pub path: PathBuf,
    pub object: Option<String>,
    pub mass_kg: f64,
    pub roi: Option<[f64; 4]>,
    pub point: Option<[f64; 2]>,
    pub category: Option<String>,
    /// True extents, sorted descending, metres.
    pub size_m: Option<[f64; 3]>,
}

/// See [`ConfigSpec::order`].
pub type OrderKey = (
    String,
    Option<String>,
    String,
    usize,
    Option<PromptSet>,
    String,
);

/// One configuration of the cross product.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct ConfigSpec {
    /// The backend or the profile named on the command line ("geometry", "openai",
    /// "profile:qwen").
    pub source: String,
    pub backend: Backend,
    pub model: Option<String>,
    pub tools: String,
    pub frames: Option<usize>,
    /// The prompt set (null for the geometry backend, which sends none).
    pub prompts: Option<PromptSet>,
}

impl ConfigSpec {
    /// A short readable name: `openai:qwen3-vl tools=auto frames=15 prompts=paper`.
    pub fn name(&self) -> String {
        let mut s = self.source.clone();
        if let Some(m) = &self.model {
            s.push_str(&format!(":{m}"));
        }
        s.push_str(&format!(" tools={}", self.tools));
        s.push_str(&format!(
            " frames={}",
            self.frames.map(|f| f.to_string()).unwrap_or("15".into())
        ));
        if let Some(p) = self.prompts {
            s.push_str(&format!(" prompts={p}"));
        }
        s
    }

    /// The order of reports and summaries: source, model, tools, then the frame count as a
    /// number (5 before 15), then the prompt set; the name last, so that no two tie.
    pub fn order(&self) -> OrderKey {
        (
            self.source.clone(),
            self.model.clone(),
            self.tools.clone(),
            self.frames.unwrap_or(crate::pipeline::sample::PAPER_FRAMES),
            self.prompts,
            self.name(),
        )
    }

    /// A stable identifier: the first 12 hex digits of the SHA-256 of its name.
    pub fn id(&self) -> String {
        digest(&self.name())[..12].to_owned()
    }

    pub fn tools_setting(&self) -> ToolsSetting {
        crate::contracts::ToolsSetting::parse(&self.tools).unwrap_or_default()
    }
}

pub fn digest(s: &str) -> String {
    digest_bytes(s.as_bytes())
}

/// SHA-256 of bytes, in hex.
pub fn digest_bytes(b: &[u8]) -> String {
    crate::contracts::model::sha256_hex(b)
}

/// The shard of a job: a hash of the capture and the configuration, modulo `n`.
pub fn shard_of(capture: &str, config_id: &str, n: u32) -> u32 {
    let d = Sha256::digest(format!("{capture}\n{config_id}").as_bytes());
    let v = u64::from_le_bytes([d[0], d[1], d[2], d[3], d[4], d[5], d[6], d[7]]);
    (v % n.max(1) as u64) as u32
}

/// One line of `results.jsonl`: one sample under one configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResultLine {
    pub capture: String,
    /// Where the capture was read from (for replaying the worst samples).
    pub path: String,
    pub roi: Option<[f64; 4]>,
    pub point: Option<[f64; 2]>,
    pub object: Option<String>,
    pub category: Option<String>,
    pub config_id: String,
    pub config: ConfigSpec,
    /// The estimate (null when no mass was parsed).
    pub mass_kg: Option<f64>,
    pub true_mass_kg: f64,
    pub parsed: bool,
    /// min(m/m̂, m̂/m); null when unparsed.
    pub mnre: Option<f64>,
    /// Why the sample has no estimate (the replay failed, or the server never answered a
    /// call: then `lost`), else null.
    pub error: Option<String>,
    /// The server never answered one of the sample's model calls (a timeout, a failure, a
    /// dropped connection, a spent quota): not a result of the model, counted apart from
    /// MnRE and redone by `eval --resume`.
    #[serde(default)]
    pub lost: bool,
    /// The 3D size, sorted descending (m).
    pub size_m: Option<[f64; 3]>,
    pub true_size_m: Option<[f64; 3]>,
    /// Mean relative error of the three sorted extents against the truth.
    pub size_error: Option<f64>,
    pub warnings: Vec<String>,
    pub elapsed_ms: u64,
    /// The model exchanges (so the worst samples can be replayed offline for the viewer).
    #[serde(default)]
    pub exchanges: Vec<Exchange>,
}

impl ResultLine {
    /// The job's key.
    pub fn key(&self) -> (String, String) {
        (self.capture.clone(), self.config_id.clone())
    }
}

/// `size_m` of a manifest or capture: three sorted extents, or D,H (a round shape: D, D, H)
/// or D (a sphere).
pub fn sorted_size(v: &[f64]) -> Option<[f64; 3]> {
    let mut e = match v {
        [a, b, c] => [*a, *b, *c],
        [d, h] => [*d, *d, *h],
        [d] => [*d, *d, *d],
        _ => return None,
    };
    if e.iter().any(|x| !x.is_finite() || *x <= 0.0) {
        return None;
    }
    e.sort_by(|a, b| b.total_cmp(a));
    Some(e)
}

#[derive(Debug, Deserialize)]
struct ManifestRow {
    #[serde(alias = "capture")]
    path: String,
    #[serde(default)]
    object: Option<String>,
    mass_kg: f64,
    #[serde(default)]
    roi: Option<serde_json::Value>,
    #[serde(default)]
    point: Option<serde_json::Value>,
    #[serde(default)]
    category: Option<String>,
    #[serde(default)]
    size_m: Option<serde_json::Value>,
}

/// Why a manifest (or a folder of captures) gives no samples. `at` is the place of the line
/// or row (`FILE:LINE`).
#[derive(Debug, thiserror::Error)]
pub enum ManifestError {
    #[error("cannot read the {what} {}: {error}", path.display())]
    Unreadable {
        what: &'static str,
        path: PathBuf,
        error: std::io::Error,
    },
    /// A line or row that is not a sample.
    #[error("{at}: {problem}")]
    Row { at: String, problem: String },
    #[error("{name} lists no captures")]
    Empty { name: String },
    #[error("{} holds no capture with a mass_kg in its metadata", dir.display())]
    NoMasses { dir: PathBuf },
}

fn bad_row(at: &str, problem: impl Into<String>) -> ManifestError {
    ManifestError::Row {
        at: at.to_owned(),
        problem: problem.into(),
    }
}

/// Numbers from a JSON list or a "a,b,c" string.
fn numbers(v: &serde_json::Value, field: &str, at: &str) -> Result<Vec<f64>, ManifestError> {
    let parsed: Option<Vec<f64>> = match v {
        serde_json::Value::Array(a) => a.iter().map(serde_json::Value::as_f64).collect(),
        serde_json::Value::String(s) if s.trim().is_empty() => Some(Vec::new()),
        serde_json::Value::String(s) => s.split(',').map(|x| x.trim().parse().ok()).collect(),
        serde_json::Value::Null => Some(Vec::new()),
        _ => None,
    };
    parsed.ok_or_else(|| {
        bad_row(
            at,
            format!("`{field}` must be a list of numbers or \"a,b,...\""),
        )
    })
}

fn sample_of(row: ManifestRow, base: &Path, at: &str) -> Result<Sample, ManifestError> {
    if !row.mass_kg.is_finite() || row.mass_kg <= 0.0 {
        return Err(bad_row(at, "`mass_kg` must be a positive number"));
    }
    let roi = match &row.roi {
        Some(v) => match numbers(v, "roi", at)?.as_slice() {
            [] => None,
            [a, b, c, d] => Some([*a, *b, *c, *d]),
            _ => return Err(bad_row(at, "`roi` needs four numbers x0,y0,x1,y1")),
        },
        None => None,
    };
    let point = match &row.point {
        Some(v) => match numbers(v, "point", at)?.as_slice() {
            [] => None,
            [u, v] => Some([*u, *v]),
            _ => return Err(bad_row(at, "`point` needs two numbers u,v")),
        },
        None => None,
    };
    let size_m = match &row.size_m {
        Some(v) => {
            let n = numbers(v, "size_m", at)?;
            if n.is_empty() {
                None
            } else {
                Some(sorted_size(&n).ok_or_else(|| {
                    bad_row(at, "`size_m` needs 1 to 3 positive lengths in metres")
                })?)
            }
        }
        None => None,
    };
    Ok(Sample {
        path: base.join(&row.path),
        capture: row.path,
        object: row.object.filter(|o| !o.is_empty()),
        mass_kg: row.mass_kg,
        roi,
        point,
        category: row.category.filter(|c| !c.is_empty()),
        size_m,
    })
}

/// The rows of a CSV manifest (header row first; a spreadsheet's byte-order mark, CRLF line
/// ends, quoted fields with commas, quotes and newlines, `#` comment lines and empty rows are
/// all read), each with its place for messages (`FILE:LINE`).
fn csv_rows(text: &str, name: &str) -> Result<Vec<(String, ManifestRow)>, ManifestError> {
    let mut rdr = csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        .flexible(true)
        .from_reader(text.as_bytes());
    let headers = rdr
        .headers()
        .map_err(|e| bad_row(name, format!("cannot read the header row: {e}")))?
        .clone();
    let column = |k: &str| headers.iter().position(|h| h.eq_ignore_ascii_case(k));
    let path_col = column("path")
        .or_else(|| column("capture"))
        .ok_or_else(|| {
            bad_row(
                name,
                format!(
                    "the header row has no `path` column (it names: {})",
                    headers.iter().collect::<Vec<_>>().join(", ")
                ),
            )
        })?;
    let mut out = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| bad_row(name, e.to_string()))?;
        if rec.iter().all(str::is_empty) {
            continue;
        }
        let line = rec.position().map_or(0, |p| p.line());
        let at = format!("{name}:{line}");
        let get = |i: Option<usize>| i.and_then(|i| rec.get(i)).filter(|v| !v.is_empty());
        let text_of = |k: &str| get(column(k)).map(|v| serde_json::Value::String(v.to_owned()));
        let path = get(Some(path_col))
            .ok_or_else(|| bad_row(&at, format!("column {} (`path`) is empty", path_col + 1)))?;
        let mass_col = column("mass_kg");
        let mass_kg = match get(mass_col) {
            None => {
                return Err(bad_row(
                    &at,
                    format!(
                        "column {} (`mass_kg`) is empty",
                        mass_col.map_or("missing".to_owned(), |c| (c + 1).to_string())
                    ),
                ))
            }
            Some(v) => v.parse::<f64>().map_err(|_| {
                bad_row(
                    &at,
                    format!(
                        "column {} (`mass_kg`): {v:?} is not a number",
                        mass_col.map_or(0, |c| c + 1)
                    ),
                )
            })?,
        };
        let row = ManifestRow {
            path: path.to_owned(),
            object: get(column("object")).map(str::to_owned),
            mass_kg,
            roi: text_of("roi"),
            point: text_of("point"),
            category: get(column("category")).map(str::to_owned),
            size_m: text_of("size_m"),
        };
        out.push((at, row));
    }
    Ok(out)
}

/// Reads a manifest: JSONL (one object per line) or CSV with a header row.
pub fn read_manifest(path: &Path) -> Result<Vec<Sample>, ManifestError> {
    let text = std::fs::read_to_string(path).map_err(|error| ManifestError::Unreadable {
        what: "manifest",
        path: path.to_owned(),
        error,
    })?;
    // Spreadsheets' "CSV UTF-8" (and some editors) start the file with a byte-order mark.
    let text = text.strip_prefix('\u{feff}').unwrap_or(&text);
    let base = path.parent().unwrap_or(Path::new("."));
    let name = path.display().to_string();
    let csv = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("csv"));
    let rows = if csv {
        csv_rows(text, &name)?
    } else {
        let mut rows = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let at = format!("{name}:{}", i + 1);
            if line.trim().is_empty() || line.trim_start().starts_with('#') {
                continue;
            }
            rows.push((
                at.clone(),
                serde_json::from_str(line).map_err(|e| bad_row(&at, e.to_string()))?,
            ));
        }
        rows
    };
    let out = rows
        .into_iter()
        .map(|(at, row)| sample_of(row, base, &at))
        .collect::<Result<Vec<_>, _>>()?;
    if out.is_empty() {
        return Err(ManifestError::Empty { name });
    }
    Ok(out)
}

/// The captures of a folder whose `physquant.capture` metadata holds `mass_kg`; the others
/// are returned by name, to be reported.
pub fn read_dir(dir: &Path) -> Result<(Vec<Sample>, Vec<String>), ManifestError> {
    let paths = crate::mcapio::files_in(dir).map_err(|error| ManifestError::Unreadable {
        what: "folder",
        path: dir.to_owned(),
        error,
    })?;
    let (mut out, mut skipped) = (Vec::new(), Vec::new());
    for p in paths {
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let meta = crate::mcapio::McapSource::open(&p).ok().and_then(|s| {
            s.metadata_named(crate::contracts::capture::CAPTURE_METADATA)
                .map(|m| crate::contracts::CaptureMeta::from_map(&m.metadata, &mut Vec::new()))
        });
        match meta {
            Some(m) if m.mass_kg.is_some_and(|k| k > 0.0) => out.push(Sample {
                capture: name,
                path: p.clone(),
                object: m.object.clone(),
                mass_kg: m.mass_kg.unwrap_or_default(),
                roi: None,
                point: None,
                category: m.category.clone(),
                size_m: m.size_m.as_deref().and_then(sorted_size),
            }),
            _ => skipped.push(format!(
                "{}: no mass_kg in its physquant.capture metadata",
                p.display()
            )),
        }
    }
    if out.is_empty() {
        return Err(ManifestError::NoMasses {
            dir: dir.to_owned(),
        });
    }
    Ok((out, skipped))
}

#[cfg(test)]
mod tests {
    #[test]
    fn configurations_are_ordered_by_their_frame_count_as_a_number() {
        let spec = |f: usize| super::ConfigSpec {
            source: "geometry".into(),
            backend: crate::contracts::Backend::Geometry,
            model: None,
            tools: "auto".into(),
            frames: Some(f),
            prompts: None,
        };
        let mut v = [spec(15), spec(5), spec(1), spec(10)];
        v.sort_by_key(|c| c.order());
        let frames: Vec<usize> = v.iter().filter_map(|c| c.frames).collect();
        assert_eq!(frames, [1, 5, 10, 15]);
    }

    use super::*;

    #[test]
    fn manifests_read_as_csv_and_jsonl() {
        let dir = std::env::temp_dir().join(format!("pq-manifest-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let csv = dir.join("m.csv");
        std::fs::write(
            &csv,
            "path,object,mass_kg,roi,category,size_m\na.mcap,mug,0.35,\"10,20,30,40\",kitchen,\"0.08,0.1\"\n",
        )
        .unwrap();
        let s = read_manifest(&csv).unwrap();
        assert_eq!(s[0].roi, Some([10.0, 20.0, 30.0, 40.0]));
        assert_eq!(s[0].size_m, Some([0.1, 0.08, 0.08]));
        assert_eq!(s[0].path, dir.join("a.mcap"));
        let jl = dir.join("m.jsonl");
        std::fs::write(
            &jl,
            "{\"capture\": \"b.mcap\", \"object\": \"box\", \"mass_kg\": 0.2, \"roi\": [1, 2, 3, 4]}\n",
        )
        .unwrap();
        let s = read_manifest(&jl).unwrap();
        assert_eq!(s[0].capture, "b.mcap");
        std::fs::write(&jl, "{\"path\": \"b.mcap\", \"mass_kg\": -1}\n").unwrap();
        let e = read_manifest(&jl).unwrap_err();
        assert!(
            matches!(&e, ManifestError::Row { at, problem } if at.ends_with("m.jsonl:1") && problem.contains("`mass_kg`")),
            "{e:?}"
        );
        // A spreadsheet's CSV: byte-order mark, CRLF, a comment, an empty row, a quoted field
        // with a comma, a quote and a newline.
        std::fs::write(
            &csv,
            "\u{feff}path,object,mass_kg,roi\r\n# measured on the kitchen scale\r\n,,,\r\na.mcap,\"mug, \"\"blue\"\"\r\nlarge\",0.35,\"1, 2, 3, 4\"\r\n",
        )
        .unwrap();
        let s = read_manifest(&csv).unwrap();
        assert_eq!(s.len(), 1);
        assert_eq!(s[0].object.as_deref(), Some("mug, \"blue\"\r\nlarge"));
        assert_eq!(s[0].roi, Some([1.0, 2.0, 3.0, 4.0]));
        // A bad value: the row's line and the column, by number and name.
        std::fs::write(
            &csv,
            "path,object,mass_kg\nb.mcap,box,0.2\nc.mcap,cup,heavy\n",
        )
        .unwrap();
        let e = read_manifest(&csv).unwrap_err().to_string();
        assert!(
            e.ends_with("m.csv:3: column 3 (`mass_kg`): \"heavy\" is not a number"),
            "{e}"
        );
        std::fs::write(&csv, "capture,mass_kg\nd.mcap,0.1\n").unwrap();
        assert_eq!(read_manifest(&csv).unwrap()[0].capture, "d.mcap");
        std::fs::write(&csv, "file,mass_kg\nd.mcap,0.1\n").unwrap();
        let e = read_manifest(&csv).unwrap_err().to_string();
        assert!(
            e.contains("no `path` column (it names: file, mass_kg)"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn shards_partition_the_jobs() {
        let n = 3;
        let mut counts = [0; 3];
        for i in 0..300 {
            counts[shard_of(&format!("c{i}.mcap"), "abc", n) as usize] += 1;
        }
        assert!(counts.iter().all(|c| *c > 70), "{counts:?}");
        // Shards run on different machines and builds: the assignment is pinned to its
        // definition (SHA-256 of "capture\nconfig", first 8 bytes little-endian, mod n),
        // computed here by another implementation (Python's hashlib).
        assert_eq!(shard_of("x", "y", 3), 0);
        assert_eq!(shard_of("mug.mcap", "3f2a9c", 32), 22);
        assert_eq!(shard_of("c7.mcap", "abc", 5), 0);
        assert_eq!(shard_of("c7.mcap", "abc", 0), 0, "n = 0 is one shard");
    }
}
