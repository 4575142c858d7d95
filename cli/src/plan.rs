//! `ehatune plan`.

use std::path::PathBuf;

use clap::Args as ClapArgs;

use super::args::ExperimentArgs;
use ehatune_tuner::ops::{Plan, PlanOptions};

/// Arguments of `plan`.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// The fit experiment (with [fit.free]); the plan is made around its current values of
    /// the free keys (include a fitted.toml to plan around a fit).
    #[command(flatten)]
    exp: ExperimentArgs,
    /// How many recordings to choose.
    #[arg(long, default_value_t = 3, value_name = "N")]
    count: usize,
    /// The pressure transducers' noise on ΔP, Pa (standard deviation).
    #[arg(long, default_value_t = 1e4, value_name = "PA")]
    pressure_noise_pa: f64,
    /// The rig records no pressure: plan on the encoder reading alone.
    #[arg(long)]
    no_pressure: bool,
    /// Offer closed-loop recordings only (the rig's drive cannot play a voltage).
    #[arg(long)]
    closed_loop_only: bool,
    /// Write the references to play (references/<name>.csv), plan.md, plan.json and a fit.toml that
    /// reads the recordings back from data/<name>.csv into this folder (new or empty).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

/// Runs `plan`.
pub fn exec(args: Args) -> anyhow::Result<()> {
    let opts = PlanOptions {
        count: args.count,
        pressure_noise_pa: (!args.no_pressure).then_some(args.pressure_noise_pa),
        open_loop: !args.closed_loop_only,
    };
    let p = ehatune_tuner::ops::plan(&args.exp.source(), &opts, args.out.as_deref())?;
    if args.json {
        say!("{}", serde_json::to_string_pretty(&p)?);
        return Ok(());
    }
    print_plan(&p);
    if let Some(dir) = &args.out {
        say!();
        say!(
            "wrote {0}/references/<name>.csv (what the rig plays), {0}/fit.toml, {0}/plan.md and {0}/plan.json: record each reference into {0}/data/<name>.csv, then `ehatune fit {0}/fit.toml`",
            dir.display()
        );
    }
    Ok(())
}

fn short(key: &str) -> &str {
    key.rsplit('.').next().unwrap_or(key)
}

fn pct(v: f64) -> String {
    match v {
        v if !v.is_finite() => "unident.".into(),
        v if v < 0.01 => format!("{v:.1e}"),
        v => format!("{v:.2}"),
    }
}

fn print_plan(p: &Plan) {
    say!(
        "recording plan: {} recordings chosen of {} for {} (nominal {}), {}",
        p.chosen.len(),
        p.recordings.len(),
        p.parameters.join(", "),
        (p.parameters.iter().zip(&p.nominal))
            .map(|(k, v)| format!("{} {v:.4e}", short(k)))
            .collect::<Vec<_>>()
            .join(", "),
        match p.options.pressure_noise_pa {
            Some(n) => format!("reading and pressure (ΔP noise {n:e} Pa)"),
            None => "the reading alone (no pressure)".into(),
        }
    );
    say!();
    // every column wide enough for its parameter's name and a space
    let w = (p.parameters.iter().map(|k| short(k).chars().count() + 4)).fold(15, usize::max);
    // and the recordings' column for the longest name
    let n = (p.recordings.iter().map(|r| r.name.chars().count())).fold(19, usize::max);
    let mut head = format!("  {:<n$} {:>6} {:>10} ", "recording", "chosen", "travel mm");
    for k in &p.parameters {
        head.push_str(&format!("{:>w$}", format!("{} %", short(k))));
    }
    say!("{head}  informs most");
    for (i, r) in p.recordings.iter().enumerate() {
        let mut line = format!(
            "  {:<n$} {:>6} {:>10.3} ",
            r.name,
            if p.chosen.contains(&i) { "yes" } else { "" },
            r.travel_m * 1e3
        );
        for s in &r.share_pct {
            line.push_str(&format!(
                "{:>w$}",
                if p.chosen.contains(&i) {
                    format!("{s:.0}")
                } else {
                    String::new()
                }
            ));
        }
        say!("{line}  {}", short(&r.identifies));
    }
    say!("  (%: the recording's share of the plan's information on that parameter)");
    say!();
    say!("predicted standard error (Cramér-Rao bound, relative %; a floor, the bootstrap measures the real spread):");
    let row = |name: &str, v: &[f64]| {
        let mut line = format!("  {name:<21}");
        for x in v {
            line.push_str(&format!("{:>w$}", pct(*x)));
        }
        line
    };
    let mut head = format!("  {:<21}", "");
    for k in &p.parameters {
        head.push_str(&format!("{:>w$}", short(k)));
    }
    say!("{head}");
    say!("{}", row("the plan", &p.plan_se_pct));
    if let Some(t) = &p.today_se_pct {
        say!("{}", row("today's [fit] traces", t));
    }
}
