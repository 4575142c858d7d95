//! Arguments shared by several commands, and usage errors.

use std::path::PathBuf;

use clap::Args;

use crate::error::UsageError;
use crate::experiment::Experiment;
use crate::export::load_controller;

/// Options shared by commands that read an experiment.
#[derive(Debug, Args)]
pub struct ExperimentArgs {
    /// Experiment file (TOML), e.g. experiments/paper/p585.toml.
    pub experiment: PathBuf,
    /// Override a key of the experiment by its dotted path, e.g. --set controller.kp=3585,
    /// --set friction.model=none, --set encoder.resolution=0. Repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Use this controller instead of the experiment's [controller]: a run folder (its best,
    /// or --candidate N) or a file written by `ehatune export --format json|toml`.
    #[arg(long, value_name = "RUN_DIR|FILE")]
    pub controller: Option<PathBuf>,
    /// With --controller RUN_DIR: this row of its evaluations.csv instead of the best.
    #[arg(long, value_name = "N", requires = "controller")]
    pub candidate: Option<usize>,
}

impl ExperimentArgs {
    /// The experiment with its overrides and, with --controller, the loaded controller.
    pub fn load(&self) -> anyhow::Result<Experiment> {
        let e = Experiment::load(&self.experiment, &self.sets)?;
        match &self.controller {
            None => Ok(e),
            Some(p) => Ok(e.with_controller(load_controller(p, self.candidate)?)?),
        }
    }
}

/// Options of `sweep` and `tune`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Run folder (default: results/<experiment>/<UTC time>). Must not exist or be empty.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Worker threads (default: RAYON_NUM_THREADS if set, else all cores). Results do not
    /// depend on it.
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Continue an interrupted or killed run in this folder (its manifest gives the
    /// experiment); ends with the same evaluations.csv and best.json as an uninterrupted run.
    #[arg(long, value_name = "RUN_DIR", conflicts_with = "out")]
    pub resume: Option<PathBuf>,
}

/// A usage error (exit code 2) with this message.
pub fn usage(m: &str) -> anyhow::Error {
    UsageError::new(m).into()
}

/// Checks a `--threads` value.
pub fn check_threads(threads: Option<usize>) -> anyhow::Result<()> {
    if threads == Some(0) {
        return Err(usage("--threads takes a whole number >= 1"));
    }
    Ok(())
}
