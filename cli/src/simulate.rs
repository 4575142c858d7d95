//! `ehatune simulate`: the nominal episode, or N scenarios.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args as ClapArgs;

use super::args::{usage, ExperimentArgs};
use super::output::opt;
use ehatune_tuner::ops::{ScenariosOptions, SimulateOptions};
use ehatune_tuner::simulate::{write_per_scenario, write_trace, ScenariosReport, SimulateReport};

/// Arguments of `simulate`.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// The experiment.
    #[command(flatten)]
    exp: ExperimentArgs,
    /// Write every controller sample of the nominal episode to this CSV file.
    #[arg(long, value_name = "FILE.csv")]
    trace: Option<PathBuf>,
    /// Plot the nominal episode (or --scenario I) to this SVG: position, a ±10-count zoom
    /// with the encoder staircase, voltage, pressure and friction force over time.
    #[arg(long, value_name = "FILE.svg")]
    plot: Option<PathBuf>,
    /// Run the controller on N stochastic scenarios drawn from [scenarios.vary] and print
    /// each metric's aggregates and the objective, instead of the nominal episode.
    #[arg(long, value_name = "N")]
    scenarios: Option<usize>,
    /// Scenario seed (default: the experiment's `seed`).
    #[arg(long, value_name = "S")]
    seed: Option<u64>,
    /// With --scenarios: write one row per scenario (its drawn values and every metric).
    #[arg(long, value_name = "FILE.csv", requires = "scenarios")]
    per_scenario: Option<PathBuf>,
    /// Replay scenario I of the seed (as in --per-scenario's `scenario` column) as one
    /// episode (with --trace like the nominal one).
    #[arg(long, value_name = "I", conflicts_with = "scenarios")]
    scenario: Option<usize>,
    /// Open the loop and play this command into the nominal plant instead: a CSV with columns
    /// t_s and u_v (V), one row per controller sample, as `ehatune plan` writes for an
    /// open-loop recording (references/NAME.csv). The episode lasts duration_s, the last
    /// value held past the file's end; with --trace it is what the rig would record.
    #[arg(long, value_name = "FILE.csv", conflicts_with_all = ["scenarios", "scenario"])]
    command: Option<PathBuf>,
    /// Worker threads (default: RAYON_NUM_THREADS if set, else all cores). Results do not
    /// depend on it.
    #[arg(long, value_name = "K", value_parser = super::args::parse_threads)]
    pub(crate) threads: Option<usize>,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// With --scenarios N: simulate only shard K of N of the scenarios (by index) into a
    /// shard folder (--out; default results/<experiment>/simulate-shard-K-of-N), which
    /// `ehatune merge` joins with the others into what the whole command prints (its
    /// --json) and writes (its --per-scenario). `auto` and `auto/N` read a Slurm job array
    /// or a Kubernetes Indexed Job, as `sweep --shard` does.
    #[arg(long, value_name = "K/N", value_parser = super::args::parse_shard, requires = "scenarios", conflicts_with_all = ["per_scenario", "json"])]
    shard: Option<super::args::ShardArg>,
    /// With --shard: the shard folder to write (must not exist or be empty).
    #[arg(long, value_name = "DIR", requires = "shard")]
    out: Option<PathBuf>,
}

/// Runs `simulate`.
pub fn exec(args: Args) -> anyhow::Result<()> {
    // every file the experiment reads (its includes, tables, traces) is an input too
    let read = match [&args.trace, &args.plot, &args.per_scenario]
        .iter()
        .any(|o| o.is_some())
    {
        true => args.exp.source().load()?.input_files(),
        false => vec![],
    };
    let inputs: Vec<&std::path::Path> = std::iter::once(args.exp.experiment.as_path())
        .chain(args.exp.controller.as_deref())
        .chain(args.command.as_deref())
        .chain(read.iter().map(|p| p.as_path()))
        .collect();
    let runs: Vec<&std::path::Path> = args.exp.controller.as_deref().into_iter().collect();
    for (flag, out) in [
        ("--trace", &args.trace),
        ("--plot", &args.plot),
        ("--per-scenario", &args.per_scenario),
    ] {
        if let Some(out) = out {
            super::args::refuse_overwrite(flag, out, &inputs, &runs)?;
        }
    }
    match args.scenarios {
        Some(n) => scenarios(&args, n),
        None => nominal(&args),
    }
}

