//! The `ehatune` command line: argument parsing and the commands' output.
//!
//! Exit codes: 0 success, 1 failure, 2 usage or invalid input ([`exit_code`]).

use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, Parser, Subcommand};

use crate::analysis::{analyze, Analysis};
use crate::eval::with_threads;
use crate::error::UsageError;
use crate::experiment::{Experiment, InputError};
use crate::run::{Mode, Outcome, RunOptions};
use crate::simulate::{simulate, write_trace, SimulateReport};

/// `println!` that ignores a closed stdout (`ehatune tune | head` must not lose the run's
/// report and export to a broken-pipe panic).
macro_rules! say {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout().lock(), $($t)*);
    }};
}

/// Tune the position controller of an Electro-Hydraulic Actuator.
///
/// Experiments are TOML files (see experiments/); every key can be overridden with
/// --set KEY=VALUE using its dotted path. Units are SI (m, s, N, Pa, V).
#[derive(Debug, Parser)]
#[command(name = "ehatune", version, about, long_about)]
pub struct Cli {
    /// The command.
    #[command(subcommand)]
    pub command: Command,
}

/// Options shared by commands that read an experiment.
#[derive(Debug, Args)]
pub struct ExperimentArgs {
    /// Experiment file (TOML), e.g. experiments/paper/p585.toml.
    pub experiment: PathBuf,
    /// Override a key of the experiment by its dotted path, e.g. --set controller.kp=3585,
    /// --set friction.model=none, --set encoder.resolution=0. Repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Linear analysis: margins at every gain the controller can apply, static errors, the
    /// linear step response.
    Analyze {
        /// The experiment.
        #[command(flatten)]
        exp: ExperimentArgs,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Simulate the nominal episode of an experiment (or, with --scenarios N, N stochastic
    /// scenarios in parallel) and print its metrics.
    Simulate {
        /// The experiment.
        #[command(flatten)]
        exp: ExperimentArgs,
        /// Write every controller sample of the nominal episode to this CSV file.
        #[arg(long, value_name = "FILE.csv")]
        trace: Option<PathBuf>,
        /// Run the controller on N stochastic scenarios drawn from [scenarios.vary] and print
        /// each metric's aggregates and the objective, instead of the nominal episode.
        #[arg(long, value_name = "N")]
        scenarios: Option<usize>,
        /// Scenario seed (default: the experiment's `seed`).
        #[arg(long, value_name = "S")]
        seed: Option<u64>,
        /// Worker threads (default: RAYON_NUM_THREADS if set, else all cores). Results do not
        /// depend on it.
        #[arg(long, value_name = "K")]
        threads: Option<usize>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Evaluate the [search] design (grid, random, lhs or sobol) on the scenarios and write
    /// every candidate to evaluations.csv.
    Sweep {
        /// Experiment file (TOML); not needed with --resume.
        #[arg(required_unless_present = "resume")]
        experiment: Option<PathBuf>,
        /// Override a key of the experiment by its dotted path. Repeatable.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Run options.
        #[command(flatten)]
        run: RunArgs,
    },
    /// Tune the gain-scheduled controller: the [search] design, then the optimizer; writes
    /// evaluations.csv, history.csv, best.json, manifest.json, report.md/.html and the
    /// firmware export to the run folder.
    Tune {
        /// Experiment file (default: experiments/default.toml).
        #[arg(default_value = "experiments/default.toml")]
        experiment: PathBuf,
        /// Override a key of the experiment by its dotted path. Repeatable.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Run options.
        #[command(flatten)]
        run: RunArgs,
    },
    /// Write report.md, report.html and SVG plots for a run folder (done automatically at the
    /// end of sweep and tune).
    Report {
        /// The run folder (results/<experiment>/<run-id>).
        run_dir: PathBuf,
    },
    /// Re-run a run folder's manifest into a new folder and check that evaluations.csv and
    /// best.json come out byte for byte the same (exit 0), or name the first difference (exit 1).
    Reproduce {
        /// The run folder to reproduce.
        run_dir: PathBuf,
        /// Where the re-run goes (default: RUN_DIR-reproduce).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Worker threads (results do not depend on it).
        #[arg(long, value_name = "N")]
        threads: Option<usize>,
    },
    /// Export a run's best controller (or --candidate N) to firmware configuration: C header
    /// and source, JSON or TOML, in SI and firmware units (counts, DAC counts), after checking
    /// what rounding to float32 (and fixed point) changes on the run's scenarios.
    Export {
        /// The run folder.
        run_dir: PathBuf,
        /// Output format.
        #[arg(long, value_enum, default_value = "c")]
        format: crate::export::Format,
        /// Output file (json, toml) or folder (c). Default: RUN_DIR/firmware/.
        #[arg(long, value_name = "PATH")]
        out: Option<PathBuf>,
        /// Export this row of evaluations.csv instead of the best.
        #[arg(long, value_name = "N")]
        candidate: Option<usize>,
        /// DAC scale, volts per DAC count (default: ±10 V on a 16-bit signed DAC).
        #[arg(long, value_name = "V", default_value_t = 10.0 / 32767.0)]
        dac_scale: f64,
        /// Also generate the integer-only fixed-point step (C).
        #[arg(long)]
        fixed_point: bool,
        /// Export even if the candidate violates the experiment's constraints.
        #[arg(long)]
        force: bool,
    },
    /// Measure episode throughput on the standard workload (random gain-scheduled candidates ×
    /// friction scenarios, 10 mm steps) after an untimed warm-up, and the accuracy of the fast
    /// integration against a 10× finer reference on the same episodes.
    Bench {
        /// Candidates.
        #[arg(long, default_value_t = 64)]
        candidates: usize,
        /// Friction scenarios.
        #[arg(long, default_value_t = 16)]
        scenarios: usize,
        /// Episode length, s.
        #[arg(long, default_value_t = 3.0)]
        duration: f64,
        /// Worker threads (default: RAYON_NUM_THREADS if set, else all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Skip the accuracy comparison (it runs the workload again at a 10× finer step).
        #[arg(long)]
        no_accuracy: bool,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Reproduce the paper: run every experiment in experiments/paper/ and write
    /// results/paper/report.md with the table of the paper's numbers against ehatune's (pass
    /// or fail), the recreated figures, the section-6 what-ifs, a robustness table and a study
    /// of the hammer row over blow shapes and friction levels. The friction calibration is
    /// `ehatune tune experiments/paper/calibrate.toml`.
    Paper {
        /// Folder of the paper's experiment files.
        #[arg(long, default_value = "experiments/paper", value_name = "DIR")]
        experiments: PathBuf,
        /// Where the report goes.
        #[arg(long, default_value = "results/paper", value_name = "DIR")]
        out: PathBuf,
        /// Override a key in every paper experiment (e.g. --set friction.static=25; friction
        /// keys skip the two linear-plant experiments). Repeatable.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Print the table as JSON.
        #[arg(long)]
        json: bool,
    },
}

fn usage(m: &str) -> anyhow::Error {
    UsageError::new(m).into()
}

/// Options of `sweep` and `tune`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Run folder (default: results/<experiment>/<UTC time>). Must not exist or be empty.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Worker threads (default: RAYON_NUM_THREADS if set, else all cores). Results do not
    /// depend on it.
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Continue an interrupted or killed run in this folder (its manifest gives the
    /// experiment); ends with the same evaluations.csv and best.json as an uninterrupted run.
    #[arg(long, value_name = "RUN_DIR", conflicts_with = "out")]
    pub resume: Option<PathBuf>,
}

/// The exit code for an error: 2 for invalid input, 1 otherwise.
pub fn exit_code(e: &anyhow::Error) -> i32 {
    if e.chain()
        .any(|c| c.downcast_ref::<crate::run::Interrupted>().is_some())
    {
        return 130;
    }
    if e.chain().any(|c| {
        c.downcast_ref::<InputError>().is_some() || c.downcast_ref::<UsageError>().is_some()
    }) {
        2
    } else {
        1
    }
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Tune {
            experiment,
            sets,
            run,
        } => run_search(&experiment, &sets, &run, Mode::Tune)?,
        Command::Sweep {
            experiment,
            sets,
            run,
        } => run_search(
            experiment.as_deref().unwrap_or(std::path::Path::new("")),
            &sets,
            &run,
            Mode::Sweep,
        )?,
        Command::Bench {
            candidates,
            scenarios,
            duration,
            threads,
            no_accuracy,
            json,
        } => {
            if candidates == 0
                || scenarios == 0
                || threads == Some(0)
                || !(duration.is_finite() && duration > 0.0 && duration <= 600.0)
            {
                return Err(usage("--candidates, --scenarios and --threads take whole numbers >= 1, --duration a time in (0, 600] s"));
            }
            let r = with_threads(threads, || {
                crate::bench::bench(candidates, scenarios, duration, !no_accuracy)
            })??;
            if json {
                say!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                say!(
                    "{} episodes ({} candidates × {} scenarios, {} s each) in {:.3} s on {} threads: {:.0} episodes/s, {:.0} per thread ({:.2e} samples/s per thread)",
                    r.episodes, r.candidates, r.scenarios, r.duration_s, r.wall_s, r.threads, r.episodes_per_s, r.episodes_per_s_per_thread, r.samples_per_s_per_thread
                );
                if let Some(a) = &r.accuracy {
                    say!(
                        "accuracy vs {}: settling within 2 ms on {:.1} % of episodes (max difference {:.1} ms), final encoder reading identical on {:.1} %",
                        a.reference,
                        a.settling_within_2ms_fraction * 100.0,
                        a.max_settling_difference_s * 1e3,
                        a.final_reading_identical_fraction * 100.0
                    );
                }
            }
        }
        Command::Paper {
            experiments,
            out,
            sets,
            json,
        } => {
            let r = crate::paper::reproduce_paper(&experiments, &out, &sets)?;
            if json {
                say!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                for x in &r.rows {
                    say!(
                        "{:<6} {:<48} paper {:<36} ehatune {}",
                        if x.pass { "pass" } else { "FAIL" },
                        x.what,
                        x.paper,
                        x.ehatune
                    );
                }
                say!(
                    "{} of {} rows pass; report: {}",
                    r.rows.iter().filter(|x| x.pass).count(),
                    r.rows.len(),
                    out.join("report.md").display()
                );
            }
        }
        Command::Report { run_dir } => {
            let p = crate::report::write_report(&run_dir)?;
            say!("report: {}", p.display());
        }
        Command::Reproduce {
            run_dir,
            out,
            threads,
        } => reproduce(&run_dir, out, threads)?,
        Command::Export {
            run_dir,
            format,
            out,
            candidate,
            dac_scale,
            fixed_point,
            force,
        } => {
            let o = crate::export::ExportOptions {
                format,
                out,
                candidate,
                dac_scale,
                fixed_point,
                force,
            };
            let r = crate::export::export(&run_dir, &o)?;
            print_export(&r);
        }
        Command::Analyze { exp, json } => {
            let e = Experiment::load(&exp.experiment, &exp.sets)?;
            let a = analyze(&e);
            if json {
                say!("{}", serde_json::to_string_pretty(&a)?);
            } else {
                print_analysis(&a);
            }
        }
        Command::Simulate {
            exp,
            trace,
            json,
            scenarios: Some(n),
            seed,
            threads,
        } => {
            if trace.is_some() {
                return Err(usage(
                    "--trace records the nominal episode; drop --scenarios to use it",
                ));
            }
            if n == 0 || threads == Some(0) {
                return Err(usage("--scenarios and --threads take a whole number >= 1"));
            }
            let e = Experiment::load(&exp.experiment, &exp.sets)?;
            let seed = seed.unwrap_or(e.config.seed);
            let set = crate::scenarios::draw_set(&e, seed, n)?;
            let ev = with_threads(threads, || {
                crate::simulate::simulate_scenarios(&e, &set, seed)
            })?;
            if json {
                say!("{}", serde_json::to_string_pretty(&ev)?);
            } else {
                print_evaluation(&ev);
            }
        }
        Command::Simulate {
            exp, trace, json, ..
        } => {
            let e = Experiment::load(&exp.experiment, &exp.sets)?;
            let (r, samples) = simulate(&e, trace.is_some());
            if let Some(p) = &trace {
                write_trace(p, &samples).context("writing the trace")?;
            }
            if json {
                say!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                print_simulation(&r);
                if let Some(p) = &trace {
                    say!("trace: {} ({} samples)", p.display(), samples.len());
                }
            }
        }
    }
    Ok(())
}

fn opt(v: Option<f64>, scale: f64, unit: &str, digits: usize) -> String {
    match v {
        Some(x) => format!("{:.*} {unit}", digits, x * scale),
        None => "—".to_owned(),
    }
}

fn print_analysis(a: &Analysis) {
    say!("linear analysis of `{}`", a.experiment);
    let h = &a.hydraulics;
    say!(
        "  hydraulics: κ_h = {:.1} m/m³, ω_nh = {:.1} rad/s, ζ_h = {:.4}, oil-column stiffness {:.3} N/µm",
        h.kappa_h,
        h.omega_nh_rad_s,
        h.zeta_h,
        a.hydraulic_stiffness_n_per_m * 1e-6
    );
    say!();
    say!(
        "  {:>10} {:>12} | {:>9} {:>9} {:>10} {:>10} | {:>9} {:>9} | ok",
        "K_p V/m",
        "K_i V/(m·s)",
        "GM dB",
        "PM °",
        "ω_gc r/s",
        "ω_pc r/s",
        "GM(z) dB",
        "PM(z) °"
    );
    for r in &a.regions {
        let c = &r.continuous;
        let s = &r.sampled;
        say!(
            "  {:>10.1} {:>12.1} | {:>9} {:>9} {:>10} {:>10} | {:>9} {:>9} | {}",
            r.gain_v_per_m,
            r.integral_gain_v_per_m_s,
            opt(c.gain_margin_db, 1.0, "", 2),
            opt(c.phase_margin_deg, 1.0, "", 2),
            opt(c.gain_crossover_rad_s, 1.0, "", 2),
            opt(c.phase_crossover_rad_s, 1.0, "", 1),
            opt(s.gain_margin_db, 1.0, "", 2),
            opt(s.phase_margin_deg, 1.0, "", 2),
            if r.meets_constraints { "yes" } else { "NO" }
        );
    }
    say!(
        "  constraints ({:?} loop): GM ≥ {} dB, PM ≥ {}° — {}",
        a.constraints.margin_model,
        a.constraints.min_gain_margin_db,
        a.constraints.min_phase_margin_deg,
        if a.margins_ok { "met" } else { "NOT met" }
    );
    say!();
    say!(
        "  static error: {:.4} µm per 1e-7 m³/s flow step, {:.4} µm per 1000 N force step",
        a.ess_per_unit_flow_m_per_m3_s * 1e-7 * 1e6,
        a.ess_per_unit_force_m_per_n * 1e3 * 1e6
    );
    let s = &a.linear_step;
    say!(
        "  linear {:.4} mm step: rise (10-90 %) {}, settling (2 %) {}, overshoot {:.3} %",
        a.linear_step_size_m * 1e3,
        opt(s.rise_time_s, 1.0, "s", 3),
        opt(s.settling_time_s, 1.0, "s", 3),
        s.overshoot_pct
    );
}

fn print_simulation(r: &SimulateReport) {
    let m = &r.metrics;
    say!(
        "nominal episode of `{}`{}",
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
    say!(
        "  tail |e| mean / max      {:.3} / {:.3} µm",
        m.mean_abs_error_tail_m * 1e6,
        m.max_abs_error_tail_m * 1e6
    );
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

fn print_evaluation(ev: &crate::simulate::ScenariosReport) {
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
    for name in ehatune_objectives::aggregate::METRICS {
        if let Some(s) = a.stats(name) {
            say!(
                "  {:<26} {:>12.5e} {:>12.5e} {:>12.5e} {:>12.5e} {:>12.5e}",
                name,
                s.mean,
                s.median,
                s.p,
                s.worst,
                s.cvar
            );
        }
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

fn run_search(
    path: &std::path::Path,
    sets: &[String],
    args: &RunArgs,
    mode: Mode,
) -> anyhow::Result<()> {
    if args.threads == Some(0) {
        return Err(usage("--threads takes a whole number >= 1"));
    }
    let (e, out_dir) = match &args.resume {
        Some(dir) => {
            if !sets.is_empty() {
                return Err(usage("--resume continues the run as its manifest describes it; --set cannot change it"));
            }
            let data = crate::report::load_run_manifest(dir)?;
            let m = &data.1;
            let command = if mode == Mode::Tune { "tune" } else { "sweep" };
            if m["command"] != command {
                return Err(usage(&format!(
                    "{} is a `{}` run; resume it with `ehatune {} --resume`",
                    dir.display(),
                    m["command"].as_str().unwrap_or("?"),
                    m["command"].as_str().unwrap_or("?")
                )));
            }
            if m["status"] == "complete" {
                say!(
                    "{} is already complete ({} evaluations); nothing to resume",
                    dir.display(),
                    m["evaluations"]
                );
                return Ok(());
            }
            (data.0, Some(dir.clone()))
        }
        None => (Experiment::load(path, sets)?, args.out.clone()),
    };
    if e.config.search.free.is_empty() {
        return Err(crate::experiment::InputError::Key {
            path: e.path.clone(),
            key: "search.free".into(),
            message: "no free parameters: add e.g. kp = { low = 300.0, high = 1200.0 } under [search.free]".into(),
        }
        .into());
    }
    crate::run::install_interrupt_handler();
    let threads = args.threads.unwrap_or_else(rayon::current_num_threads);
    let opts = RunOptions {
        out: out_dir,
        quiet: args.quiet,
        threads,
        resume: args.resume.is_some(),
    };
    let out = with_threads(args.threads, || crate::run::run(&e, mode, &opts))??;
    if let Some(dir) = e.calibration_dir() {
        // a calibration: the paper report of the best set, no controller report or export
        say!(
            "{} candidates in {:.1} s → {}",
            out.evaluations,
            out.wall_s,
            out.dir.display()
        );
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
        let r = with_threads(args.threads, || {
            crate::paper::reproduce_paper(&dir, &paper_dir, &out.best.calibration_sets)
        })??;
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
        return Ok(());
    }
    print_outcome(&out);
    if out.best.feasible && e.config.encoder.resolution > 0.0 {
        for format in [crate::export::Format::C, crate::export::Format::Json] {
            let o = crate::export::ExportOptions {
                format,
                out: None,
                candidate: None,
                dac_scale: 10.0 / 32767.0,
                fixed_point: true,
                force: false,
            };
            match with_threads(args.threads, || crate::export::export(&out.dir, &o))? {
                Ok(r) => print_export(&r),
                Err(err) => eprintln!("warning: firmware export skipped: {err:#}"),
            }
        }
    }
    let report = with_threads(args.threads, || crate::report::write_report(&out.dir))??;
    say!("report: {}", report.display());
    Ok(())
}

fn print_export(r: &crate::export::ExportOutcome) {
    for f in &r.files {
        say!("firmware: {}", f.display());
    }
    for c in &r.checks {
        if c.changes.is_empty() {
            say!(
                "  {}: every metric, constraint and threshold count unchanged on the run's scenarios{}",
                c.representation,
                if c.negligible > 0 { format!(" ({} differ by ≤ 1e-6 relative)", c.negligible) } else { String::new() }
            );
        } else {
            say!(
                "  {}: {} metric(s) change on the run's scenarios:",
                c.representation,
                c.changes.len()
            );
            for ch in c.changes.iter().take(8) {
                say!(
                    "    {:<36} {:.6e} → {:.6e}",
                    ch.metric,
                    ch.tuned,
                    ch.exported
                );
            }
        }
    }
}

/// A failure that is not the user's input (exit code 1) and needs no chain.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct Mismatch(String);

fn reproduce(
    dir: &std::path::Path,
    out: Option<PathBuf>,
    threads: Option<usize>,
) -> anyhow::Result<()> {
    let data = crate::report::load_run(dir)?;
    let m = &data.manifest;
    let version = m["version"].as_str().unwrap_or("?");
    if version != env!("CARGO_PKG_VERSION") {
        eprintln!(
            "warning: the run was made by ehatune {version}, this is {}",
            env!("CARGO_PKG_VERSION")
        );
    }
    let mode = if m["command"] == "sweep" {
        Mode::Sweep
    } else {
        Mode::Tune
    };
    let out = out.unwrap_or_else(|| {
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
    });
    let n = threads.unwrap_or_else(rayon::current_num_threads);
    let opts = RunOptions {
        out: Some(out.clone()),
        quiet: true,
        threads: n,
        resume: false,
    };
    with_threads(threads, || crate::run::run(&data.exp, mode, &opts))??;
    for f in ["evaluations.csv", "best.json"] {
        let a = std::fs::read_to_string(dir.join(f))
            .with_context(|| format!("cannot read {}", dir.join(f).display()))?;
        let b = std::fs::read_to_string(out.join(f))
            .with_context(|| format!("cannot read {}", out.join(f).display()))?;
        if a != b {
            let (i, (x, y)) = a
                .lines()
                .chain(std::iter::repeat(""))
                .zip(b.lines().chain(std::iter::repeat("")))
                .enumerate()
                .find(|(_, (x, y))| x != y)
                .unwrap_or((0, ("", "")));
            let what = if f == "evaluations.csv" {
                format!("row {}", i.saturating_sub(1))
            } else {
                format!("line {}", i + 1)
            };
            return Err(Mismatch(format!(
                "NOT reproduced: {f} differs at {what} (line {} of the file)\n  {}: {x}\n  {}: {y}",
                i + 1,
                dir.join(f).display(),
                out.join(f).display()
            ))
            .into());
        }
    }
    let rows = std::fs::read_to_string(out.join("evaluations.csv"))
        .map(|t| t.lines().count().saturating_sub(1))
        .unwrap_or(0);
    say!(
        "reproduced: evaluations.csv ({rows} rows) and best.json are byte-identical ({} vs {})",
        dir.display(),
        out.display()
    );
    Ok(())
}

fn print_outcome(o: &Outcome) {
    let b = &o.best;
    say!(
        "{} candidates in {:.1} s → {}",
        o.evaluations,
        o.wall_s,
        o.dir.display()
    );
    if !b.feasible {
        say!("NO candidate met the constraints; the least violating one is reported below.");
    }
    say!("best (row {}, {}):", b.index, b.stage);
    for (k, v) in &b.parameters {
        say!("  {k:<20} {v:.6e}");
    }
    say!();
    say!(
        "  {:<10} {:>11} {:>11} {:>10} {:>10} {:>9} {:>8} {:>8}",
        "",
        "objective",
        "holdout",
        "settle p50",
        "settle p90",
        "cycles",
        "GM dB",
        "PM °"
    );
    let row = |name: &str, s: &crate::run::Summary| {
        say!(
            "  {:<10} {:>11.4} {:>11.4} {:>9.3}s {:>9.3}s {:>8.1}% {:>8} {:>8}",
            name,
            s.objective,
            s.holdout_objective,
            s.settling_time_s_median,
            s.settling_time_s_p90,
            s.limit_cycle_rate * 100.0,
            opt(s.min_gain_margin_db, 1.0, "", 1),
            opt(s.min_phase_margin_deg, 1.0, "", 1)
        );
    };
    row("tuned", &b.summary);
    for (k, s) in &b.baselines {
        row(k, s);
    }
}
