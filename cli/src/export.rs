//! `ehatune export`.

use std::path::PathBuf;

use clap::Args as ClapArgs;

use ehatune_tuner::export::{ExportOptions, ExportOutcome, Format};

/// Output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FormatArg {
    /// C99 header and source.
    C,
    /// JSON.
    Json,
    /// TOML.
    Toml,
    /// An FMI 2.0 Co-Simulation FMU (the C controller behind the FMI calls, built with the
    /// system's C compiler: $CC, else cc), for Simulink, Dymola, OpenModelica, Hopsan or FMPy.
    Fmu,
}

impl From<FormatArg> for Format {
    fn from(f: FormatArg) -> Self {
        match f {
            FormatArg::C => Format::C,
            FormatArg::Json => Format::Json,
            FormatArg::Toml => Format::Toml,
            FormatArg::Fmu => Format::Fmu,
        }
    }
}

/// Arguments of `export`.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// The run folder.
    run_dir: PathBuf,
    /// Output format.
    #[arg(long, value_enum, default_value = "c")]
    format: FormatArg,
    /// Output file (json, toml, fmu) or folder (c). Default: RUN_DIR/firmware/
    /// (controller.json, controller.toml, ehatune_controller.fmu).
    #[arg(long, value_name = "PATH")]
    out: Option<PathBuf>,
    /// Export this row of evaluations.csv instead of the best.
    #[arg(long, value_name = "N")]
    candidate: Option<usize>,
    /// DAC scale, volts per DAC count. Default: the experiment's `[export]` DAC, its full
    /// scale `dac_full_scale_v` (default: the plant's u_max) over 2^(dac_bits-1) - 1 counts
    /// (dac_bits default 16).
    #[arg(long, value_name = "V")]
    dac_scale: Option<f64>,
    /// Also generate the integer-only fixed-point step (C).
    #[arg(long)]
    fixed_point: bool,
    /// Export even if the candidate violates the experiment's constraints.
    #[arg(long)]
    force: bool,
    /// With --format fmu: the run's plant (its resolved experiment: plant, friction,
    /// encoder) as a Co-Simulation FMU with inputs u_v, f_dis_n, q_dis_m3_s and outputs x_m,
    /// x_meas_m, dp_pa, v_m_s, instead of the controller (default
    /// RUN_DIR/firmware/ehatune_plant.fmu). Its library is the one built beside this binary
    /// (or EHATUNE_PLANT_LIB).
    #[arg(long, conflicts_with_all = ["candidate", "dac_scale", "fixed_point", "force"])]
    plant: bool,
}

/// The plant FMU's library: `EHATUNE_PLANT_LIB`, else beside this binary.
pub(crate) fn plant_library() -> anyhow::Result<PathBuf> {
    if let Some(p) = std::env::var_os("EHATUNE_PLANT_LIB") {
        return Ok(PathBuf::from(p));
    }
    let exe = std::env::current_exe()?;
    let dir = exe.parent().map(PathBuf::from).unwrap_or_default();
    let name = "libehatune_plant.so";
    [dir.join(name), dir.join("deps").join(name)]
        .into_iter()
        .find(|p| p.is_file())
        .ok_or_else(|| {
            super::args::usage(&format!(
                "no plant FMU library ({name}) beside {}: build the workspace (cargo build --release) or set EHATUNE_PLANT_LIB",
                exe.display()
            ))
        })
}

/// Runs `export`.
pub fn exec(args: Args) -> anyhow::Result<()> {
    if let Some(out) = &args.out {
        super::args::refuse_overwrite("--out", out, &[], &[&args.run_dir])?;
    }
    if args.plant {
        if args.format != FormatArg::Fmu {
            return Err(super::args::usage(
                "--plant exports an FMU: give --format fmu",
            ));
        }
        let f = ehatune_tuner::ops::export_plant(&args.run_dir, args.out, &plant_library()?)?;
        say!("plant FMU: {}", f.display());
        return Ok(());
    }
    let o = ExportOptions {
        format: args.format.into(),
        out: args.out,
        candidate: args.candidate,
        dac_scale: args.dac_scale,
        fixed_point: args.fixed_point,
        force: args.force,
    };
    let r = ehatune_tuner::ops::export(&args.run_dir, &o)?;
    print_export(&r);
    Ok(())
}

/// Prints the files written and what rounding changed.
pub fn print_export(r: &ExportOutcome) {
    for f in &r.files {
        say!("firmware: {}", f.display());
    }
    let range = &r.command_range;
    say!(
        "  command range: ±{} DAC counts × {:.4e} V = ±{:.4} V, the plant's ±{} V{}",
        range.firmware_dac_counts,
        range.dac_scale_v_per_count,
        range.firmware_v,
        range.plant_v,
        if range.warning.is_some() {
            ""
        } else {
            " (within one count)"
        }
    );
    if let Some(w) = &range.warning {
        eprintln!("warning: {w}");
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
