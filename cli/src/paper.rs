//! `ehatune paper`.

use std::path::PathBuf;

use clap::Args as ClapArgs;

/// Arguments of `paper`.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// Folder of the paper's experiment files.
    #[arg(long, default_value = "experiments/paper", value_name = "DIR")]
    experiments: PathBuf,
    /// Where the report goes.
    #[arg(long, default_value = "results/paper", value_name = "DIR")]
    out: PathBuf,
    /// Override a key in every paper experiment (e.g. --set friction.static=25; friction
    /// keys skip the two linear-plant experiments). Repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = super::args::parse_set)]
    sets: Vec<String>,
    /// Print the table as JSON.
    #[arg(long)]
    json: bool,
}

/// Runs `paper`.
pub fn exec(args: Args) -> anyhow::Result<()> {
    let r = ehatune_tuner::ops::paper(&args.experiments, &args.out, &args.sets)?;
    if args.json {
        say!("{}", serde_json::to_string_pretty(&r)?);
        return Ok(());
    }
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
        args.out.join("report.md").display()
    );
    Ok(())
}
