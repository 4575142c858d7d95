//! `ehatune report`.

use std::path::PathBuf;

use clap::Args as ClapArgs;

/// Arguments of `report`.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// The run folder (results/<experiment>/<run-id>).
    run_dir: PathBuf,
}

/// Runs `report`.
pub fn exec(args: Args) -> anyhow::Result<()> {
    let p = ehatune_tuner::ops::report(&args.run_dir)?;
    say!("report: {}", p.display());
    Ok(())
}
