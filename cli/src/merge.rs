//! `ehatune merge`: the shard folders of a sweep joined into one run folder, then its
//! firmware export and report, as `sweep` ends; or those of `simulate --scenarios` or
//! `verify` into what the whole command writes.

use std::path::PathBuf;

use clap::Args as ClapArgs;

use super::args::{check_threads, parse_threads};
use super::progress::Bar;
use super::search::print_finished;
use super::session::Session;
use ehatune_tuner::context::Mode;
use ehatune_tuner::ops::Merged;

/// Arguments of `merge`.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// The shard folders (written by `sweep --shard K/N`, `simulate --scenarios N --shard
    /// K/N` or `verify --shard K/N`), every K from 0 to N-1 once, in any order: e.g.
    /// results/sweep/shard-*.
    #[arg(required = true, value_name = "SHARD_DIR")]
    shards: Vec<PathBuf>,
    /// The folder to write (must not exist or be empty): the run folder of a sweep, the
    /// output folder of simulate (scenarios.json, per-scenario.csv) or verify.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Worker threads for the held-out and baseline episodes and the report (default:
    /// RAYON_NUM_THREADS if set, else all cores). Results do not depend on it.
    #[arg(long, value_name = "N", value_parser = parse_threads)]
    pub(crate) threads: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

/// Runs `merge`.
pub fn exec(args: Args, session: &Session) -> anyhow::Result<()> {
    check_threads(args.threads)?;
    for d in &args.shards {
        if d.canonicalize().ok() == args.out.canonicalize().ok() && args.out.exists() {
            return Err(super::args::usage(&format!(
                "--out {} is one of the shard folders; choose a new folder",
                args.out.display()
            )));
        }
    }
    let kind = ehatune_tuner::runfolder::shards::command_of(&args.shards)?;
    session.install_interrupt_handler();
    let bar = match kind {
        Mode::Verify => Bar::counting(args.quiet, "episodes"),
        _ => Bar::new(args.quiet),
    };
    let threads = args.threads.unwrap_or_else(rayon::current_num_threads);
    let t0 = std::time::Instant::now();
    let merged = ehatune_tuner::ops::merge(&args.shards, &args.out, threads, session.ctx(&bar))?;
    say!("merged {} shards", args.shards.len());
    match merged {
        Merged::Sweep(f) => print_finished(&f),
        Merged::Scenarios(report) => {
            use ehatune_tuner::{PER_SCENARIO, SCENARIOS_JSON};
            super::simulate::print_evaluation(&report);
            say!(
                "written: {} (the --json output) and {} (the --per-scenario file)",
                args.out.join(SCENARIOS_JSON).display(),
                args.out.join(PER_SCENARIO).display()
            );
            Ok(())
        }
        Merged::Verify(v) => super::verify::print_verified(&v, t0.elapsed().as_secs_f64()),
    }
}
