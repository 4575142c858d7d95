//! The progress bar of long runs.

use indicatif::{ProgressBar, ProgressStyle};

use ehatune_tuner::context::Progress;

/// A progress bar on stderr (hidden with `--quiet` or when stderr is not a terminal).
pub struct Bar(ProgressBar, &'static str);

impl Bar {
    /// A bar counting candidates, or a hidden one.
    pub fn new(quiet: bool) -> Self {
        Self::counting(quiet, "candidates")
    }

    /// A bar counting `unit`, or a hidden one.
    pub fn counting(quiet: bool, unit: &'static str) -> Self {
        if quiet || !std::io::IsTerminal::is_terminal(&std::io::stderr()) {
            Self(ProgressBar::hidden(), unit)
        } else {
            Self(ProgressBar::new(0), unit)
        }
    }
}

impl Progress for Bar {
    fn start(&self, total: u64) {
        if self.0.is_hidden() {
            return;
        }
        self.0.set_length(total);
        self.0.set_style(
            ProgressStyle::with_template(&format!(
                "{{msg:>12}} [{{bar:32}}] {{pos}}/{{len}} {} · {{per_sec}} · ETA {{eta}}",
                self.1
            ))
            .map(|s| s.progress_chars("=> "))
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
    }

    fn stage(&self, name: &str) {
        self.0.set_message(name.to_owned());
    }

    fn phase(&self, name: &str, total: u64, exact: bool) {
        if self.0.is_hidden() {
            return;
        }
        self.0.set_length(total);
        self.0.set_style(
            ProgressStyle::with_template(&format!(
                "{{msg:>12}} [{{bar:32}}] {{pos}}/{}{{len}} {} · {{per_sec}} · ETA {}",
                if exact { "" } else { "≤" },
                self.1,
                if exact { "{eta}" } else { "≤ {eta}" }
            ))
            .map(|s| s.progress_chars("=> "))
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        self.0.set_message(name.to_owned());
    }

    fn position(&self, done: u64) {
        self.0.set_position(done);
    }

    fn finish(&self) {
        self.0.finish_and_clear();
    }

    fn note(&self, message: &str) {
        self.0.suspend(|| eprintln!("{message}"));
    }
}
