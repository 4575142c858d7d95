//! Errors shared by every layer that are not about an experiment file: [`UsageError`] (a bad
//! argument or run folder; the command line exits 2). Experiment errors are
//! [`crate::experiment::InputError`]; a stopped operation is [`crate::context::Cancelled`].
//!
//! The library names no flag of any face: where the user can do something about an error,
//! the error carries it as a [`Remedy`], and each face says it in its own terms (the command
//! line with its flags, a binding with its arguments). The library's own wording is
//! [`Remedy`]'s `Display`.

use std::path::PathBuf;

use crate::context::Mode;

/// What the user can do about a [`UsageError`].
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Remedy {
    /// Write to another output folder.
    OtherOutput,
    /// Export anyway (a candidate that violates the constraints).
    Force,
    /// Export with a DAC scale of at least `v_per_count` (it is `now`).
    DacScaleAtLeast {
        /// The smallest scale that works, V per DAC count.
        v_per_count: f64,
        /// The scale used, V per DAC count.
        now: f64,
    },
    /// Export with a DAC scale of at most `v_per_count` (it is `now`).
    DacScaleAtMost {
        /// The largest scale that works, V per DAC count.
        v_per_count: f64,
        /// The scale used, V per DAC count.
        now: f64,
    },
    /// Resume the `mode` run in `dir`.
    Resume {
        /// Its command.
        mode: Mode,
        /// Its folder.
        dir: PathBuf,
    },
    /// Finish shard `index` of `count` of `mode` in `dir` (a sweep's resumes; the others run
    /// again), then merge.
    FinishShard {
        /// The command of the shards.
        mode: Mode,
        /// The shard's folder.
        dir: PathBuf,
        /// K.
        index: usize,
        /// N.
        count: usize,
    },
    /// Run the missing shards (one or `several`) of `count` of `mode`, then merge all.
    RunMissingShards {
        /// The command of the shards.
        mode: Mode,
        /// N.
        count: usize,
        /// More than one is missing.
        several: bool,
    },
    /// Give the folders that shards of `mode` wrote.
    GiveShards {
        /// The command of the shards.
        mode: Mode,
    },
    /// Merge the `count` shards and use the merged folder.
    Merge {
        /// N.
        count: usize,
    },
    /// Do not shard a raced sweep, or race nothing (a single racing stage of the scenario
    /// count).
    NoShardsOrRaceNothing,
}

impl std::fmt::Display for Remedy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Remedy::OtherOutput => write!(f, "choose another output folder"),
            Remedy::Force => write!(f, "force the export to write it anyway"),
            Remedy::DacScaleAtLeast { v_per_count, now } => write!(
                f,
                "use a DAC scale ≥ {v_per_count:.3e} V per count (now {now:.3e})"
            ),
            Remedy::DacScaleAtMost { v_per_count, now } => write!(
                f,
                "use a DAC scale ≤ {v_per_count:.3e} V per count (now {now:.3e})"
            ),
            Remedy::Resume { mode, dir } => {
                write!(f, "resume the {} in {}", mode.command(), dir.display())
            }
            Remedy::FinishShard {
                mode: Mode::Sweep,
                dir,
                ..
            } => write!(f, "resume the sweep shard in {}, then merge", dir.display()),
            Remedy::FinishShard {
                mode, index, count, ..
            } => write!(
                f,
                "run shard {index}/{count} of the {} again, then merge",
                mode.command()
            ),
            Remedy::RunMissingShards {
                mode,
                count,
                several,
            } => write!(
                f,
                "run {} of the {count} shards of the {}, then merge all {count}",
                if *several { "each" } else { "it" },
                mode.command()
            ),
            Remedy::GiveShards { mode } => {
                write!(
                    f,
                    "merge takes the folders that shards of a {} wrote",
                    mode.command()
                )
            }
            Remedy::Merge { count } => write!(f, "merge the {count} shards and use the result"),
            Remedy::NoShardsOrRaceNothing => write!(
                f,
                "do not shard it, or race nothing (a single racing stage of scenarios.count)"
            ),
        }
    }
}

/// A usage error: an argument out of range, a run folder that cannot be used.
#[derive(Debug, thiserror::Error)]
#[error("{message}{}", .remedy.as_ref().map(|r| format!("; {r}")).unwrap_or_default())]
pub struct UsageError {
    /// What is wrong.
    pub message: String,
    /// What to do about it, if there is something.
    pub remedy: Option<Remedy>,
}

impl UsageError {
    /// A usage error with this message.
    pub fn new(m: impl Into<String>) -> Self {
        Self {
            message: m.into(),
            remedy: None,
        }
    }

    /// A usage error with this message and what to do about it.
    pub fn with(m: impl Into<String>, remedy: Remedy) -> Self {
        Self {
            message: m.into(),
            remedy: Some(remedy),
        }
    }
}
