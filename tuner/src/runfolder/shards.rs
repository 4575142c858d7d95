//! Shard folders (`sweep --shard K/N`, `simulate --scenarios N --shard K/N`,
//! `verify --shard K/N`) read back for `ehatune merge`: each checked on its own, then as a set.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::lock::RunLock;
use super::{Manifest, Mode, Shard, Status};
use crate::error::{Remedy, UsageError};
use crate::experiment::Experiment;
use crate::runfolder as folder;

fn usage(m: String) -> anyhow::Error {
    UsageError::new(m).into()
}

fn short(sha: &str) -> &str {
    &sha[..sha.len().min(12)]
}

/// Shards of one sweep at most (a job array of more tasks than that is a mistake).
pub const MAX_SHARDS: usize = 1_000_000;

/// One shard folder, read and checked on its own.
pub struct ShardDir {
    /// Its folder.
    pub dir: PathBuf,
    /// The experiment, from its manifest.
    pub exp: Experiment,
    /// Its manifest.
    pub manifest: Manifest,
    /// Which part it holds.
    pub shard: Shard,
}

impl ShardDir {
    /// Locks the shard folder for a merge that reads it (refused while a writer holds it).
    pub fn lock(&self) -> anyhow::Result<RunLock> {
        RunLock::acquire_reader(&self.dir, "a merge")
    }
}

/// Reads shard folder `dir`: a manifest of a shard of `mode`, complete.
fn read_shard(dir: &Path, mode: Mode) -> anyhow::Result<ShardDir> {
    let (exp, manifest) = folder::load_manifest(dir)?;
    let Some(shard) = manifest.shard else {
        return Err(UsageError::with(
            format!(
                "{} is not a shard (its manifest has no `shard`)",
                dir.display()
            ),
            Remedy::GiveShards { mode },
        )
        .into());
    };
    if shard.count == 0 || shard.count > MAX_SHARDS || shard.index >= shard.count {
        return Err(usage(format!(
            "{}: its manifest says shard {}/{}, not K/N with 0 <= K < N <= {MAX_SHARDS} (edited by hand?)",
            dir.display(),
            shard.index,
            shard.count
        )));
    }
    if manifest.command != mode {
        return Err(usage(format!(
            "{} is a shard of `{}`, the first one given of `{}`: merge the shards of one command",
            dir.display(),
            manifest.command.command(),
            mode.command()
        )));
    }
    if manifest.status != Status::Complete {
        let state = match manifest.status {
            Status::Interrupted => "was interrupted",
            _ => "is unfinished (still running, or killed)",
        };
        return Err(UsageError::with(
            format!(
                "shard {}/{} ({}) {state}",
                shard.index,
                shard.count,
                dir.display()
            ),
            Remedy::FinishShard {
                mode,
                dir: dir.to_owned(),
                index: shard.index,
                count: shard.count,
            },
        )
        .into());
    }
    Ok(ShardDir {
        dir: dir.to_owned(),
        exp,
        manifest,
        shard,
    })
}

/// Every shard `0..N` exactly once, of one experiment, version and count; returned in order.
fn check_set(shards: Vec<ShardDir>) -> anyhow::Result<Vec<ShardDir>> {
    let Some(first) = shards.first() else {
        return Err(usage("merge needs at least one shard folder".into()));
    };
    let (sha, version, count) = (
        first.manifest.experiment_sha256.clone(),
        first.manifest.version.clone(),
        first.shard.count,
    );
    let name0 = first.dir.display().to_string();
    let command = first.manifest.command;
    for s in &shards[1..] {
        let m = &s.manifest;
        if m.experiment_sha256 != sha {
            return Err(usage(format!(
                "{} is a shard of another experiment (`{}`, sha256 {}) than {} (`{}`, sha256 {}): merge the shards of one sweep",
                s.dir.display(),
                m.experiment_name,
                short(&m.experiment_sha256),
                name0,
                first.manifest.experiment_name,
                short(&sha)
            )));
        }
        if m.version != version {
            return Err(usage(format!(
                "{} was written by ehatune {}, {} by {}: run every shard with one version",
                s.dir.display(),
                m.version,
                name0,
                version
            )));
        }
        if s.shard.count != count {
            return Err(usage(format!(
                "{} is shard {}/{}, {} is shard {}/{}: every shard of a sweep has the same count",
                s.dir.display(),
                s.shard.index,
                s.shard.count,
                name0,
                first.shard.index,
                count
            )));
        }
    }
    let mut by_index: BTreeMap<usize, ShardDir> = BTreeMap::new();
    for s in shards {
        if let Some(other) = by_index.get(&s.shard.index) {
            return Err(usage(format!(
                "shard {}/{count} is given twice: {} and {}",
                s.shard.index,
                other.dir.display(),
                s.dir.display()
            )));
        }
        by_index.insert(s.shard.index, s);
    }
    let rows = by_index.values().map(|s| s.shard.end).max().unwrap_or(0);
    // the count of missing shards, and the first few named (a count of millions would make
    // a message of millions)
    const NAMED: usize = 10;
    let n_missing = count - by_index.len();
    if n_missing > 0 {
        let mut named: Vec<String> = (0..count)
            .filter(|k| !by_index.contains_key(k))
            .take(NAMED)
            .map(|k| {
                let s = Shard::of(k, count, rows);
                format!("{k}/{count} (rows {}..{})", s.first, s.end)
            })
            .collect();
        if n_missing > NAMED {
            named.push(format!("and {} more", n_missing - NAMED));
        }
        return Err(UsageError::with(
            format!(
                "missing shard{} {} of the {count}",
                if n_missing == 1 { "" } else { "s" },
                named.join(", ")
            ),
            Remedy::RunMissingShards {
                mode: command,
                count,
                several: n_missing > 1,
            },
        )
        .into());
    }
    Ok(by_index.into_values().collect())
}

/// Reads and checks the shard folders `dirs` of `mode` (the first one's command when `None`)
/// as one complete set, in shard order; each is locked while it is read (a shard still being
/// written is refused), one at a time, so a merge of many shards holds one lock file open,
/// not one per shard. Its rows are read again later under [`ShardDir::lock`].
pub fn read_set(dirs: &[PathBuf], mode: Mode) -> anyhow::Result<Vec<ShardDir>> {
    let mut shards = vec![];
    let mut seen = std::collections::BTreeSet::new();
    for d in dirs {
        if !seen.insert(d.canonicalize().unwrap_or_else(|_| d.clone())) {
            return Err(usage(format!("{} is given twice", d.display())));
        }
        folder::require_run_folder(d)?;
        let _lock = RunLock::acquire_reader(d, "a merge")?;
        shards.push(read_shard(d, mode)?);
    }
    check_set(shards)
}

/// The command of the first shard folder of `dirs` (what `merge` is merging).
pub fn command_of(dirs: &[PathBuf]) -> anyhow::Result<Mode> {
    let Some(d) = dirs.first() else {
        return Err(usage("merge needs at least one shard folder".into()));
    };
    Ok(folder::load_manifest(d)?.1.command)
}
