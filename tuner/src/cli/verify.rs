//! `ehatune verify RUN_DIR`: Monte Carlo with intervals, worst cases, sensitivity and the
//! `[verify]` requirements; exit 0 when every requirement passes, 1 otherwise.

use std::path::PathBuf;

use clap::Args as ClapArgs;

use super::args::check_threads;
use super::output::opt;
use super::progress::{install_interrupt_handler, Bar};
use crate::eval::with_threads;
use crate::export::load_controller;
use crate::runfolder::verify::{Verdict, VerifyReport, VERIFY_DIR};
use crate::runfolder::{self, Mode};
use crate::verify::{describe, verify, VerifyOptions};

/// Arguments of `verify`.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// A tune run folder.
    run: PathBuf,
    /// Verify this row of evaluations.csv instead of the best.
    #[arg(long, value_name = "N")]
    candidate: Option<usize>,
    /// Monte Carlo scenarios (default: [verify] scenarios of the experiment, 4096).
    #[arg(long, value_name = "N")]
    scenarios: Option<usize>,
    /// Scenario seed (default: derived from the experiment's, distinct from the tuning and
    /// holdout sets).
    #[arg(long, value_name = "S")]
    seed: Option<u64>,
    /// Output folder (default: RUN_DIR/verify, which also adds a section to the run's
    /// report).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Worker threads (default: RAYON_NUM_THREADS if set, else all cores). Results do not
    /// depend on it.
    #[arg(long, value_name = "K", value_parser = super::args::parse_threads)]
    threads: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

/// The controller did not pass: a requirement failed or is undecided.
#[derive(Debug, thiserror::Error)]
#[error("verification {0}: see {1}")]
pub struct NotPassed(String, String);

/// Runs `verify`.
pub fn exec(args: Args) -> anyhow::Result<()> {
    check_threads(args.threads)?;
    if args.scenarios.is_some_and(|n| n < 16) {
        return Err(super::args::usage("--scenarios takes a whole number >= 16"));
    }
    if !args.run.join(runfolder::MANIFEST).is_file() {
        return Err(super::args::usage(&format!(
            "{} is not a run folder (no {}): pass the folder `ehatune tune` wrote",
            args.run.display(),
            runfolder::MANIFEST
        )));
    }
    let worker = crate::eval::distribute::is_worker();
    // in an MPI run rank 0 holds the lock and writes; the other ranks compute their share
    let lock = match worker {
        false => Some(runfolder::lock_run(&args.run, "a verify")?),
        true => None,
    };
    let data = runfolder::load(&args.run)?;
    if data.manifest.command != Mode::Tune && data.manifest.command != Mode::Sweep {
        return Err(super::args::usage(&format!(
            "{} is not a tune or sweep run: verify signs off a tuned controller",
            args.run.display()
        )));
    }
    let ctrl = load_controller(&args.run, args.candidate)?;
    let candidate = args.candidate.unwrap_or(data.best.index);
    let default_out = args.out.is_none();
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| args.run.join(VERIFY_DIR));
    let o = VerifyOptions {
        scenarios: args.scenarios,
        seed: args.seed,
        out: out.clone(),
    };
    install_interrupt_handler();
    let bar = Bar::counting(args.quiet || worker, "episodes");
    let t0 = std::time::Instant::now();
    let r = with_threads(args.threads, || {
        verify(&data.exp, &ctrl, &args.run, candidate, &o, &bar)
    })??;
    drop(lock);
    if worker {
        return Ok(());
    }
    print_report(&r, t0.elapsed().as_secs_f64());
    say!("verify folder: {}", out.display());
    if default_out {
        let report = crate::report::write_report(&args.run)?;
        say!("report: {}", report.display());
    }
    match r.verdict {
        Verdict::Pass => Ok(()),
        v => Err(NotPassed(
            format!("{v:?}").to_lowercase(),
            out.join(runfolder::verify::VERIFY).display().to_string(),
        )
        .into()),
    }
}

fn print_report(r: &VerifyReport, wall_s: f64) {
    let m = &r.monte_carlo;
    let pct = |x: f64| format!("{:.2} %", 100.0 * x);
    say!(
        "verify `{}` candidate {}: {} fresh scenarios (seed {}) in {:.1} s, {:.0} % intervals",
        r.experiment,
        r.candidate,
        m.scenarios,
        m.seed,
        wall_s,
        100.0 * r.confidence
    );
    for (name, x) in [
        ("limit cycle", &m.limit_cycle),
        ("unsettled", &m.unsettled),
        ("violation", &m.violation),
    ] {
        say!(
            "  {name:<14} {:>8} ({} of {})  [{} … {}]",
            pct(x.rate),
            x.count,
            x.n,
            pct(x.low),
            pct(x.high)
        );
    }
    for (name, x) in [
        ("settling p50", &m.settling_p50_s),
        ("settling p90", &m.settling_p90_s),
    ] {
        say!(
            "  {name:<14} {:>8.3} s  [{:.3} … {:.3}] s",
            x.value,
            x.low,
            x.high
        );
    }
    say!("  objective      {:.4}", m.objective);
    say!(
        "  margins ({}): GM {}, PM {}, worst over the uncertain plant",
        r.margins.margin_model,
        opt(r.margins.min_gain_margin_db, 1.0, "dB", 2),
        opt(r.margins.min_phase_margin_deg, 1.0, "°", 2)
    );
    say!("worst cases found (compass search from the worst Monte Carlo scenarios):");
    for w in &r.worst_cases {
        let f = |x: f64| match w.target.as_str() {
            "settling_time_s" => format!("{x:.3} s"),
            "limit_cycle_amplitude_m" => format!("{:.2} µm", x * 1e6),
            _ => format!("{x:.4}"),
        };
        say!(
            "  {:<24} {} (Monte Carlo worst {}, {} episodes) trace {}",
            w.target,
            f(w.value),
            f(w.monte_carlo_worst),
            w.episodes,
            w.trace
        );
        for line in describe(&w.values) {
            say!("      {line}");
        }
    }
    if let Some(s) = &r.sensitivity {
        say!(
            "sensitivity of one scenario's objective (Sobol, N = {}): key, first order, total",
            s.samples
        );
        for (i, k) in s.keys.iter().enumerate() {
            say!("  {k:<30} {:>7.3} {:>7.3}", s.first_order[i], s.total[i]);
        }
    }
    say!("requirements:");
    for q in &r.requirements {
        say!(
            "  {:<18} {} {:<10} estimate {:.4} [{:.4} … {:.4}]  {}",
            q.key,
            q.relation,
            q.limit,
            q.estimate,
            q.low,
            q.high,
            format!("{:?}", q.verdict).to_uppercase()
        );
    }
    say!("verdict: {}", format!("{:?}", r.verdict).to_uppercase());
}
