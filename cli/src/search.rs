//! `ehatune sweep`, `ehatune tune` and `ehatune fit`: run the search, print the outcome,
//! export the firmware (tune, sweep) and write the report.

use std::path::PathBuf;

use clap::Args as ClapArgs;

use super::args::{check_threads, usage, RunArgs};
use super::export::print_export;
use super::output::opt;
use super::progress::Bar;
use super::session::Session;
use ehatune_tuner::analysis::robust::{describe_at, describe_sides};
use ehatune_tuner::context::Mode;
use ehatune_tuner::experiment::Experiment;
use ehatune_tuner::export::Format;
use ehatune_tuner::ops::{After, Finished, SearchOptions, Searched};
use ehatune_tuner::runfolder::fit::FitSummary;
use ehatune_tuner::runfolder::verify::Verdict;
use ehatune_tuner::runfolder::{self, Summary};
use ehatune_tuner::Outcome;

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
    let o = options(Mode::Fit, args.experiment, args.sets, &args.run, None)?;
    run_search(&o, &args.run, session)
}

/// Runs `sweep`.
pub fn sweep(args: SweepArgs, session: &Session) -> anyhow::Result<()> {
    let shard = args.shard.map(super::args::resolve_shard).transpose()?;
    let o = options(Mode::Sweep, args.experiment, args.sets, &args.run, shard)?;
    run_search(&o, &args.run, session)
}

/// Runs `tune`.
pub fn tune(args: TuneArgs, session: &Session) -> anyhow::Result<()> {
    // the experiment argument has a default: with --resume the manifest's is the one
    let experiment = args.run.resume.is_none().then_some(args.experiment);
    let o = options(Mode::Tune, experiment, args.sets, &args.run, None)?;
    run_search(&o, &args.run, session)
}

/// The search's options from the arguments (checked).
fn options(
    mode: Mode,
    experiment: Option<PathBuf>,
    sets: Vec<String>,
    run: &RunArgs,
    shard: Option<(usize, usize)>,
) -> anyhow::Result<SearchOptions> {
    check_threads(run.threads)?;
    if run.resume.is_some() && !sets.is_empty() {
        return Err(usage(
            "--resume continues the run as its manifest describes it; --set cannot change it",
        ));
    }
    Ok(SearchOptions {
        mode,
        experiment,
        sets,
        out: run.out.clone(),
        resume: run.resume.clone(),
        shard,
        threads: run.threads.unwrap_or_else(rayon::current_num_threads),
        force: run.force,
    })
}

/// Runs (or resumes) the search and prints what it did.
fn run_search(o: &SearchOptions, args: &RunArgs, session: &Session) -> anyhow::Result<()> {
    session.install_interrupt_handler();
    let bar = Bar::new(args.quiet || session.is_worker());
    match ehatune_tuner::ops::search(o, session.ctx(&bar))? {
        // an MPI rank other than 0 has computed its share; rank 0 prints and reports
        Searched::Worker => Ok(()),
        Searched::Shard(s) => {
            let (k, n, r) = (s.shard.index, s.shard.count, &s.shard);
            say!(
                "shard {k}/{n}: design rows {}..{} ({} candidates) in {:.1} s → {}",
                r.first,
                r.end,
                r.len(),
                s.wall_s,
                s.dir.display()
            );
            say!("when all {n} shards are done: ehatune merge SHARD_DIR... --out RUN_DIR");
            Ok(())
        }
        Searched::AlreadyComplete {
            dir,
            evaluations,
            shard: Some(s),
            ..
        } => {
            say!(
                "{} is already complete (shard {}/{}, {evaluations} rows); nothing to resume",
                dir.display(),
                s.index,
                s.count
            );
            Ok(())
        }
        Searched::AlreadyComplete {
            dir,
            evaluations,
            wrote,
            after,
            ..
        } => {
            match wrote.is_empty() {
                true => say!(
                    "{} is already complete ({evaluations} evaluations); nothing to resume",
                    dir.display()
                ),
                false => say!(
                    "{} is complete ({evaluations} evaluations) but has no {}: writing {}",
                    dir.display(),
                    wrote.join(" or "),
                    if wrote.len() == 1 { "it" } else { "them" }
                ),
            }
            if let Some(after) = &after {
                print_after(after);
            }
            Ok(())
        }
        Searched::Finished(f) => print_finished(&f),
    }
}

/// A finished run: its result, then what was written after it.
pub(super) fn print_finished(f: &Finished) -> anyhow::Result<()> {
    let out = &f.outcome;
    match &f.after {
        After::Calibration { .. } => print_calibration(out),
        After::Fit { summary, .. } => print_fit(out, summary),
        After::Controller { .. } => print_outcome(out, &f.experiment),
    }
    print_after(&f.after);
    if let After::Calibration { .. } = &f.after {
        say!(
            "use it: ehatune paper --set {}",
            out.best.calibration_sets.join(" --set ")
        );
    }
    Ok(())
}

