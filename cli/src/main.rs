//! # ehatune
//!
//! The `ehatune` command line over the `ehatune-tuner` library: the only code that knows clap,
//! the terminal, signals or the process's exit code.
//!
//! One file per command, each with its `Args` and an `exec` that validates them, calls the
//! library and prints; shared argument groups in [`args`], output helpers in [`output`], the
//! progress bar and signal handler in [`progress`]. Exit codes: 0 success, 1 failure, 2 usage
//! or invalid input, 130 interrupted ([`exit_code`]).

#[macro_use]
mod output;
mod analyze;
mod args;
mod bench;
mod compare;
mod export;
mod fmu;
mod init;
mod keys;
mod merge;
mod paper;
mod plan;
mod progress;
mod ranks;
mod report;
mod reproduce;
mod search;
mod session;
mod simulate;
mod verify;

use clap::{Parser, Subcommand};

use ehatune_tuner::context::{Cancelled, Mode};
use ehatune_tuner::error::Remedy;
use ehatune_tuner::error::UsageError;
use ehatune_tuner::experiment::InputError;
use session::Session;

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

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Linear analysis: margins at every gain the controller can apply, static errors, the
    /// linear step response.
    Analyze(analyze::Args),
    /// Simulate the nominal episode of an experiment (or, with --scenarios N, N stochastic
    /// scenarios in parallel) and print its metrics.
    Simulate(simulate::Args),
    /// Evaluate the [search] design (grid, random, lhs or sobol) on the scenarios and write
    /// every candidate to evaluations.csv.
    Sweep(search::SweepArgs),
    /// Join shard folders (the tasks of a Slurm or Kubernetes job array): those of `sweep
    /// --shard K/N` into one run folder, byte-identical to the sweep run on one machine, then
    /// the firmware export and the report; those of `simulate --scenarios S --shard K/N` into
    /// its --json output and --per-scenario file; those of `verify --shard K/N` into the
    /// verify folder.
    Merge(merge::Args),
    /// Tune the gain-scheduled controller: the [search] design, then the optimizer; writes
    /// evaluations.csv, history.csv, best.json, manifest.json, report.md/.html and the
    /// firmware export to the run folder.
    Tune(search::TuneArgs),
    /// Fit plant and friction keys ([fit] free) to measured traces: each trace replayed
    /// closed-loop, the design then the optimizer on the loss; writes the run folder,
    /// fitted.toml (include it from a tune experiment), fit.json and a report.
    Fit(search::FitArgs),
    /// Plan the recordings of a fit: rank candidate recordings (steps, ramps, an open-loop
    /// doublet) by the Fisher information they carry on each [fit.free] key, choose the
    /// D-optimal few, predict each key's standard error for them and for today's traces, and
    /// (--out DIR) write the references to play and a fit.toml that reads the recordings back.
    Plan(plan::Args),
    /// Write report.md, report.html and SVG plots for a run folder (done automatically at the
    /// end of sweep and tune).
    Report(report::Args),
    /// Re-run a run folder's manifest into a new folder and check that evaluations.csv and
    /// best.json come out byte for byte the same (exit 0), or name the first difference (exit 1).
    Reproduce(reproduce::Args),
    /// Export a run's best controller (or --candidate N) to firmware configuration: C header
    /// and source, JSON or TOML, in SI and firmware units (counts, DAC counts), after checking
    /// what rounding to float32 (and fixed point) changes on the run's scenarios.
    Export(export::Args),
    /// Write an experiment's controller (its [controller], or --controller RUN|FILE) or, with
    /// --plant, its plant as an FMI 2.0 Co-Simulation FMU, without a run folder (the paper's
    /// controllers, a hand-tuned one); a run's are `export RUN --format fmu [--plant]`
    Fmu(fmu::Args),
    /// Measure episode throughput on the standard workload (random gain-scheduled candidates ×
    /// friction scenarios, 10 mm steps) after an untimed warm-up, and the accuracy of the fast
    /// integration against a 10× finer reference on the same episodes.
    Bench(bench::Args),
    /// Reproduce the paper: run every experiment in experiments/paper/ and write
    /// results/paper/report.md with the table of the paper's numbers against ehatune's (pass
    /// or fail), the recreated figures, the section-6 what-ifs, a robustness table and a study
    /// of the hammer row over blow shapes and friction levels. The friction calibration is
    /// `ehatune tune experiments/paper/calibrate.toml`.
    Paper(paper::Args),
    /// Sign off a tuned controller before flashing: a large Monte Carlo on fresh scenarios
    /// with confidence intervals, worst cases searched within the scenario ranges and
    /// replayed, Sobol sensitivity, and the [verify] requirements (pass, fail, or undecided
    /// at this sample size). Writes RUN_DIR/verify/ and a section of the run's report; exit 0
    /// when every requirement passes, 1 otherwise.
    Verify(verify::Args),
    /// List every key of an experiment file (or of one SECTION) with its type, unit, default,
    /// allowed values and meaning, from the structs the parser uses.
    Keys(keys::KeysArgs),
    /// Print (or --out FILE) a JSON Schema of the experiment format, for TOML editors
    /// (taplo / Even Better TOML: put `#:schema PATH` on a file's first line).
    Schema(keys::SchemaArgs),
    /// Start an experiment folder for your own rig: a commented rig.toml (every plant,
    /// friction, encoder and controller key at its default, with its unit), a tune.toml and a
    /// fit.toml that include it, and a README. Refuses a folder that is not empty.
    Init(init::Args),
    /// Print a shell completion script: `ehatune completions bash > ~/.local/share/bash-completion/completions/ehatune`
    /// (zsh: a file `_ehatune` on $fpath; fish: ~/.config/fish/completions/ehatune.fish;
    /// powershell: add the output to $PROFILE).
    Completions(CompletionsArgs),
    /// Compare two or more runs side by side: their gains, objectives (tuning and held-out),
    /// settling, limit cycles and margins; --plot overlays their nominal step responses.
    Compare(compare::Args),
}

