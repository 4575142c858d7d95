//! `ehatune merge SHARD_DIR... --out RUN_DIR`: the shards of a sweep put back together.
//!
//! The shards are checked first, each problem named: all of one experiment (the SHA-256 of
//! its resolved TOML), one ehatune version and one shard count; none missing or given twice;
//! each complete, its rows intact (the checksum chain) and as many as its part of the design.
//! Their rows are then written, renumbered and re-chained, to a new run folder, which is
//! finished as a resumed sweep would be: the rows are replayed (each checked against the
//! design point the sweep proposes at that index), and best.json, history.csv and the
//! manifest are written. So evaluations.csv, history.csv and best.json are byte-identical
//! to those of the same sweep run on one machine.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::{run, Outcome, Progress, RunOptions};
use crate::error::UsageError;
use crate::experiment::Experiment;
use crate::runfolder::evaluations::{self, EvaluationsWriter};
use crate::runfolder::{self as folder, Manifest, Mode, Shard, Status};

/// One shard folder, read and checked on its own.
struct ShardDir {
    dir: PathBuf,
    exp: Experiment,
    manifest: Manifest,
    shard: Shard,
}

fn usage(m: String) -> anyhow::Error {
    UsageError::new(m).into()
}

fn short(sha: &str) -> &str {
    &sha[..sha.len().min(12)]
}

/// Reads shard folder `dir`: a manifest of a sweep shard, complete.
fn read_shard(dir: &Path) -> anyhow::Result<ShardDir> {
    let (exp, manifest) = folder::load_manifest(dir)?;
    let Some(shard) = manifest.shard else {
        return Err(usage(format!(
            "{} is not a shard (its manifest has no `shard`): merge takes the folders that `ehatune sweep --shard K/N` wrote",
            dir.display()
        )));
    };
    if manifest.status != Status::Complete {
        let state = match manifest.status {
            Status::Interrupted => "was interrupted",
            _ => "is unfinished (still running, or killed)",
        };
        return Err(usage(format!(
            "shard {}/{} ({}) {state} after {} of its {} rows: finish it with `ehatune sweep --resume {}`, then merge",
            shard.index,
            shard.count,
            dir.display(),
            folder::evaluation_rows(dir),
            shard.len(),
            dir.display()
        )));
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
    let missing: Vec<String> = (0..count)
        .filter(|k| !by_index.contains_key(k))
        .map(|k| {
            let s = Shard::of(k, count, rows);
            format!("{k}/{count} (rows {}..{})", s.first, s.end)
        })
        .collect();
    if !missing.is_empty() {
        return Err(usage(format!(
            "missing shard{} {} of the {count}: run `ehatune sweep EXPERIMENT --shard K/{count}` for {}, then merge all {count}",
            if missing.len() == 1 { "" } else { "s" },
            missing.join(", "),
            if missing.len() == 1 { "it" } else { "each" }
        )));
    }
    Ok(by_index.into_values().collect())
}

/// Writes the shards' rows, renumbered from 0 and re-chained, to `dir`/evaluations.csv.
fn write_rows(shards: &[ShardDir], dir: &Path) -> anyhow::Result<usize> {
    let sha = &shards[0].manifest.experiment_sha256;
    let mut header0: Option<String> = None;
    let mut writer: Option<EvaluationsWriter> = None;
    let mut index = 0usize;
    for s in shards {
        let path = s.dir.join(folder::EVALUATIONS);
        let n = evaluations::for_each_checked_row(&path, sha, |header, text| {
            if header0.as_deref() != Some(header) {
                if let Some(h) = &header0 {
                    anyhow::bail!(
                        "{}: its header differs from the first shard's ({h})",
                        path.display()
                    );
                }
                header0 = Some(header.to_owned());
                writer = Some(EvaluationsWriter::create(
                    &dir.join(folder::EVALUATIONS),
                    header,
                    sha,
                )?);
            }
            let w = writer
                .as_mut()
                .ok_or_else(|| anyhow::anyhow!("no writer"))?;
            // the first field is the row's index in its shard
            let rest = text.split_once(',').map_or("", |(_, r)| r);
            w.write_text(&format!("{index},{rest}"))?;
            index += 1;
            Ok(())
        })?;
        if n != s.shard.len() {
            return Err(usage(format!(
                "{}: {n} whole rows, but shard {}/{} holds {} (rows {}..{} of the design): finish it with `ehatune sweep --resume {}`",
                path.display(),
                s.shard.index,
                s.shard.count,
                s.shard.len(),
                s.shard.first,
                s.shard.end,
                s.dir.display()
            )));
        }
    }
    match writer {
        Some(mut w) => w.flush()?,
        None => {
            // every shard empty: the header of a sweep with no rows
            let names = crate::search::SearchSpace::new(
                &shards[0].exp.config.search,
                &shards[0].exp.config.controller,
            )
            .names;
            EvaluationsWriter::create(
                &dir.join(folder::EVALUATIONS),
                &evaluations::header(&names),
                sha,
            )?
            .flush()?;
        }
    }
    Ok(index)
}

/// Merges the shard folders `dirs` into the new run folder `out` and finishes it there (as
/// [`run`] would a resumed sweep).
pub fn merge(
    dirs: &[PathBuf],
    out: &Path,
    threads: usize,
    progress: &dyn Progress,
) -> anyhow::Result<Outcome> {
    // each shard is locked while it is read: one still being written is refused
    let mut locks = vec![];
    let mut shards = vec![];
    let mut seen = std::collections::BTreeSet::new();
    for d in dirs {
        if !seen.insert(d.canonicalize().unwrap_or_else(|_| d.clone())) {
            return Err(usage(format!("{} is given twice", d.display())));
        }
        locks.push(folder::lock_run(d, "a merge")?);
        shards.push(read_shard(d)?);
    }
    let shards = check_set(shards)?;
    let exp = shards[0].exp.clone();
    crate::search::WRITING.store(true, std::sync::atomic::Ordering::SeqCst);
    let dir = folder::create(&exp.name, &Some(out.to_owned()))?;
    {
        let _lock = folder::lock::RunLock::acquire(&dir, "merge")?;
        let rows = write_rows(&shards, &dir)?;
        progress.note(&format!(
            "merge: {rows} rows of {} shards written to {}",
            shards.len(),
            dir.join(folder::EVALUATIONS).display()
        ));
    }
    drop(locks);
    let opts = RunOptions {
        out: Some(dir),
        threads,
        resume: true,
        merged_shards: Some(shards.len()),
    };
    run(&exp, Mode::Sweep, &opts, progress)
}
