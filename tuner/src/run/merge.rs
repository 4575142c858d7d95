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

use std::path::{Path, PathBuf};

use super::{run, Outcome, RunOptions};
use crate::context::Context;
use crate::error::{Remedy, UsageError};
use crate::runfolder::evaluations::{self, EvaluationsWriter};
use crate::runfolder::shards::{read_set, ShardDir};
use crate::runfolder::{self as folder, Mode};

/// Writes the shards' rows, renumbered from 0 and re-chained, to `dir`/evaluations.csv.
fn write_rows(shards: &[ShardDir], dir: &Path) -> anyhow::Result<usize> {
    let sha = &shards[0].manifest.experiment_sha256;
    let mut header0: Option<String> = None;
    let mut writer: Option<EvaluationsWriter> = None;
    let mut index = 0usize;
    for s in shards {
        let path = s.dir.join(folder::EVALUATIONS);
        let _lock = s.lock()?;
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
            return Err(UsageError::with(
                format!(
                    "{}: {n} whole rows, but shard {}/{} holds {} (rows {}..{} of the design)",
                    path.display(),
                    s.shard.index,
                    s.shard.count,
                    s.shard.len(),
                    s.shard.first,
                    s.shard.end,
                ),
                Remedy::FinishShard {
                    mode: Mode::Sweep,
                    dir: s.dir.clone(),
                    index: s.shard.index,
                    count: s.shard.count,
                },
            )
            .into());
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
    ctx: Context<'_>,
) -> anyhow::Result<Outcome> {
    let shards = read_set(dirs, Mode::Sweep)?;
    let exp = shards[0].exp.clone();
    ctx.cancel.arm();
    let existed = out.exists();
    let dir = folder::create(&exp.name, &Some(out.to_owned()))?;
    let merged = (|| {
        {
            let _lock = folder::lock::RunLock::acquire(&dir, "merge")?;
            let rows = write_rows(&shards, &dir)?;
            ctx.progress.note(&format!(
                "merge: {rows} rows of {} shards written to {}",
                shards.len(),
                dir.join(folder::EVALUATIONS).display()
            ));
        }
        let opts = RunOptions {
            out: Some(dir.clone()),
            threads,
            resume: true,
            merged_shards: Some(shards.len()),
        };
        run(&exp, Mode::Sweep, &opts, ctx)
    })();
    // a refused merge leaves nothing behind (an interrupted one stays, to resume as a sweep)
    if let Err(e) = &merged {
        if !e.is::<crate::context::Cancelled>() {
            discard(&dir, existed);
        }
    }
    merged
}

/// Removes what a refused merge wrote into `dir` (the folder too, unless it `existed`, empty,
/// before the merge).
fn discard(dir: &Path, existed: bool) {
    if !existed {
        let _ = std::fs::remove_dir_all(dir);
        return;
    }
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let p = e.path();
            let _ = match p.is_dir() {
                true => std::fs::remove_dir_all(&p),
                false => std::fs::remove_file(&p),
            };
        }
    }
}
