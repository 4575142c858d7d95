//! `ehatune verify RUN_DIR`: Monte Carlo with intervals, worst cases, sensitivity and the
//! `[verify]` requirements; exit 0 when every requirement passes, 1 otherwise.

use std::path::PathBuf;

use clap::Args as ClapArgs;

use super::args::check_threads;
use super::output::opt;
use super::progress::Bar;
use super::session::Session;
use ehatune_tuner::ops::{Verified, VerifyRequest};
use ehatune_tuner::runfolder;
use ehatune_tuner::runfolder::verify::{Verdict, VerifyReport, WorstTarget};
use ehatune_tuner::verify::describe;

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
    /// holdout sets; the tuning, held-out and re-ranking seeds are refused: not fresh).
    #[arg(long, value_name = "S")]
    seed: Option<u64>,
    /// Output folder (default: RUN_DIR/verify, which also adds a section to the run's
    /// report).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Worker threads (default: RAYON_NUM_THREADS if set, else all cores). Results do not
    /// depend on it.
    #[arg(long, value_name = "K", value_parser = super::args::parse_threads)]
    pub(crate) threads: Option<usize>,
    /// Simulate only shard K of N of the Monte Carlo scenarios (by index) into a shard
    /// folder (--out; default RUN_DIR/verify-shard-K-of-N); `ehatune merge` joins the N
    /// shards and finishes the verification (worst cases, sensitivity, requirements) into its
    /// --out, as this command would. `auto` and `auto/N` read a Slurm job array or a
    /// Kubernetes Indexed Job, as `sweep --shard` does.
    #[arg(long, value_name = "K/N", value_parser = super::args::parse_shard)]
    shard: Option<super::args::ShardArg>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

/// The controller did not pass: a requirement failed or is undecided.
#[derive(Debug, thiserror::Error)]
#[error("verification {0}: see {1}")]
pub struct NotPassed(String, String);

/// Runs `verify`.
pub fn exec(args: Args, session: &Session) -> anyhow::Result<()> {
    check_threads(args.threads)?;
    if args.scenarios.is_some_and(|n| n < 16) {
        return Err(super::args::usage("--scenarios takes a whole number >= 16"));
    }
    let shard = args.shard.map(super::args::resolve_shard).transpose()?;
    let r = VerifyRequest {
        run: args.run,
        candidate: args.candidate,
        scenarios: args.scenarios,
        seed: args.seed,
        out: args.out,
        shard,
        threads: args.threads.unwrap_or_else(rayon::current_num_threads),
    };
    session.install_interrupt_handler();
    let bar = Bar::counting(args.quiet || session.is_worker(), "episodes");
    let t0 = std::time::Instant::now();
    let v = ehatune_tuner::ops::verify(&r, session.ctx(&bar))?;
    print_verified(&v, t0.elapsed().as_secs_f64())
}

/// What a verify (or a merge of its shards) found; an error unless it passed.
pub fn print_verified(v: &Verified, wall_s: f64) -> anyhow::Result<()> {
    match v {
        Verified::Worker => Ok(()),
        Verified::Shard { dir, shard } => {
            let (k, n) = (shard.index, shard.count);
            say!(
                "shard {k}/{n} of the Monte Carlo: scenarios {}..{} → {}",
                shard.first,
                shard.end,
                dir.display()
            );
            say!("when all {n} shards are done: ehatune merge SHARD_DIR... --out VERIFY_DIR");
            Ok(())
        }
        Verified::Report {
            report,
            dir,
            run_report,
        } => {
            print_report(report, wall_s);
            say!("verify folder: {}", dir.display());
            if let Some(p) = run_report {
                say!("report: {}", p.display());
            }
            verdict(report, dir)
        }
    }
}

/// Exit 0 when the verification passed; else the error naming the verdict.
fn verdict(r: &VerifyReport, out: &std::path::Path) -> anyhow::Result<()> {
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
        say!("  {name:<14} {}", x.text(3, "s"));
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
        let f = |x: f64| match w.target {
            WorstTarget::SettlingTime => format!("{x:.3} s"),
            WorstTarget::LimitCycleAmplitude => format!("{:.2} µm", x * 1e6),
            WorstTarget::Objective => format!("{x:.4}"),
        };
        if w.target == WorstTarget::LimitCycleAmplitude && w.value == 0.0 {
            // nothing to name: the search's end is any scenario
            say!(
                "  {:<24} none: no Monte Carlo scenario cycles, nor any of {} probes from them",
                w.target,
                w.episodes
            );
            continue;
        }
        say!(
            "  {:<24} {} (Monte Carlo worst {}, {} probes) trace {}",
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
        say!("  {}", q.line());
    }
    say!("verdict: {}", format!("{:?}", r.verdict).to_uppercase());
}
