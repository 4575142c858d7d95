//! Shards of `simulate --scenarios N` (and the manifest of any episodes shard, which
//! `verify --shard` writes too): shard K of N simulates scenarios `⌊K·S/N⌋..⌊(K+1)·S/N⌋` of
//! the S, by index, into a shard folder; `ehatune merge` concatenates their episodes and writes what the
//! whole command would have: `scenarios.json` (its `--json` output) and `per-scenario.csv`
//! (its `--per-scenario` file).

use std::path::{Path, PathBuf};
use std::time::{Instant, SystemTime};

use ehatune_objectives::EpisodeMetrics;
use rayon::prelude::*;

use crate::distribute::Dist;
use crate::experiment::Experiment;
use crate::runfolder::shards::{read_set, ShardDir};
use crate::runfolder::{self as folder, episodes, Manifest, Mode, Shard, Status};
use crate::scenarios::{self, Scenario};
use crate::simulate::{scenarios_report, write_per_scenario, ScenariosReport};

/// The merged `simulate --scenarios` output files.
pub const SCENARIOS_JSON: &str = "scenarios.json";
/// See [`SCENARIOS_JSON`].
pub const PER_SCENARIO: &str = "per-scenario.csv";

/// What an episodes shard is about.
#[derive(Debug, Clone)]
pub struct EpisodesShard<'a> {
    /// The experiment (for verify, the run's, with the candidate's controller).
    pub exp: &'a Experiment,
    /// `Simulate` or `Verify`.
    pub mode: Mode,
    /// Scenario seed.
    pub seed: u64,
    /// Scenarios of the whole command.
    pub total: usize,
    /// For verify: the run folder and the candidate given (`None`: the best).
    pub verifies: Option<(String, Option<usize>)>,
    /// For verify: the SHA-256 of the verified controller ([`controller_sha256`]).
    ///
    /// [`controller_sha256`]: crate::runfolder::controller_sha256
    pub verified_controller_sha256: Option<String>,
    /// Worker threads (for the manifest).
    pub threads: usize,
}

/// Scenarios `first..end` of the set drawn with `seed`, in parallel, in order.
pub fn draw_range(
    exp: &Experiment,
    seed: u64,
    first: usize,
    end: usize,
) -> anyhow::Result<Vec<Scenario>> {
    Ok((first..end)
        .into_par_iter()
        .map(|i| scenarios::draw(exp, seed, i))
        .collect::<Result<_, _>>()?)
}

/// Writes episodes shard `shard` of `what` to the new folder `out`: episodes.csv of the
/// shard's scenarios and the manifest.
pub fn write_episodes_shard(
    what: &EpisodesShard<'_>,
    shard: Shard,
    out: &Path,
    episodes: &[EpisodeMetrics],
    started: (SystemTime, Instant),
) -> anyhow::Result<PathBuf> {
    let exp = what.exp;
    let dir = folder::create(&exp.name, &Some(out.to_owned()))?;
    let _lock = folder::lock::RunLock::acquire(&dir, what.mode.command())?;
    let sha_episodes = episodes::write(&dir.join(episodes::EPISODES), shard.first, episodes)?;
    let (toml_text, sha) = folder::resolved(exp);
    let wall_s = started.1.elapsed().as_secs_f64();
    let c = &exp.config;
    let m = Manifest {
        arch: std::env::consts::ARCH.into(),
        command: what.mode,
        episodes: episodes.len(),
        episodes_per_s: episodes.len() as f64 / wall_s.max(1e-9),
        evaluations: episodes.len(),
        experiment: serde_json::to_value(c).unwrap_or_default(),
        experiment_file: crate::experiment::absolute(&exp.path).display().to_string(),
        experiment_name: exp.name.clone(),
        experiment_sha256: sha,
        experiment_toml: toml_text,
        finished_utc: folder::utc_stamp(SystemTime::now()),
        git_commit: folder::git_commit(),
        holdout_seed: 0,
        os: std::env::consts::OS.into(),
        percentile: None,
        scoring: None,
        resumed_from_evaluations: None,
        shard: Some(shard),
        merged_shards: None,
        episodes_sha256: Some(sha_episodes),
        verifies: what.verifies.clone(),
        verified_controller_sha256: what.verified_controller_sha256.clone(),
        inputs: folder::inputs::hashes(exp)?,
        rustc: env!("EHATUNE_RUSTC_VERSION").into(),
        scenarios: what.total,
        seed: what.seed,
        started_utc: folder::utc_stamp(started.0),
        status: Status::Complete,
        threads: what.threads,
        tool: "ehatune".into(),
        version: env!("CARGO_PKG_VERSION").into(),
        wall_s,
    };
    folder::write_json_sorted(&dir.join(folder::MANIFEST), &m)?;
    Ok(dir)
}

/// Runs shard `(k, n)` of `simulate --scenarios total` of the experiment's own controller
/// into `out`; returns the folder and the shard.
pub fn simulate_shard(
    what: &EpisodesShard<'_>,
    (k, n): (usize, usize),
    out: &Path,
) -> anyhow::Result<(PathBuf, Shard)> {
    let started = (SystemTime::now(), Instant::now());
    let exp = what.exp;
    let shard = Shard::of(k, n, what.total);
    let set = draw_range(exp, what.seed, shard.first, shard.end)?;
    let ep = crate::eval::evaluate(
        Dist::LOCAL,
        &set,
        &exp.config.controller,
        &exp.config.metrics,
    );
    let dir = write_episodes_shard(what, shard, out, &ep, started)?;
    Ok((dir, shard))
}

/// The episodes of a complete, checked set of episodes shards, in scenario order.
pub fn gather_episodes(shards: &[ShardDir]) -> anyhow::Result<Vec<EpisodeMetrics>> {
    let mut all = Vec::new();
    for s in shards {
        let sha = s.manifest.episodes_sha256.as_deref().unwrap_or_default();
        let path = s.dir.join(episodes::EPISODES);
        let _lock = s.lock()?;
        all.extend(episodes::read(&path, sha, s.shard.first, s.shard.len())?);
    }
    Ok(all)
}

/// Merges `simulate --scenarios N --shard K/N` folders into `out`: scenarios.json and
/// per-scenario.csv, as the whole command writes them.
pub fn merge_simulate(dirs: &[PathBuf], out: &Path) -> anyhow::Result<ScenariosReport> {
    let shards = read_set(dirs, Mode::Simulate)?;
    let exp = shards[0].exp.clone();
    let (seed, total) = (shards[0].manifest.seed, shards[0].manifest.scenarios);
    let episodes = gather_episodes(&shards)?;
    let set = draw_range(&exp, seed, 0, total)?;
    let dir = folder::create(&exp.name, &Some(out.to_owned()))?;
    write_per_scenario(&dir.join(PER_SCENARIO), &set, &episodes)?;
    let report = scenarios_report(&exp, seed, episodes);
    let mut json = serde_json::to_string_pretty(&report)?;
    json.push('\n');
    crate::files::write_atomic(&dir.join(SCENARIOS_JSON), json.as_bytes())?;
    Ok(report)
}