/// The firmware written, the report (or a calibration's paper report).
fn print_after(after: &After) {
    match after {
        After::Controller {
            verified,
            undecided_at,
            refused,
            firmware,
            report,
        } => {
            if let Some(n) = undecided_at {
                say!("check: undecided on {n} fresh scenarios (an interval straddles a [verify] requirement): checked again on [verify] scenarios");
            }
            if let Some(v) = verified {
                say!(
                    "check: {} on {} fresh scenarios held {} s past the episode (the soak): limit cycles {:.2} %, unsettled {:.2} %, settling p90 {:.3} s{}",
                    format!("{:?}", v.verdict).to_uppercase(),
                    v.monte_carlo.scenarios,
                    v.soak_s,
                    100.0 * v.monte_carlo.limit_cycle.rate,
                    100.0 * v.monte_carlo.unsettled.rate,
                    v.monte_carlo.settling_p90_s.value,
                    match v.requirements.iter().find(|q| q.verdict != Verdict::Pass) {
                        Some(q) => format!(" ({} {:?})", q.key, q.verdict).to_lowercase(),
                        None => String::new(),
                    }
                );
            }
            if let Some(why) = refused {
                eprintln!("warning: no firmware written: {why}; pass --force to export it anyway");
            }
            // both formats fail the same way (the fixed-point check): each reason once
            let mut told: Vec<String> = vec![];
            for (format, r) in firmware {
                match r {
                    // the check is the same for both formats: printed once
                    Ok(r) if *format == Format::Json => {
                        for f in &r.files {
                            say!("firmware: {}", f.display());
                        }
                    }
                    Ok(r) => print_export(r),
                    Err(err) => {
                        let why = crate::describe(err);
                        if !told.contains(&why) {
                            eprintln!("warning: firmware export skipped: {why}");
                            told.push(why);
                        }
                    }
                }
            }
            say!("report: {}", report.display());
        }
        After::Fit { report, .. } => say!("report: {}", report.display()),
        After::Calibration { paper, dir } => {
            say!(
                "{} of {} paper rows pass with it; report: {}",
                paper.rows.iter().filter(|x| x.pass).count(),
                paper.rows.len(),
                dir.join("report.md").display()
            );
        }
    }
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
fn print_fit(out: &Outcome, f: &FitSummary) {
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
    // the file column as wide as the longest name
    let w = (f.traces.iter().chain(&f.holdout)).fold(28, |w, t| w.max(t.csv.chars().count()));
    for (what, traces) in [("trace", &f.traces), ("held-out", &f.holdout)] {
        for t in traces {
            match &t.loss {
                Some(l) => say!(
                    "  {what:<9} {:<w$} loss {:>8.3}  rms {:.2} counts (residual correlation {:.2})  settling {:.3} s (measured {:.3} s)  final {:+.0} counts (measured {:+.0})",
                    t.csv,
                    l.total,
                    l.rms_counts,
                    l.residual_lag_correlation,
                    l.simulated.settling_s,
                    l.measured.settling_s,
                    l.simulated.final_offset_counts,
                    l.measured.final_offset_counts
                ),
                None => say!("  {what:<9} {:<w$} invalid with its overrides", t.csv),
            }
        }
    }
    for m in &f.mismatch {
        say!("MODEL MISMATCH: {m}");
    }
    say!(
        "fitted.toml: {} (include it from a tune experiment{})",
        out.dir.join(runfolder::FITTED).display(),
        if f.mismatch.is_empty() {
            ""
        } else {
            ", after reading the mismatch above: its values are the best of a model that does not describe the rig"
        }
    );
}

/// A calibration's best friction and how to use it.
fn print_calibration(out: &Outcome) {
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
    if let Some(c) = b.rerank.as_ref().and_then(|r| r.confirmation.as_ref()) {
        say!(
            "  the re-ranking's winner met [verify] on the soak; on {} soaked scenarios (fresh ones added) limit cycles {:.2} %, unsettled {:.2} %: {}",
            c.scenarios,
            100.0 * c.limit_cycle_rate,
            100.0 * c.unsettled_rate,
            match c.met {
                true => "within half the allowed rates, their 95 % intervals within them, confirmed",
                false => "above half the allowed rates or an interval above them, so polished on them all",
            }
        );
    }
    if let Some(p) = b.rerank.as_ref().and_then(|r| r.polish.as_ref()) {
        let confirmed = b.rerank.as_ref().is_some_and(|r| r.confirmation.is_some());
        say!(
            "  {}; the polish around row {} ({} candidates, search.rerank.polish) {}: limit cycles {:.2} %, unsettled {:.2} %{}",
            match confirmed {
                true => "the winner missed [verify] there",
                false => "no re-ranked row met [verify] on the soak",
            },
            p.start,
            p.evaluations,
            match p.taken {
                true => "met it and is the result",
                false => "did not meet it either",
            },
            100.0 * p.limit_cycle_rate,
            100.0 * p.unsettled_rate,
            match p.confirmed_on {
                Some(n) => format!(" on {n} soaked scenarios (confirmed on fresh ones)"),
                None => String::new(),
            }
        );
    }
    for hit in e.config.search.at_bounds(&b.parameters) {
        eprintln!("warning: {}", hit.message());
    }
    for w in &b.warnings {
        eprintln!("warning: {}", w.message);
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
    if let Some(soak) = b.soak_s {
        say!(
            "  the summaries above ran every scenario {soak} s past its {} s episode (the soak); the search's rows did not",
            e.config.duration_s
        );
    }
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
