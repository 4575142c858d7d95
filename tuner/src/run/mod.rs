//! `ehatune sweep`, `ehatune tune` and `ehatune fit`: a search over the experiment's free
//! parameters, written to a run folder as it goes.
//!
//! A run draws the tuning and held-out scenarios, creates (or, resuming, reopens) the run
//! folder, writes the manifest, evaluates the design in batches of 64, then (tune) the
//! optimizer, and finally scores the best row against the paper's controllers. Every row
//! reaches `evaluations.csv` as its batch finishes, so an interrupted run keeps what it did;
//! a resumed one replays the rows on disk and ends byte-identical to an uninterrupted run.
//! Progress reaches the caller through the context's [`Progress`]; nothing here prints.

mod best;
pub use best::summary_of;
mod fit;
mod merge;
mod polish;
pub use polish::CONFIRM_FACTOR;
pub mod scenario_shards;

pub use merge::merge;

use std::path::PathBuf;
use std::time::{Instant, SystemTime};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

pub use crate::runfolder::Mode;

use crate::context::{Cancelled, Context, Progress, Resumable};
use crate::error::{Remedy, UsageError};
use crate::eval::CandidateResult;
use crate::experiment::search::Optimizer;
use crate::experiment::Experiment;
use crate::runfolder::evaluations::{self, EvaluationsWriter};
use crate::runfolder::history::HistoryWriter;
use crate::runfolder::{self as folder, Best, Manifest, Shard, Status};
use crate::scenarios::draw_set;
use crate::search::{
    optimize, BudgetReached, CachedRow, Observer, Problem, Row, Scorer, Scoring, SearchSpace, Stage,
};
use crate::seeds::{self, Stream};

/// Options of a run.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// The run folder; default `results/<experiment>/<utc-time>`.
    pub out: Option<PathBuf>,
    /// Worker threads actually used (for the manifest).
    pub threads: usize,
    /// Continue the run in `out` (which must hold its manifest and evaluations.csv).
    pub resume: bool,
    /// `out` holds the rows of this many shards, put together by `ehatune merge`: the run
    /// replays them (as a resume does) and writes best.json, history.csv and the manifest.
    pub merged_shards: Option<usize>,
}

/// What a finished run reports.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The run folder.
    pub dir: PathBuf,
    /// `best.json`'s content.
    pub best: Best,
    /// Every evaluation.
    pub rows: Vec<Row>,
    /// Candidates evaluated.
    pub evaluations: usize,
    /// Wall time, s.
    pub wall_s: f64,
}

/// What a finished shard of a sweep reports.
#[derive(Debug, Clone)]
pub struct ShardOutcome {
    /// The shard folder.
    pub dir: PathBuf,
    /// Which rows of the design it holds.
    pub shard: Shard,
    /// Wall time, s.
    pub wall_s: f64,
}

/// Writes each row and batch to the run folder and moves the progress.
struct RunObserver<'p> {
    evaluations: EvaluationsWriter,
    history: HistoryWriter,
    progress: &'p dyn Progress,
}

impl Observer for RunObserver<'_> {
    fn evaluated(&mut self, row: &Row, result: &CandidateResult) -> anyhow::Result<()> {
        self.evaluations.write(row, result)
    }

    fn batch_done(&mut self, evaluations: usize, stage: Stage, best: f64) -> anyhow::Result<()> {
        self.evaluations.flush()?;
        self.history.line(evaluations, stage.name(), best)?;
        self.progress.position(evaluations as u64);
        Ok(())
    }
}

/// The observer of a rank that writes nothing.
struct Unobserved;

impl Observer for Unobserved {
    fn evaluated(&mut self, _: &Row, _: &CandidateResult) -> anyhow::Result<()> {
        Ok(())
    }
    fn batch_done(&mut self, _: usize, _: Stage, _: f64) -> anyhow::Result<()> {
        Ok(())
    }
}

