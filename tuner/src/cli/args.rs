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
    #[arg(long, value_name = "N", value_parser = parse_threads)]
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

/// Parses `--threads`: a whole number >= 1; above [`MAX_THREADS`] it is capped with a warning
/// (more threads only cost memory, a stack each; results never depend on the count).
pub fn parse_threads(s: &str) -> Result<usize, String> {
    let n: usize = s.trim().parse().map_err(|_| {
        format!(
            "`{}` is not a whole number >= 1",
            ehatune_sim::error::cut(s.to_owned())
        )
    })?;
    if n == 0 {
        return Err("takes a whole number >= 1".into());
    }
    if n > MAX_THREADS {
        eprintln!(
            "warning: --threads {n} capped at {MAX_THREADS} (this machine has {} cores; results do not depend on the count)",
            std::thread::available_parallelism().map_or(1, |c| c.get())
        );
        return Ok(MAX_THREADS);
    }
    Ok(n)
}

/// Most worker threads: more only cost memory (a stack each).
pub const MAX_THREADS: usize = 256;

/// Caps `RAYON_NUM_THREADS` at [`MAX_THREADS`] (with a warning) before any pool is built.
pub fn cap_rayon_threads() {
    let v = std::env::var("RAYON_NUM_THREADS").ok();
    if let Some(n) = v.and_then(|v| v.trim().parse::<usize>().ok()) {
        if n > MAX_THREADS {
            eprintln!("warning: RAYON_NUM_THREADS={n} capped at {MAX_THREADS}");
            std::env::set_var("RAYON_NUM_THREADS", MAX_THREADS.to_string());
        }
    }
}

/// `path` made absolute without requiring it to exist (its folder is resolved when it does).
fn resolved(path: &std::path::Path) -> PathBuf {
    if let Ok(p) = path.canonicalize() {
        return p;
    }
    let parent = path.parent().filter(|p| !p.as_os_str().is_empty());
    let base = parent
        .map(|p| p.canonicalize().unwrap_or_else(|_| p.to_owned()))
        .unwrap_or_else(|| std::env::current_dir().unwrap_or_default());
    base.join(path.file_name().unwrap_or_default())
}

/// Refuses an output path `out` (named by `flag`) that is one of `inputs`, or a file that a
/// run folder in `runs` keeps (its manifest, evaluations, best.json, ...): writing it would
/// destroy what the command reads.
pub fn refuse_overwrite(
    flag: &str,
    out: &std::path::Path,
    inputs: &[&std::path::Path],
    runs: &[&std::path::Path],
) -> anyhow::Result<()> {
    let o = resolved(out);
    if let Some(i) = inputs.iter().find(|i| resolved(i) == o) {
        return Err(usage(&format!(
            "{flag} {} is an input of this command ({}); choose another file",
            out.display(),
            i.display()
        )));
    }
    for run in runs {
        let r = resolved(run);
        let kept = [
            crate::runfolder::MANIFEST,
            crate::runfolder::BEST,
            crate::runfolder::EVALUATIONS,
            crate::runfolder::HISTORY,
            crate::runfolder::EXPORT_CHECK,
            crate::runfolder::FIT,
            crate::runfolder::FITTED,
            crate::runfolder::lock::LOCK,
        ];
        if o == r || kept.iter().any(|k| r.join(k) == o) {
            return Err(usage(&format!(
                "{flag} {} would overwrite a file of the run folder {}; choose another path",
                out.display(),
                run.display()
            )));
        }
    }
    Ok(())
}
