//! `physquant inspect FILE [--json] [--check]`.

use std::path::PathBuf;

use anyhow::Context as _;
use clap::Args;

use super::{print, print_json, report_warnings, Outcome, TopicArgs};

#[derive(Debug, Args)]
pub struct InspectArgs {
    /// The MCAP file.
    pub file: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Also decode every image, camera model, transform and joint-state message and report
    /// each one that fails.
    #[arg(long)]
    pub check: bool,
    #[command(flatten)]
    pub topics: TopicArgs,
}

pub fn run(args: InspectArgs) -> anyhow::Result<Outcome> {
    let report = crate::inspect::inspect(&args.file, &args.topics.overrides(), args.check)
        .context("inspect failed")?;
    report_warnings(&report.warnings);
    if args.json {
        print_json(&report)?;
    } else {
        print(&crate::inspect::render(&report))?;
    }
    Ok(Outcome::from_warnings(&report.warnings))
}
