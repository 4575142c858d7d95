//! `ehatune init DIR [--template rig|paper]`: a new experiment folder for a user's rig.

use std::path::PathBuf;

use clap::{Args as ClapArgs, ValueEnum};

use ehatune_tuner::experiment::template::Template;

/// The rig a new folder starts from.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum TemplateArg {
    /// Your own EHA: every key at its default, to be replaced by the nameplate and the fit.
    Rig,
    /// The paper's EHA (the reference case) and the main job's tuning set-up.
    Paper,
}

/// Arguments of `init`.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// The folder to create (or an empty one): rig.toml, tune.toml, fit.toml, README.md and the
    /// schema for editors are written there.
    dir: PathBuf,
    /// What the files describe.
    #[arg(long, value_enum, default_value = "rig")]
    template: TemplateArg,
}

/// Runs `init`.
pub fn exec(args: Args) -> anyhow::Result<()> {
    let dir = &args.dir;
    let template = match args.template {
        TemplateArg::Rig => Template::Rig,
        TemplateArg::Paper => Template::Paper,
    };
    for p in ehatune_tuner::ops::init(dir, template)? {
        say!("wrote {}", p.display());
    }
    say!(
        "next: edit {} (your rig's nameplate), then `ehatune analyze {}` and `ehatune tune {}`",
        dir.join("rig.toml").display(),
        dir.join("rig.toml").display(),
        dir.join("tune.toml").display()
    );
    Ok(())
}
