//! `ehatune compare RUN_DIR RUN_DIR...`: runs side by side.

use std::collections::BTreeSet;
use std::path::PathBuf;

use clap::Args as ClapArgs;

use ehatune_tuner::report::compare::plot;

/// Arguments of `compare`.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// Two or more run folders (tune or sweep); RUN_DIR#ROW compares row ROW of the run's
    /// evaluations.csv (a front point, say) instead of its best, scored on the run's tuning
    /// and held-out scenarios as best.json scores the best.
    #[arg(required = true, num_args = 2.., value_name = "RUN_DIR[#ROW]")]
    runs: Vec<PathBuf>,
    /// Also draw the runs' nominal step responses, overlaid, with a ±10 µm zoom, to this SVG.
    #[arg(long, value_name = "FILE.svg")]
    plot: Option<PathBuf>,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

/// Runs `compare`.
pub fn exec(args: Args) -> anyhow::Result<()> {
    if let Some(p) = &args.plot {
        let dirs = (args.runs.iter())
            .map(|r| ehatune_tuner::report::compare::parse_run(r).map(|d| d.0))
            .collect::<anyhow::Result<Vec<PathBuf>>>()?;
        let runs: Vec<&std::path::Path> = dirs.iter().map(PathBuf::as_path).collect();
        super::args::refuse_overwrite("--plot", p, &[], &runs)?;
    }
    let runs = ehatune_tuner::ops::compare(&args.runs)?;
    // short labels: A, B, C ... with the folder they stand for
    let labels: Vec<String> = (0..runs.len())
        .map(|i| {
            let letter = (b'A' + (i % 26) as u8) as char;
            if i < 26 {
                letter.to_string()
            } else {
                format!("{letter}{}", i / 26)
            }
        })
        .collect();
    if args.json {
        say!("{}", serde_json::to_string_pretty(&runs)?);
    } else {
        for (l, r) in labels.iter().zip(&runs) {
            say!(
                "  {l}: {} ({} of `{}`, row {})",
                r.dir.display(),
                r.command,
                r.experiment,
                r.candidate
            );
        }
        say!("");
        let names: BTreeSet<&String> = runs.iter().flat_map(|r| r.parameters.keys()).collect();
        let row = |label: &str, cells: Vec<String>| {
            say!(
                "  {label:<22}{}",
                cells.iter().map(|c| format!("{c:>14}")).collect::<String>()
            );
        };
        row("", labels.clone());
        for n in &names {
            row(
                n,
                runs.iter()
                    .map(|r| {
                        r.parameters
                            .get(*n)
                            .map_or("—".into(), |v| format!("{v:.5e}"))
                    })
                    .collect(),
            );
        }
        // an infeasible one's objective is a penalty: its weighted terms say more
        let feasible = |r: &ehatune_tuner::report::compare::Compared, x: f64, raw: f64| {
            if r.summary.feasible {
                format!("{x:.4}")
            } else {
                format!("✗ {raw:.4}")
            }
        };
        row(
            "objective",
            runs.iter()
                .map(|r| feasible(r, r.summary.objective, r.summary.raw_objective))
                .collect(),
        );
        row(
            "held-out objective",
            runs.iter()
                .map(|r| {
                    feasible(
                        r,
                        r.summary.holdout_objective,
                        r.summary.holdout_raw_objective,
                    )
                })
                .collect(),
        );
        let num = |x: Option<f64>, scale: f64, digits: usize, unit: &str| {
            x.map_or("—".into(), |v| format!("{:.*}{unit}", digits, v * scale))
        };
        row(
            "settling p50 (s)",
            runs.iter()
                .map(|r| num(r.summary.settling_time_s_median, 1.0, 3, ""))
                .collect(),
        );
        let pct: BTreeSet<String> = runs.iter().map(|r| r.percentile.to_string()).collect();
        let pct = match pct.len() {
            1 => format!("p{}", pct.iter().next().map_or("", |p| p.as_str())),
            _ => "percentile".into(),
        };
        row(
            &format!("settling {pct} (s)"),
            runs.iter()
                .map(|r| num(r.summary.settling_time_s_percentile, 1.0, 3, ""))
                .collect(),
        );
        row(
            "limit cycles",
            runs.iter()
                .map(|r| num(r.summary.limit_cycle_rate, 100.0, 1, " %"))
                .collect(),
        );
        row(
            "unsettled",
            runs.iter()
                .map(|r| num(r.summary.unsettled_rate, 100.0, 1, " %"))
                .collect(),
        );
        let m = |x: Option<f64>| x.map_or("∞".into(), |v| format!("{v:.1}"));
        row(
            "min GM (dB)",
            runs.iter()
                .map(|r| m(r.summary.min_gain_margin_db))
                .collect(),
        );
        row(
            "min PM (°)",
            runs.iter()
                .map(|r| m(r.summary.min_phase_margin_deg))
                .collect(),
        );
        if runs.iter().any(|r| !r.summary.feasible) {
            say!("  ✗ violates its experiment's constraints (shown: its objective without the penalty)");
        }
        if runs.windows(2).any(|w| w[0].experiment != w[1].experiment) {
            say!("  note: the runs come from different experiments: their objectives are on different scenario sets");
        }
    }
    if let Some(p) = &args.plot {
        plot(p, &runs, &labels)?;
        if !args.json {
            say!("plot: {}", p.display());
        }
    }
    Ok(())
}
