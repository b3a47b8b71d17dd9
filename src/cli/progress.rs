//! A progress bar on stderr for long jobs (rendering, importing), drawn only when stderr is a
//! terminal.

use std::sync::Mutex;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// The bar on screen, if any: log lines are written above it, not through it.
static ACTIVE: Mutex<Option<ProgressBar>> = Mutex::new(None);

/// Where `tracing` writes: stderr, with the active progress bar (if any) lifted out of the
/// way for the line and drawn again below it.
pub struct LogWriter;

impl std::io::Write for LogWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let bar = ACTIVE.lock().unwrap_or_else(|e| e.into_inner()).clone();
        match bar {
            Some(b) if !b.is_finished() => b.suspend(|| std::io::stderr().write_all(buf))?,
            _ => std::io::stderr().write_all(buf)?,
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        std::io::stderr().flush()
    }
}

/// A bar with a label, the count, the rate and the time left.
pub struct Progress {
    bar: ProgressBar,
}

impl Progress {
    pub fn new(label: &str) -> Self {
        let bar = ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::stderr());
        let style =
            ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} ({per_sec}, {eta} left)")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("#> ");
        bar.set_style(style);
        bar.set_prefix(label.to_owned());
        *ACTIVE.lock().unwrap_or_else(|e| e.into_inner()) = Some(bar.clone());
        Self { bar }
    }

    pub fn set_label(&self, label: &str) {
        self.bar.set_prefix(label.to_owned());
    }

    /// Reports `done` of `total` (a `done` beyond `total` is shown as done).
    pub fn update(&self, done: usize, total: usize) {
        self.bar.set_length(total as u64);
        self.bar.set_position(done.min(total) as u64);
        if done >= total {
            self.bar.finish();
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        if !self.bar.is_finished() {
            self.bar.abandon();
        }
        ACTIVE.lock().unwrap_or_else(|e| e.into_inner()).take();
    }
}

/// A spinner naming what runs now (the stage, the model call in flight, and for how long),
/// fed by [`crate::status`]; drawn only when stderr is a terminal, cleared when dropped.
pub struct Spinner {
    bar: ProgressBar,
    _watching: crate::status::Watching,
}

impl Spinner {
    pub fn start() -> Self {
        let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr());
        let style = ProgressStyle::with_template("{spinner} {msg} ({elapsed})")
            .unwrap_or_else(|_| ProgressStyle::default_spinner());
        bar.set_style(style);
        if !bar.is_hidden() {
            bar.enable_steady_tick(std::time::Duration::from_millis(120));
        }
        *ACTIVE.lock().unwrap_or_else(|e| e.into_inner()) = Some(bar.clone());
        let shown = bar.clone();
        let watching = crate::status::watch(move |what| {
            shown.set_message(what.to_owned());
            shown.reset_elapsed();
        });
        Self {
            bar,
            _watching: watching,
        }
    }
}

impl Drop for Spinner {
    fn drop(&mut self) {
        self.bar.finish_and_clear();
        ACTIVE.lock().unwrap_or_else(|e| e.into_inner()).take();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn more_done_than_total_does_not_panic() {
        let p = Progress::new("test");
        p.update(5, 3);
        p.update(0, 0);
    }
}
