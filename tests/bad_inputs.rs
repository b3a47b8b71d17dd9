//! The bad-input matrix: every bad input the issues have named that this project can make
//! here, one row each, with the exit code it must give and the words its message must hold
//! (exit codes: 1 error, 2 bad arguments, 3 finished with warnings).

use std::path::{Path, PathBuf};
use std::time::Duration;

use crate::common::recording;
use crate::common::server::{chat_completion, Response, Server};

struct Row {
    what: &'static str,
    args: Vec<String>,
    exit: i32,
    /// Words the stderr must hold, all of them.
    words: Vec<&'static str>,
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

/// A ROS 2 `sensor_msgs/msg/Image` as its fields.
#[derive(Clone)]
struct RosImage {
    sec: i32,
    nanosec: u32,
    frame_id: String,
    height: u32,
    width: u32,
    encoding: String,
    big_endian: u8,
    step: u32,
    data: Vec<u8>,
}

impl RosImage {
    fn read(data: &[u8]) -> RosImage {
        let mut c = physquant::capture::cdr::Cdr::new(data).unwrap();
        RosImage {
            sec: c.i32("sec").unwrap(),
            nanosec: c.u32("nanosec").unwrap(),
            frame_id: c.string("frame_id").unwrap(),
            height: c.u32("height").unwrap(),
            width: c.u32("width").unwrap(),
            encoding: c.string("encoding").unwrap(),
            big_endian: c.u8("is_bigendian").unwrap(),
            step: c.u32("step").unwrap(),
            data: c.bytes("data").unwrap().to_vec(),
        }
    }

    fn cdr(&self) -> Vec<u8> {
        let mut w = physquant::capture::cdr::CdrWriter::new();
        w.i32(self.sec)
            .u32(self.nanosec)
            .string(&self.frame_id)
            .u32(self.height)
            .u32(self.width)
            .string(&self.encoding)
            .u8(self.big_endian)
            .u32(self.step)
            .bytes(&self.data);
        w.finish()
    }

