//! `ehatune sweep`, `ehatune tune` and `ehatune fit`: run the search, print the outcome,
//! export the firmware (tune, sweep) and write the report.

use std::path::{Path, PathBuf};

use clap::Args as ClapArgs;

use super::args::{check_threads, usage, RunArgs};
use super::export::print_export;
use super::output::opt;
use super::progress::Bar;
use super::session::Session;
use ehatune_tuner::analysis::robust::{describe_at, describe_sides};
use ehatune_tuner::experiment::{Experiment, InputError};
use ehatune_tuner::export::{ExportOptions, Format};
use ehatune_tuner::run::{Mode, Outcome, RunOptions};
use ehatune_tuner::runfolder::{self, Status, Summary};

/// Arguments of `sweep`.
#[derive(Debug, ClapArgs)]
pub struct SweepArgs {
    /// Experiment file (TOML); not needed with --resume.
    #[arg(required_unless_present = "resume")]
    experiment: Option<PathBuf>,
    /// Override a key of the experiment by its dotted path. Repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = super::args::parse_set)]
    sets: Vec<String>,
    /// Evaluate only shard K of N of the design (rows ⌊K·R/N⌋ to ⌊(K+1)·R/N⌋ of its R), in
    /// a shard folder (default results/<experiment>/shard-K-of-N) that `ehatune merge`
    /// joins with the others. `auto` takes K and N from a Slurm job array
    /// (SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_COUNT); `auto/N` takes K from
    /// SLURM_ARRAY_TASK_ID or a Kubernetes Indexed Job's JOB_COMPLETION_INDEX.
    #[arg(long, value_name = "K/N", value_parser = super::args::parse_shard, conflicts_with = "resume")]
    shard: Option<super::args::ShardArg>,
    /// Run options.
    #[command(flatten)]
    pub(crate) run: RunArgs,
}

/// Arguments of `tune`.
#[derive(Debug, ClapArgs)]
pub struct TuneArgs {
    /// Experiment file (default: experiments/default.toml).
    #[arg(default_value = "experiments/default.toml")]
    experiment: PathBuf,
    /// Override a key of the experiment by its dotted path. Repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = super::args::parse_set)]
    sets: Vec<String>,
    /// Run options.
    #[command(flatten)]
    pub(crate) run: RunArgs,
}

/// Arguments of `fit`.
#[derive(Debug, ClapArgs)]
pub struct FitArgs {
    /// Fit experiment file (TOML with a [fit] section), e.g. experiments/fit/fit.toml; not
    /// needed with --resume.
    #[arg(required_unless_present = "resume")]
    pub experiment: Option<PathBuf>,
    /// Override a key of the experiment by its dotted path. Repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = super::args::parse_set)]
    pub sets: Vec<String>,
    /// Run options.
    #[command(flatten)]
    pub run: RunArgs,
}

/// Runs `fit`.
pub fn fit(args: FitArgs, session: &Session) -> anyhow::Result<()> {
    let path = args.experiment.unwrap_or_default();
    run_search(&path, &args.sets, &args.run, Mode::Fit, session)
}

/// Runs `sweep`.
pub fn sweep(args: SweepArgs, session: &Session) -> anyhow::Result<()> {
    if let (Some(given), Some(dir)) = (&args.experiment, &args.run.resume) {
        let (_, m) = runfolder::load_manifest(dir)?;
        let same = |a: &Path, b: &Path| match (a.canonicalize(), b.canonicalize()) {
            (Ok(x), Ok(y)) => x == y,
            _ => a == b,
        };
        if !same(given, Path::new(&m.experiment_file)) {
            return Err(usage(&format!(
                "{} was run from {}, not {}: --resume continues the run its manifest describes; drop the experiment argument",
                dir.display(),
                m.experiment_file,
                given.display()
            )));
        }
    }
    let path = args.experiment.unwrap_or_default();
    if let Some(arg) = args.shard {
        let (k, n) = super::args::resolve_shard(arg)?;
        check_threads(args.run.threads)?;
        let e = Experiment::load(&path, &args.sets)?;
        let out = args.run.out.clone().unwrap_or_else(|| {
            PathBuf::from("results")
                .join(&e.name)
                .join(format!("shard-{k}-of-{n}"))
        });
        return run_shard(&e, (k, n), Some(out), false, &args.run, session);
    }
    if let Some(dir) = &args.run.resume {
        let (e, m) = runfolder::load_manifest(dir)?;
        if let Some(s) = m.shard {
            if !args.sets.is_empty() {
                return Err(usage(
                    "--resume continues the run as its manifest describes it; --set cannot change it",
                ));
            }
            if m.status == Status::Complete {
                say!(
                    "{} is already complete (shard {}/{}, {} rows); nothing to resume",
                    dir.display(),
                    s.index,
                    s.count,
                    s.len()
                );
                return Ok(());
            }
            return run_shard(
                &e,
                (s.index, s.count),
                Some(dir.clone()),
                true,
                &args.run,
                session,
            );
        }
    }
    run_search(&path, &args.sets, &args.run, Mode::Sweep, session)
}

