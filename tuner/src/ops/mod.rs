//! # ops: what every face of ehatune calls
//!
//! One function per command, each taking typed options (and, for the long ones, a
//! [`Context`]: cancellation, distribution, progress) and returning typed results. The
//! command line turns its flags into these options and prints what comes back; a binding
//! (Python, FMI) does the same with its own arguments. Nothing here parses a flag or prints,
//! and no face adds logic of its own: the same options give the same numbers, bit for bit,
//! whoever asked.
//!
//! | command | function |
//! |---|---|
//! | `tune`, `sweep`, `fit` | [`search`] |
//! | `verify` | [`verify`] (and [`verify_merge`] for its shards) |
//! | `simulate` | [`simulate`], [`scenarios`], [`scenarios_shard`] |
//! | `analyze` | [`analyze`] |
//! | `export` | [`export`], [`export_plant`] |
//! | `fmu` | [`fmu`] |
//! | `report` | [`report`] |
//! | `merge` | [`merge`] |
//! | `reproduce` | [`reproduce`] |
//! | `compare` | [`compare`] |
//! | `init` | [`init`] |
//! | `paper` | [`paper`] |
//! | `bench` | [`bench`] |
//! | (bindings) many candidates on one scenario set | [`evaluate`], [`candidate_at`], [`candidate_with`], [`free`] |

mod evaluate;
mod search;
mod verify;

use std::path::{Path, PathBuf};

use ehatune_sim::episode::Sample;

pub use evaluate::{candidate_at, candidate_with, evaluate, free, Evaluated, FreeParameter};
pub use search::{After, Finished, SearchOptions, Searched};
pub use verify::{Verified, VerifyRequest};

use crate::analysis::Analysis;
use crate::context::{Context, Mode};
use crate::experiment::Experiment;
use crate::export::{ExportOptions, ExportOutcome};
use crate::report::compare::Compared;
use crate::run::scenario_shards::EpisodesShard;
use crate::run::{Outcome, RunOptions};
use crate::runfolder::{self, Shard};
use crate::scenarios::Scenario;
use crate::simulate::{ScenariosReport, SimulateReport};

/// An experiment file with its overrides and, optionally, a controller to use instead of
/// its `[controller]`.
#[derive(Debug, Clone, Default)]
pub struct Source {
    /// The experiment file.
    pub experiment: PathBuf,
    /// Overrides (`KEY=VALUE`, dotted keys).
    pub sets: Vec<String>,
    /// A run folder (its best, or row `candidate`) or a controller file an export wrote.
    pub controller: Option<PathBuf>,
    /// With a run folder: this row instead of the best.
    pub candidate: Option<usize>,
}

impl Source {
    /// The experiment, checked, with the controller loaded in; overrides of `controller.*`
    /// apply to the loaded controller too (on top of it, never dropped).
    pub fn load(&self) -> anyhow::Result<Experiment> {
        let e = Experiment::load(&self.experiment, &self.sets)?;
        match &self.controller {
            None => Ok(e),
            Some(p) => with_controller_file(e, &self.sets, p, self.candidate),
        }
    }
}

/// `e` with the controller of `file` (a run folder, its best or row `candidate`, or a
/// controller file an export wrote) instead of its `[controller]`; the `controller.*`
/// overrides among `sets` apply on top of the loaded controller (never dropped).
pub fn with_controller_file(
    e: Experiment,
    sets: &[String],
    file: &Path,
    candidate: Option<usize>,
) -> anyhow::Result<Experiment> {
    let mut c = crate::export::load_controller(file, candidate)?;
    let over: Vec<&String> = (sets.iter())
        .filter(|s| s.trim_start().starts_with("controller."))
        .collect();
    if !over.is_empty() {
        c = overridden(c, &over, &e.path)?;
    }
    Ok(e.with_controller(c)?)
}

