//! `ehatune fmu`: an experiment's controller or plant as an FMU, without a run folder.

use std::path::PathBuf;

use clap::Args as ClapArgs;

use super::args::ExperimentArgs;
use ehatune_tuner::ops::FmuOptions;

/// Arguments of `fmu`.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// The experiment (its [controller], or --controller RUN|FILE).
    #[command(flatten)]
    exp: ExperimentArgs,
    /// The plant (the experiment's plant, friction and encoder, overrides applied) instead of
    /// the controller.
    #[arg(long)]
    plant: bool,
    /// The FMU to write.
    #[arg(long, value_name = "F.fmu")]
    out: PathBuf,
}

/// Runs `fmu`.
pub fn exec(args: Args) -> anyhow::Result<()> {
    let inputs: Vec<&std::path::Path> = std::iter::once(args.exp.experiment.as_path())
        .chain(args.exp.controller.as_deref())
        .collect();
    let runs: Vec<&std::path::Path> = args.exp.controller.as_deref().into_iter().collect();
    super::args::refuse_overwrite("--out", &args.out, &inputs, &runs)?;
    let plant_library = match args.plant {
        true => Some(super::export::plant_library()?),
        false => None,
    };
    let f = ehatune_tuner::ops::fmu(&FmuOptions {
        source: args.exp.source(),
        out: args.out,
        plant_library,
    })?;
    let what = if args.plant { "plant" } else { "controller" };
    say!("{what} FMU: {}", f.display());
    Ok(())
}