/// Runs (or resumes) shard `k` of `n` of a sweep into `out` and says how to merge it.
fn run_shard(
    e: &Experiment,
    (k, n): (usize, usize),
    out: Option<PathBuf>,
    resume: bool,
    args: &RunArgs,
    session: &Session,
) -> anyhow::Result<()> {
    require_free(e)?;
    session.install_interrupt_handler();
    let opts = RunOptions {
        out,
        threads: args.threads.unwrap_or_else(rayon::current_num_threads),
        resume,
        merged_shards: None,
    };
    let bar = Bar::new(args.quiet);
    let o = ehatune_tuner::run::run_shard(e, (k, n), &opts, session.ctx(&bar))?;
    let s = o.shard;
    say!(
        "shard {k}/{n}: design rows {}..{} ({} candidates) in {:.1} s → {}",
        s.first,
        s.end,
        s.len(),
        o.wall_s,
        o.dir.display()
    );
    say!("when all {n} shards are done: ehatune merge SHARD_DIR... --out RUN_DIR");
    Ok(())
}

/// Runs `tune`.
pub fn tune(args: TuneArgs, session: &Session) -> anyhow::Result<()> {
    run_search(&args.experiment, &args.sets, &args.run, Mode::Tune, session)
}

/// The experiment to run and its folder: from the file, or from the manifest of the run to
/// resume (`None` when that run is already complete: then its missing report or firmware,
/// if a kill came between the last evaluation and them, are written now).
fn experiment_and_folder(
    path: &Path,
    sets: &[String],
    args: &RunArgs,
    mode: Mode,
    session: &Session,
) -> anyhow::Result<Option<(Experiment, Option<PathBuf>)>> {
    let Some(dir) = &args.resume else {
        return Ok(Some((Experiment::load(path, sets)?, args.out.clone())));
    };
    if !sets.is_empty() {
        return Err(usage(
            "--resume continues the run as its manifest describes it; --set cannot change it",
        ));
    }
    let (exp, m) = runfolder::load_manifest(dir)?;
    if m.command != mode {
        let c = m.command.command();
        return Err(usage(&format!(
            "{} is a `{c}` run; resume it with `ehatune {c} --resume`",
            dir.display(),
        )));
    }
    if m.status == Status::Complete {
        if session.is_worker() {
            return Ok(None);
        }
        let missing = missing_outputs(dir, &exp, mode)?;
        if missing.is_empty() {
            say!(
                "{} is already complete ({} evaluations); nothing to resume",
                dir.display(),
                m.evaluations
            );
        } else {
            say!(
                "{} is complete ({} evaluations) but has no {}: writing {}",
                dir.display(),
                m.evaluations,
                missing.join(" or "),
                if missing.len() == 1 { "it" } else { "them" }
            );
            let feasible = runfolder::load(dir)?.best.summary.feasible;
            finish_outputs(dir, &exp, mode, feasible)?;
        }
        return Ok(None);
    }
    Ok(Some((exp, Some(dir.clone()))))
}

/// An input error unless the experiment has free parameters to search.
fn require_free(e: &Experiment) -> anyhow::Result<()> {
    if e.config.search.free.is_empty() {
        return Err(InputError::Key {
            path: e.path.clone(),
            key: "search.free".into(),
            message: "no free parameters: add e.g. kp = { low = 300.0, high = 1200.0 } under [search.free]".into(),
        }
        .into());
    }
    Ok(())
}

