//! Helpers shared by the integration tests.
#![allow(dead_code)]

pub mod r3d;
pub mod server;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// The third-party fixtures beside the project (never copied into it).
pub fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/fixtures")
}

/// A scratch folder removed when dropped.
pub struct TempDir(PathBuf);

impl TempDir {
    pub fn new(tag: &str) -> Self {
        static N: AtomicUsize = AtomicUsize::new(0);
        let dir = std::env::temp_dir().join(format!(
            "physquant-test-{tag}-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&dir).expect("create a temp dir");
        Self(dir)
    }

    pub fn path(&self) -> &Path {
        &self.0
    }

    pub fn join(&self, p: impl AsRef<Path>) -> PathBuf {
        self.0.join(p)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        std::fs::remove_dir_all(&self.0).ok();
    }
}

/// A capture of `recordings/`, as an argument.
pub fn recording(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("recordings")
        .join(name)
        .display()
        .to_string()
}

/// The physquant binary built for the tests.
pub fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_physquant"))
}

/// Runs the binary with `args` in the folder `dir` (where its default outputs land).
pub fn run_in(dir: &Path, args: &[&str]) -> std::process::Output {
    std::process::Command::new(bin())
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run physquant")
}

/// Every message of a `.rrd` file, decoded.
pub fn decode_rrd(path: &Path) -> Vec<rerun::log::LogMsg> {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    rerun::external::re_log_encoding::DecoderApp::decode_eager(std::io::BufReader::new(file))
        .unwrap_or_else(|e| panic!("{} is not a readable recording: {e}", path.display()))
        .map(|m| m.unwrap_or_else(|e| panic!("{}: {e}", path.display())))
        .collect()
}