/// `simulate --scenarios N`.
fn scenarios(args: &Args, n: usize) -> anyhow::Result<()> {
    if args.trace.is_some() || args.plot.is_some() {
        return Err(usage(
            "--trace and --plot record one episode (the nominal one, or --scenario I); drop --scenarios to use them",
        ));
    }
    if n == 0 || n > ehatune_tuner::experiment::MAX_SCENARIOS {
        return Err(usage(&format!(
            "--scenarios takes a whole number in [1, {}]",
            ehatune_tuner::experiment::MAX_SCENARIOS
        )));
    }
    super::args::check_threads(args.threads)?;
    let o = ScenariosOptions {
        source: args.exp.source(),
        count: n,
        seed: args.seed,
    };
    if let Some(arg) = args.shard {
        return shard(args, &o, super::args::resolve_shard(arg)?);
    }
    let (ev, set) = ehatune_tuner::ops::scenarios(&o)?;
    if let Some(p) = &args.per_scenario {
        write_per_scenario(p, &set, &ev.episodes)?;
    }
    if args.json {
        say!("{}", serde_json::to_string_pretty(&ev)?);
    } else {
        print_evaluation(&ev);
        if let Some(p) = &args.per_scenario {
            say!("per scenario: {} ({} rows)", p.display(), set.len());
        }
    }
    Ok(())
}

/// `simulate --scenarios N --shard K/N`.
fn shard(args: &Args, o: &ScenariosOptions, (k, count): (usize, usize)) -> anyhow::Result<()> {
    let t0 = std::time::Instant::now();
    let threads = args.threads.unwrap_or_else(rayon::current_num_threads);
    let (dir, s, seed) =
        ehatune_tuner::ops::scenarios_shard(o, (k, count), args.out.clone(), threads)?;
    say!(
        "shard {k}/{count}: scenarios {}..{} of {} (seed {seed}) in {:.1} s → {}",
        s.first,
        s.end,
        o.count,
        t0.elapsed().as_secs_f64(),
        dir.display()
    );
    say!("when all {count} shards are done: ehatune merge SHARD_DIR... --out DIR");
    Ok(())
}

/// The nominal episode (or scenario I), with an optional trace.
fn nominal(args: &Args) -> anyhow::Result<()> {
    let trace = &args.trace;
    let sim = ehatune_tuner::ops::simulate(&SimulateOptions {
        source: args.exp.source(),
        scenario: args.scenario,
        seed: args.seed,
        record: trace.is_some() || args.plot.is_some(),
        command: args.command.clone(),
    })?;
    let (e, r, samples) = (&sim.experiment, &sim.report, &sim.samples);
    if let (Some(sc), false) = (&sim.scenario, args.json) {
        say!(
            "scenario {} of seed {}:",
            sc.index,
            args.seed.unwrap_or(e.config.seed)
        );
        for (k, v) in &sc.draws {
            say!("  {k} = {v}");
        }
    }
    if let Some(p) = trace {
        write_trace(p, samples).context("writing the trace")?;
    }
    let what = match (args.scenario, &args.command) {
        (Some(i), _) => format!("scenario {i}"),
        (None, Some(c)) => format!("open loop, {}", c.display()),
        (None, None) => "nominal episode".to_owned(),
    };
    if let Some(p) = &args.plot {
        ehatune_tuner::simulate::plot_episode(p, e, samples, &what)?;
    }
    if args.json {
        say!("{}", serde_json::to_string_pretty(r)?);
    } else {
        print_simulation(r, &what);
        if let Some(p) = trace {
            say!("trace: {} ({} samples)", p.display(), samples.len());
        }
        if let Some(p) = &args.plot {
            say!("plot: {}", p.display());
        }
    }
    if r.metrics.diverged {
        anyhow::bail!(
            "the episode diverged (the load left the travel or a state blew up): its metrics describe the run up to there"
        );
    }
    Ok(())
}

