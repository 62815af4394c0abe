//! Progress bars on stderr (indicatif), drawn only when stderr is a terminal and `--quiet` is not
//! given, so that pipes, logs and tests see only the results.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal as _;
use std::time::Duration;

/// A bar or spinner on stderr, or nothing.
pub struct Bar(Option<ProgressBar>);

impl Bar {
    /// Whether bars are drawn at all.
    fn wanted(quiet: bool) -> bool {
        !quiet && std::io::stderr().is_terminal()
    }

    /// A bar of `total` units with an ETA.
    pub fn new(quiet: bool, total: usize, message: &str) -> Self {
        if !Self::wanted(quiet) {
            return Bar(None);
        }
        let bar = ProgressBar::with_draw_target(Some(total as u64), ProgressDrawTarget::stderr());
        bar.set_style(
            ProgressStyle::with_template("{msg} [{wide_bar}] {pos}/{len} ETA {eta}")
                .expect("a valid template")
                .progress_chars("=> "),
        );
        bar.set_message(message.to_string());
        Bar(Some(bar))
    }

    /// A spinner for work of unknown length.
    pub fn spinner(quiet: bool, message: &str) -> Self {
        if !Self::wanted(quiet) {
            return Bar(None);
        }
        let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr());
        bar.set_style(
            ProgressStyle::with_template("{spinner} {msg}  {elapsed}").expect("a valid template"),
        );
        bar.set_message(message.to_string());
        bar.enable_steady_tick(Duration::from_millis(120));
        Bar(Some(bar))
    }

    /// Moves the bar to `done` of its units, with a new message.
    pub fn set(&self, done: usize, message: &str) {
        if let Some(b) = &self.0 {
            b.set_position(done as u64);
            b.set_message(message.to_string());
        }
    }

    /// Shows a new message (for spinners).
    pub fn message(&self, message: &str) {
        if let Some(b) = &self.0 {
            b.set_message(message.to_string());
        }
    }

    /// Sets the number of units (when it is known only after the work started).
    pub fn set_length(&self, total: usize) {
        if let Some(b) = &self.0 {
            b.set_length(total as u64);
        }
    }

    /// Moves the bar one unit on.
    pub fn inc(&self) {
        if let Some(b) = &self.0 {
            b.inc(1);
        }
    }

    /// Prints `line` above the bar; `false` when no bar is drawn (the caller prints it).
    pub fn println(&self, line: &str) -> bool {
        match &self.0 {
            Some(b) => {
                b.println(line);
                true
            }
            None => false,
        }
    }

    /// The library observer that moves this bar.
    pub fn observer(&self) -> impl FnMut(&tcpromp::progress::Progress<'_>) + '_ {
        move |p| self.set(p.done, p.stage)
    }

    /// Removes the bar from the terminal.
    pub fn finish(&self) {
        if let Some(b) = &self.0 {
            b.finish_and_clear();
        }
    }
}

impl Drop for Bar {
    fn drop(&mut self) {
        self.finish();
    }
}
