//! The progress bar of long runs, and the SIGINT/SIGTERM handler.

use indicatif::{ProgressBar, ProgressStyle};

use crate::run::Progress;
use crate::search::{INTERRUPTED, WRITING};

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

/// Installs the SIGINT/SIGTERM handler: during setup (nothing written yet) a signal exits at
/// once with code 130; once a run folder is being written the first signal asks the work to
/// stop after the current batch and a second exits at once.
pub fn install_interrupt_handler() {
    let _ = ctrlc::set_handler(|| {
        use std::sync::atomic::Ordering::SeqCst;
        if !WRITING.load(SeqCst) {
            eprintln!("\ninterrupted before anything was written");
            std::process::exit(130);
        }
        if INTERRUPTED.swap(true, SeqCst) {
            std::process::exit(130);
        }
        if crate::distribute::size() > 1 {
            // under MPI a signal usually means the launcher is ending the job (a rank died,
            // or it was cancelled): this rank may never reach the end of its batch
            if crate::distribute::rank() == 0 {
                let resume = match crate::run::CURRENT.lock().ok().and_then(|c| c.clone()) {
                    Some((cmd, dir)) => format!("ehatune {cmd} --resume {}", dir.display()),
                    None => "--resume RUN_DIR".to_owned(),
                };
                eprintln!(
                    "\nthe MPI job is being stopped (a rank failed, or the job was cancelled): every finished batch is in the run folder; continue with: {resume}"
                );
            }
            return;
        }
        eprintln!("\nstopping after the current batch (press Ctrl-C again to abort now)...");
    });
}
