//! Beyond the table: the section-6 what-ifs and the robustness of NL-P.

use std::path::Path;

use crate::distribute::Dist;
use crate::eval::evaluate;
use crate::plots::{self, Line};
use crate::reference::{us, Runner};
use crate::scenarios::draw_set;

/// One what-if: its plot's file name and the table cells (experiment, then P, PI, NL-P).
pub type WhatIf = (String, Vec<String>);

/// Section 6: a ramp over a damaged rail and a leak while holding, each with P 585, PI and
/// NL-P; writes their plots into `out`.
pub fn what_ifs(r: &Runner, out: &Path) -> anyhow::Result<Vec<WhatIf>> {
    let kinds: [(&str, Vec<&str>); 3] = [
        ("P 585", vec!["controller.kind=p"]),
        (
            "PI (K_i = 500)",
            vec!["controller.kind=pi", "controller.ki=500"],
        ),
        ("NL-P", vec!["controller.kind=nl-p"]),
    ];
    let mut whatif = vec![];
    for (file, title, y_label, t_max) in [
        (
            "whatif-rail.toml",
            "Section 6: 10 mm/s ramp over a damaged rail (3× friction at 4-6 mm)",
            "position − reference (µm)",
            1.5,
        ),
        (
            "whatif-leak.toml",
            "Section 6: a −1e-7 m³/s leak starts at t = 1 s while holding x_d = 0",
            "position − target (µm)",
            6.0,
        ),
    ] {
        let mut lines = vec![];
        let mut cells = vec![file.to_owned()];
        for (i, (name, sets)) in kinds.iter().enumerate() {
            let (m, s) = r.run(file, sets)?;
            lines.push(Line {
                label: name.to_string(),
                points: s
                    .iter()
                    .filter(|x| x.t_s <= t_max)
                    .map(|x| (x.t_s, (x.x_m - x.x_ref_m) * 1e6))
                    .collect(),
                color: i,
                steps: false,
                dashed: false,
            });
            let peak = s
                .iter()
                .map(|x| (x.x_m - x.x_ref_m).abs())
                .fold(0.0, f64::max);
            cells.push(format!(
                "peak {}, final {}",
                us(peak),
                us(m.final_error_m.abs())
            ));
        }
        let svg = file.replace(".toml", ".svg");
        plots::lines(
            &out.join(&svg),
            title,
            "time (s)",
            y_label,
            &lines,
            None,
            &vec![],
            false,
        )?;
        whatif.push((svg, cells));
    }

    Ok(whatif)
}

/// One robustness case: (case, settled fraction, median settling s).
pub type RobustnessCase = (String, f64, Option<f64>);

/// NL-P on 32 scenarios of ±20 % friction, ±30 % bulk modulus and a 40 kg load, around the
/// friction and bulk modulus in use.
pub fn robustness(r: &Runner) -> anyhow::Result<Vec<RobustnessCase>> {
    let nominal = r.load("nl-p.toml", &[])?.config;
    let uniform = |key: &str, centre: f64, rel: f64| {
        format!(
            r#"scenarios.vary."{key}"={{ dist = "uniform", low = {}, high = {} }}"#,
            centre * (1.0 - rel),
            centre * (1.0 + rel)
        )
    };
    let f_c = uniform("friction.coulomb", nominal.friction.coulomb, 0.2);
    let f_s = uniform("friction.static", nominal.friction.static_level, 0.2);
    let beta = uniform("plant.bulk_modulus", nominal.plant.bulk_modulus, 0.3);
    let mut robustness = vec![];
    for (case, vary) in [
        (
            "friction ±20 % (Coulomb, static)",
            vec![f_c.as_str(), f_s.as_str()],
        ),
        ("bulk modulus ±30 %", vec![beta.as_str()]),
        (
            "40 kg load (friction ±20 %)",
            vec!["plant.mass=40", f_c.as_str(), f_s.as_str()],
        ),
    ] {
        let mut sets = vec!["scenarios.count=32", "metrics.band_m=1e-6"];
        sets.extend(vary);
        let e = r.load("nl-p.toml", &sets)?;
        let sc = draw_set(&e, 1, 32)?;
        let ms = evaluate(Dist::LOCAL, &sc, &e.config.controller, &e.config.metrics);
        let mut t: Vec<f64> = ms.iter().filter_map(|m| m.settling_time_s).collect();
        t.sort_by(f64::total_cmp);
        let frac = t.len() as f64 / ms.len() as f64;
        robustness.push((case.to_owned(), frac, t.get(t.len() / 2).copied()));
    }

    Ok(robustness)
}