/// `ctrl` with the `controller.*` overrides `sets` applied (checked as the experiment's are).
fn overridden(
    ctrl: ehatune_sim::prelude::ControllerConfig,
    sets: &[&String],
    path: &Path,
) -> anyhow::Result<ehatune_sim::prelude::ControllerConfig> {
    use crate::experiment::InputError;
    let mut t = toml::Table::new();
    t.insert("controller".into(), toml::Value::try_from(&ctrl)?);
    for s in sets {
        crate::experiment::apply_set(&mut t, s).map_err(|(key, message)| InputError::Key {
            path: path.to_owned(),
            key,
            message,
        })?;
    }
    let value = t
        .remove("controller")
        .unwrap_or(toml::Value::Table(toml::Table::new()));
    Ok(crate::experiment::error::deserialize_table(
        value,
        path,
        "controller.",
    )?)
}

/// Runs (or resumes) a tune, sweep or fit, and writes what follows it.
pub fn search(o: &SearchOptions, ctx: Context<'_>) -> anyhow::Result<Searched> {
    search::search(o, ctx)
}

/// Verifies a run's controller (or one shard of its Monte Carlo).
pub fn verify(r: &VerifyRequest, ctx: Context<'_>) -> anyhow::Result<Verified> {
    verify::run(r, ctx)
}

/// Finishes a verification from its merged Monte Carlo shards.
pub fn verify_merge(dirs: &[PathBuf], out: &Path, ctx: Context<'_>) -> anyhow::Result<Verified> {
    verify::merge_shards(dirs, out, ctx)
}

/// The linear analysis of an experiment's controller.
pub fn analyze(src: &Source) -> anyhow::Result<Analysis> {
    Ok(crate::analysis::analyze(&src.load()?))
}

/// One episode: the nominal one, or scenario `scenario` of `seed` (default the experiment's).
#[derive(Debug, Clone, Default)]
pub struct SimulateOptions {
    /// The experiment.
    pub source: Source,
    /// A scenario to replay instead of the nominal episode.
    pub scenario: Option<usize>,
    /// Its seed.
    pub seed: Option<u64>,
    /// Keep every sample (for a trace or a plot).
    pub record: bool,
    /// Play this open-loop command (a CSV of `t_s` and `u_v`) instead of closing the loop.
    pub command: Option<PathBuf>,
}

/// An episode simulated.
#[derive(Debug)]
pub struct Simulated {
    /// The experiment (with its controller).
    pub experiment: Experiment,
    /// The scenario replayed, if one was.
    pub scenario: Option<Scenario>,
    /// Its metrics.
    pub report: SimulateReport,
    /// Every sample, when recorded.
    pub samples: Vec<Sample>,
}

/// Simulates one episode.
pub fn simulate(o: &SimulateOptions) -> anyhow::Result<Simulated> {
    let e = o.source.load()?;
    let Some(path) = &o.command else {
        return simulate_experiment(e, o.scenario, o.seed, o.record);
    };
    if let Some(fmu) = &e.config.plant.fmu {
        return Err(crate::error::UsageError::new(format!(
            "an open-loop command plays into ehatune's own plant; {} steps the FMU {fmu} (plant.fmu) instead: run the FMU open loop in the tool that made it, or drop plant.fmu",
            e.path.display()
        ))
        .into());
    }
    let ts = e.config.controller.sample_time;
    let tol = e.config.fit.as_ref().map_or(1e-3, |f| f.time_tolerance);
    let u_v = crate::fit::trace::read_command(path, ts, tol)?;
    let (report, samples) = crate::simulate::simulate_command(&e, &u_v, o.record);
    Ok(Simulated {
        experiment: e,
        scenario: None,
        report,
        samples,
    })
}

/// Simulates one episode of a loaded experiment: the nominal one, or scenario `scenario` of
/// `seed` (default the experiment's); `record` keeps every sample.
pub fn simulate_experiment(
    e: Experiment,
    scenario: Option<usize>,
    seed: Option<u64>,
    record: bool,
) -> anyhow::Result<Simulated> {
    let (scenario, (report, samples)) = match scenario {
        None => (None, crate::simulate::simulate(&e, record)),
        Some(i) => {
            let seed = seed.unwrap_or(e.config.seed);
            let sc = crate::scenarios::draw(&e, seed, i)?;
            let r = crate::simulate::simulate_scenario(&e, &sc);
            (Some(sc), r)
        }
    };
    Ok(Simulated {
        experiment: e,
        scenario,
        report,
        samples,
    })
}

