//! `ehatune merge`: the shard folders of a sweep joined into one run folder, then its
//! firmware export and report, as `sweep` ends; or those of `simulate --scenarios` or
//! `verify` into what the whole command writes.

use std::path::PathBuf;

use clap::Args as ClapArgs;

use super::args::{check_threads, parse_threads};
use super::progress::Bar;
use super::search::{finish_outputs, print_outcome};
use super::session::Session;
use ehatune_tuner::run::Mode;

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
    match ehatune_tuner::runfolder::shards::command_of(&args.shards)? {
        Mode::Simulate => return merge_simulate(&args),
        Mode::Verify => {
            return super::verify::merge_shards(&args.shards, &args.out, args.quiet, session)
        }
        _ => {}
    }
    session.install_interrupt_handler();
    let bar = Bar::new(args.quiet);
    let threads = args.threads.unwrap_or_else(rayon::current_num_threads);
    let out = ehatune_tuner::run::merge(&args.shards, &args.out, threads, session.ctx(&bar))?;
    let (data, _) = (ehatune_tuner::runfolder::load_manifest(&out.dir)?, ());
    let e = data.0;
    say!("merged {} shards", args.shards.len());
    print_outcome(&out, &e);
    finish_outputs(&out.dir, &e, Mode::Sweep, out.best.feasible)
}

/// Merges `simulate --scenarios N --shard K/N` folders.
fn merge_simulate(args: &Args) -> anyhow::Result<()> {
    use ehatune_tuner::run::scenario_shards::{merge_simulate, PER_SCENARIO, SCENARIOS_JSON};
    let report = merge_simulate(&args.shards, &args.out)?;
    say!("merged {} shards", args.shards.len());
    super::simulate::print_evaluation(&report);
    say!(
        "written: {} (the --json output) and {} (the --per-scenario file)",
        args.out.join(SCENARIOS_JSON).display(),
        args.out.join(PER_SCENARIO).display()
    );
    Ok(())
}