/// Arguments of `completions`.
#[derive(Debug, clap::Args)]
pub struct CompletionsArgs {
    /// The shell.
    #[arg(value_enum)]
    shell: clap_complete::Shell,
}

impl Command {
    /// The command's `--threads`, if it has the flag and it was given.
    fn threads(&self) -> Option<usize> {
        match self {
            Command::Simulate(a) => a.threads,
            Command::Sweep(a) => a.run.threads,
            Command::Merge(a) => a.threads,
            Command::Tune(a) => a.run.threads,
            Command::Fit(a) => a.run.threads,
            Command::Reproduce(a) => a.threads,
            Command::Bench(a) => a.threads,
            Command::Verify(a) => a.threads,
            _ => None,
        }
    }
}

/// The exit code for an error: 130 interrupted, 2 invalid input or usage, 1 otherwise.
pub fn exit_code(e: &anyhow::Error) -> i32 {
    if e.chain().any(|c| c.downcast_ref::<Cancelled>().is_some()) {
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

/// What the command line says of an error: the chain, as `{:#}` does, with what the user
/// can do said in flags and commands.
pub fn describe(e: &anyhow::Error) -> String {
    if let Some(c) = e.chain().find_map(|c| c.downcast_ref::<Cancelled>()) {
        return match &c.resumable {
            Some(r) => format!(
                "interrupted after {} evaluations; continue with: ehatune {} --resume {}",
                r.evaluations,
                r.mode.command(),
                r.dir.display()
            ),
            None => "interrupted: nothing written; run it again".into(),
        };
    }
    let parts: Vec<String> = e
        .chain()
        .map(|c| match c.downcast_ref::<UsageError>() {
            Some(UsageError {
                message,
                remedy: Some(r),
            }) => format!("{message}; {}", remedy(r)),
            _ => c.to_string(),
        })
        .collect();
    parts.join(": ")
}

/// A [`Remedy`] in the command line's terms.
fn remedy(r: &Remedy) -> String {
    match r {
        Remedy::OtherOutput => "choose another --out".into(),
        Remedy::Force => "pass --force to export it anyway".into(),
        Remedy::DacScaleAtLeast { v_per_count, now } => {
            format!("use --dac-scale ≥ {v_per_count:.3e} V per count (now {now:.3e})")
        }
        Remedy::DacScaleAtMost { v_per_count, now } => {
            format!("use --dac-scale ≤ {v_per_count:.3e} V per count (now {now:.3e})")
        }
        Remedy::Resume { mode, dir } => format!(
            "continue with: ehatune {} --resume {}",
            mode.command(),
            dir.display()
        ),
        Remedy::FinishShard {
            mode: Mode::Sweep,
            dir,
            ..
        } => format!(
            "finish it with `ehatune sweep --resume {}`, then merge",
            dir.display()
        ),
        Remedy::FinishShard {
            mode, index, count, ..
        } => format!(
            "run `ehatune {} ... --shard {index}/{count}` again, then merge",
            mode.command()
        ),
        Remedy::RunMissingShards {
            mode,
            count,
            several,
        } => format!(
            "run `ehatune {} ... --shard K/{count}` for {}, then merge all {count}",
            mode.command(),
            if *several { "each" } else { "it" }
        ),
        Remedy::GiveShards { mode } => format!(
            "merge takes the folders that `ehatune {} --shard K/N` wrote",
            mode.command()
        ),
        Remedy::Merge { count } => format!(
            "join the {count} shards with `ehatune merge SHARD_DIR... --out DIR` and use DIR"
        ),
        Remedy::NoShardsOrRaceNothing => "drop --shard, or race nothing for a sharded sweep (--set search.racing.stages=[N] with N = scenarios.count: one stage races nothing)".into(),
        r => r.to_string(),
    }
}

/// Runs a parsed command line, on a pool of its `--threads` (built once) when it has one.
pub fn run(cli: Cli, session: &Session) -> anyhow::Result<()> {
    args::cap_rayon_threads();
    let pool = match cli.command.threads() {
        Some(n) => Some(rayon::ThreadPoolBuilder::new().num_threads(n).build()?),
        None => None,
    };
    let go = move || dispatch(cli.command, session);
    let result = match &pool {
        Some(p) => p.install(go),
        None => go(),
    };
    // the command's own error first; else a lost stdout is one
    result.and_then(|()| output::check_stdout())
}

fn dispatch(command: Command, session: &Session) -> anyhow::Result<()> {
    match command {
        Command::Analyze(a) => analyze::exec(a),
        Command::Plan(a) => plan::exec(a),
        Command::Simulate(a) => simulate::exec(a),
        Command::Sweep(a) => search::sweep(a, session),
        Command::Merge(a) => merge::exec(a, session),
        Command::Tune(a) => search::tune(a, session),
        Command::Fit(a) => search::fit(a, session),
        Command::Report(a) => report::exec(a),
        Command::Reproduce(a) => reproduce::exec(a, session),
        Command::Export(a) => export::exec(a),
        Command::Fmu(a) => fmu::exec(a),
        Command::Bench(a) => bench::exec(a),
        Command::Paper(a) => paper::exec(a),
        Command::Verify(a) => verify::exec(a, session),
        Command::Keys(a) => keys::keys_exec(a),
        Command::Schema(a) => keys::schema_exec(a),
        Command::Init(a) => init::exec(a),
        Command::Compare(a) => compare::exec(a),
        Command::Completions(a) => {
            use clap::CommandFactory;
            let mut out = Vec::new();
            clap_complete::generate(a.shell, &mut Cli::command(), "ehatune", &mut out);
            say!("{}", String::from_utf8_lossy(&out).trim_end());
            Ok(())
        }
    }
}

fn main() {
    ranks::main(|session| {
        let cli = Cli::parse();
        // under MPI, ranks other than 0 take part in the commands that split their work
        if session.is_worker() && !ranks::distributed(&cli.command) {
            return Ok(());
        }
        run(cli, session)
    })
}