/// The experiment's controller on `count` scenarios of `seed`.
#[derive(Debug, Clone, Default)]
pub struct ScenariosOptions {
    /// The experiment.
    pub source: Source,
    /// How many scenarios.
    pub count: usize,
    /// Their seed (default the experiment's).
    pub seed: Option<u64>,
}

/// The controller on N scenarios: its evaluation and the scenarios.
pub fn scenarios(o: &ScenariosOptions) -> anyhow::Result<(ScenariosReport, Vec<Scenario>)> {
    check_count(o.count)?;
    let e = o.source.load()?;
    let seed = o.seed.unwrap_or(e.config.seed);
    let set = crate::scenarios::draw_set(&e, seed, o.count)?;
    Ok((crate::simulate::simulate_scenarios(&e, &set, seed), set))
}

/// A usage error unless `n` scenarios is a count simulate takes (1 to [`MAX_SCENARIOS`]).
///
/// [`MAX_SCENARIOS`]: crate::experiment::MAX_SCENARIOS
fn check_count(n: usize) -> anyhow::Result<()> {
    let max = crate::experiment::MAX_SCENARIOS;
    if n == 0 || n > max {
        return Err(crate::error::UsageError::new(format!(
            "{n} scenarios: simulate takes 1 to {max}"
        ))
        .into());
    }
    Ok(())
}

/// A usage error unless shard `k` of `count` is one (0 ≤ k < count ≤ [`MAX_SHARDS`]).
///
/// [`MAX_SHARDS`]: crate::runfolder::MAX_SHARDS
pub fn check_shard((k, count): (usize, usize)) -> anyhow::Result<()> {
    let max = crate::runfolder::MAX_SHARDS;
    if count == 0 || count > max || k >= count {
        return Err(crate::error::UsageError::new(format!(
            "shard {k}/{count}: a shard is K/N with 0 <= K < N <= {max}"
        ))
        .into());
    }
    Ok(())
}

/// One shard of [`scenarios`], written to `out` (default
/// `results/<experiment>/simulate-shard-K-of-N`) for [`merge`].
pub fn scenarios_shard(
    o: &ScenariosOptions,
    (k, count): (usize, usize),
    out: Option<PathBuf>,
    threads: usize,
) -> anyhow::Result<(PathBuf, Shard, u64)> {
    check_shard((k, count))?;
    check_count(o.count)?;
    let e = o.source.load()?;
    let seed = o.seed.unwrap_or(e.config.seed);
    let out = out.unwrap_or_else(|| {
        PathBuf::from("results")
            .join(&e.name)
            .join(format!("simulate-shard-{k}-of-{count}"))
    });
    let what = EpisodesShard {
        exp: &e,
        mode: Mode::Simulate,
        seed,
        total: o.count,
        verifies: None,
        verified_controller_sha256: None,
        threads,
    };
    let (dir, s) = crate::run::scenario_shards::simulate_shard(&what, (k, count), &out)?;
    Ok((dir, s, seed))
}

/// Exports a run's controller to firmware configuration.
pub fn export(run: &Path, o: &ExportOptions) -> anyhow::Result<ExportOutcome> {
    crate::export::export(run, o)
}

/// Writes the plant of the run in `dir` as an FMI 2.0 Co-Simulation FMU to `out` (default
/// `RUN/firmware/ehatune_plant.fmu`), packing the plant library at `library`.
pub fn export_plant(dir: &Path, out: Option<PathBuf>, library: &Path) -> anyhow::Result<PathBuf> {
    crate::export::fmu_plant::export_plant(dir, out, library)
}

/// What `fmu` writes of an experiment.
#[derive(Debug, Clone)]
pub struct FmuOptions {
    /// The experiment (and, optionally, a controller instead of its `[controller]`).
    pub source: Source,
    /// The FMU to write.
    pub out: PathBuf,
    /// The plant instead of the controller, packing the plant library at this path.
    pub plant_library: Option<PathBuf>,
}