fn run_search(
    path: &Path,
    sets: &[String],
    args: &RunArgs,
    mode: Mode,
    session: &Session,
) -> anyhow::Result<()> {
    check_threads(args.threads)?;
    let Some((e, out_dir)) = experiment_and_folder(path, sets, args, mode, session)? else {
        return Ok(());
    };
    if mode != Mode::Fit {
        require_free(&e)?;
    }
    session.install_interrupt_handler();
    let opts = RunOptions {
        out: out_dir,
        threads: args.threads.unwrap_or_else(rayon::current_num_threads),
        resume: args.resume.is_some(),
        merged_shards: None,
    };
    let worker = session.is_worker();
    let bar = Bar::new(args.quiet || worker);
    let out = ehatune_tuner::run::run(&e, mode, &opts, session.ctx(&bar))?;
    if worker {
        // an MPI rank other than 0 has computed its share; rank 0 prints and reports
        return Ok(());
    }
    if let Some(dir) = e.calibration_dir() {
        return calibration_outcome(&out, &dir);
    }
    if mode == Mode::Fit {
        print_fit(&out)?;
        let report = ehatune_tuner::report::write_report(&out.dir)?;
        say!("report: {}", report.display());
        return Ok(());
    }
    print_outcome(&out, &e);
    finish_outputs(&out.dir, &e, mode, out.best.feasible)
}

/// Whether a tune or sweep exports firmware: its best is feasible and the encoder quantises
/// (the fixed-point export works in counts).
fn exports_firmware(e: &Experiment, feasible: bool) -> bool {
    feasible && e.config.encoder.resolution > 0.0
}

/// The firmware files the automatic export writes, relative to the run folder.
const FIRMWARE: [&str; 3] = [
    "firmware/ehatune_controller.h",
    "firmware/ehatune_controller.c",
    "firmware/controller.json",
];

/// What a complete run should have written after its evaluations and has not ("the report",
/// "the firmware").
fn missing_outputs(dir: &Path, e: &Experiment, mode: Mode) -> anyhow::Result<Vec<&'static str>> {
    let mut missing = vec![];
    if e.calibration_dir().is_some() {
        return Ok(missing);
    }
    if mode != Mode::Fit {
        let feasible = runfolder::load(dir)?.best.summary.feasible;
        if exports_firmware(e, feasible) && FIRMWARE.iter().any(|f| !dir.join(f).is_file()) {
            missing.push("firmware");
        }
    }
    if ["report.md", "report.html"]
        .iter()
        .any(|f| !dir.join(f).is_file())
    {
        missing.push("report");
    }
    Ok(missing)
}

/// After the evaluations: the firmware export (tune, sweep) and the report.
pub(super) fn finish_outputs(
    dir: &Path,
    e: &Experiment,
    mode: Mode,
    feasible: bool,
) -> anyhow::Result<()> {
    if mode != Mode::Fit && exports_firmware(e, feasible) {
        for format in [Format::C, Format::Json] {
            let o = ExportOptions {
                format,
                out: None,
                candidate: None,
                dac_scale: None,
                fixed_point: true,
                force: false,
            };
            match ehatune_tuner::export::export(dir, &o) {
                // the check is the same for both formats: printed once
                Ok(r) if format == Format::Json => {
                    for f in &r.files {
                        say!("firmware: {}", f.display());
                    }
                }
                Ok(r) => print_export(&r),
                Err(err) => eprintln!(
                    "warning: firmware export skipped: {}",
                    crate::describe(&err)
                ),
            }
        }
    }
    let report = ehatune_tuner::report::write_report(dir)?;
    say!("report: {}", report.display());
    Ok(())
}

/// How many candidates, how long, where.
fn print_head(out: &Outcome) {
    say!(
        "{} candidates in {:.1} s → {}",
        out.evaluations,
        out.wall_s,
        out.dir.display()
    );
}

/// The fitted values with their intervals, and the held-out check.
fn print_fit(out: &Outcome) -> anyhow::Result<()> {
    let f = runfolder::fit_summary(&out.dir)?;
    print_head(out);
    say!(
        "fitted (row {}, {}), loss {:.4}:",
        out.best.index,
        out.best.stage,
        f.loss
    );
    for p in &f.parameters {
        say!("  {:<26} {}", p.name, p.describe());
    }
    for (what, traces) in [("trace", &f.traces), ("held-out", &f.holdout)] {
        for t in traces {
            match &t.loss {
                Some(l) => say!(
                    "  {what:<9} {:<28} loss {:>8.3}  rms {:.2} counts  settling {:.3} s (measured {:.3} s)  final {:+.0} counts (measured {:+.0})",
                    t.csv,
                    l.total,
                    l.rms_counts,
                    l.simulated.settling_s,
                    l.measured.settling_s,
                    l.simulated.final_offset_counts,
                    l.measured.final_offset_counts
                ),
                None => say!("  {what:<9} {:<28} invalid with its overrides", t.csv),
            }
        }
    }
    say!(
        "fitted.toml: {} (include it from a tune experiment)",
        out.dir.join(runfolder::FITTED).display()
    );
    Ok(())
}