/// What every manifest of one run shares.
struct ManifestBase<'a> {
    exp: &'a Experiment,
    mode: Mode,
    scoring: Scoring,
    threads: usize,
    toml_text: String,
    sha: String,
    started: SystemTime,
    t0: Instant,
    resumed_from: Option<usize>,
    shard: Option<Shard>,
    merged_shards: Option<usize>,
    inputs: Vec<folder::InputFile>,
}

impl ManifestBase<'_> {
    fn manifest(&self, status: Status, evaluations: usize, episodes: usize) -> Manifest {
        let wall_s = self.t0.elapsed().as_secs_f64();
        let c = &self.exp.config;
        Manifest {
            arch: std::env::consts::ARCH.into(),
            command: self.mode,
            episodes,
            episodes_per_s: episodes as f64 / wall_s.max(1e-9),
            evaluations,
            experiment: serde_json::to_value(c).unwrap_or_default(),
            experiment_file: crate::experiment::absolute(&self.exp.path)
                .display()
                .to_string(),
            experiment_name: self.exp.name.clone(),
            experiment_sha256: self.sha.clone(),
            experiment_toml: self.toml_text.clone(),
            finished_utc: folder::utc_stamp(SystemTime::now()),
            git_commit: folder::git_commit(),
            holdout_seed: seeds::seed(c.seed, Stream::Holdout),
            os: std::env::consts::OS.into(),
            percentile: Some(c.objective.percentile),
            scoring: Some(self.scoring),
            resumed_from_evaluations: self.resumed_from,
            shard: self.shard,
            merged_shards: self.merged_shards,
            episodes_sha256: None,
            verifies: None,
            verified_controller_sha256: None,
            inputs: self.inputs.clone(),
            rustc: env!("EHATUNE_RUSTC_VERSION").into(),
            scenarios: c.scenarios.count,
            seed: c.seed,
            started_utc: folder::utc_stamp(self.started),
            status,
            threads: self.threads,
            tool: "ehatune".into(),
            version: env!("CARGO_PKG_VERSION").into(),
            wall_s,
        }
    }

    /// Writes the manifest, if this process `writes` the run folder.
    fn write_if(
        &self,
        writes: bool,
        dir: &std::path::Path,
        status: Status,
        evaluations: usize,
        episodes: usize,
    ) -> anyhow::Result<()> {
        if !writes {
            return Ok(());
        }
        folder::write_json_sorted(
            &dir.join(folder::MANIFEST),
            &self.manifest(status, evaluations, episodes),
        )
    }
}

/// Candidate evaluations the run plans (for the progress bar).
fn planned(exp: &Experiment, mode: Mode, space: &SearchSpace, design: usize) -> usize {
    let s = &exp.config.search;
    design
        + match (mode, s.optimizer) {
            (Mode::Sweep, _) => 0,
            (_, Optimizer::NelderMead) => s.starts * (s.iterations as usize * 2 + space.dim() + 1),
            (_, Optimizer::ParticleSwarm) => s.particles * (s.iterations as usize + 1),
            (_, Optimizer::SimulatedAnnealing) => s.iterations as usize + 1,
        }
        + match (mode, &exp.config.fit) {
            (Mode::Fit, Some(f)) => f.scan.planned(space.dim(), s.iterations as usize),
            _ => 0,
        }
}

/// The rows on disk of a resumed run and a writer appending after them; or a new file.
fn open_evaluations(
    dir: &std::path::Path,
    space: &SearchSpace,
    resume: bool,
    sha: &str,
    progress: &dyn Progress,
) -> anyhow::Result<(Vec<CachedRow>, EvaluationsWriter)> {
    let header = evaluations::header(&space.names);
    let path = dir.join(folder::EVALUATIONS);
    if !resume {
        return Ok((vec![], EvaluationsWriter::create(&path, &header, sha)?));
    }
    let recovered = evaluations::recover_rows(&path, &header, &space.names, sha)?;
    if recovered.discarded_bytes > 0 {
        progress.note(&format!(
            "resume: discarded {} bytes of a torn last row of {}",
            recovered.discarded_bytes,
            path.display()
        ));
    }
    let mut w = EvaluationsWriter::append(&path, &recovered)?;
    w.flush()?;
    Ok((recovered.rows, w))
}

