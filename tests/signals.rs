//! Ctrl-C (SIGINT) and SIGTERM while a model call is in flight: `replay` finishes its `.rrd`
//! and run file so that both reopen with the real readers, and `eval` keeps every finished
//! line so that `--resume` does only the rest. A second signal while stopping ends the process
//! at once.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::common::server::{chat_completion, Response, Server};
use crate::common::{recording, TempDir};

fn model(url: &str) -> Vec<String> {
    [
        "--backend",
        "openai",
        "--base-url",
        &format!("{url}/v1"),
        "--model",
        "m",
        "--tools",
        "none",
        "--frames",
        "3",
        "--num-ctx",
        "32768",
        "--timeout-s",
        "60",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

fn spawn(dir: &Path, args: &[String]) -> Child {
    Command::new(crate::common::bin())
        .args(args)
        .current_dir(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run physquant")
}

fn wait_for(what: &str, mut done: impl FnMut() -> bool) {
    let started = Instant::now();
    while !done() {
        assert!(started.elapsed() < Duration::from_secs(60), "{what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn signal(child: &Child, name: &str) {
    let ok = Command::new("kill")
        .args([&format!("-{name}"), &child.id().to_string()])
        .status()
        .expect("kill")
        .success();
    assert!(ok, "kill -{name}");
}

/// The exit code and stderr, within `limit` of the signal (a model call of 60 s is in flight,
/// so finishing on time means it was given up).
fn finish(mut child: Child, limit: Duration) -> (Option<i32>, String) {
    let started = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        if started.elapsed() > limit {
            child.kill().ok();
            panic!("still running {limit:?} after the signal");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = child.wait_with_output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn sigint_during_a_model_call_finishes_the_recording_and_the_run_file() {
    let tmp = TempDir::new("signal-replay");
    let server = Server::start(|_, _| {
        Response::json(chat_completion("m", "Answer: 0.3 kg", None))
            .delayed(Duration::from_secs(60))
    });
    let mut args: Vec<String> = [
        "replay",
        &recording("mug.mcap"),
        "--save",
        "run.rrd",
        "--results",
        "run.mcap",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    args.extend(model(&server.url()));
    let child = spawn(tmp.path(), &args);
    wait_for("the mass request never came", || {
        !server.requests().is_empty()
    });
    signal(&child, "INT");
    let (code, err) = finish(child, Duration::from_secs(10));
    assert_eq!(code, Some(130), "{err}");
    for words in ["interrupted by SIGINT", "run.rrd and run.mcap finished"] {
        assert!(err.contains(words), "{words:?} not in {err}");
    }
    assert!(!err.contains("panicked"), "{err}");

    // The recording reopens with Rerun's own decoder and holds the frames measured.
    let msgs = crate::common::decode_rrd(&tmp.join("run.rrd"));
    let text = format!("{msgs:?}");
    assert!(text.contains("camera"), "no camera entity in the recording");
    assert!(msgs.len() > 5, "{} messages", msgs.len());

    // The run file: in place (no .partial), read by the mcap crate and by physquant.
    assert!(!tmp.join("run.mcap.partial").exists());
    let bytes = std::fs::read(tmp.join("run.mcap")).unwrap();
    let mut topics = std::collections::BTreeMap::<String, usize>::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.expect("every message of the run file reads");
        *topics.entry(m.channel.topic.clone()).or_default() += 1;
    }
    assert_eq!(topics.get("/physquant/detection"), Some(&3), "{topics:?}");
    assert_eq!(
        topics.get("/physquant/estimate"),
        None,
        "an interrupted run has no estimate"
    );
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a summary section");
    assert!(summary.stats.is_some());
    let src = physquant::mcapio::McapSource::open(tmp.join("run.mcap")).unwrap();
    assert!(src.warnings().is_empty(), "{:?}", src.warnings());
}

#[test]
fn sigterm_during_eval_keeps_every_finished_line_and_resume_does_the_rest() {
    let tmp = TempDir::new("signal-eval");
    let manifest = tmp.join("m.csv");
    let mut csv = String::from("path,object,mass_kg\n");
    for (name, object, mass) in [
        ("box", "box", 0.2),
        ("mug", "mug", 0.35),
        ("glass", "glass", 0.25),
    ] {
        csv.push_str(&format!(
            "{},{object},{mass}\n",
            recording(&format!("{name}.mcap"))
        ));
    }
    std::fs::write(&manifest, csv).unwrap();
    // The first request is answered at once; later ones hang until `fast` is set.
    let fast = Arc::new(AtomicBool::new(false));
    let server = {
        let fast = fast.clone();
        Server::start(move |_, n| {
            let r = Response::json(chat_completion("m", "Answer: 0.3 kg", None));
            if n == 0 || fast.load(Ordering::SeqCst) {
                r
            } else {
                r.delayed(Duration::from_secs(60))
            }
        })
    };
    let mut args: Vec<String> = ["eval", &manifest.display().to_string()]
        .iter()
        .map(|s| s.to_string())
        .collect();
    args.extend(model(&server.url()));
    args.extend(["--concurrency", "1", "--worst", "0", "--out", "out"].map(String::from));
    let child = spawn(tmp.path(), &args);
    wait_for("the second sample's request never came", || {
        server.requests().len() >= 2
    });
    signal(&child, "TERM");
    let (code, err) = finish(child, Duration::from_secs(10));
    assert_eq!(code, Some(143), "{err}");
    for words in ["interrupted by SIGTERM", "--resume", "1 now"] {
        assert!(err.contains(words), "{words:?} not in {err}");
    }
    let results = tmp.join("out/results.jsonl");
    let kept = std::fs::read_to_string(&results).unwrap();
    assert_eq!(kept.lines().count(), 1, "{kept}");
    let line: serde_json::Value = serde_json::from_str(kept.lines().next().unwrap()).unwrap();
    assert_eq!(line["mass_kg"], 0.3);

    // Resumed: the two unfinished samples are asked for, once each, and nothing else.
    fast.store(true, Ordering::SeqCst);
    let before = server.requests().len();
    args.push("--resume".into());
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = crate::common::run_in(tmp.path(), &args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(server.requests().len() - before, 2);
    let all = std::fs::read_to_string(&results).unwrap();
    assert_eq!(all.lines().count(), 3, "{all}");
    assert!(tmp.join("out/summary.json").exists());
}

/// A loopback port nothing listens on (the listener is dropped at once).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Reads the child's stdout until `until` appears; what it printed by then.
fn read_until(stdout: &mut impl std::io::Read, until: &str, what: &str) -> String {
    let (mut printed, mut buf) = (Vec::new(), [0u8; 4096]);
    while !String::from_utf8_lossy(&printed).contains(until) {
        let n = stdout.read(&mut buf).unwrap();
        assert!(
            n > 0,
            "{what} exited: {}",
            String::from_utf8_lossy(&printed)
        );
        printed.extend_from_slice(&buf[..n]);
    }
    String::from_utf8_lossy(&printed).into_owned()
}

/// The raw HTTP/1.1 reply to `GET path` on a loopback port.
fn http_get(port: u16, path: &str) -> String {
    use std::io::{Read as _, Write as _};
    let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).expect("the web port");
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut reply = String::new();
    s.read_to_string(&mut reply).ok();
    reply
}

/// `replay --serve` serves the web viewer's page and the recording's gRPC port on 127.0.0.1,
/// prints the URL to open, keeps serving after the replay, and Ctrl-C ends it cleanly.
#[test]
fn a_served_replay_keeps_serving_until_ctrl_c() {
    let tmp = crate::common::TempDir::new("signals-serve");
    let (web, grpc) = (free_port(), free_port());
    let args: Vec<String> = [
        "replay",
        &crate::common::recording("mug.mcap"),
        "--serve",
        "--web-port",
        &web.to_string(),
        "--grpc-port",
        &grpc.to_string(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut child = spawn(tmp.path(), &args);
    let mut stdout = child.stdout.take().unwrap();
    // The summary is printed once the replay is done; the servers are still up after it.
    let text = read_until(&mut stdout, "mug:", "replay --serve");
    let want = format!(
        "open the viewer at http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127%2E0%2E0%2E1%3A{grpc}%2Fproxy"
    );
    assert!(text.contains(&want), "{text}");
    let page = http_get(web, "/");
    assert!(page.starts_with("HTTP/1.1 200"), "{page}");
    assert!(page.contains("re_viewer"), "the web viewer's page: {page}");
    std::thread::sleep(Duration::from_millis(500));
    assert!(
        std::net::TcpStream::connect(("127.0.0.1", grpc)).is_ok(),
        "the recording's gRPC port is served after the replay"
    );
    assert!(child.try_wait().unwrap().is_none(), "still serving");
    signal(&child, "INT");
    let (code, stderr) = finish(child, Duration::from_secs(10));
    assert_eq!(code, Some(0), "{stderr}");
    assert!(stderr.contains("until Ctrl-C"), "{stderr}");
}

/// `view RUN.rrd --serve` serves a saved recording as it is; a taken port is an error naming
/// its flag; a file that is neither a recording nor a run file is a usage error.
#[test]
fn a_saved_recording_is_served_and_taken_ports_are_named() {
    let tmp = crate::common::TempDir::new("signals-view");
    let rrd = tmp.join("mug.rrd");
    let out = Command::new(crate::common::bin())
        .args(["replay", &crate::common::recording("mug.mcap"), "--save"])
        .arg(&rrd)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let taken_port = taken.local_addr().unwrap().port();
    let (web, grpc) = (free_port(), free_port());
    let view = |web: u16, grpc: u16| -> Vec<String> {
        [
            "view",
            rrd.to_str().unwrap(),
            "--serve",
            "--web-port",
            &web.to_string(),
            "--grpc-port",
            &grpc.to_string(),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    let busy = Command::new(crate::common::bin())
        .args(view(taken_port, grpc))
        .output()
        .unwrap();
    assert_eq!(busy.status.code(), Some(1));
    let e = String::from_utf8_lossy(&busy.stderr);
    assert!(
        e.contains(&format!("127.0.0.1:{taken_port} (--web-port)")),
        "{e}"
    );

    let mut child = spawn(tmp.path(), &view(web, grpc));
    let mut stdout = child.stdout.take().unwrap();
    let printed = read_until(&mut stdout, "\n", "view --serve");
    assert!(printed.starts_with(&format!("open the viewer at http://127.0.0.1:{web}/?url=")));
    let page = http_get(web, "/");
    assert!(
        page.starts_with("HTTP/1.1 200") && page.contains("re_viewer"),
        "{page}"
    );
    assert!(std::net::TcpStream::connect(("127.0.0.1", grpc)).is_ok());
    signal(&child, "INT");
    let (code, stderr) = finish(child, Duration::from_secs(10));
    assert_eq!(code, Some(0), "{stderr}");
    drop(taken);

    let odd = tmp.join("notes.txt");
    std::fs::write(&odd, "x").unwrap();
    let out = Command::new(crate::common::bin())
        .args(["view", odd.to_str().unwrap(), "--serve"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("(.rrd) or a run file (.mcap)"));
}

/// The child process of [`a_second_signal_while_stopping_ends_the_process_at_once`]: it
/// installs physquant's handlers, takes a first SIGINT (a stop is requested, the process goes
/// on to finish its files), then a second one, which must end it at once with 130.
#[test]
#[ignore = "run in a child process by a_second_signal_while_stopping_ends_the_process_at_once"]
fn second_signal_child() {
    if std::env::var_os("PHYSQUANT_SIGNAL_CHILD").is_none() {
        return;
    }
    use signal_hook::consts::SIGINT;
    physquant::interrupt::install().unwrap();
    signal_hook::low_level::raise(SIGINT).unwrap();
    assert_eq!(
        physquant::interrupt::requested().map(|i| i.signal),
        Some(SIGINT)
    );
    println!("stopping after the first signal");
    signal_hook::low_level::raise(SIGINT).unwrap();
    std::thread::sleep(Duration::from_secs(5));
    println!("still running after the second signal");
}

#[test]
fn a_second_signal_while_stopping_ends_the_process_at_once() {
    let started = Instant::now();
    let out = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "signals::second_signal_child",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env("PHYSQUANT_SIGNAL_CHILD", "1")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("stopping after the first signal"),
        "the first signal ended the process: {stdout}"
    );
    assert!(!stdout.contains("still running"), "{stdout}");
    assert_eq!(out.status.code(), Some(130), "{stdout}");
    // At once: well before the child's 5 s sleep would have ended.
    assert!(started.elapsed() < Duration::from_secs(4));
}
