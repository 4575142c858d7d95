//! `ehatune verify RUN_DIR`: Monte Carlo with intervals, worst cases, sensitivity and the
//! `[verify]` requirements; exit 0 when every requirement passes, 1 otherwise.

use std::path::PathBuf;

use clap::Args as ClapArgs;

use super::args::check_threads;
use super::output::opt;
use super::progress::Bar;
use super::session::Session;
use ehatune_tuner::export::load_controller;
use ehatune_tuner::runfolder::verify::{Verdict, VerifyReport, WorstTarget, VERIFY_DIR};
use ehatune_tuner::runfolder::{self, Mode};
use ehatune_tuner::verify::{describe, monte_carlo_shard, verify, VerifyOptions};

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
    if !args.run.join(runfolder::MANIFEST).is_file() {
        return Err(super::args::usage(&format!(
            "{} is not a run folder (no {}): pass the folder `ehatune tune` wrote",
            args.run.display(),
            runfolder::MANIFEST
        )));
    }
    let worker = session.is_worker();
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
    if let Some(arg) = args.shard {
        let (k, n) = super::args::resolve_shard(arg)?;
        let out = args
            .out
            .clone()
            .unwrap_or_else(|| args.run.join(format!("verify-shard-{k}-of-{n}")));
        let o = VerifyOptions {
            scenarios: args.scenarios,
            seed: args.seed,
            out,
            monte_carlo: None,
        };
        let threads = args.threads.unwrap_or_else(rayon::current_num_threads);
        let (dir, s) = monte_carlo_shard(
            &data.exp,
            &ctrl,
            (&args.run, args.candidate),
            &o,
            (k, n),
            threads,
        )?;
        drop(lock);
        say!(
            "shard {k}/{n} of the Monte Carlo: scenarios {}..{} → {}",
            s.first,
            s.end,
            dir.display()
        );
        say!("when all {n} shards are done: ehatune merge SHARD_DIR... --out VERIFY_DIR");
        return Ok(());
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| args.run.join(VERIFY_DIR));
    let o = VerifyOptions {
        scenarios: args.scenarios,
        seed: args.seed,
        out: out.clone(),
        monte_carlo: None,
    };
    session.install_interrupt_handler();
    let bar = Bar::counting(args.quiet || worker, "episodes");
    let t0 = std::time::Instant::now();
    let r = verify(
        &data.exp,
        &ctrl,
        &args.run,
        candidate,
        &o,
        session.ctx(&bar),
    )?;
    drop(lock);
    if worker {
        return Ok(());
    }
    print_report(&r, t0.elapsed().as_secs_f64());
    say!("verify folder: {}", out.display());
    if default_out {
        let report = ehatune_tuner::report::write_report(&args.run)?;
        say!("report: {}", report.display());
    }
    verdict(&r, &out)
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
        let f = |x: f64| match w.target {
            WorstTarget::SettlingTime => format!("{x:.3} s"),
            WorstTarget::LimitCycleAmplitude => format!("{:.2} µm", x * 1e6),
            WorstTarget::Objective => format!("{x:.4}"),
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

/// `ehatune merge` of `verify --shard K/N` folders: the Monte Carlo episodes joined, then the
/// verification finished into `out` as `verify RUN_DIR --out out` would.
pub fn merge_shards(
    dirs: &[PathBuf],
    out: &std::path::Path,
    quiet: bool,
    session: &Session,
) -> anyhow::Result<()> {
    let (shards, locks) = runfolder::shards::read_set(dirs, Mode::Verify)?;
    let m = &shards[0].manifest;
    let Some((run, candidate)) = m.verifies.clone() else {
        return Err(super::args::usage(&format!(
            "{}: its manifest does not name the run it verifies",
            shards[0].dir.display()
        )));
    };
    for s in &shards[1..] {
        if s.manifest.verifies.as_ref() != Some(&(run.clone(), candidate)) {
            return Err(super::args::usage(&format!(
                "{} verifies another run or candidate than {} ({run}): merge the shards of one verify",
                s.dir.display(),
                shards[0].dir.display()
            )));
        }
    }
    let run_dir = PathBuf::from(&run);
    let _run_lock = runfolder::lock_run(&run_dir, "a verify")?;
    let data = runfolder::load(&run_dir)?;
    if data.manifest.experiment_sha256 != m.experiment_sha256 {
        return Err(super::args::usage(&format!(
            "{run} has changed since its verify shards were run (its experiment hash differs): run the shards again"
        )));
    }
    let ctrl = load_controller(&run_dir, candidate)?;
    let candidate = candidate.unwrap_or(data.best.index);
    let (seed, total) = (m.seed, m.scenarios);
    let mc = ehatune_tuner::run::scenario_shards::gather_episodes(&shards)?;
    drop(locks);
    let o = VerifyOptions {
        scenarios: Some(total),
        seed: Some(seed),
        out: out.to_owned(),
        monte_carlo: Some(mc),
    };
    session.install_interrupt_handler();
    let bar = Bar::counting(quiet, "episodes");
    let t0 = std::time::Instant::now();
    let r = verify(&data.exp, &ctrl, &run_dir, candidate, &o, session.ctx(&bar))?;
    say!("merged {} shards", shards.len());
    print_report(&r, t0.elapsed().as_secs_f64());
    say!("verify folder: {}", out.display());
    verdict(&r, out)
}
