//! `ehatune reproduce`: re-run a manifest and compare.

use std::path::PathBuf;

use clap::Args as ClapArgs;

use super::args::check_threads;
use super::session::Session;
use ehatune_tuner::context::NoProgress;

/// Arguments of `reproduce`.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// The run folder to reproduce.
    run_dir: PathBuf,
    /// Where the re-run goes (default: RUN_DIR-reproduce).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Worker threads (results do not depend on it).
    #[arg(long, value_name = "N", value_parser = super::args::parse_threads)]
    pub(crate) threads: Option<usize>,
}

/// A failure that is not the user's input (exit code 1) and needs no chain.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct Mismatch(String);

/// Runs `reproduce`.
pub fn exec(args: Args, session: &Session) -> anyhow::Result<()> {
    check_threads(args.threads)?;
    let dir = &args.run_dir;
    let threads = args.threads.unwrap_or_else(rayon::current_num_threads);
    let r = ehatune_tuner::ops::reproduce(dir, args.out, threads, session.ctx(&NoProgress))?;
    if r.version != env!("CARGO_PKG_VERSION") {
        eprintln!(
            "warning: the run was made by ehatune {}, this is {}",
            r.version,
            env!("CARGO_PKG_VERSION")
        );
    }
    if let Some(d) = r.difference {
        return Err(Mismatch(format!("NOT reproduced: {d}")).into());
    }
    say!(
        "reproduced: evaluations.csv ({} rows) and best.json are byte-identical ({} vs {})",
        r.rows,
        dir.display(),
        r.out.display()
    );
    Ok(())
}
