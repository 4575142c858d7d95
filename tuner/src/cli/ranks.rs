//! The `mpi` feature: `mpirun -n P ehatune tune|fit|sweep|verify ...` with the episodes of
//! every batch split across the P ranks ([`crate::distribute`] says how, and why the
//! results are byte-identical to one process's for any P).
//!
//! [`main`] initialises MPI (when the feature is built in), installs the collectives, runs
//! the command and ends the job: rank 0 prints the command's error; an interrupt (every rank
//! stops at the same batch) or an error every rank shares (outside the split work) finalises
//! normally; an error inside the split work aborts the whole job, so no rank waits forever
//! for one that has gone. A rank that dies is the MPI launcher's to
//! report: it ends the job, and the run folder (written batch by batch by rank 0) resumes.
//! Without the feature, [`main`] just runs the command.

/// Commands whose work is split across the ranks; under MPI the other commands run on rank 0
/// alone (the other ranks exit at once).
pub fn distributed(command: &crate::cli::Command) -> bool {
    use crate::cli::Command as C;
    matches!(command, C::Tune(_) | C::Fit(_) | C::Sweep(_) | C::Verify(_))
}

/// Runs `run` as the process's command and exits with its code.
pub fn main(run: impl FnOnce() -> anyhow::Result<()>) -> ! {
    #[cfg(feature = "mpi")]
    let session = mpi_binding::init();
    let result = run();
    let code = match &result {
        Ok(()) => 0,
        Err(e) => crate::cli::exit_code(e),
    };
    let rank = crate::distribute::rank();
    // an interrupt stops every rank at the same batch, and an error outside the split work
    // (a bad experiment file) is every rank's: rank 0 says it; a rank failing alone says so
    let alone = crate::distribute::section_failed() && code != 130;
    if let Err(e) = &result {
        if rank == 0 {
            eprintln!("error: {e:#}");
        } else if alone {
            eprintln!("error on MPI rank {rank}: {e:#}");
        }
    }
    #[cfg(feature = "mpi")]
    if let Some(s) = session {
        s.end(code);
    }
    std::process::exit(code)
}

#[cfg(feature = "mpi")]
mod mpi_binding {
    use mpi::datatype::PartitionMut;
    use mpi::environment::{Threading, Universe};
    use mpi::topology::SimpleCommunicator;
    use mpi::traits::*;
    use mpi::Count;

    use crate::distribute::{self, Collective};

    /// MPI, initialised; finalised by [`Session::end`].
    pub struct Session {
        universe: Universe,
    }

    fn all_gather(block: &[f64]) -> Vec<f64> {
        let w = SimpleCommunicator::world();
        let mine = Count::try_from(block.len()).unwrap_or(Count::MAX);
        let mut counts = vec![0 as Count; w.size() as usize];
        w.all_gather_into(&mine, &mut counts[..]);
        let displs: Vec<Count> = counts
            .iter()
            .scan(0, |at, &c| {
                let d = *at;
                *at += c;
                Some(d)
            })
            .collect();
        let total: usize = counts.iter().map(|&c| c as usize).sum();
        let mut out = vec![0.0f64; total];
        {
            let mut p = PartitionMut::new(&mut out[..], counts, &displs[..]);
            w.all_gather_varcount_into(block, &mut p);
        }
        out
    }

    fn broadcast(v: Vec<f64>) -> Vec<f64> {
        let w = SimpleCommunicator::world();
        let root = w.process_at_rank(0);
        let mut len = v.len() as u64;
        root.broadcast_into(&mut len);
        let mut buf = if w.rank() == 0 {
            v
        } else {
            vec![0.0; len as usize]
        };
        root.broadcast_into(&mut buf[..]);
        buf
    }

    /// Initialises MPI (a process started without a launcher is a group of one) and installs
    /// the collectives.
    pub fn init() -> Option<Session> {
        let Some((universe, _)) = mpi::initialize_with_threading(Threading::Serialized) else {
            eprintln!("warning: MPI could not be initialised; running as one process");
            return None;
        };
        let w = universe.world();
        distribute::install(Collective {
            rank: w.rank() as usize,
            size: w.size() as usize,
            all_gather,
            broadcast,
        });
        Some(Session { universe })
    }

    impl Session {
        /// Ends the job with `code`: finalises after success or an interrupt (every rank gets
        /// there together), aborts every rank after any other error.
        pub fn end(self, code: i32) {
            let size = distribute::size();
            if size > 1 && distribute::rank() == 0 && code == 0 {
                let (gathers, bytes, s) = distribute::traffic();
                eprintln!(
                    "mpi: {size} ranks; {gathers} gathers brought {:.2} MB to each rank in {s:.3} s",
                    bytes as f64 / 1e6
                );
            }
            // an error inside the split work may leave other ranks waiting for this one
            if size > 1 && code != 130 && distribute::section_failed() {
                eprintln!(
                    "ehatune: ending the MPI job (rank {} failed); the run folder resumes with `--resume`",
                    distribute::rank()
                );
                self.universe.world().abort(code);
            }
            drop(self.universe);
        }
    }
}