/// A shard's part of the design the whole sweep would evaluate (capped by the budget), and
/// its budget; or the whole design.
fn take_shard(
    design: Vec<Vec<f64>>,
    budget: usize,
    shard: Option<(usize, usize)>,
) -> (Vec<Vec<f64>>, usize, Option<Shard>) {
    match shard {
        None => (design, budget, None),
        Some((k, n)) => {
            let s = Shard::of(k, n, design.len().min(budget));
            (design[s.first..s.end].to_vec(), s.len(), Some(s))
        }
    }
}

/// The rows on disk (resuming) and the observer that writes evaluations.csv and history.csv.
fn open_outputs<'p>(
    dir: &std::path::Path,
    space: &SearchSpace,
    resume: bool,
    sha: &str,
    progress: &'p dyn Progress,
) -> anyhow::Result<(Vec<CachedRow>, Box<dyn Observer + 'p>)> {
    let (cache, evaluations) = open_evaluations(dir, space, resume, sha, progress)?;
    let history = HistoryWriter::create(&dir.join(folder::HISTORY))?;
    let observer = RunObserver {
        evaluations,
        history,
        progress,
    };
    Ok((cache, Box::new(observer)))
}

/// The design in batches of 64, then (tune) the optimizer, until the budget; each phase named
/// to `progress` with its total (`planned`: the optimizer's most).
fn search(
    problem: &Problem<'_>,
    design: &[Vec<f64>],
    mode: Mode,
    seed: u64,
    progress: &dyn Progress,
    planned: usize,
) -> anyhow::Result<()> {
    progress.phase(
        Stage::Design.name(),
        design.len().min(problem.budget) as u64,
        true,
    );
    for chunk in design.chunks(64) {
        match problem.batch(chunk) {
            Ok(_) => {}
            Err(e) if e.is::<BudgetReached>() => break,
            Err(e) => return Err(e),
        }
    }
    if mode != Mode::Sweep && problem.space.dim() > 0 && problem.evaluated() < problem.budget {
        let stage = Stage::of(problem.experiment().config.search.optimizer);
        progress.phase(stage.name(), planned.min(problem.budget) as u64, false);
        optimize(problem, seed)?;
        if let (Mode::Fit, Some(fit)) = (mode, &problem.experiment().config.fit) {
            let s = &problem.experiment().config.search;
            let most = fit.scan.planned(problem.space.dim(), s.iterations as usize);
            progress.phase(Stage::Scan.name(), most as u64, false);
            crate::search::scan::escape(problem, &fit.scan)?;
        }
        let s = &problem.experiment().config.search;
        if let (Mode::Tune, Some(_)) = (mode, &s.pareto) {
            let rows = problem.rows()?;
            if let Some(best) = Row::best(&rows) {
                let levels = s.pareto_levels.as_ref().map_or(6, Vec::len);
                let per = s
                    .pareto_iterations
                    .unwrap_or(crate::search::front::DEFAULT_ITERATIONS);
                progress.phase(
                    Stage::Front.name(),
                    (levels * (per as usize * 2 + problem.space.dim() + 1)) as u64,
                    false,
                );
                crate::search::front::sweep(problem, best)?;
            }
        }
    }
    // a resumed (or merged) run's best row on disk, scored again: rows edited under a valid
    // checksum chain are found here
    problem.audit()
}

/// Runs a sweep or a tune of a validated experiment.
pub fn run(
    exp: &Experiment,
    mode: Mode,
    opts: &RunOptions,
    ctx: Context<'_>,
) -> anyhow::Result<Outcome> {
    ctx.dist
        .section(|| execute(exp, mode, opts, None, ctx, finish_run))
}

