//! `ehatune init DIR [--template rig|paper]`: a new experiment folder for a user's rig.

use std::path::PathBuf;

use clap::{Args as ClapArgs, ValueEnum};

use ehatune_tuner::experiment::schema::schema;
use ehatune_tuner::experiment::template::{files, Template};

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
    if dir.is_file() {
        return Err(super::args::usage(&format!(
            "{} is a file, not a folder; init writes a new folder",
            dir.display()
        )));
    }
    if dir.is_dir() {
        let mut entries = std::fs::read_dir(dir)
            .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", dir.display()))?;
        if entries.next().is_some() {
            return Err(super::args::usage(&format!(
                "{} is not empty: init writes only into a new or empty folder (nothing was written)",
                dir.display()
            )));
        }
    }
    std::fs::create_dir_all(dir)
        .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", dir.display()))?;
    let template = match args.template {
        TemplateArg::Rig => Template::Rig,
        TemplateArg::Paper => Template::Paper,
    };
    let schema_json = serde_json::to_string_pretty(&schema())? + "\n";
    let written = files(template, &schema_json);
    let paths: Vec<(PathBuf, &[u8])> = written
        .iter()
        .map(|(name, text)| (dir.join(name), text.as_bytes()))
        .collect();
    let refs: Vec<(&std::path::Path, &[u8])> =
        paths.iter().map(|(p, b)| (p.as_path(), *b)).collect();
    ehatune_tuner::files::write_all_atomic(&refs)?;
    for (name, _) in &written {
        say!("wrote {}", dir.join(name).display());
    }
    say!(
        "next: edit {} (your rig's nameplate), then `ehatune analyze {}` and `ehatune tune {}`",
        dir.join("rig.toml").display(),
        dir.join("rig.toml").display(),
        dir.join("tune.toml").display()
    );
    Ok(())
}
