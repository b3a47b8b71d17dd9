//! `physquant view FILE`: a viewer recording (`.rrd`) or a run file (`.mcap`) in Rerun's web
//! viewer (`--serve`) or a native viewer (`rerun` on PATH).

use std::path::PathBuf;

use clap::Args;

use super::{usage, Outcome};

#[derive(Debug, Args)]
pub struct ViewArgs {
    /// A viewer recording (RUN.rrd, shown as it is) or a run file (RUN.mcap, replayed from its
    /// recorded answers: no model is asked).
    pub file: PathBuf,
    /// Serve Rerun's web viewer and the recording for a browser (prints the URL to open) until
    /// Ctrl-C; without it, a native Rerun viewer (`rerun` on PATH) opens the file.
    #[arg(long)]
    pub serve: bool,
    #[command(flatten)]
    pub ports: super::args::ServeArgs,
}

pub fn run(args: ViewArgs) -> anyhow::Result<Outcome> {
    let ext = args
        .file
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    if !args.file.is_file() {
        return Err(usage(format!("{}: no such file", args.file.display())));
    }
    match (ext.as_str(), args.serve) {
        ("mcap", _) => {
            // A run file replays alone; the replay serves or spawns the viewer itself.
            let mut argv = vec![
                "physquant".to_owned(),
                "replay".to_owned(),
                args.file.display().to_string(),
            ];
            if args.serve {
                argv.push("--serve".to_owned());
                argv.extend(args.ports.to_args());
            } else {
                argv.push("--spawn".to_owned());
            }
            let cli = <super::Cli as clap::Parser>::try_parse_from(argv)
                .map_err(|e| usage(e.to_string()))?;
            super::run(cli)
        }
        ("rrd", true) => {
            let serve = args.ports.serve();
            let served = crate::viewer::serve_rrd(&args.file, &serve)?;
            super::print(&format!("open the viewer at {}\n", serve.page_url()))?;
            super::replay::serve_until_stopped(served, &serve)?;
            Ok(Outcome::Clean)
        }
        ("rrd", false) => {
            let status = std::process::Command::new("rerun")
                .arg(&args.file)
                .status()
                .map_err(|e| {
                    anyhow::anyhow!(
                        "cannot start a Rerun viewer (is `rerun` on PATH? or use --serve): {e}"
                    )
                })?;
            if status.success() {
                Ok(Outcome::Clean)
            } else {
                Err(anyhow::anyhow!(
                    "rerun {} exited with {status}",
                    args.file.display()
                ))
            }
        }
        _ => Err(usage(format!(
            "{}: view opens a viewer recording (.rrd) or a run file (.mcap)",
            args.file.display()
        ))),
    }
}