fn print_simulation(r: &SimulateReport, what: &str) {
    let m = &r.metrics;
    say!(
        "{what} of `{}`{}",
        r.experiment,
        if m.diverged { " — DIVERGED" } else { "" }
    );
    say!(
        "  rise time (10-90 %)      {}",
        opt(m.rise_time_s, 1.0, "s", 3)
    );
    say!(
        "  settling (±{:.2} µm)      {}",
        r.band_m * 1e6,
        opt(m.settling_time_s, 1.0, "s", 3)
    );
    say!("  overshoot                {:.3} %", m.overshoot_pct);
    say!("  final error (reading)    {:.3} µm", m.final_error_m * 1e6);
    say!(
        "  final position (true)    {:.6} mm",
        r.final_position_m * 1e3
    );
    if m.diverged {
        say!("  tail |e| mean / max      — (stopped before the tail)");
    } else {
        say!(
            "  tail |e| mean / max      {:.3} / {:.3} µm",
            m.mean_abs_error_tail_m * 1e6,
            m.max_abs_error_tail_m * 1e6
        );
    }
    say!(
        "  limit cycle              {}",
        if m.limit_cycle {
            format!(
                "YES: {:.1} µm peak-to-peak, period {}, {} reversals",
                m.limit_cycle_amplitude_m * 1e6,
                opt(m.limit_cycle_period_s, 1.0, "s", 2),
                m.reversals
            )
        } else {
            format!("no ({} reversals)", m.reversals)
        }
    );
    if !m.recovery_times_s.is_empty() {
        let list: Vec<String> = m
            .recovery_times_s
            .iter()
            .map(|t| opt(*t, 1.0, "s", 3))
            .collect();
        say!("  recovery per event       {}", list.join(", "));
    }
    say!(
        "  peak |u| / saturated     {:.3} V / {:.1} %",
        m.peak_u_v,
        m.saturation_fraction * 100.0
    );
    say!("  peak |ΔP|                {:.3} MPa", m.peak_dp_pa * 1e-6);
    say!(
        "  IAE / effort             {:.3e} m·s / {:.3} V²·s",
        m.iae_m_s,
        m.control_effort_v2_s
    );
}

pub(super) fn print_evaluation(ev: &ScenariosReport) {
    let a = &ev.aggregate;
    say!(
        "`{}` on {} scenarios (seed {})",
        ev.experiment,
        a.scenarios,
        ev.seed
    );
    say!(
        "  {:<26} {:>12} {:>12} {:>12} {:>12} {:>12}",
        "metric",
        "mean",
        "median",
        "p",
        "worst",
        "cvar"
    );
    for m in ehatune_objectives::Metric::ALL {
        let s = a.stats_of(m);
        say!(
            "  {:<26} {:>12.5e} {:>12.5e} {:>12.5e} {:>12.5e} {:>12.5e}",
            m.name(),
            s.mean,
            s.median,
            s.p,
            s.worst,
            s.cvar
        );
    }
    say!(
        "  unsettled {:.1} %, limit cycle {:.1} %, diverged {:.1} %",
        a.unsettled_rate * 100.0,
        a.limit_cycle_rate * 100.0,
        a.diverged_rate * 100.0
    );
    let v = &ev.score.violations;
    say!(
        "  objective {:.6} (terms {:.6}); constraints {} (GM short {:.2} dB, PM short {:.2}°, saturation over {:.3}, pressure over {:.3})",
        ev.objective,
        ev.score.raw,
        if ev.score.feasible { "met" } else { "NOT met" },
        v.gain_margin_db,
        v.phase_margin_deg,
        v.saturation_fraction,
        v.peak_dp
    );
}
