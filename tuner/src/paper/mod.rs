//! `ehatune paper`: every experiment of the paper, the table of its numbers against ehatune's,
//! the recreated figures (Figs. 7, 9, 11, 12, 14, 15, 16), the section-6 what-ifs, a
//! robustness table and a study of the hammer row, written to `results/paper/report.md`.
//!
//! - [`crate::reference`] computes the table (it is also the calibration objective);
//! - [`figures`]: the paper's figures from the table's runs;
//! - [`sections`]: what-ifs and robustness;
//! - [`study`]: the hammer study.

pub mod figures;
pub mod sections;
pub mod study;

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context as _;
use ehatune_sim::prelude::FrictionParams;
use serde::Serialize;

use crate::reference::{secs, table, Blow, Row, Runner, Table};
use sections::{RobustnessCase, WhatIf};
use study::HammerCase;

/// The whole comparison.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PaperResult {
    /// Table rows in the paper's order.
    pub rows: Vec<Row>,
    /// Robustness rows: (case, settled fraction, median settling s).
    pub robustness: Vec<(String, f64, Option<f64>)>,
    /// The headline numbers as values: P 585 rise and tail error, NL-I K_i = 500 and NL-P
    /// on-target times, mean hammer recovery (unrecovered = 2 s).
    pub headline: std::collections::BTreeMap<String, f64>,
    /// The blows of `hammer.toml` as measured.
    pub hammer_blows: Vec<Blow>,
    /// The hammer row over blow shapes and friction.
    pub hammer_study: Vec<HammerCase>,
}

/// Runs everything and writes the report, its figures and `paper.json` into `out`; returns
/// the comparison.
pub fn reproduce_paper(
    experiments: &Path,
    out: &Path,
    sets: &[String],
) -> anyhow::Result<PaperResult> {
    let Table {
        rows,
        headline,
        hammer_blows,
        traces,
    } = table(experiments, sets)?;
    let r = Runner {
        dir: experiments.to_owned(),
        global: sets.to_vec(),
    };
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    figures::write_all(out, &traces)?;
    let whatif = sections::what_ifs(&r, out)?;
    let robustness = sections::robustness(&r)?;
    let hammer_study = study::hammer_study(&r)?;
    let friction = r.load("nl-p.toml", &[])?.config.friction;
    let mut md = markdown(experiments, sets, &friction, &rows, &whatif, &robustness);
    study::report(out, &hammer_study, &mut md)?;
    crate::files::write_atomic(&out.join("report.md"), md.as_bytes())?;
    let res = PaperResult {
        rows,
        robustness,
        headline,
        hammer_blows,
        hammer_study,
    };
    crate::files::write_atomic(
        &out.join("paper.json"),
        (serde_json::to_string_pretty(&res)? + "\n").as_bytes(),
    )?;
    Ok(res)
}

/// The report up to the hammer section: the table, the figures, what-ifs and robustness.
fn markdown(
    experiments: &Path,
    sets: &[String],
    fr: &FrictionParams,
    rows: &[Row],
    whatif: &[WhatIf],
    robustness: &[RobustnessCase],
) -> String {
    let pass = rows.iter().filter(|r| r.pass).count();
    let mut md = String::new();
    let _ = writeln!(md, "# ehatune against the paper\n");
    let _ = writeln!(md, "Every row of the paper's table (docs/paper.md in the ehatune repository), from the experiment files in `{}` with the friction `{}`: F_c {} N, F_s∞ {} N, γ {} ms, D_c {} µm, capture {} µm/s, B {} N·s/m ({}). **{pass} of {} rows pass.**\n", experiments.display(), serde_json::to_value(fr.model).ok().and_then(|v| v.as_str().map(str::to_owned)).unwrap_or_default(), fr.coulomb, fr.static_level, fr.dwell_time * 1e3, fr.slip_distance * 1e6, fr.capture_velocity * 1e6, fr.viscous, if sets.is_empty() { "the defaults".to_owned() } else { format!("the defaults with `{}`", sets.join("`, `")) }, rows.len());
    let _ = writeln!(
        md,
        "| what | where | paper | ehatune | tolerance | |\n|---|---|---|---|---|---|"
    );
    for x in rows {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} |",
            x.what,
            x.source,
            x.paper,
            x.ehatune,
            x.tolerance,
            if x.pass { "pass" } else { "**FAIL**" }
        );
    }
    let _ = writeln!(md, "\n## Figures\n");
    for (f, cap) in [
        (
            "fig7.svg",
            "Fig. 7: the linear model's 10 mm step (Eq. 17).",
        ),
        (
            "fig9.svg",
            "Fig. 9: P 585 near steady state, true position and encoder reading.",
        ),
        (
            "fig11.svg",
            "Fig. 11: the nonlinear integral controller at four integral gains (encoder readings).",
        ),
        (
            "fig12.svg",
            "Fig. 12: the stick-slip limit cycle of K_i = 1500.",
        ),
        (
            "fig14.svg",
            "Fig. 14: the nonlinear proportional controller reaching the target.",
        ),
        ("fig15.svg", "Fig. 15: eight successive 1 µm steps."),
        (
            "fig16.svg",
            "Fig. 16: three hammer blows (A·ΔP peaks ≈ 40 N) while holding x_d = 0.",
        ),
    ] {
        let _ = writeln!(md, "![{cap}]({f})\n\n*{cap}*\n");
    }
    let _ = writeln!(md, "## Section 6 what-ifs\n\n| experiment | P 585 | PI (K_i = 500) | NL-P |\n|---|---|---|---|");
    for (_, cells) in whatif {
        let _ = writeln!(md, "| {} |", cells.join(" | "));
    }
    for (svg, _) in whatif {
        let _ = writeln!(md, "\n![{svg}]({svg})\n");
    }
    let _ = writeln!(md, "## Robustness of NL-P beyond the paper\n\n32 scenarios each, 10 mm step; settled means the reading stays within ±1 µm to the end.\n\n| case | settled within ±1 µm | median settling |\n|---|---|---|");
    for (case, frac, med) in robustness {
        let _ = writeln!(md, "| {case} | {:.0} % | {} |", frac * 100.0, secs(*med));
    }
    md
}