/// Runs shard `index` of `count` of a sweep: the design rows [`Shard::of`] gives it, written
/// to a shard folder (manifest, evaluations.csv, history.csv) that `ehatune merge` puts
/// together with the others. No best.json: the best of a sweep is chosen over all shards.
pub fn run_shard(
    exp: &Experiment,
    (index, count): (usize, usize),
    opts: &RunOptions,
    ctx: Context<'_>,
) -> anyhow::Result<ShardOutcome> {
    let shard = Some((index, count));
    ctx.dist.section(|| {
        execute(exp, Mode::Sweep, opts, shard, ctx, |end| {
            end.write_manifest(Status::Complete, 0)?;
            Ok(ShardOutcome {
                dir: end.dir.clone(),
                shard: end.base.shard.unwrap_or_else(|| Shard::of(index, count, 0)),
                wall_s: end.base.t0.elapsed().as_secs_f64(),
            })
        })
    })
}

/// A search that ran to its end (its budget, or its optimizer's), for the run or shard that
/// finishes it.
struct Ended<'e, 'a> {
    problem: &'e Problem<'a>,
    rows: Vec<Row>,
    dir: PathBuf,
    base: &'e ManifestBase<'a>,
    writes: bool,
}

impl Ended<'_, '_> {
    /// The manifest with `status`, counting the rows' episodes and `extra` ones.
    fn write_manifest(&self, status: Status, extra: usize) -> anyhow::Result<()> {
        let n = self.rows.len();
        let episodes = row_episodes(self.problem, n) + extra;
        self.base
            .write_if(self.writes, &self.dir, status, n, episodes)
    }
}

/// A whole run's end: best.json (with the final scoring), a fit's intervals and
/// fitted.toml, the complete manifest.
fn finish_run(end: &Ended<'_, '_>) -> anyhow::Result<Outcome> {
    let rows = &end.rows;
    let best_row = Row::best(rows).ok_or_else(|| anyhow::anyhow!("no candidate was evaluated"))?;
    let (best, mut extra) = best::summarise(end.problem, rows, best_row)?;
    if end.writes {
        folder::write_json(&end.dir.join(folder::BEST), &best)?;
        // (a result polished on the soak is no row of the front: it is not marked there)
        let polished =
            (best.rerank.as_ref()).is_some_and(|r| r.polish.as_ref().is_some_and(|p| p.taken));
        let result = (!polished).then_some(best.index);
        if let Some((front, n)) = crate::search::front::summarise(end.problem, result)? {
            folder::write_json(&end.dir.join(folder::PARETO_JSON), &front)?;
            let csv = crate::search::front::csv(&front, &end.problem.space, &rows[..]);
            crate::files::write_atomic(&end.dir.join(folder::PARETO_CSV), csv.as_bytes())?;
            extra += n;
        }
    }
    let dir = end.writes.then_some(end.dir.as_path());
    let extra = extra + fit::finish(end.problem, best_row, dir)?;
    let wall_s = end.base.t0.elapsed().as_secs_f64();
    end.write_manifest(Status::Complete, extra)?;
    Ok(Outcome {
        dir: end.dir.clone(),
        best,
        evaluations: rows.len(),
        rows: rows.clone(),
        wall_s,
    })
}

/// The episodes behind `rows` rows: a fixed number per candidate (its scenarios or traces),
/// or with racing those this process ran (a resumed raced run cannot know its replayed
/// rows').
fn row_episodes(problem: &Problem<'_>, rows: usize) -> usize {
    match problem.scorer.per_candidate() {
        Some(k) => rows * k,
        None => problem.episodes_run(),
    }
}

/// A raced sweep cut into shards is refused: each batch depends on the ones before it.
fn refuse_raced_shards(exp: &Experiment, shard: Option<(usize, usize)>) -> anyhow::Result<()> {
    let raced = (exp.config.search.racing.as_ref()).is_some_and(|r| r.stages.len() > 1);
    if shard.is_some() && raced {
        return Err(UsageError::with(
            format!(
                "{}: [search.racing] makes every batch depend on the ones before it (the incumbent), so a raced sweep cannot be cut into shards",
                exp.path.display()
            ),
            Remedy::NoShardsOrRaceNothing,
        )
        .into());
    }
    Ok(())
}

