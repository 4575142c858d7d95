//! `tune`, `sweep` and `fit`: a search run to its end, then what follows it (the firmware
//! export and the report of a controller; a fit's report; a calibration's paper report).

use std::path::{Path, PathBuf};

use crate::context::{Context, Mode};
use crate::error::UsageError;
use crate::experiment::{Experiment, InputError};
use crate::export::{ExportOptions, ExportOutcome, Format};
use crate::paper::PaperResult;
use crate::run::{Outcome, RunOptions, ShardOutcome};
use crate::runfolder::fit::FitSummary;
use crate::runfolder::verify::Verdict;
use crate::runfolder::{self, Status};

/// What to search and where.
#[derive(Debug, Clone)]
pub struct SearchOptions {
    /// `tune`, `sweep` or `fit`.
    pub mode: Mode,
    /// The experiment file (with `resume`, the manifest's is used; if given, it must be the
    /// same file).
    pub experiment: Option<PathBuf>,
    /// Overrides (`KEY=VALUE`); none when resuming.
    pub sets: Vec<String>,
    /// The run folder (default `results/<experiment>/<UTC time>`, or for a shard
    /// `results/<experiment>/shard-K-of-N`).
    pub out: Option<PathBuf>,
    /// Continue the run in this folder.
    pub resume: Option<PathBuf>,
    /// Only shard K of N of a sweep's design.
    pub shard: Option<(usize, usize)>,
    /// Worker threads (for the manifest; the caller's pool runs the work).
    pub threads: usize,
    /// Write the firmware even where a set-up warning says the search found nothing to flash.
    pub force: bool,
}

/// How a search ended.
#[derive(Debug)]
pub enum Searched {
    /// The run finished (a resumed one to the same end).
    Finished(Box<Finished>),
    /// A resumed run was already complete; `wrote` names what was written now (the report or
    /// the firmware, which a kill after the last evaluation had cut off).
    AlreadyComplete {
        /// The run folder.
        dir: PathBuf,
        /// Its evaluations.
        evaluations: usize,
        /// The shard it is, for a shard of a sweep.
        shard: Option<crate::runfolder::Shard>,
        /// What was missing and is written now (`report`, `firmware`).
        wrote: Vec<&'static str>,
        /// The export and report written now, if any were missing.
        after: Option<Box<After>>,
    },
    /// A shard of a sweep.
    Shard(ShardOutcome),
    /// An MPI rank other than 0: it computed its share and writes nothing.
    Worker,
}

/// A finished run and what followed it.
#[derive(Debug)]
pub struct Finished {
    /// The experiment it ran.
    pub experiment: Experiment,
    /// The run's outcome.
    pub outcome: Outcome,
    /// What followed.
    pub after: After,
}

/// What a finished run wrote after its evaluations.
#[derive(Debug)]
pub enum After {
    /// A controller (tune, sweep): the check of the result on fresh scenarios held on for the
    /// soak, the firmware export, one result per format (C, JSON; none when the best violates
    /// the constraints, the encoder does not quantise, or a warning refuses it), and the report.
    Controller {
        /// The verification the run ended with (a tune's).
        verified: Option<Box<crate::runfolder::verify::VerifyReport>>,
        /// The check's first scenario count, when that left the verdict undecided and the
        /// check went on to `[verify] scenarios` (the first ones among them).
        undecided_at: Option<usize>,
        /// Why no firmware was written, when a set-up warning refused it (`force` overrides).
        refused: Option<String>,
        /// Each format's export, or why it was skipped.
        firmware: Vec<(Format, anyhow::Result<ExportOutcome>)>,
        /// report.md.
        report: PathBuf,
    },
    /// A fit: its intervals and losses, and the report.
    Fit {
        /// fit.json.
        summary: FitSummary,
        /// report.md.
        report: PathBuf,
    },
    /// A friction calibration: the paper report of the best set.
    Calibration {
        /// The paper table with the best set.
        paper: PaperResult,
        /// Its folder.
        dir: PathBuf,
    },
}

