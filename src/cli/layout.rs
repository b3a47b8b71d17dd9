//! `physquant layout OUT_DIR`: the viewer layouts that `viewer_layouts/` holds.

use std::path::PathBuf;

use clap::Args;

use super::{print, Outcome};

#[derive(Debug, Args)]
pub struct LayoutArgs {
    /// Folder to write the .rbl files into.
    pub out_dir: PathBuf,
}

pub fn run(args: LayoutArgs) -> anyhow::Result<Outcome> {
    for path in crate::viewer::write_layouts(&args.out_dir)? {
        print(&format!("{}\n", path.display()))?;
    }
    Ok(Outcome::Clean)
}