/// The run folder (new, or the one resumed; a worker rank's is only a name) and, where this
/// process writes it, its lock.
fn open_folder(
    exp: &Experiment,
    mode: Mode,
    opts: &RunOptions,
    ctx: Context<'_>,
) -> anyhow::Result<(PathBuf, Option<folder::lock::RunLock>)> {
    let writes = ctx.writes();
    let dir = if opts.resume || !writes {
        opts.out.clone().unwrap_or_default()
    } else {
        folder::create(&exp.name, &opts.out)?
    };
    ctx.cancel.writing(mode, dir.clone());
    let lock = match writes {
        true => Some(folder::lock::RunLock::acquire(&dir, mode.command())?),
        false => None,
    };
    Ok((dir, lock))
}

/// The run, or one shard of a sweep, up to the end of its search; `end` finishes it.
fn execute<T>(
    exp: &Experiment,
    mode: Mode,
    opts: &RunOptions,
    shard: Option<(usize, usize)>,
    ctx: Context<'_>,
    end: impl FnOnce(&Ended<'_, '_>) -> anyhow::Result<T>,
) -> anyhow::Result<T> {
    let progress = ctx.progress;
    crate::reference::check_calibration_sets(exp)?;
    refuse_raced_shards(exp, shard)?;
    let started = SystemTime::now();
    let t0 = Instant::now();
    let c = &exp.config;
    let seed = c.seed;
    let n_s = c.scenarios.count;
    let scenarios = draw_set(exp, seeds::seed(seed, Stream::Tuning), n_s)?;
    let search_cfg = fit::search_config(exp, mode)?;
    let space = SearchSpace::new(&search_cfg, &c.controller);
    let design = space.design(&search_cfg, seed);
    // what scores a candidate, chosen once (a fit's traces are read and checked before
    // anything is written)
    let scorer = Scorer::of(exp, mode, scenarios)?;
    // from here on a stop must leave the run folder consistent
    ctx.cancel.arm();
    // in an MPI run rank 0 alone writes the run folder; the other ranks compute their share
    let writes = ctx.writes();
    let (dir, _lock) = open_folder(exp, mode, opts, ctx)?;
    let budget = c.search.max_evaluations.unwrap_or(usize::MAX);
    let (design, budget, shard) = take_shard(design, budget, shard);
    let planned = planned(exp, mode, &space, design.len());
    progress.start(planned.min(budget) as u64);
    let (toml_text, sha) = folder::resolved(exp);
    let inputs = folder::inputs::hashes(exp)?;
    let (cache, observer) = match writes {
        true => open_outputs(&dir, &space, opts.resume, &sha, progress)?,
        false => (vec![], Box::new(Unobserved) as Box<dyn Observer>),
    };
    // a resumed run's rows, read by rank 0, replayed by every rank
    let cache = ctx.dist.from_rank0(cache);
    let base = ManifestBase {
        exp,
        mode,
        scoring: scorer.scoring(),
        threads: opts.threads,
        toml_text,
        sha,
        started,
        t0,
        resumed_from: (opts.resume && opts.merged_shards.is_none()).then_some(cache.len()),
        shard,
        merged_shards: opts.merged_shards,
        inputs,
    };
    base.write_if(writes, &dir, Status::Running, cache.len(), 0)?;
    let problem = Problem::new(
        exp,
        ctx,
        space,
        scorer,
        budget,
        cache,
        ChaCha8Rng::seed_from_u64(seeds::seed(seed, Stream::AnnealingSteps)),
        observer,
    );
    let searched = search(&problem, &design, mode, seed, progress, planned);
    progress.finish();
    if let Err(e) = searched {
        if !e.is::<Cancelled>() {
            return Err(e);
        }
        let n = problem.evaluated();
        let fresh = n.saturating_sub(problem.cached());
        let episodes = row_episodes(&problem, fresh);
        base.write_if(writes, &dir, Status::Interrupted, n, episodes)?;
        return Err(Cancelled {
            resumable: Some(Resumable {
                mode,
                dir,
                evaluations: n,
            }),
        }
        .into());
    }
    end(&Ended {
        problem: &problem,
        rows: problem.rows()?,
        dir,
        base: &base,
        writes,
    })
}
