//! From mass to grasp, through the binary: a plan from a run file, its channel and summary
//! key, and a record → report round trip over trials with telemetry, checked value by value.

use std::path::Path;

use physquant::capture::decode::decode_joint_state;
use physquant::contracts::grasp::{GraspPlan, TrialOutcome};
use physquant::mcapio::McapSource;
use physquant::synth::{self, ShapeKind, SynthSpec};
use serde_json::Value;

use crate::common::{run_in, TempDir};

fn ok(dir: &Path, args: &[&str]) -> String {
    let out = run_in(dir, args);
    assert!(
        out.status.success(),
        "{args:?}: {}\n{}",
        String::from_utf8_lossy(&out.stderr),
        String::from_utf8_lossy(&out.stdout)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// A box capture with its truth (0.15 kg of pine, 10 x 6 x 5 cm) replayed with a gripper.
fn run_file(dir: &Path) {
    let spec = SynthSpec {
        size_m: vec![0.1, 0.06, 0.05],
        frames: 16,
        ..SynthSpec::new(ShapeKind::Box)
    };
    synth::write_capture(&spec, &dir.join("box.mcap"), &mut |_, _| {}).unwrap();
    ok(
        dir,
        &[
            "replay",
            "box.mcap",
            "--results",
            "run.mcap",
            "--save",
            "run.rrd",
            "--gripper",
            "xarm",
            "--mu",
            "0.5",
            "-q",
        ],
    );
}

#[test]
fn a_plan_from_a_run_file_uses_the_upper_end_of_its_interval() {
    let tmp = TempDir::new("grasp-plan");
    run_file(tmp.path());
    let summary = physquant::results::read_summary(&tmp.join("run.mcap")).unwrap();
    let [_, hi] = summary.mass_interval_kg.unwrap();
    let plan = summary
        .grasp
        .clone()
        .expect("replay --gripper puts the plan in the summary");
    // m (g + a) S / mu with the interval's upper end, g = 9.80665, a = 2, S = 2, mu = 0.5.
    let want = hi * (9.80665 + 2.0) * 2.0 / 0.5;
    assert!(
        (plan.force_total_n - want).abs() < 1e-9,
        "{} vs {want}",
        plan.force_total_n
    );
    assert_eq!(plan.force_per_contact_n, plan.force_total_n / 2.0);
    // The channel holds the same plan.
    let src = McapSource::open(tmp.join("run.mcap")).unwrap();
    let ch = src
        .channel_by_topic("/physquant/grasp")
        .expect("the grasp channel");
    let msg = src.read(&src.channel_messages(ch.id)[0]).unwrap();
    let recorded: GraspPlan = serde_json::from_slice(&msg.data).unwrap();
    assert_eq!(recorded, plan);
    // `grasp plan --from` makes the same plan; the stock gripper closes to width − 5 mm.
    let out = ok(
        tmp.path(),
        &[
            "grasp",
            "plan",
            "--from",
            "run.mcap",
            "--gripper",
            "xarm",
            "--mu",
            "0.5",
            "--json",
        ],
    );
    let from: GraspPlan = serde_json::from_str(&out).unwrap();
    assert_eq!(from.force_total_n, plan.force_total_n);
    assert!(
        from.object.mass_source.contains("upper end"),
        "{}",
        from.object.mass_source
    );
    let width = summary.size_m.unwrap().width;
    assert!((from.close_to_m.unwrap() - (width - 0.005)).abs() < 1e-12);
    let units = ((width - 0.005) * 1000.0 * 10.0).floor();
    assert!(
        from.commands
            .iter()
            .any(|c| c.starts_with(&format!("arm.set_gripper_position({units:.0},"))),
        "{:?}",
        from.commands
    );
    // The viewer's grasp panel.
    let msgs = crate::common::decode_rrd(&tmp.join("run.rrd"));
    let text = format!("{msgs:?}");
    assert!(
        text.contains("stages/grasp"),
        "no grasp panel in the recording"
    );
}

#[test]
fn bad_calibrations_and_missing_masses_are_usage_errors() {
    let tmp = TempDir::new("grasp-bad");
    std::fs::write(tmp.join("down.csv"), "level,newtons\n1,5\n50,30\n80,25\n").unwrap();
    let out = run_in(
        tmp.path(),
        &[
            "grasp",
            "plan",
            "--mass-kg",
            "0.5",
            "--gripper",
            "xarm-g2",
            "--calibration",
            "down.csv",
        ],
    );
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("down.csv") && err.contains("not monotone"),
        "{err}"
    );
    let out = run_in(tmp.path(), &["grasp", "plan", "--gripper", "xarm"]);
    assert_eq!(out.status.code(), Some(2));
    let out = run_in(tmp.path(), &["grasp", "plan", "--from", "nothing.mcap"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nothing.mcap"));
}

/// Telemetry of one trial: the pads close from 60 mm to 45 mm, the force ramps to `peak` N
/// from 0.8 s, the object is lifted from `lift` s until `down` s (or the end).
fn telemetry(path: &Path, peak: f64, lift: f64, down: Option<f64>) {
    let mut text = String::new();
    for i in 0..=30 {
        let t = i as f64 / 10.0;
        let force = (40.0 * (t - 0.8)).clamp(0.0, peak);
        let lifted = t >= lift && down.is_none_or(|d| t < d);
        text.push_str(
            &serde_json::json!({
                "t": t,
                "position_mm": (60.0 - 20.0 * t).max(45.0),
                "current_a": 0.1 + 0.02 * force,
                "force_n": force,
                "lifted": lifted,
            })
            .to_string(),
        );
        text.push('\n');
    }
    std::fs::write(path, text).unwrap();
}

/// (name, method, outcome, peak force, lift, down, true mass)
type Trial = (
    &'static str,
    &'static str,
    &'static str,
    f64,
    f64,
    Option<f64>,
    Option<&'static str>,
);

#[test]
fn trials_round_trip_through_record_and_report() {
    let tmp = TempDir::new("trials");
    let dir = tmp.path();
    run_file(dir);
    std::fs::create_dir(dir.join("trials")).unwrap();
    let trials: [Trial; 5] = [
        ("a", "physquant", "success", 12.0, 1.0, None, None),
        ("b", "physquant", "success", 12.0, 1.1, None, None),
        ("c", "physquant", "slip", 12.0, 1.2, Some(2.5), Some("0.3")),
        ("d", "fixed-5N", "drop", 5.0, 1.0, Some(1.5), None),
        ("e", "fixed-5N", "success", 5.0, 1.3, None, Some("0.12")),
    ];
    for (name, method, outcome, peak, lift, down, truth) in trials {
        let tel = dir.join(format!("{name}.jsonl"));
        telemetry(&tel, peak, lift, down);
        let out = format!("trials/{name}.mcap");
        let tel = tel.display().to_string();
        let mut args = vec![
            "trial",
            "record",
            "--capture",
            "box.mcap",
            "--run",
            "run.mcap",
            "--outcome",
            outcome,
            "--telemetry",
            &tel,
            "--method",
            method,
        ];
        if let Some(t) = truth {
            args.extend(["--true-mass-kg", t]);
        }
        if method == "fixed-5N" {
            args.extend(["--force-n", "5"]);
        }
        args.push(&out);
        ok(dir, &args);
    }
    let estimate = physquant::results::read_summary(&dir.join("run.mcap"))
        .unwrap()
        .mass_kg
        .unwrap();

    // One trial file, value by value.
    let rec = physquant::trial::read_record(&dir.join("trials/c.mcap")).unwrap();
    assert_eq!(rec.outcome, TrialOutcome::Slip);
    assert_eq!(rec.true_mass_kg, Some(0.3));
    assert_eq!(rec.mass_ratio, Some(estimate / 0.3));
    let s = &rec.telemetry;
    assert_eq!(s.samples, 31);
    assert_eq!(s.peak_force_n, Some(12.0));
    assert_eq!(s.min_position_mm, Some(45.0));
    assert!((s.peak_current_a.unwrap() - 0.34).abs() < 1e-12);
    assert!((s.lifted_at_s.unwrap() - 1.2).abs() < 1e-12);
    assert!((s.held_s.unwrap() - 1.2).abs() < 1e-9, "{s:?}"); // 1.2 s to 2.4 s
                                                              // The truth of the capture's metadata when no flag gives one.
    let rec_a = physquant::trial::read_record(&dir.join("trials/a.mcap")).unwrap();
    assert_eq!(rec_a.true_mass_kg, Some(0.15));

    // The telemetry channels decode to the lines they came from.
    let src = McapSource::open(dir.join("trials/c.mcap")).unwrap();
    let ch = src.channel_by_topic("/trial/gripper/joint_states").unwrap();
    assert_eq!(ch.message_encoding, "cdr");
    let locs = src.channel_messages(ch.id);
    assert_eq!(locs.len(), 31);
    let msg = src.read(&locs[10]).unwrap(); // t = 1.0 s: 40 mm → 45 mm, force 8 N
    let (_, joints) = decode_joint_state(&msg.data).unwrap();
    assert_eq!(joints, vec![("gripper".to_owned(), 0.045)]);
    let ch = src.channel_by_topic("/trial/events").unwrap();
    assert_eq!(
        src.channel_messages(ch.id).len(),
        3,
        "lifted, down, outcome"
    );

    // The report.
    let out = ok(dir, &["trial", "report", "trials", "--out", "rep"]);
    assert!(out.contains("| physquant | 3 | 2 | 0.67 |"), "{out}");
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("rep/summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["trials"], 5);
    let methods = summary["methods"].as_array().unwrap();
    // Sorted by name: fixed-5N (1 of 2), physquant (2 of 3).
    assert_eq!(methods[0]["method"], "fixed-5N");
    assert_eq!(methods[0]["successes"], 1);
    assert_eq!(methods[1]["successes"], 2);
    // Wilson, 2 of 3: p = 2/3, z = 1.96, z²/n = 1.28053; centre (0.66667 + 0.64026) / 2.28053
    // = 0.57308; half 1.96 × sqrt(0.074074 + 0.106711) / 2.28053 = 0.36545 → [0.2076, 0.9385].
    let iv = methods[1]["interval"].as_array().unwrap();
    assert!((iv[0].as_f64().unwrap() - 0.2076).abs() < 1e-3, "{iv:?}");
    assert!((iv[1].as_f64().unwrap() - 0.9385).abs() < 1e-3, "{iv:?}");
    // Mass error bands: c's estimate/0.3 and e's estimate/0.12 against a, b, d's /0.15.
    let band = |r: f64| {
        if r < 1.0 / 1.5 {
            "under 0.67x (too light)"
        } else if r > 1.5 {
            "over 1.5x (too heavy)"
        } else {
            "within 1.5x"
        }
    };
    let mut want: std::collections::BTreeMap<&str, usize> = Default::default();
    for t in [0.15, 0.15, 0.3, 0.15, 0.12] {
        *want.entry(band(estimate / t)).or_default() += 1;
    }
    // The summary's bands are exactly the bands the trials fall in, each with its count (an
    // empty or a dropped band fails).
    let got: std::collections::BTreeMap<&str, usize> = summary["mass_error"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| {
            (
                b["band"].as_str().unwrap(),
                b["trials"].as_u64().unwrap() as usize,
            )
        })
        .collect();
    assert_eq!(got, want);
    assert_eq!(got.values().sum::<usize>(), 5);
    // The worst: failures by |ln(estimate / truth)|, largest first.
    let worst = summary["worst"].as_array().unwrap();
    assert_eq!(worst.len(), 2);
    let ratios: Vec<f64> = worst
        .iter()
        .map(|w| w["mass_ratio"].as_f64().unwrap())
        .collect();
    let mut expect = [estimate / 0.3, estimate / 0.15];
    expect.sort_by(|a, b| b.ln().abs().total_cmp(&a.ln().abs()));
    assert_eq!(ratios, expect);
    let d = worst.iter().find(|w| w["outcome"] == "drop").unwrap();
    assert_eq!(
        d["force_total_n"], 5.0,
        "the commanded force, not the plan's"
    );
    assert!(d["file"].as_str().unwrap().ends_with("d.mcap"));
    for png in ["success_rate.png", "outcome_vs_mass_error.png"] {
        let img = image::open(dir.join("rep").join(png)).unwrap();
        assert_eq!((img.width(), img.height()), (960, 600), "{png}");
    }
}