/// Runs (or resumes) a search.
pub fn search(o: &SearchOptions, ctx: Context<'_>) -> anyhow::Result<Searched> {
    if let Some(dir) = &o.resume {
        return resume(o, dir, ctx);
    }
    let path = o.experiment.clone().unwrap_or_default();
    let e = Experiment::load(&path, &o.sets)?;
    if o.mode != Mode::Fit {
        require_free(&e)?;
    }
    if let Some(shard) = o.shard {
        super::check_shard(shard)?;
        let out = o.out.clone().unwrap_or_else(|| {
            PathBuf::from("results")
                .join(&e.name)
                .join(format!("shard-{}-of-{}", shard.0, shard.1))
        });
        return run_shard(&e, shard, out, false, o.threads, ctx);
    }
    finish(e, o, o.out.clone(), false, ctx)
}

/// Continues the run in `dir` as its manifest describes it.
fn resume(o: &SearchOptions, dir: &Path, ctx: Context<'_>) -> anyhow::Result<Searched> {
    let (e, m) = runfolder::load_manifest(dir)?;
    if !o.sets.is_empty() {
        return Err(UsageError::new(
            "a resumed run continues as its manifest describes it; overrides cannot change it",
        )
        .into());
    }
    if let Some(given) = &o.experiment {
        let same = |a: &Path, b: &Path| match (a.canonicalize(), b.canonicalize()) {
            (Ok(x), Ok(y)) => x == y,
            _ => a == b,
        };
        if !same(given, Path::new(&m.experiment_file)) {
            return Err(UsageError::new(format!(
                "{} was run from {}, not {}: a resume continues the run its manifest describes",
                dir.display(),
                m.experiment_file,
                given.display()
            ))
            .into());
        }
    }
    if m.command != o.mode {
        let c = m.command.command();
        return Err(UsageError::new(format!(
            "{} is a `{c}` run, not a `{}`: resume it as a {c}",
            dir.display(),
            o.mode.command()
        ))
        .into());
    }
    if let Some(s) = m.shard {
        if m.status == Status::Complete {
            return Ok(Searched::AlreadyComplete {
                dir: dir.to_owned(),
                evaluations: s.len(),
                shard: Some(s),
                wrote: vec![],
                after: None,
            });
        }
        return run_shard(&e, (s.index, s.count), dir.to_owned(), true, o.threads, ctx);
    }
    if m.status != Status::Complete {
        return finish(e, o, Some(dir.to_owned()), true, ctx);
    }
    if !ctx.writes() {
        return Ok(Searched::Worker);
    }
    let wrote = missing_outputs(dir, &e, o.mode)?;
    let after = match wrote.is_empty() {
        true => None,
        false => Some(Box::new(after_controller(
            dir,
            &e,
            o.mode,
            o.force,
            ctx.alone(),
        )?)),
    };
    Ok(Searched::AlreadyComplete {
        dir: dir.to_owned(),
        evaluations: m.evaluations,
        shard: None,
        wrote,
        after,
    })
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

fn run_shard(
    e: &Experiment,
    shard: (usize, usize),
    out: PathBuf,
    resume: bool,
    threads: usize,
    ctx: Context<'_>,
) -> anyhow::Result<Searched> {
    require_free(e)?;
    let opts = RunOptions {
        out: Some(out),
        threads,
        resume,
        merged_shards: None,
    };
    Ok(Searched::Shard(crate::run::run_shard(
        e, shard, &opts, ctx,
    )?))
}

/// Runs `e` to its end, then what follows the run.
fn finish(
    e: Experiment,
    o: &SearchOptions,
    out: Option<PathBuf>,
    resume: bool,
    ctx: Context<'_>,
) -> anyhow::Result<Searched> {
    let opts = RunOptions {
        out,
        threads: o.threads,
        resume,
        merged_shards: None,
    };
    let outcome = crate::run::run(&e, o.mode, &opts, ctx)?;
    if !ctx.writes() {
        return Ok(Searched::Worker);
    }
    // what follows runs on this process alone
    let after = following(&outcome, &e, o.mode, o.force, ctx.alone())?;
    Ok(Searched::Finished(Box::new(Finished {
        experiment: e,
        outcome,
        after,
    })))
}

/// What follows a finished run, by what it scored.
pub(crate) fn following(
    outcome: &Outcome,
    e: &Experiment,
    mode: Mode,
    force: bool,
    ctx: Context<'_>,
) -> anyhow::Result<After> {
    let dir = &outcome.dir;
    if let Some(paper) = e.calibration_dir() {
        let out = dir.join("paper");
        let r = crate::paper::reproduce_paper(&paper, &out, &outcome.best.calibration_sets)?;
        return Ok(After::Calibration { paper: r, dir: out });
    }
    if mode == Mode::Fit {
        let summary = runfolder::fit_summary(dir)?;
        let report = crate::report::write_report(dir)?;
        return Ok(After::Fit { summary, report });
    }
    after_controller(dir, e, mode, force, ctx)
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

/// What a complete run should have written after its evaluations and has not (`report`,
/// `firmware`).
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

/// Fresh scenarios for the check a tune ends with (at most; `[verify] scenarios` if fewer).
const CHECK_SCENARIOS: usize = 1024;

/// After a tune's or sweep's evaluations: the check of the result on fresh scenarios held on
/// for the soak (a tune's), the firmware export (unless a warning refuses it) and the report.
pub(crate) fn after_controller(
    dir: &Path,
    e: &Experiment,
    mode: Mode,
    force: bool,
    ctx: Context<'_>,
) -> anyhow::Result<After> {
    let best = runfolder::load(dir)?.best;
    let check = |scenarios: usize| -> anyhow::Result<_> {
        let r = crate::ops::VerifyRequest {
            run: dir.to_owned(),
            candidate: None,
            scenarios: Some(scenarios),
            seed: None,
            out: None,
            shard: None,
            threads: rayon::current_num_threads(),
        };
        Ok(match super::verify::run(&r, ctx)? {
            crate::ops::Verified::Report { report, .. } => Some(report),
            _ => None,
        })
    };
    let (mut verified, mut undecided_at) = (None, None);
    if mode == Mode::Tune && e.calibration_dir().is_none() {
        let first = e.config.verify.scenarios.min(CHECK_SCENARIOS);
        verified = check(first)?;
        // undecided: the intervals straddle a requirement; `[verify] scenarios` narrow them
        let all = e.config.verify.scenarios;
        if all > first
            && verified
                .as_ref()
                .is_some_and(|v| v.verdict == Verdict::Undecided)
        {
            // (a stage of its own: its Monte Carlo counts from 0 again)
            ctx.progress
                .stage("check undecided: again on [verify] scenarios");
            verified = check(all)?;
            undecided_at = Some(first);
        }
    }
    let refused = match (best.refuses_firmware(), force) {
        (Some(w), false) => Some(w.message.clone()),
        _ => None,
    };
    let mut firmware = vec![];
    if mode != Mode::Fit && refused.is_none() && exports_firmware(e, best.feasible) {
        for format in [Format::C, Format::Json] {
            let o = ExportOptions {
                format,
                out: None,
                candidate: None,
                dac_scale: None,
                fixed_point: true,
                force: false,
            };
            firmware.push((format, crate::export::export(dir, &o)));
        }
        if let Some(v) = &verified {
            write_verdict(dir, v, e.config.duration_s)?;
        }
    }
    let report = crate::report::write_report(dir)?;
    Ok(After::Controller {
        verified,
        undecided_at,
        refused,
        firmware,
        report,
    })
}

/// `firmware/verification.txt`: whether the exported gains passed the check the tune ended
/// with, beside the files a firmware build takes.
fn write_verdict(
    dir: &Path,
    v: &crate::runfolder::verify::VerifyReport,
    duration_s: f64,
) -> anyhow::Result<()> {
    let fw = dir.join("firmware");
    if !fw.is_dir() {
        return Ok(());
    }
    let mut text = format!(
        "{}: candidate {} checked on {} fresh scenarios, each held {} s past its {} s episode (the soak), against [verify]\n",
        format!("{:?}", v.verdict).to_uppercase(),
        v.candidate,
        v.monte_carlo.scenarios,
        v.soak_s,
        duration_s,
    );
    for q in &v.requirements {
        text.push_str(&format!("  {}\n", q.line()));
    }
    text.push_str(
        "details: ../verify/verify.json; sign off again with `verify` on more scenarios\n",
    );
    crate::files::write_atomic(&fw.join("verification.txt"), text.as_bytes())
}