/// An experiment's controller (or, with a plant library, its plant) as an FMI 2.0
/// Co-Simulation FMU, without a run folder: the FMUs of `export --format fmu [--plant]` for
/// an experiment's own `[controller]` (the paper's, a hand-tuned one).
pub fn fmu(o: &FmuOptions) -> anyhow::Result<PathBuf> {
    let e = o.source.load()?;
    let abs = crate::experiment::inputs::absolute(&o.out);
    if let Some(i) = e.input_files().iter().find(|i| **i == abs) {
        return Err(crate::error::UsageError::new(format!(
            "{} is an input of the experiment ({}); write the FMU to another path",
            o.out.display(),
            i.display()
        ))
        .into());
    }
    if let Some(lib) = &o.plant_library {
        let so = crate::export::fmu_plant::library(lib)?;
        crate::export::fmu_plant::write_plant(&e, &o.out, &so)?;
        return Ok(o.out.clone());
    }
    let c = &e.config;
    let dac = c.export.dac_scale_v_per_count(c.plant.u_max);
    let (_, sha) = runfolder::resolved(&e);
    let v = crate::export::stamped(&e, &c.controller, (&sha, "", 0), dac);
    let bytes = crate::export::fmu::build(&v, None)?;
    if let Some(p) = o.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(p)
            .map_err(|err| anyhow::anyhow!("cannot create {}: {err}", p.display()))?;
    }
    crate::files::write_atomic(&o.out, &bytes)?;
    Ok(o.out.clone())
}

/// Writes a run's report (report.md, report.html, the plots); returns report.md.
pub fn report(run: &Path) -> anyhow::Result<PathBuf> {
    crate::report::write_report(run)
}

/// Runs side by side.
pub fn compare(runs: &[PathBuf]) -> anyhow::Result<Vec<Compared>> {
    crate::report::compare::compare(runs)
}

/// What merging shard folders made.
#[derive(Debug)]
pub enum Merged {
    /// A sweep's run folder, finished as a sweep ends.
    Sweep(Box<Finished>),
    /// `simulate --scenarios`'s output.
    Scenarios(Box<ScenariosReport>),
    /// A verification.
    Verify(Verified),
}

/// Joins the shard folders `dirs` (all of one command, every shard once) into `out`.
pub fn merge(
    dirs: &[PathBuf],
    out: &Path,
    threads: usize,
    ctx: Context<'_>,
) -> anyhow::Result<Merged> {
    match runfolder::shards::command_of(dirs)? {
        Mode::Simulate => Ok(Merged::Scenarios(Box::new(
            crate::run::scenario_shards::merge_simulate(dirs, out)?,
        ))),
        Mode::Verify => Ok(Merged::Verify(verify::merge_shards(dirs, out, ctx)?)),
        _ => {
            ctx.cancel.arm();
            let outcome = crate::run::merge(dirs, out, threads, ctx)?;
            let (e, _) = runfolder::load_manifest(&outcome.dir)?;
            let after = search::following(&outcome, &e, Mode::Sweep, false, ctx.alone())?;
            Ok(Merged::Sweep(Box::new(Finished {
                experiment: e,
                outcome,
                after,
            })))
        }
    }
}

/// What a reproduction found.
#[derive(Debug)]
pub struct Reproduced {
    /// The version of ehatune that made the run.
    pub version: String,
    /// The fresh run's folder.
    pub out: PathBuf,
    /// Its outcome.
    pub outcome: Outcome,
    /// The first difference in evaluations.csv or best.json, if any.
    pub difference: Option<String>,
    /// Rows of evaluations.csv.
    pub rows: usize,
}

/// Re-runs a run folder's manifest into `out` (default `RUN-reproduce`, `-reproduce-2`, ...)
/// and compares evaluations.csv and best.json byte for byte.
pub fn reproduce(
    run: &Path,
    out: Option<PathBuf>,
    threads: usize,
    ctx: Context<'_>,
) -> anyhow::Result<Reproduced> {
    let data = runfolder::load(run)?;
    let out = out.unwrap_or_else(|| default_reproduction(run));
    let opts = RunOptions {
        out: Some(out.clone()),
        threads,
        resume: false,
        merged_shards: None,
    };
    let outcome = crate::run::run(&data.exp, data.manifest.command, &opts, ctx)?;
    Ok(Reproduced {
        version: data.manifest.version.clone(),
        difference: runfolder::first_difference(run, &out)?,
        rows: runfolder::evaluation_rows(&out),
        out,
        outcome,
    })
}

