//! What one process of the command line hands every command: the cancellation token its
//! signal handler sets, and (under MPI) the process group.

use std::sync::{Arc, Once};

use ehatune_tuner::context::{Cancel, Context, Progress};
use ehatune_tuner::distribute::{Dist, Group};

/// The process's token and group.
pub struct Session {
    cancel: Arc<Cancel>,
    group: Option<Group>,
    handler: Once,
}

impl Session {
    /// A session of one process, or of a rank of `group`.
    pub fn new(group: Option<Group>) -> Self {
        Self {
            cancel: Arc::new(Cancel::new()),
            group,
            handler: Once::new(),
        }
    }

    /// The process group, if there is one.
    pub fn group(&self) -> Option<&Group> {
        self.group.as_ref()
    }

    /// Whether this process is an MPI rank other than 0.
    pub fn is_worker(&self) -> bool {
        self.dist().is_worker()
    }

    /// The distribution of a command whose work is split across the ranks.
    pub fn dist(&self) -> Dist<'_> {
        Dist::split(self.group.as_ref())
    }

    /// The context of a command, watched by `progress`.
    pub fn ctx<'a>(&'a self, progress: &'a dyn Progress) -> Context<'a> {
        Context {
            cancel: &self.cancel,
            dist: self.dist(),
            progress,
        }
    }

    /// Installs the SIGINT/SIGTERM handler (once): before the command has state on disk (its
    /// token is not armed) a signal exits at once with code 130; after, the first signal asks
    /// the work to stop after the current batch and a second exits at once.
    pub fn install_interrupt_handler(&self) {
        self.handler.call_once(|| {
            let cancel = Arc::clone(&self.cancel);
            let (rank, size) = (self.dist().rank(), self.dist().size());
            let _ = ctrlc::set_handler(move || on_signal(&cancel, rank, size));
        });
    }
}

fn on_signal(cancel: &Cancel, rank: usize, size: usize) {
    if !cancel.armed() {
        eprintln!("\ninterrupted before anything was written");
        std::process::exit(130);
    }
    if cancel.request() {
        std::process::exit(130);
    }
    if size > 1 {
        // under MPI a signal usually means the launcher is ending the job (a rank died, or it
        // was cancelled): this rank may never reach the end of its batch
        if rank == 0 {
            let resume = match cancel.written() {
                Some((mode, dir)) => {
                    format!("ehatune {} --resume {}", mode.command(), dir.display())
                }
                None => "--resume RUN_DIR".to_owned(),
            };
            eprintln!(
                "\nthe MPI job is being stopped (a rank failed, or the job was cancelled): every finished batch is in the run folder; continue with: {resume}"
            );
        }
        return;
    }
    eprintln!("\nstopping after the current batch (press Ctrl-C again to abort now)...");
}
