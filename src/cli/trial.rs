//! `physquant trial record` and `physquant trial report`: grasp trials as MCAP files, and
//! what a folder of them shows.

use std::path::PathBuf;

use clap::{Args, Subcommand};

use super::grasp::GripArgs;
use super::{args, print, Outcome};
use crate::contracts::grasp::{GripperKind, TrialOutcome};
use crate::trial::{self, report};

#[derive(Debug, Subcommand)]
pub enum TrialCommand {
    /// Record one grasp trial: the run's estimate, the grip plan, the outcome and the
    /// gripper's telemetry, as an MCAP that Rerun and Foxglove open.
    Record(RecordArgs),
    /// Success rate per method, outcome against mass error and the worst trials of a folder
    /// of trial files: a table, summary.json and plots.
    Report(ReportArgs),
}

#[derive(Debug, Args)]
pub struct RecordArgs {
    /// The capture the object was measured in.
    #[arg(long, value_name = "C.mcap")]
    pub capture: PathBuf,
    /// The run file of `replay --results` whose estimate set the grip.
    #[arg(long, value_name = "RUN.mcap")]
    pub run: PathBuf,
    /// How the trial ended.
    #[arg(long, value_enum)]
    pub outcome: TrialOutcome,
    /// Gripper telemetry: one JSON object per line, {"t": s, "position_mm", "current_a",
    /// "force_n", "lifted"} (all but t optional).
    #[arg(long, value_name = "FILE.jsonl")]
    pub telemetry: Option<PathBuf>,
    /// Free text kept with the trial.
    #[arg(long)]
    pub notes: Option<String>,
    /// How the grip was chosen; trials are compared by it (e.g. physquant, fixed-20N).
    #[arg(long, default_value = "physquant")]
    pub method: String,
    /// The object's true mass (default: the capture's metadata, else the run's).
    #[arg(long, value_name = "KG", value_parser = args::positive)]
    pub true_mass_kg: Option<f64>,
    /// The total grip force actually commanded, N, when it was not the plan's (a
    /// fixed-force baseline).
    #[arg(long, value_name = "N", value_parser = args::positive)]
    pub force_n: Option<f64>,
    /// Plan for this gripper when the run file holds no plan.
    #[arg(long, value_enum)]
    pub gripper: Option<GripperKind>,
    #[command(flatten)]
    pub grip: GripArgs,
    /// The trial file to write.
    pub out: PathBuf,
}

#[derive(Debug, Args)]
pub struct ReportArgs {
    /// A folder of trial files (.mcap).
    pub dir: PathBuf,
    /// Where report.md, summary.json and the plots go (default: DIR/report).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// How many failed trials to list.
    #[arg(long, default_value_t = 10)]
    pub worst: usize,
}

pub fn run(command: TrialCommand) -> anyhow::Result<Outcome> {
    match command {
        TrialCommand::Record(a) => record(a),
        TrialCommand::Report(a) => report_dir(a),
    }
}

fn record(a: RecordArgs) -> anyhow::Result<Outcome> {
    let input = trial::RecordInput {
        capture: a.capture,
        run: a.run,
        outcome: a.outcome,
        method: a.method,
        telemetry: a.telemetry,
        notes: a.notes,
        true_mass_kg: a.true_mass_kg,
        force_n: a.force_n,
        grasp: a.gripper.map(|g| a.grip.settings(g)).transpose()?,
        out: a.out.clone(),
    };
    let r = trial::record(&input)?;
    let ratio = r
        .mass_ratio
        .map(|v| format!(", estimate/truth {v:.2}"))
        .unwrap_or_default();
    print(&format!(
        "{}: {} ({}), {} telemetry samples{ratio}\n",
        a.out.display(),
        r.outcome,
        r.method,
        r.telemetry.samples
    ))?;
    Ok(Outcome::Clean)
}

fn report_dir(a: ReportArgs) -> anyhow::Result<Outcome> {
    let (trials, skipped) = report::read_dir(&a.dir)?;
    if trials.is_empty() {
        anyhow::bail!(
            "{} holds no trial files (.mcap with a /trial/record channel)",
            a.dir.display()
        );
    }
    for s in &skipped {
        tracing::warn!("skipped: {s}");
    }
    let r = report::summarise(&trials, skipped.clone(), a.worst);
    let out = a.out.unwrap_or_else(|| a.dir.join("report"));
    let files = report::write(&r, &trials, &out)?;
    let mut text = report::markdown(&r);
    for f in files {
        text.push_str(&format!("wrote {}\n", f.display()));
    }
    print(&text)?;
    Ok(if skipped.is_empty() {
        Outcome::Clean
    } else {
        Outcome::Warnings(skipped.len())
    })
}
