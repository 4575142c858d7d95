//! `verify`: the sign-off of a run's controller, whole, as one shard of its Monte Carlo, or
//! finished from the merged shards.

use std::path::{Path, PathBuf};

use crate::context::{Context, Mode};
use crate::error::UsageError;
use crate::export::load_controller;
use crate::runfolder::verify::{VerifyReport, VERIFY_DIR};
use crate::runfolder::{self, Shard};
use crate::verify::{monte_carlo_shard, verify, VerifyOptions};

/// What to verify.
#[derive(Debug, Clone)]
pub struct VerifyRequest {
    /// A tune (or sweep) run folder.
    pub run: PathBuf,
    /// This row instead of the best.
    pub candidate: Option<usize>,
    /// Monte Carlo scenarios (default `[verify] scenarios`).
    pub scenarios: Option<usize>,
    /// Scenario seed (default the experiment's verify stream).
    pub seed: Option<u64>,
    /// The verify folder (default `RUN/verify`, which also adds a section to the run's
    /// report), or a shard's folder (default `RUN/verify-shard-K-of-N`).
    pub out: Option<PathBuf>,
    /// Only shard K of N of the Monte Carlo.
    pub shard: Option<(usize, usize)>,
    /// Worker threads (for a shard's manifest).
    pub threads: usize,
}

/// How a verify ended.
#[derive(Debug)]
pub enum Verified {
    /// The whole verification.
    Report {
        /// What it found.
        report: Box<VerifyReport>,
        /// The verify folder.
        dir: PathBuf,
        /// The run's report, rewritten with the verification (default folder only).
        run_report: Option<PathBuf>,
    },
    /// One shard of the Monte Carlo.
    Shard {
        /// Its folder.
        dir: PathBuf,
        /// Its scenarios.
        shard: Shard,
    },
    /// An MPI rank other than 0.
    Worker,
}

/// Verifies a run's controller.
pub fn run(r: &VerifyRequest, ctx: Context<'_>) -> anyhow::Result<Verified> {
    if !r.run.join(runfolder::MANIFEST).is_file() {
        return Err(UsageError::new(format!(
            "{} is not a run folder (no {}): verify the folder a tune wrote",
            r.run.display(),
            runfolder::MANIFEST
        ))
        .into());
    }
    // in an MPI run rank 0 holds the lock and writes; the other ranks compute their share
    let lock = match ctx.writes() {
        true => Some(runfolder::lock_run_for(
            &r.run,
            r.out.as_deref(),
            "a verify",
        )?),
        false => None,
    };
    let data = runfolder::load(&r.run)?;
    if data.manifest.command != Mode::Tune && data.manifest.command != Mode::Sweep {
        return Err(UsageError::new(format!(
            "{} is not a tune or sweep run: verify signs off a tuned controller",
            r.run.display()
        ))
        .into());
    }
    check_request(r, &data.exp)?;
    let ctrl = load_controller(&r.run, r.candidate)?;
    let candidate = r.candidate.unwrap_or(data.best.index);
    if let Some((k, n)) = r.shard {
        let out = (r.out.clone()).unwrap_or_else(|| r.run.join(format!("verify-shard-{k}-of-{n}")));
        let o = VerifyOptions {
            scenarios: r.scenarios,
            seed: r.seed,
            out,
            monte_carlo: None,
        };
        let at = (r.run.as_path(), r.candidate);
        let (dir, shard) = monte_carlo_shard(&data.exp, &ctrl, at, &o, (k, n), r.threads)?;
        drop(lock);
        return Ok(Verified::Shard { dir, shard });
    }
    let out = r.out.clone().unwrap_or_else(|| r.run.join(VERIFY_DIR));
    let o = VerifyOptions {
        scenarios: r.scenarios,
        seed: r.seed,
        out: out.clone(),
        monte_carlo: None,
    };
    ctx.cancel.arm();
    let report = verify(&data.exp, &ctrl, &r.run, candidate, &o, ctx)?;
    drop(lock);
    if !ctx.writes() {
        return Ok(Verified::Worker);
    }
    let run_report = match r.out {
        None => Some(crate::report::write_report(&r.run)?),
        Some(_) => None,
    };
    Ok(Verified::Report {
        report: Box::new(report),
        dir: out,
        run_report,
    })
}