/// `RUN-reproduce`, or `-reproduce-2`, ... if taken.
fn default_reproduction(dir: &Path) -> PathBuf {
    let base = dir
        .as_os_str()
        .to_string_lossy()
        .trim_end_matches('/')
        .to_owned();
    let mut p = PathBuf::from(format!("{base}-reproduce"));
    let mut k = 2;
    while p.exists() {
        p = PathBuf::from(format!("{base}-reproduce-{k}"));
        k += 1;
    }
    p
}

/// Starts an experiment folder for a rig in `dir` (new or empty): the files `template`
/// describes and the schema for editors; returns what it wrote.
pub fn init(
    dir: &Path,
    template: crate::experiment::template::Template,
) -> anyhow::Result<Vec<PathBuf>> {
    use crate::error::UsageError;
    if dir.is_file() {
        return Err(UsageError::new(format!(
            "{} is a file, not a folder; init writes a new folder",
            dir.display()
        ))
        .into());
    }
    if dir.is_dir() {
        let mut entries = std::fs::read_dir(dir)
            .map_err(|e| UsageError::new(format!("cannot read {}: {e}", dir.display())))?;
        if entries.next().is_some() {
            return Err(UsageError::new(format!(
                "{} is not empty: init writes only into a new or empty folder (nothing was written)",
                dir.display()
            ))
            .into());
        }
    }
    std::fs::create_dir_all(dir)
        .map_err(|e| UsageError::new(format!("cannot create {}: {e}", dir.display())))?;
    let schema_json = serde_json::to_string_pretty(&crate::experiment::schema::schema())? + "\n";
    let written = crate::experiment::template::files(template, &schema_json);
    let paths: Vec<(PathBuf, &[u8])> = written
        .iter()
        .map(|(name, text)| (dir.join(name), text.as_bytes()))
        .collect();
    let refs: Vec<(&Path, &[u8])> = paths.iter().map(|(p, b)| (p.as_path(), *b)).collect();
    crate::files::write_all_atomic(&refs)?;
    Ok(paths.into_iter().map(|(p, _)| p).collect())
}

/// Runs every experiment of the paper in `experiments` (with the overrides `sets`) and
/// writes the paper report to `out`.
pub fn paper(
    experiments: &Path,
    out: &Path,
    sets: &[String],
) -> anyhow::Result<crate::paper::PaperResult> {
    crate::paper::reproduce_paper(experiments, out, sets)
}

/// The episode-throughput benchmark (and the fast path's accuracy when `accuracy`).
pub fn bench(
    candidates: usize,
    scenarios: usize,
    duration_s: f64,
    accuracy: bool,
) -> anyhow::Result<crate::bench::BenchReport> {
    crate::bench::bench(candidates, scenarios, duration_s, accuracy)
}

pub use crate::fit::plan::{Plan, PlanOptions, Recording};

/// The recording plan of a fit experiment ([`crate::fit::plan`]); with `out`, also the
/// references to play and the fit.toml that reads the recordings back, written there.
pub fn plan(
    src: &Source,
    opts: &PlanOptions,
    out: Option<&std::path::Path>,
) -> anyhow::Result<Plan> {
    if opts.count == 0 {
        return Err(crate::error::UsageError::new(
            "count 0: a plan chooses at least one recording",
        )
        .into());
    }
    if let Some(pa) = opts
        .pressure_noise_pa
        .filter(|p| !(p.is_finite() && *p > 0.0))
    {
        return Err(crate::error::UsageError::new(format!(
            "pressure noise {pa} Pa: a noise level above 0 Pa (or a rig that records no pressure)"
        ))
        .into());
    }
    if let Some(dir) = out.filter(|d| std::fs::read_dir(d).is_ok_and(|mut e| e.next().is_some())) {
        return Err(crate::error::UsageError::new(format!(
            "{}: the folder exists and is not empty (a plan's recordings go into its data/): choose a new one",
            dir.display()
        ))
        .into());
    }
    let exp = src.load()?;
    let p = crate::fit::plan::plan(&exp, opts)?;
    if let Some(dir) = out {
        crate::fit::plan::write(&p, &exp, &src.sets, dir)?;
        let json = serde_json::to_string_pretty(&p)?;
        crate::files::write_atomic(&dir.join("plan.json"), json.as_bytes())?;
    }
    Ok(p)
}
