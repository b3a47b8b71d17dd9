//! The binary as a user runs it: exit codes, stdout for results, stderr for diagnostics.

use std::process::{Command, Output, Stdio};

use crate::common::recording;

fn run(args: &[&str]) -> Output {
    Command::new(crate::common::bin())
        .args(args)
        .output()
        .unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn inspect_a_recording() {
    let out = run(&["inspect", &recording("mug.mcap")]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let s = text(&out.stdout);
    assert!(
        s.contains("color /camera/color/image, depth /camera/depth/image"),
        "{s}"
    );
    assert!(s.contains("mass_kg=0.3596"), "{s}");
    let out = run(&["inspect", "--json", &recording("mug.mcap")]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["roles"]["depth_info"], "/camera/depth/camera_info");
    assert_eq!(v["capture"]["object"], "mug");
    assert_eq!(v["messages"], 24 * 5);
}

#[test]
fn a_cut_file_warns_and_exits_3() {
    let tmp = crate::common::TempDir::new("cli-cut");
    let bytes = std::fs::read(recording("box.mcap")).unwrap();
    let cut = tmp.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let out = run(&["inspect", cut.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(3));
    assert!(
        text(&out.stderr).contains("truncated_file"),
        "{}",
        text(&out.stderr)
    );
    assert!(text(&out.stdout).contains("/camera/color/image"));
}

#[test]
fn broken_files_are_errors_naming_the_file() {
    let out = run(&[
        "inspect",
        &format!(
            "{}/mcap_edge/chunk_not_closed.mcap",
            crate::common::fixtures().display()
        ),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    // What is wrong, not only which file: a missing fixture would name the file too.
    assert!(
        err.starts_with("error: ")
            && err.contains("the chunk record at byte 39 was never closed")
            && err.contains("the writer did not finish this file")
            && err.contains("chunk_not_closed.mcap"),
        "{err}"
    );
    assert!(out.stdout.is_empty());
    let out = run(&[
        "inspect",
        &format!("{}/README.md", env!("CARGO_MANIFEST_DIR")),
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("not an MCAP file"));
    let out = run(&["inspect", "does/not/exist.mcap"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("does/not/exist.mcap"));
}

#[test]
fn bad_arguments_exit_2() {
    for args in [
        vec!["synth", "x.mcap", "--shape", "cube"],
        vec!["synth", "x.mcap", "--shape", "box", "--size-m", "0.1,0.2"],
        vec!["synth", "x.mcap", "--color", "640by480"],
        vec!["inspect"],
        vec!["no-such-command"],
    ] {
        let out = run(&args);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{args:?}: {}",
            text(&out.stderr)
        );
        assert!(!text(&out.stderr).is_empty());
    }
}

#[test]
fn a_closed_stdout_is_not_an_error() {
    let mut child = Command::new(crate::common::bin())
        .args(["inspect", "--json", &recording("mug.mcap")])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
}

#[test]
fn errors_say_each_cause_once() {
    let tmp = crate::common::TempDir::new("once");
    let dir = tmp.path().to_str().unwrap().to_owned();
    for (args, cause) in [
        (vec!["replay", "missing.mcap"], "No such file or directory"),
        (vec!["inspect", "missing.mcap"], "No such file or directory"),
        (vec!["inspect", dir.as_str()], "Is a directory"),
        (
            vec!["import", "r3d", "missing.r3d", "out.mcap"],
            "No such file or directory",
        ),
        (
            vec![
                "replay",
                "missing.mcap",
                "--config",
                "missing.toml",
                "--profile",
                "p",
            ],
            "No such file or directory",
        ),
    ] {
        let o = crate::common::run_in(tmp.path(), &args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert_eq!(
            err.matches(cause).count(),
            1,
            "{args:?} says its cause {} times: {err}",
            err.matches(cause).count()
        );
        assert!(
            err.contains("missing") || err.contains(&dir),
            "{args:?} names the file: {err}"
        );
    }
}

/// Every flag and argument of every command says what it is for in `--help`.
#[test]
fn every_argument_of_every_command_has_a_help_line() {
    use clap::CommandFactory as _;
    fn walk(cmd: &clap::Command, path: &str, missing: &mut Vec<String>) {
        let path = format!("{path} {}", cmd.get_name());
        if cmd.get_about().is_none() && !cmd.is_hide_set() {
            missing.push(format!("{path} (the command itself)"));
        }
        for arg in cmd.get_arguments() {
            let builtin = matches!(arg.get_id().as_str(), "help" | "version");
            if !builtin && !arg.is_hide_set() && arg.get_help().is_none() {
                missing.push(format!("{path} {}", arg.get_id()));
            }
        }
        for sub in cmd.get_subcommands() {
            walk(sub, &path, missing);
        }
    }
    let mut cmd = physquant::cli::Cli::command();
    cmd.build();
    let mut missing = Vec::new();
    walk(&cmd, "", &mut missing);
    assert!(
        missing.is_empty(),
        "{} argument(s) without a help line:\n{}",
        missing.len(),
        missing.join("\n")
    );
}

/// `physquant completions bash`, sourced in bash, completes subcommands and flags.
#[test]
fn bash_completions_complete_subcommands_and_flags() {
    let out = run(&["completions", "bash"]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let tmp = crate::common::TempDir::new("cli-completions");
    let script = tmp.join("physquant.bash");
    std::fs::write(&script, &out.stdout).unwrap();
    let complete = |words: &[&str]| {
        let line = format!(
            "source '{}'; COMP_WORDS=({}); COMP_CWORD={}; _physquant physquant '{}' '{}'; \
             printf '%s\\n' \"${{COMPREPLY[@]}}\"",
            script.display(),
            words.join(" "),
            words.len() - 1,
            words[words.len() - 1],
            words[words.len() - 2],
        );
        let o = std::process::Command::new("bash")
            .args(["--norc", "-c", &line])
            .output()
            .expect("bash");
        text(&o.stdout)
            .lines()
            .map(str::to_owned)
            .collect::<Vec<_>>()
    };
    assert_eq!(complete(&["physquant", "rep"]), ["replay"]);
    let evals = complete(&["physquant", "eval", "--re"]);
    assert!(evals.contains(&"--resume".to_owned()), "{evals:?}");
    let all = complete(&["physquant", ""]);
    for sub in ["inspect", "replay", "eval", "diff", "completions", "man"] {
        assert!(all.contains(&sub.to_owned()), "{sub} not in {all:?}");
    }
}

/// `physquant man` writes a page that man reads, with the exit codes; `--help` has them too.
#[test]
fn the_man_page_and_help_give_the_exit_codes() {
    let out = run(&["man"]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let roff = text(&out.stdout);
    assert!(
        roff.starts_with(".ie") || roff.contains(".TH physquant"),
        "{roff}"
    );
    assert!(roff.contains("Exit codes"), "{roff}");
    let help = text(&run(&["--help"]).stdout);
    for line in [
        "0    ok",
        "2    bad arguments",
        "3    finished with warnings",
    ] {
        assert!(help.contains(line), "{line} not in --help:\n{help}");
    }
    let tmp = crate::common::TempDir::new("cli-man");
    let out = run(&["man", "--out", tmp.path().to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    for page in ["physquant.1", "physquant-replay.1", "physquant-eval.1"] {
        assert!(tmp.join(page).is_file(), "{page}");
    }
}

/// The replay's spinner names the stage running, on a terminal only: piped stderr stays clean.
#[test]
fn the_replay_spinner_shows_on_a_terminal_only() {
    let tmp = crate::common::TempDir::new("cli-spinner");
    let rrd = tmp.join("mug.rrd");
    let piped = run(&[
        "replay",
        &recording("mug.mcap"),
        "--save",
        rrd.to_str().unwrap(),
    ]);
    assert_eq!(piped.status.code(), Some(0), "{}", text(&piped.stderr));
    assert!(
        !text(&piped.stderr).contains("decode ("),
        "a spinner on a pipe: {}",
        text(&piped.stderr)
    );
    // Under a pseudo-terminal (util-linux `script`), the stages are named as they run.
    let line = format!(
        "'{}' replay '{}' --save '{}'",
        crate::common::bin().display(),
        recording("mug.mcap"),
        rrd.display()
    );
    let log = tmp.join("tty.log");
    let Ok(status) = std::process::Command::new("script")
        .args(["-qec", &line, log.to_str().unwrap()])
        .stdout(Stdio::null())
        .status()
    else {
        eprintln!("no `script` here: the terminal half is not checked");
        return;
    };
    assert!(status.success());
    let seen = String::from_utf8_lossy(&std::fs::read(&log).unwrap()).into_owned();
    for stage in ["sample (", "decode (", "fuse (", "mass ("] {
        assert!(
            seen.contains(stage),
            "{stage} not shown on the terminal: {seen}"
        );
    }
}