/// Refuses a request whose size the machine cannot hold, or whose seed would draw the
/// scenarios the controller was tuned or judged on (they are not fresh).
fn check_request(r: &VerifyRequest, exp: &crate::experiment::Experiment) -> anyhow::Result<()> {
    use crate::experiment::MAX_SCENARIOS;
    use crate::seeds::{seed, Stream};
    if let Some(shard) = r.shard {
        super::check_shard(shard)?;
    }
    if let Some(n) = r.scenarios {
        if !(16..=MAX_SCENARIOS).contains(&n) {
            return Err(UsageError::new(format!(
                "{n} scenarios: verify takes 16 to {MAX_SCENARIOS}"
            ))
            .into());
        }
    }
    if let Some(s) = r.seed {
        let base = exp.config.seed;
        let taken = [
            (
                Stream::Tuning,
                "the tuning scenarios (the experiment's seed)",
            ),
            (
                Stream::Holdout,
                "the held-out scenarios best.json is scored on",
            ),
            (Stream::Rerank, "the re-ranking's scenarios"),
        ];
        if let Some((_, what)) = taken.iter().find(|(st, _)| seed(base, *st) == s) {
            return Err(UsageError::new(format!(
                "seed {s} draws {what}: a sign-off needs fresh scenarios; choose another seed, or none (the verify stream)"
            ))
            .into());
        }
    }
    Ok(())
}

/// Finishes a verification from the folders of its Monte Carlo shards into `out`, as the
/// whole verify with that folder would.
pub fn merge_shards(dirs: &[PathBuf], out: &Path, ctx: Context<'_>) -> anyhow::Result<Verified> {
    let shards = runfolder::shards::read_set(dirs, Mode::Verify)?;
    let m = &shards[0].manifest;
    let Some((run, candidate)) = m.verifies.clone() else {
        return Err(UsageError::new(format!(
            "{}: its manifest does not name the run it verifies",
            shards[0].dir.display()
        ))
        .into());
    };
    for s in &shards[1..] {
        if s.manifest.verifies.as_ref() != Some(&(run.clone(), candidate)) {
            return Err(UsageError::new(format!(
                "{} verifies another run or candidate than {} ({run}): merge the shards of one verify",
                s.dir.display(),
                shards[0].dir.display()
            ))
            .into());
        }
    }
    let run_dir = PathBuf::from(&run);
    let _run_lock = runfolder::lock_run_for(&run_dir, Some(out), "a verify")?;
    let data = runfolder::load(&run_dir)?;
    if data.manifest.experiment_sha256 != m.experiment_sha256 {
        return Err(UsageError::new(format!(
            "{run} has changed since its verify shards were run (its experiment hash differs): run the shards again"
        ))
        .into());
    }
    let ctrl = load_controller(&run_dir, candidate)?;
    let sha = runfolder::controller_sha256(&ctrl);
    if let Some(s) = shards
        .iter()
        .find(|s| (s.manifest.verified_controller_sha256.as_ref()).is_some_and(|x| *x != sha))
    {
        return Err(UsageError::new(format!(
            "{} verified another controller than {run} now holds (candidate {}): its episodes cannot be merged into this verify; run the shards again",
            s.dir.display(),
            candidate.map_or("the best".to_owned(), |c| c.to_string())
        ))
        .into());
    }
    let candidate = candidate.unwrap_or(data.best.index);
    let (seed, total) = (m.seed, m.scenarios);
    let mc = crate::run::scenario_shards::gather_episodes(&shards)?;
    let o = VerifyOptions {
        scenarios: Some(total),
        seed: Some(seed),
        out: out.to_owned(),
        monte_carlo: Some(mc),
    };
    ctx.cancel.arm();
    let report = verify(&data.exp, &ctrl, &run_dir, candidate, &o, ctx)?;
    Ok(Verified::Report {
        report: Box::new(report),
        dir: out.to_owned(),
        run_report: None,
    })
}
