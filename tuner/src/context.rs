//! The context a long operation runs in, passed down explicitly (as argmin hands its
//! interrupt to the executor): whether it has been asked to stop ([`Cancel`]), where its
//! independent work runs ([`Dist`]: this process's threads or the ranks of an MPI job), and
//! who watches it ([`Progress`]). Nothing here is process-wide state: a binding (the command
//! line, a Python module) makes one [`Cancel`] per operation and hands it to whatever should
//! be able to stop it (a signal handler, a `KeyboardInterrupt` check).
//!
//! Being stopped is one error, [`Cancelled`], whichever operation was stopped; it says what
//! was kept and, for a run folder, where it resumes.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

use crate::distribute::Dist;
use serde::{Deserialize, Serialize};

/// Which command made a run (or a shard of one).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// The design only.
    Sweep,
    /// The design, then the optimizer.
    Tune,
    /// A tune of experiment keys against measured traces.
    Fit,
    /// A shard of `simulate --scenarios N`: its scenarios' episodes.
    Simulate,
    /// A shard of `verify`'s Monte Carlo: its scenarios' episodes.
    Verify,
}

impl Mode {
    /// The command's name.
    pub fn command(self) -> &'static str {
        match self {
            Mode::Sweep => "sweep",
            Mode::Tune => "tune",
            Mode::Fit => "fit",
            Mode::Simulate => "simulate",
            Mode::Verify => "verify",
        }
    }
}

/// A request to stop, shared between the operation and whoever may ask for it.
///
/// An operation **arms** the token once it has state on disk that a stop must leave
/// consistent (a run folder being written); before that, nothing is lost by ending the
/// process at once, and a handler may do so ([`Cancel::armed`]). Armed, a request makes the
/// work stop at its next check (between batches, each well under a second).
#[derive(Debug, Default)]
pub struct Cancel {
    requested: AtomicBool,
    armed: AtomicBool,
    writing: Mutex<Option<(Mode, PathBuf)>>,
}

impl Cancel {
    /// A token nobody has asked to stop.
    pub fn new() -> Self {
        Self::default()
    }

    /// Asks the operation to stop; returns whether it had already been asked.
    pub fn request(&self) -> bool {
        self.requested.swap(true, Ordering::SeqCst)
    }

    /// Whether a stop has been asked for.
    pub fn is_requested(&self) -> bool {
        self.requested.load(Ordering::SeqCst)
    }

    /// From now on the operation has state on disk that a stop must leave consistent.
    pub fn arm(&self) {
        self.armed.store(true, Ordering::SeqCst);
    }

    /// Whether the operation has state on disk to keep consistent.
    pub fn armed(&self) -> bool {
        self.armed.load(Ordering::SeqCst)
    }

    /// Records the run folder being written (what a handler can name when the job is ended
    /// from outside).
    pub fn writing(&self, mode: Mode, dir: PathBuf) {
        if let Ok(mut w) = self.writing.lock() {
            *w = Some((mode, dir));
        }
    }

    /// The run folder being written, if any.
    pub fn written(&self) -> Option<(Mode, PathBuf)> {
        self.writing.lock().ok().and_then(|w| w.clone())
    }
}

/// What a stopped run left: the folder that resumes it.
#[derive(Debug, Clone, PartialEq)]
pub struct Resumable {
    /// The command of the run.
    pub mode: Mode,
    /// Its folder.
    pub dir: PathBuf,
    /// Evaluations on disk.
    pub evaluations: usize,
}

/// The operation was asked to stop ([`Cancel::request`]) and did, at a check between batches.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}", match .resumable {
    Some(r) => format!("interrupted after {} evaluations; the run in {} resumes where it stopped", r.evaluations, r.dir.display()),
    None => "interrupted: nothing written".to_owned(),
})]
pub struct Cancelled {
    /// The run folder that resumes the work (`None`: nothing was kept).
    pub resumable: Option<Resumable>,
}

/// What a long operation tells whoever watches it (the command line draws a progress bar).
pub trait Progress: Sync {
    /// The operation will evaluate about `total` items.
    fn start(&self, _total: u64) {}
    /// A stage begins (`design`, `nelder-mead`, `monte carlo`, ...).
    fn stage(&self, _name: &str) {}
    /// A phase of a search begins: `name`, ending at `total` items in all (exactly, or at
    /// most when `exact` is false: an optimizer may converge sooner).
    fn phase(&self, name: &str, _total: u64, _exact: bool) {
        self.stage(name);
    }
    /// Items done so far.
    fn position(&self, _done: u64) {}
    /// The operation is over (or stopped).
    fn finish(&self) {}
    /// Something worth saying that is not an error (a torn row discarded on resume).
    fn note(&self, _message: &str) {}
}

/// No progress shown.
pub struct NoProgress;

impl Progress for NoProgress {}

/// Everything an operation is handed besides its options.
#[derive(Clone, Copy)]
pub struct Context<'a> {
    /// Whether to stop.
    pub cancel: &'a Cancel,
    /// Where independent work runs.
    pub dist: Dist<'a>,
    /// Who watches.
    pub progress: &'a dyn Progress,
}

impl<'a> Context<'a> {
    /// A context of one process, showing nothing, that `cancel` stops.
    pub fn local(cancel: &'a Cancel) -> Self {
        Self {
            cancel,
            dist: Dist::LOCAL,
            progress: &NoProgress,
        }
    }

    /// The same context with its work kept on this process.
    pub fn alone(self) -> Self {
        Self {
            dist: self.dist.alone(),
            ..self
        }
    }

    /// The same context, watched by `progress`.
    pub fn with_progress(self, progress: &'a dyn Progress) -> Self {
        Self { progress, ..self }
    }

    /// Whether every rank should stop now: rank 0's request decides for all, so the ranks of
    /// a split operation stop at the same batch.
    pub fn stop_requested(&self) -> bool {
        self.dist.rank0_flag(self.cancel.is_requested())
    }

    /// Whether this process writes the operation's files (rank 0, or a single process).
    pub fn writes(&self) -> bool {
        !self.dist.is_worker()
    }
}