    /// The same message as ROS 1 serialises it: no encapsulation header, a `seq` first, no
    /// alignment, strings without their NUL.
    fn ros1(&self) -> Vec<u8> {
        let mut v = Vec::new();
        let string = |v: &mut Vec<u8>, s: &str| {
            v.extend_from_slice(&(s.len() as u32).to_le_bytes());
            v.extend_from_slice(s.as_bytes());
        };
        v.extend_from_slice(&7u32.to_le_bytes());
        v.extend_from_slice(&(self.sec as u32).to_le_bytes());
        v.extend_from_slice(&self.nanosec.to_le_bytes());
        string(&mut v, &self.frame_id);
        v.extend_from_slice(&self.height.to_le_bytes());
        v.extend_from_slice(&self.width.to_le_bytes());
        string(&mut v, &self.encoding);
        v.push(self.big_endian);
        v.extend_from_slice(&self.step.to_le_bytes());
        v.extend_from_slice(&(self.data.len() as u32).to_le_bytes());
        v.extend_from_slice(&self.data);
        v
    }
}

/// The ROS 1 definition of `sensor_msgs/Image`, as a ROS 1 bag converted carelessly keeps it.
const ROS1_IMAGE: &str = "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n\
uint8 is_bigendian\nuint32 step\nuint8[] data\n\
================================================================================\n\
MSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n";

/// What to change in the real RealSense capture.
enum Edit {
    /// Each color image, rewritten.
    Color(fn(RosImage) -> RosImage),
    /// Each depth image, rewritten.
    Depth(fn(RosImage) -> RosImage),
    /// The images as ROS 1 data under a ROS 1 definition, with the ROS 2 type name kept.
    Ros1Images,
}

/// The real RealSense D435 capture (ROS 2) with one edit, written to `dir/name`.
fn realsense_with(dir: &Path, name: &str, edit: Edit) -> String {
    let src = crate::common::fixtures().join("ros2/realsense_d435/rs_d435_ros2.mcap");
    let bytes = std::fs::read(src).unwrap();
    let path = dir.join(name);
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .create(std::io::BufWriter::new(
            std::fs::File::create(&path).unwrap(),
        ))
        .unwrap();
    let mut channels = std::collections::BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().unwrap();
        let is_image = schema.name == "sensor_msgs/msg/Image";
        let is_color = m.channel.topic.contains("Color");
        let ros1 = is_image && matches!(edit, Edit::Ros1Images);
        let id = *channels.entry(m.channel.topic.clone()).or_insert_with(|| {
            let data: &[u8] = if ros1 {
                ROS1_IMAGE.as_bytes()
            } else {
                &schema.data
            };
            let sid = w.add_schema(&schema.name, &schema.encoding, data).unwrap();
            w.add_channel(
                sid,
                &m.channel.topic,
                &m.channel.message_encoding,
                &m.channel.metadata,
            )
            .unwrap()
        });
        let data = match (&edit, is_image, is_color) {
            (Edit::Color(f), true, true) => f(RosImage::read(&m.data)).cdr(),
            (Edit::Depth(f), true, false) => f(RosImage::read(&m.data)).cdr(),
            (Edit::Ros1Images, true, _) => RosImage::read(&m.data).ros1(),
            _ => m.data.to_vec(),
        };
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence: m.sequence,
            log_time: m.log_time,
            publish_time: m.publish_time,
        };
        w.write_to_known_channel(&header, &data).unwrap();
    }
    w.finish().unwrap();
    path.display().to_string()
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
            &["'1,2,3' for '--roi", "expected X0,Y0,X1,Y1"],
        ),
        row(
            "no frames asked for",
            &["replay", &mug, "--frames", "0"],
            2,
            &["'0' for '--frames", "must be at least 1"],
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
    let tall = realsense_with(
        dir,
        "tall.mcap",
        Edit::Color(|i| RosImage {
            height: i.height * 2,
            ..i
        }),
    );
    let yuv = realsense_with(
        dir,
        "yuv.mcap",
        Edit::Color(|i| RosImage {
            encoding: "yuv422_yuy2".into(),
            ..i
        }),
    );
    let huge = realsense_with(
        dir,
        "huge.mcap",
        Edit::Color(|i| RosImage {
            width: 100_000,
            height: 100_000,
            step: 300_000,
            ..i
        }),
    );
    let nan = realsense_with(
        dir,
        "nan.mcap",
        Edit::Depth(|i| RosImage {
            encoding: "32FC1".into(),
            step: i.width * 4,
            data: f32::NAN.to_le_bytes().repeat((i.width * i.height) as usize),
            ..i
        }),
    );
    let ros1 = realsense_with(dir, "ros1.mcap", Edit::Ros1Images);
    rows.extend([
        row(
            "an image whose declared size does not match its data",
            &["replay", &tall],
            1,
            &[
                "tall.mcap",
                "640x960",
                "the message has 921600",
                "could be decoded",
            ],
        ),
        row(
            "an unsupported image encoding",
            &["replay", &yuv],
            1,
            &["yuv.mcap", "yuv422_yuy2"],
        ),
        row(
            "an absurd image size",
            &["replay", &huge],
            1,
            &["huge.mcap", "100000x100000", "16384-pixel limit"],
        ),
        row(
            "NaN depth everywhere",
            &["replay", &nan],
            1,
            &["nan.mcap", "too little depth", "--roi"],
        ),
        row(
            "ROS 1 message definitions under ROS 2 type names",
            &["replay", &ros1],
            1,
            &[
                "ros1.mcap",
                "ROS 1",
                "sensor_msgs/msg/Image",
                "/device_0/sensor_1/Color_0/image/data",
            ],
        ),
        row(
            "more frames than a run holds at once",
            &["replay", &recording("mug.mcap"), "--frames", "100000"],
            2,
            &["--frames", "at most 120", "held in memory"],
        ),
        row(
            "a prompt box on empty table (an empty mask)",
            &["replay", &recording("mug.mcap"), "--roi", "0,0,40,30"],
            3,
            &["roi_fallback", "nothing stands out of the support plane"],
        ),
    ]);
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
        // Each cause is said once: no part of a message repeats an earlier one (as in
        // "No such file or directory (os error 2): No such file or directory (os error 2)",
        // or "A: B: A").
        for line in err.lines() {
            if let Some(part) = said_twice(line) {
                failures.push(format!("{}: {part:?} said twice in {line}", r.what));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n---\n"));
    assert_eq!(rows.len(), 27, "every row ran");
}

/// The first part of a `: `-joined message that an earlier part already said.
fn said_twice(line: &str) -> Option<&str> {
    let parts: Vec<&str> = line.split(": ").map(str::trim).collect();
    parts
        .iter()
        .enumerate()
        .find(|(i, p)| p.len() > 3 && parts[..*i].contains(p))
        .map(|(_, p)| *p)
}

#[test]
fn a_cause_said_twice_is_caught_adjacent_or_not() {
    assert_eq!(said_twice("error: A file: x: A file"), Some("A file"));
    assert_eq!(
        said_twice("error: cannot open: cannot open"),
        Some("cannot open")
    );
    assert_eq!(said_twice("error: cannot open m.mcap: no such file"), None);
}
