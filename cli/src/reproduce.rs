//! `ehatune reproduce`: re-run a manifest and compare.

use std::path::PathBuf;

use clap::Args as ClapArgs;

use super::args::check_threads;
use super::session::Session;
use ehatune_tuner::context::NoProgress;
use ehatune_tuner::run::RunOptions;
use ehatune_tuner::runfolder;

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

/// `RUN_DIR-reproduce`, or `-reproduce-2`, ... if taken.
fn default_out(dir: &std::path::Path) -> PathBuf {
    let base = dir
        .as_os_str()
        .to_string_lossy()
        .trim_end_matches('/')
        .to_owned();
    let mut p = PathBuf::from(format!("{base}-reproduce"));
    let mut k = 2;
    while p.exists() {
        p = PathBuf::from(format!("{base}-reproduce-{k}"));
        k += 1;
    }
    p
}

/// Runs `reproduce`.
pub fn exec(args: Args, session: &Session) -> anyhow::Result<()> {
    check_threads(args.threads)?;
    let dir = &args.run_dir;
    let data = runfolder::load(dir)?;
    let version = &data.manifest.version;
    if version != env!("CARGO_PKG_VERSION") {
        eprintln!(
            "warning: the run was made by ehatune {version}, this is {}",
            env!("CARGO_PKG_VERSION")
        );
    }
    let mode = data.manifest.command;
    let out = args.out.unwrap_or_else(|| default_out(dir));
    let opts = RunOptions {
        out: Some(out.clone()),
        threads: args.threads.unwrap_or_else(rayon::current_num_threads),
        resume: false,
        merged_shards: None,
    };
    ehatune_tuner::run::run(&data.exp, mode, &opts, session.ctx(&NoProgress))?;
    if let Some(d) = runfolder::first_difference(dir, &out)? {
        return Err(Mismatch(format!("NOT reproduced: {d}")).into());
    }
    let rows = runfolder::evaluation_rows(&out);
    say!(
        "reproduced: evaluations.csv ({rows} rows) and best.json are byte-identical ({} vs {})",
        dir.display(),
        out.display()
    );
    Ok(())
}
