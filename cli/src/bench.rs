//! `ehatune bench`.

use clap::Args as ClapArgs;

use super::args::usage;

/// Arguments of `bench`.
#[derive(Debug, ClapArgs)]
pub struct Args {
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
    #[arg(long, value_name = "K", value_parser = super::args::parse_threads)]
    pub(crate) threads: Option<usize>,
    /// Skip the accuracy comparison (it runs the workload again at a 10× finer step).
    #[arg(long)]
    no_accuracy: bool,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// Runs `bench`.
pub fn exec(args: Args) -> anyhow::Result<()> {
    let Args {
        candidates,
        scenarios,
        duration,
        threads,
        no_accuracy,
        json,
    } = args;
    if candidates == 0
        || scenarios == 0
        || threads == Some(0)
        || !(duration.is_finite() && duration > 0.0 && duration <= 600.0)
    {
        return Err(usage("--candidates, --scenarios and --threads take whole numbers >= 1, --duration a time in (0, 600] s"));
    }
    super::args::check_threads(threads)?;
    let work = candidates as f64 * scenarios as f64 * duration / 1e-3;
    if work > ehatune_tuner::experiment::MAX_DESIGN_SAMPLES {
        return Err(usage(&format!(
            "--candidates {candidates} × --scenarios {scenarios} × {duration} s is {work:.2e} controller samples; at most {:e}",
            ehatune_tuner::experiment::MAX_DESIGN_SAMPLES
        )));
    }
    let r = ehatune_tuner::ops::bench(candidates, scenarios, duration, !no_accuracy)?;
    if json {
        say!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        say!(
            "{} episodes ({} candidates × {} scenarios, {} s each) in {:.3} s on {}: {:.0} episodes/s, {:.0} per thread ({:.2e} samples/s per thread)",
            r.episodes, r.candidates, r.scenarios, r.duration_s, r.wall_s, ehatune_tuner::count(r.threads, "thread"), r.episodes_per_s, r.episodes_per_s_per_thread, r.samples_per_s_per_thread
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
    Ok(())
}