/// A calibration: the paper report of the best set, no controller report or export.
fn calibration_outcome(out: &Outcome, paper: &Path) -> anyhow::Result<()> {
    print_head(out);
    say!(
        "best friction (row {}, {}), objective {:.4}:",
        out.best.index,
        out.best.stage,
        out.best.objective
    );
    for (k, v) in &out.best.parameters {
        say!("  {k:<26} {v:.6e}");
    }
    let paper_dir = out.dir.join("paper");
    let r = ehatune_tuner::paper::reproduce_paper(paper, &paper_dir, &out.best.calibration_sets)?;
    say!(
        "{} of {} paper rows pass with it; report: {}",
        r.rows.iter().filter(|x| x.pass).count(),
        r.rows.len(),
        paper_dir.join("report.md").display()
    );
    say!(
        "use it: ehatune paper --set {}",
        out.best.calibration_sets.join(" --set ")
    );
    Ok(())
}

pub(super) fn print_outcome(o: &Outcome, e: &Experiment) {
    let b = &o.best;
    print_head(o);
    if !b.feasible {
        say!("NO candidate met the constraints; the least violating one is reported below.");
    }
    say!("best (row {}, {}):", b.index, b.stage);
    for (k, v) in &b.parameters {
        say!("  {k:<20} {v:.6e}");
    }
    for hit in e.config.search.at_bounds(&b.parameters) {
        eprintln!("warning: {}", hit.message());
    }
    say!();
    say!(
        "  {:<10} {:>11} {:>11} {:>10} {:>10} {:>9} {:>8} {:>8}",
        "",
        "objective",
        "holdout",
        "settle p50",
        format!("settle p{}", e.config.objective.percentile),
        "cycles",
        "GM dB",
        "PM °"
    );
    // an infeasible controller's objective carries the penalty: show the objective itself
    let obj = |x: f64, raw: f64, feasible: bool| {
        if feasible {
            format!("{x:.4}")
        } else {
            format!("✗ {raw:.4}")
        }
    };
    let num = |x: Option<f64>, scale: f64, digits: usize| {
        x.map_or("—".into(), |v| format!("{:.*}", digits, v * scale))
    };
    let row = |name: &str, s: &Summary| {
        say!(
            "  {:<10} {:>11} {:>11} {:>9}s {:>9}s {:>8}% {:>8} {:>8}",
            name,
            obj(s.objective, s.raw_objective, s.feasible),
            obj(s.holdout_objective, s.holdout_raw_objective, s.feasible),
            num(s.settling_time_s_median, 1.0, 3),
            num(s.settling_time_s_percentile, 1.0, 3),
            num(s.limit_cycle_rate, 100.0, 1),
            opt(s.min_gain_margin_db, 1.0, "", 1),
            opt(s.min_phase_margin_deg, 1.0, "", 1)
        );
    };
    row("tuned", &b.summary);
    for (k, s) in &b.baselines {
        row(k, s);
    }
    if b.baselines.values().any(|s| !s.feasible) {
        say!("  ✗ violates the constraints (objective shown without the penalty)");
    }
    say!("  {}", margins_note(e, &b.summary));
}

/// What the GM and PM columns are: the loop, and the worst over which plants (and where).
fn margins_note(e: &Experiment, s: &Summary) -> String {
    let model = e.config.analysis.margin_model.label();
    let b = e.plant_box();
    if !b.is_uncertain() {
        return format!(
            "GM, PM: smallest over the schedule's regions, {model} loop, nominal plant"
        );
    }
    format!(
        "GM, PM: worst over the schedule's regions and the uncertain plant ({}), {model} loop\n  tuned: worst GM at {}; worst PM at {}",
        describe_sides(&b.parameters),
        describe_at(&s.min_gain_margin_at),
        describe_at(&s.min_phase_margin_at)
    )
}
