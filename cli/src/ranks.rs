//! The `mpi` feature: `mpirun -n P ehatune tune|fit|sweep|verify ...` with the episodes of
//! every batch split across the P ranks ([`ehatune_tuner::distribute`] says how, and why the
//! results are byte-identical to one process's for any P).
//!
//! [`main`] initialises MPI (when the feature is built in), installs the collectives, runs
//! the command and ends the job: rank 0 prints the command's error; an interrupt (every rank
//! stops at the same batch) or an error every rank shares (outside the split work) finalises
//! normally; an error inside the split work aborts the whole job, so no rank waits forever
//! for one that has gone. A rank that dies is the MPI launcher's to
//! report: it ends the job, and the run folder (written batch by batch by rank 0) resumes.
//! Without the feature, [`main`] just runs the command.

use crate::session::Session;

/// Commands whose work is split across the ranks; under MPI the other commands run on rank 0
/// alone (the other ranks exit at once).
pub fn distributed(command: &crate::Command) -> bool {
    use crate::Command as C;
    matches!(command, C::Tune(_) | C::Fit(_) | C::Sweep(_) | C::Verify(_))
}

/// Runs `run` as the process's command (in the session of its MPI group, when it has one)
/// and exits with its code.
pub fn main(run: impl FnOnce(&Session) -> anyhow::Result<()>) -> ! {
    #[cfg(feature = "mpi")]
    let (mpi, group) = mpi_binding::init();
    #[cfg(not(feature = "mpi"))]
    let group = None;
    let session = Session::new(group);
    let result = run(&session);
    let code = match &result {
        Ok(()) => 0,
        Err(e) => crate::exit_code(e),
    };
    let rank = session.dist().rank();
    // an interrupt stops every rank at the same batch, and an error outside the split work
    // (a bad experiment file) is every rank's: rank 0 says it; a rank failing alone says so
    let alone = session.group().is_some_and(|g| g.section_failed()) && code != 130;
    if let Err(e) = &result {
        if rank == 0 {
            eprintln!("error: {}", crate::describe(e));
        } else if alone {
            eprintln!("error on MPI rank {rank}: {}", crate::describe(e));
        }
    }
    #[cfg(feature = "mpi")]
    if let Some(m) = mpi {
        m.end(code, session.group());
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

    use ehatune_tuner::distribute::{Collective, Group};

    /// MPI, initialised; finalised by [`Mpi::end`].
    pub struct Mpi {
        universe: Universe,
    }

    /// The world communicator's collectives.
    struct World {
        rank: usize,
        size: usize,
    }

    impl Collective for World {
        fn rank(&self) -> usize {
            self.rank
        }
        fn size(&self) -> usize {
            self.size
        }
        fn all_gather(&self, block: &[f64]) -> Vec<f64> {
            all_gather(block)
        }
        fn broadcast(&self, v: Vec<f64>) -> Vec<f64> {
            broadcast(v)
        }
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

    /// Initialises MPI (a process started without a launcher is a group of one) and makes its
    /// group (none for a group of one).
    pub fn init() -> (Option<Mpi>, Option<Group>) {
        let Some((universe, _)) = mpi::initialize_with_threading(Threading::Serialized) else {
            eprintln!("warning: MPI could not be initialised; running as one process");
            return (None, None);
        };
        let w = universe.world();
        let group = Group::new(Box::new(World {
            rank: w.rank() as usize,
            size: w.size() as usize,
        }));
        (Some(Mpi { universe }), group)
    }

    impl Mpi {
        /// Ends the job with `code`: finalises after success or an interrupt (every rank gets
        /// there together), aborts every rank after any other error.
        pub fn end(self, code: i32, group: Option<&Group>) {
            if let Some(g) = group {
                if g.rank() == 0 && code == 0 {
                    let (gathers, bytes, s) = g.traffic();
                    eprintln!(
                        "mpi: {} ranks; {gathers} gathers brought {:.2} MB to each rank in {s:.3} s",
                        g.size(),
                        bytes as f64 / 1e6
                    );
                }
                // an error inside the split work may leave other ranks waiting for this one
                if code != 130 && g.section_failed() {
                    eprintln!(
                        "ehatune: ending the MPI job (rank {} failed); the run folder resumes with `--resume`",
                        g.rank()
                    );
                    self.universe.world().abort(code);
                }
            }
            drop(self.universe);
        }
    }
}
