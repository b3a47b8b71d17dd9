//! The bad-input matrix: every bad input the issues have named that this project can make
//! here, one row each, with the exit code it must give and the words its message must hold
//! (exit codes: 1 error, 2 bad arguments, 3 finished with warnings).

use std::path::{Path, PathBuf};
use std::time::Duration;

use crate::common::server::{chat_completion, Response, Server};

struct Row {
    what: &'static str,
    args: Vec<String>,
    exit: i32,
    /// Words the stderr must hold, all of them.
    words: Vec<&'static str>,
}

fn recording(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("recordings")
        .join(name)
        .display()
        .to_string()
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> String {
    let p: PathBuf = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p.display().to_string()
}

fn row(what: &'static str, args: &[&str], exit: i32, words: &[&'static str]) -> Row {
    Row {
        what,
        args: args.iter().map(|s| s.to_string()).collect(),
        exit,
        words: words.to_vec(),
    }
}

#[test]
fn every_bad_input_gets_its_exit_code_and_says_what_is_wrong() {
    let tmp = crate::common::TempDir::new("bad-inputs");
    let dir = tmp.path();
    let mug = std::fs::read(recording("mug.mcap")).unwrap();
    let cut = write(dir, "cut.mcap", &mug[..mug.len() / 2]);
    let mut rng = physquant::geometry::Rng::new(11);
    let noise: Vec<u8> = (0..5000).map(|_| rng.next_u64() as u8).collect();
    let noise = write(dir, "noise.mcap", &noise);
    let empty = write(dir, "empty.mcap", b"");
    let text = write(dir, "notes.mcap", b"# not a recording\n");
    std::fs::create_dir_all(dir.join("folder.mcap")).unwrap();
    let folder = dir.join("folder.mcap").display().to_string();
    let unclosed = crate::common::fixtures()
        .join("mcap_edge/chunk_not_closed.mcap")
        .display()
        .to_string();
    let bag = crate::common::fixtures()
        .join("ros2/rosbag2/talker/talker.mcap")
        .display()
        .to_string();
    let broken_zip = write(dir, "broken.r3d", b"PK\x03\x04 not really a zip");
    let bad_toml = write(dir, "bad.toml", b"[profiles.p]\nbakend = \"openai\"\n");
    let mug = recording("mug.mcap");
    // A color image and a depth image that is zero (no depth) everywhere.
    let color = dir.join("color.png");
    image::RgbImage::from_pixel(64, 48, image::Rgb([100, 120, 140]))
        .save(&color)
        .unwrap();
    let depth = dir.join("depth.png");
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(64, 48)
        .save(&depth)
        .unwrap();
    let (color, depth) = (color.display().to_string(), depth.display().to_string());
    let no_depth = dir.join("no_depth.mcap").display().to_string();
    let o = crate::common::run_in(
        dir,
        &[
            "import", "frames", "--color", &color, "--depth", &depth, "--fx", "50", "--fy", "50",
            "--cx", "32", "--cy", "24", &no_depth,
        ],
    );
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );

    // Model servers that misbehave as real ones do.
    let garbage =
        Server::start(|_, _| Response::json(chat_completion("m", "¯\\_(ツ)_/¯ no idea", None)));
    let limited = Server::start(|_, _| {
        Response::status(429, "{\"error\": {\"message\": \"Rate limit reached\", \"type\": \"requests\", \"code\": \"rate_limit_exceeded\"}}")
            .with_header("retry-after", "0")
    });
    let slow = Server::start(|_, _| {
        Response::json(chat_completion("m", "Answer: 0.3 kg", None)).delayed(Duration::from_secs(3))
    });
    let model = |url: String| -> Vec<String> {
        [
            "--backend",
            "openai",
            "--base-url",
            &format!("{url}/v1"),
            "--model",
            "m",
            "--detector",
            "embedded",
            "--num-ctx",
            "32768",
            "--max-retries",
            "1",
            "--timeout-s",
            "0.5",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };

    let mut rows = vec![
        row(
            "a file cut in half",
            &["replay", &cut],
            3,
            &["truncated_file", "recovered"],
        ),
        row(
            "random bytes",
            &["replay", &noise],
            1,
            &["not an MCAP file", "noise.mcap"],
        ),
        row(
            "an empty file",
            &["replay", &empty],
            1,
            &["not an MCAP file", "0 bytes", "empty.mcap"],
        ),
        row(
            "a text file",
            &["inspect", &text],
            1,
            &["not an MCAP file", "notes.mcap"],
        ),
        row(
            "a directory",
            &["replay", &folder],
            1,
            &["Is a directory", "folder.mcap"],
        ),
        row(
            "a missing file",
            &["replay", "nowhere.mcap"],
            1,
            &["cannot open", "nowhere.mcap", "No such file"],
        ),
        row(
            "an unclosed chunk",
            &["replay", &unclosed],
            1,
            &[
                "never closed",
                "the writer did not finish this file",
                "chunk_not_closed.mcap",
            ],
        ),
        row(
            "a broken zip",
            &["import", "r3d", &broken_zip, "out.mcap"],
            1,
            &["not a Record3D export", "zip", "broken.r3d"],
        ),
        row(
            "a misspelt profile key",
            &["replay", &mug, "--config", &bad_toml, "--profile", "p"],
            2,
            &["bakend", "bad.toml"],
        ),
        row(
            "an unknown profile",
            &["replay", &mug, "--profile", "nope"],
            2,
            &["no profile \"nope\""],
        ),
        row(
            "a box outside the image",
            &["replay", &mug, "--roi", "5000,5000,6000,6000"],
            2,
            &["--roi", "outside the 640x480 image"],
        ),
        row(
            "a point outside the image",
            &["replay", &mug, "--point=-3,10"],
            2,
            &["--point", "outside"],
        ),
        row(
            "a malformed box",
            &["replay", &mug, "--roi", "1,2,3"],
            2,
            &["--roi"],
        ),
        row(
            "no frames asked for",
            &["replay", &mug, "--frames", "0"],
            2,
            &["--frames"],
        ),
        row(
            "missing intrinsics",
            &[
                "import", "frames", "--color", &color, "--depth", &depth, "x.mcap",
            ],
            1,
            &["no fx", "--fx --fy --cx --cy"],
        ),
        row(
            "zero depth everywhere",
            &["replay", &no_depth],
            1,
            &["too little depth", "no object found", "--roi"],
        ),
    ];
    rows.push(row(
        "a ROS 2 bag without camera images",
        &["replay", &bag],
        1,
        &[
            "not an RGB-D capture",
            "no color or depth image topic",
            "--color-topic",
            "talker.mcap",
        ],
    ));
    for (what, url, exit, words) in [
        (
            "a model that answers garbage",
            garbage.url(),
            3,
            vec!["mass_unparsed", "no \"Answer: X kg\""],
        ),
        (
            "a model that answers 429 forever",
            limited.url(),
            3,
            vec!["vlm_failed", "HTTP 429", "after 2 attempts"],
        ),
        (
            "a model slower than the timeout",
            slow.url(),
            3,
            vec!["vlm_failed", "timed out after 0.5 s"],
        ),
    ] {
        let mut args: Vec<String> = vec!["replay".into(), mug.clone()];
        args.extend(model(url));
        rows.push(Row {
            what,
            args,
            exit,
            words,
        });
    }

    let mut failures = Vec::new();
    for r in &rows {
        let args: Vec<&str> = r.args.iter().map(String::as_str).collect();
        let o = crate::common::run_in(dir, &args);
        let err = String::from_utf8_lossy(&o.stderr);
        let code = o.status.code();
        let missing: Vec<&&str> = r.words.iter().filter(|w| !err.contains(**w)).collect();
        if code != Some(r.exit) || !missing.is_empty() {
            failures.push(format!(
                "{}: exit {code:?} (want {}), missing {missing:?}\n{err}",
                r.what, r.exit
            ));
        }
        assert!(!err.contains("panicked"), "{}: {err}", r.what);
    }
    assert!(failures.is_empty(), "{}", failures.join("\n---\n"));
    assert_eq!(rows.len(), 20, "every row ran");
}
