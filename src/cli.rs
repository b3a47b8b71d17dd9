//! Command-line interface: clap types, validated once into settings, dispatched to the library.
//! Results go to stdout, diagnostics to stderr.

use std::io::Write as _;
use std::path::PathBuf;

use anyhow::Context as _;
use clap::{Args, Parser, Subcommand};

use crate::capture::roles::TopicOverrides;
use crate::warnings::Warning;

#[derive(Debug, Parser)]
#[command(
    name = "physquant",
    version,
    about = "Replay RGB-D captures stored as MCAP through the PhysQuantAgent mass-estimation \
             pipeline and inspect every stage in Rerun"
)]
pub struct Cli {
    /// More diagnostics on stderr (-v info, -vv debug). RUST_LOG overrides.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,
    /// Only errors on stderr.
    #[arg(short, long, global = true)]
    pub quiet: bool,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Topics, schemas, counts, time span, detected roles and capture metadata of an MCAP file.
    Inspect(InspectArgs),
}

#[derive(Debug, Args, Clone, Default)]
pub struct TopicArgs {
    /// Color image topic (default: found from schemas and encodings).
    #[arg(long, value_name = "TOPIC")]
    pub color_topic: Option<String>,
    /// Depth image topic.
    #[arg(long, value_name = "TOPIC")]
    pub depth_topic: Option<String>,
    /// Camera model topic of the color camera.
    #[arg(long, value_name = "TOPIC")]
    pub info_topic: Option<String>,
    /// Camera model topic of the depth camera (default: matched by frame id or topic prefix).
    #[arg(long, value_name = "TOPIC")]
    pub depth_info_topic: Option<String>,
}

impl TopicArgs {
    pub fn overrides(&self) -> TopicOverrides {
        TopicOverrides {
            color: self.color_topic.clone(),
            depth: self.depth_topic.clone(),
            color_info: self.info_topic.clone(),
            depth_info: self.depth_info_topic.clone(),
        }
    }
}

#[derive(Debug, Args)]
pub struct InspectArgs {
    /// The MCAP file.
    pub file: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub topics: TopicArgs,
}

/// How a command ended when it did not fail.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    Clean,
    /// Finished, but data was skipped or degraded (exit code 3).
    Warnings(usize),
}

impl Outcome {
    pub fn from_warnings(w: &[Warning]) -> Self {
        if w.is_empty() {
            Outcome::Clean
        } else {
            Outcome::Warnings(w.len())
        }
    }
}

/// An error in the arguments (exit code 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

pub fn usage(msg: impl Into<String>) -> anyhow::Error {
    UsageError(msg.into()).into()
}

pub fn is_usage_error(err: &anyhow::Error) -> bool {
    err.downcast_ref::<UsageError>().is_some()
}

pub fn is_broken_pipe(err: &anyhow::Error) -> bool {
    err.chain().any(|e| {
        e.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

pub fn init_tracing(verbose: u8, quiet: bool) {
    let default = match (quiet, verbose) {
        (true, _) => "error",
        (false, 0) => "warn",
        (false, 1) => "info",
        _ => "debug",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(format!("physquant={default},warn")));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .without_time()
        .with_target(false)
        .init();
}

/// Writes to stdout; a closed pipe ends the program quietly (see `main`).
pub fn print(text: &str) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())?;
    out.flush()?;
    Ok(())
}

pub fn print_json<T: serde::Serialize>(value: &T) -> anyhow::Result<()> {
    let mut s = serde_json::to_string_pretty(value)?;
    s.push('\n');
    print(&s)
}

/// Logs warnings the library collected (those it did not log itself).
fn report_warnings(warnings: &[Warning]) {
    for w in warnings {
        tracing::warn!("{w}");
    }
}

pub fn run(cli: Cli) -> anyhow::Result<Outcome> {
    match cli.command {
        Command::Inspect(args) => {
            let report = crate::inspect::inspect(&args.file, &args.topics.overrides())
                .context("inspect failed")?;
            report_warnings(&report.warnings);
            if args.json {
                print_json(&report)?;
            } else {
                print(&crate::inspect::render(&report))?;
            }
            Ok(Outcome::from_warnings(&report.warnings))
        }
    }
}
