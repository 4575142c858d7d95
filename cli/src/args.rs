//! Arguments shared by several commands, and usage errors.

use std::path::PathBuf;

use clap::Args;

use ehatune_tuner::error::UsageError;
use ehatune_tuner::ops::Source;

/// Options shared by commands that read an experiment.
#[derive(Debug, Args)]
pub struct ExperimentArgs {
    /// Experiment file (TOML), e.g. experiments/paper/p585.toml.
    pub experiment: PathBuf,
    /// Override a key of the experiment by its dotted path, e.g. --set controller.kp=3585,
    /// --set friction.model=none, --set encoder.resolution=0. Repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = super::args::parse_set)]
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
    /// The experiment, its overrides and controller, as the library takes them.
    pub fn source(&self) -> Source {
        Source {
            experiment: self.experiment.clone(),
            sets: self.sets.clone(),
            controller: self.controller.clone(),
            candidate: self.candidate,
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
    /// Write the firmware even when a set-up check says the search found nothing to flash (a
    /// flat objective, a result no better than the rig's own controller).
    #[arg(long)]
    pub force: bool,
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

/// Checks a `--set` argument: `KEY=VALUE` (the value is parsed with the experiment).
pub fn parse_set(s: &str) -> Result<String, String> {
    match s.split_once('=') {
        Some((k, _)) if !k.trim().is_empty() => Ok(s.to_owned()),
        _ => Err("takes KEY=VALUE, e.g. --set controller.kp=3585".into()),
    }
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
            ehatune_tuner::runfolder::MANIFEST,
            ehatune_tuner::runfolder::BEST,
            ehatune_tuner::runfolder::EVALUATIONS,
            ehatune_tuner::runfolder::HISTORY,
            ehatune_tuner::runfolder::EXPORT_CHECK,
            ehatune_tuner::runfolder::FIT,
            ehatune_tuner::runfolder::FITTED,
            ehatune_tuner::runfolder::lock::LOCK,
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

/// `--shard K/N`, `auto/N` or `auto`, as given.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShardArg {
    /// Shard K of N.
    Fixed(usize, usize),
    /// K from the job array's environment; N given, or (`auto`) from it too.
    Auto(Option<usize>),
}

pub use ehatune_tuner::runfolder::MAX_SHARDS;

/// Parses `--shard`: `K/N` (0 ≤ K < N), `auto/N` or `auto`.
pub fn parse_shard(s: &str) -> Result<ShardArg, String> {
    let bad = || {
        format!(
            "`{}` is not K/N (0 <= K < N, e.g. 3/64), auto/N or auto",
            ehatune_sim::error::cut(s.to_owned())
        )
    };
    let s = s.trim();
    if s == "auto" {
        return Ok(ShardArg::Auto(None));
    }
    let (k, n) = s.split_once('/').ok_or_else(bad)?;
    let n: usize = n.trim().parse().map_err(|_| bad())?;
    if n == 0 || n > MAX_SHARDS {
        return Err(format!("N in `{s}` must be in [1, {MAX_SHARDS}]"));
    }
    if k.trim() == "auto" {
        return Ok(ShardArg::Auto(Some(n)));
    }
    let k: usize = k.trim().parse().map_err(|_| bad())?;
    if k >= n {
        return Err(format!(
            "K in `{s}` must be below N (shards are numbered 0 to {})",
            n - 1
        ));
    }
    Ok(ShardArg::Fixed(k, n))
}

/// The (K, N) of a `--shard` argument, reading a job array's environment for `auto`:
/// Slurm's `SLURM_ARRAY_TASK_ID` (less `SLURM_ARRAY_TASK_MIN`) and `SLURM_ARRAY_TASK_COUNT`,
/// or a Kubernetes Indexed Job's `JOB_COMPLETION_INDEX` (which needs `auto/N`).
pub fn resolve_shard(arg: ShardArg) -> anyhow::Result<(usize, usize)> {
    resolve_shard_with(arg, |k| std::env::var(k).ok())
}

/// [`resolve_shard`] with the environment given (for tests).
pub fn resolve_shard_with(
    arg: ShardArg,
    env: impl Fn(&str) -> Option<String>,
) -> anyhow::Result<(usize, usize)> {
    let n_given = match arg {
        ShardArg::Fixed(k, n) => return Ok((k, n)),
        ShardArg::Auto(n) => n,
    };
    let number = |key: &str| -> anyhow::Result<Option<usize>> {
        match env(key) {
            None => Ok(None),
            Some(v) => v.trim().parse().map(Some).map_err(|_| {
                usage(&format!(
                    "--shard auto: {key}={} is not a whole number",
                    ehatune_sim::error::cut(v)
                ))
            }),
        }
    };
    let (k, n_env, from) = if let Some(id) = number("SLURM_ARRAY_TASK_ID")? {
        let min = number("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
        let k = id.checked_sub(min).ok_or_else(|| {
            usage(&format!(
                "--shard auto: SLURM_ARRAY_TASK_ID={id} is below SLURM_ARRAY_TASK_MIN={min}"
            ))
        })?;
        (k, number("SLURM_ARRAY_TASK_COUNT")?, "SLURM_ARRAY_TASK_ID")
    } else if let Some(k) = number("JOB_COMPLETION_INDEX")? {
        (k, None, "JOB_COMPLETION_INDEX")
    } else {
        return Err(usage(
            "--shard auto: neither SLURM_ARRAY_TASK_ID (a Slurm job array) nor JOB_COMPLETION_INDEX (a Kubernetes Indexed Job) is set; give --shard K/N",
        ));
    };
    let n = n_given.or(n_env).ok_or_else(|| {
        usage(&format!(
            "--shard auto: {from} gives the shard but nothing gives the count: use --shard auto/N with N the job's completions"
        ))
    })?;
    if n == 0 || n > MAX_SHARDS {
        return Err(usage(&format!(
            "--shard auto: a count of {n} shards (from {}) must be in [1, {MAX_SHARDS}]",
            if n_given.is_some() {
                "auto/N"
            } else {
                "SLURM_ARRAY_TASK_COUNT"
            }
        )));
    }
    if k >= n {
        return Err(usage(&format!(
            "--shard auto: shard {k} from {from} is not below the count {n}"
        )));
    }
    Ok((k, n))
}

#[cfg(test)]
mod shard_tests {
    use super::*;

    #[test]
    fn shard_arguments_parse_and_auto_reads_slurm_or_kubernetes() {
        assert_eq!(parse_shard("2/3"), Ok(ShardArg::Fixed(2, 3)));
        assert_eq!(parse_shard("auto"), Ok(ShardArg::Auto(None)));
        assert_eq!(parse_shard("auto/8"), Ok(ShardArg::Auto(Some(8))));
        for bad in ["3/3", "1/0", "x", "1/", "-1/3", "2/3/4"] {
            assert!(parse_shard(bad).is_err(), "{bad}");
        }
        let slurm = |k: &str| match k {
            "SLURM_ARRAY_TASK_ID" => Some("5".to_owned()),
            "SLURM_ARRAY_TASK_MIN" => Some("1".to_owned()),
            "SLURM_ARRAY_TASK_COUNT" => Some("64".to_owned()),
            _ => None,
        };
        let r = resolve_shard_with(ShardArg::Auto(None), slurm).expect("slurm");
        assert_eq!(r, (4, 64));
        let k8s = |k: &str| (k == "JOB_COMPLETION_INDEX").then(|| "7".to_owned());
        let r = resolve_shard_with(ShardArg::Auto(Some(8)), k8s).expect("k8s");
        assert_eq!(r, (7, 8));
        let e = resolve_shard_with(ShardArg::Auto(None), k8s).expect_err("no count");
        assert!(e.to_string().contains("auto/N"), "{e}");
        let e = resolve_shard_with(ShardArg::Auto(None), |_| None).expect_err("no env");
        assert!(e.to_string().contains("SLURM_ARRAY_TASK_ID"), "{e}");
    }
}
