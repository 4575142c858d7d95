//! `ehatune paper`: every experiment of the paper, the table of its numbers against ehatune's,
//! the recreated figures (Figs. 7, 9, 11, 12, 14, 15, 16), the section-6 what-ifs and a
//! robustness table, written to `results/paper/report.md`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use ehatune_objectives::EpisodeMetrics;
use ehatune_sim::episode::Sample;
use ehatune_sim::linear::{step_metrics, LinearModel};
use serde::Serialize;

use crate::analysis::analyze;
use crate::batch::evaluate;
use crate::experiment::Experiment;
use crate::plots::{self, Line};
use crate::scenarios::draw_set;
use crate::simulate::simulate;

/// One row of the table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    /// What is compared.
    pub what: String,
    /// Where in the paper.
    pub source: String,
    /// The paper's value.
    pub paper: String,
    /// ehatune's value.
    pub ehatune: String,
    /// The tolerance or band.
    pub tolerance: String,
    /// Whether ehatune is inside it.
    pub pass: bool,
}

/// The whole comparison.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PaperResult {
    /// Table rows in design.md's order.
    pub rows: Vec<Row>,
    /// Robustness rows: (case, settled fraction, median settling s).
    pub robustness: Vec<(String, f64, Option<f64>)>,
    /// The headline numbers as values: P 585 rise and tail error, NL-I K_i = 500 and NL-P
    /// on-target times, mean hammer recovery (unrecovered = 2 s).
    pub headline: std::collections::BTreeMap<String, f64>,
}

/// The calibration objective of a paper run: one per failing row, plus a tenth of the
/// relative distance of the headline times to the paper's (NL-I 3.5 s, NL-P 1.5 s, hammer 1 s,
/// P 585 rise 0.3 s). Lower is better; a set passing every row scores below 0.4.
pub fn calibration_objective(r: &PaperResult) -> f64 {
    let fails = r.rows.iter().filter(|x| !x.pass).count() as f64;
    let h = |k: &str| r.headline.get(k).copied().unwrap_or(0.0);
    let rel = |x: f64, target: f64| (x - target).abs() / target;
    fails
        + 0.1
            * (rel(h("nl_i_500_on_target_s"), 3.5)
                + rel(h("nl_p_on_target_s"), 1.5)
                + rel(h("hammer_recovery_mean_s"), 1.0)
                + rel(h("p585_rise_time_s"), 0.3))
}

fn row(what: &str, source: &str, paper: &str, ehatune: String, tolerance: &str, pass: bool) -> Row {
    Row {
        what: what.into(),
        source: source.into(),
        paper: paper.into(),
        ehatune,
        tolerance: tolerance.into(),
        pass,
    }
}

fn us(x: f64) -> String {
    format!("{:.2} µm", x * 1e6)
}

fn secs(x: Option<f64>) -> String {
    x.map(|t| format!("{t:.3} s"))
        .unwrap_or_else(|| "never".into())
}

struct Runner {
    dir: PathBuf,
    global: Vec<String>,
}

impl Runner {
    fn load(&self, file: &str, sets: &[&str]) -> anyhow::Result<Experiment> {
        let mut all = self.global.clone();
        all.extend(sets.iter().map(|s| s.to_string()));
        Ok(Experiment::load(&self.dir.join(file), &all)?)
    }

    fn run(&self, file: &str, sets: &[&str]) -> anyhow::Result<(EpisodeMetrics, Vec<Sample>)> {
        let (r, s) = simulate(&self.load(file, sets)?, true);
        Ok((r.metrics, s))
    }
}

/// Zoomed lines: true position and encoder reading minus `target`, in µm.
fn zoom(label: &str, s: &[Sample], color: usize, t_max: f64) -> Vec<Line> {
    let w: Vec<&Sample> = s.iter().filter(|x| x.t_s <= t_max).collect();
    vec![
        Line {
            label: format!("{label} (true)"),
            points: w
                .iter()
                .map(|x| (x.t_s, (x.x_m - x.x_ref_m) * 1e6))
                .collect(),
            color,
            steps: false,
            dashed: false,
        },
        Line {
            label: format!("{label} (encoder)"),
            points: w
                .iter()
                .map(|x| (x.t_s, (x.x_meas_m - x.x_ref_m) * 1e6))
                .collect(),
            color,
            steps: true,
            dashed: true,
        },
    ]
}

/// Runs everything and writes the report into `out`; returns the comparison. With `out` =
/// `None` only the table is computed (no figures, what-ifs or robustness: the calibration
/// objective's fast path).
pub fn reproduce_paper(
    experiments: &Path,
    out: Option<&Path>,
    sets: &[String],
) -> anyhow::Result<PaperResult> {
    let r = Runner {
        dir: experiments.to_owned(),
        global: sets.to_vec(),
    };
    // validate the overrides on one file before writing anything
    r.load("p585.toml", &[])?;
    let mut rows = vec![];
    let mut headline = std::collections::BTreeMap::new();

    // analytic rows
    let a = analyze(&r.load("flow-disturbance.toml", &[])?);
    let e11 = a.ess_per_unit_flow_m_per_m3_s * 1e-7;
    rows.push(row(
        "E_ss, P 585, 1e-7 m³/s flow step (analytic)",
        "Eq. 11",
        "24.9 µm",
        us(e11),
        "± 0.1 µm",
        (e11 - 24.9e-6).abs() <= 0.1e-6,
    ));
    let (m, _) = r.run("flow-disturbance.toml", &[])?;
    let s11 = m.final_error_m.abs();
    rows.push(row(
        "E_ss, P 585, flow step (simulated, linear plant)",
        "Eq. 11",
        "24.9 µm",
        us(s11),
        "± 1 %",
        (s11 / 24.9e-6 - 1.0).abs() <= 0.01,
    ));
    let e15 = a.ess_per_unit_force_m_per_n * 1000.0;
    rows.push(row(
        "E_ss, P 585, 1000 N force step (analytic)",
        "Eq. 15",
        "74 µm",
        us(e15),
        "± 1 µm (paper rounds)",
        (e15 - 74e-6).abs() <= 1e-6,
    ));
    let (m, _) = r.run("force-disturbance.toml", &[])?;
    let s15 = m.final_error_m.abs();
    rows.push(row(
        "E_ss, P 585, force step (simulated, linear plant)",
        "Eq. 15",
        "74 µm",
        us(s15),
        "± 1 µm",
        (s15 - 74e-6).abs() <= 1e-6,
    ));
    let pi = ["controller.kind=pi", "controller.ki=500", "duration_s=15"];
    let (mf, _) = r.run("flow-disturbance.toml", &pi)?;
    let (mq, _) = r.run("force-disturbance.toml", &pi)?;
    let worst_pi = mf.final_error_m.abs().max(mq.final_error_m.abs());
    rows.push(row(
        "E_ss with PI (K_i = 500), either disturbance",
        "Eqs. 12, 16",
        "0",
        us(worst_pi),
        "< 0.1 µm",
        worst_pi < 0.1e-6,
    ));
    let m585 = &analyze(&r.load("p585.toml", &[])?).regions[0].continuous;
    let (gm, pm) = (
        m585.gain_margin_db.unwrap_or(f64::INFINITY),
        m585.phase_margin_deg.unwrap_or(0.0),
    );
    rows.push(row(
        "gain / phase margin, K_p = 585",
        "§7.3",
        "26 dB / 88°",
        format!("{gm:.2} dB / {pm:.2}°"),
        "± 0.5 dB / ± 1°",
        (gm - 26.0).abs() <= 0.5 && (pm - 88.0).abs() <= 1.0,
    ));
    let m3585 = &analyze(&r.load("p585.toml", &["controller.kp=3585"])?).regions[0].continuous;
    let (gm, pm) = (
        m3585.gain_margin_db.unwrap_or(f64::INFINITY),
        m3585.phase_margin_deg.unwrap_or(0.0),
    );
    rows.push(row(
        "gain / phase margin, K_p = 3585",
        "§7.3",
        "10 dB / 76°",
        format!("{gm:.2} dB / {pm:.2}°"),
        "± 0.5 dB / ± 1°",
        (gm - 10.0).abs() <= 0.5 && (pm - 76.0).abs() <= 1.0,
    ));
    let p585 = r.load("p585.toml", &[])?;
    let c = &p585.config;
    let lin = LinearModel::new(&c.plant, c.friction.viscous, c.controller.sample_time, 0);
    let y = lin.step_response(585.0, 0.0, 0.01, 1.5, 1e-4);
    let ls = step_metrics(&y, 1e-4, 0.01);
    rows.push(row(
        "linear 10 mm step (Eq. 17)",
        "Fig. 7",
        "critically damped, rise ≈ 0.3 s",
        format!(
            "rise {}, overshoot {:.3} %",
            secs(ls.rise_time_s),
            ls.overshoot_pct
        ),
        "rise 0.25-0.35 s, overshoot < 0.1 %",
        ls.rise_time_s.is_some_and(|t| (0.25..=0.35).contains(&t)) && ls.overshoot_pct < 0.1,
    ));

    // experimental rows
    let (mp, sp) = r.run("p585.toml", &[])?;
    let (m2, _) = r.run("p585.toml", &["metrics.band_m=2e-4"])?;
    let ok = mp.rise_time_s.is_some_and(|t| (0.25..=0.35).contains(&t))
        && m2
            .settling_time_s
            .is_some_and(|t| (0.45..=0.75).contains(&t))
        && (1e-6..=3e-6).contains(&mp.max_abs_error_tail_m);
    rows.push(row(
        "experiment, P 585, 10 mm step",
        "Figs. 8-9",
        "rise 0.3 s, settle 0.6 s, E_ss 2 µm",
        format!(
            "rise {}, settle (2 %) {}, tail error ≤ {}",
            secs(mp.rise_time_s),
            secs(m2.settling_time_s),
            us(mp.max_abs_error_tail_m)
        ),
        "rise 0.25-0.35 s, settle 0.45-0.75 s, error 1-3 µm",
        ok,
    ));
    let mut nli = vec![];
    for ki in [0.0, 500.0, 1000.0, 1500.0] {
        let k = format!("controller.ki={ki}");
        nli.push((ki, r.run("nl-i.toml", &[&k])?));
    }
    let t500 = nli[1].1 .0.settling_time_s;
    rows.push(row(
        "nonlinear integral, K_i = 500",
        "Fig. 11",
        "< 1 µm only after ≈ 3.5 s",
        format!(
            "reading on target from {}, limit cycle: {}",
            secs(t500),
            nli[1].1 .0.limit_cycle
        ),
        "on target at 2.5-4.5 s, no cycle",
        t500.is_some_and(|t| (2.5..=4.5).contains(&t)) && !nli[1].1 .0.limit_cycle,
    ));
    let cyc = |i: usize| {
        let m = &nli[i].1 .0;
        format!(
            "cycle {} ({:.1} µm p-p, period {})",
            m.limit_cycle,
            m.limit_cycle_amplitude_m * 1e6,
            secs(m.limit_cycle_period_s)
        )
    };
    rows.push(row(
        "nonlinear integral, K_i = 1000, 1500",
        "Figs. 11-12",
        "stick-slip limit cycle",
        format!("{}; {}", cyc(2), cyc(3)),
        "limit cycle at both",
        nli[2].1 .0.limit_cycle && nli[3].1 .0.limit_cycle,
    ));
    let (mn, sn) = r.run("nl-p.toml", &[])?;
    rows.push(row(
        "nonlinear proportional 585 + 3000 @ ±5 µm",
        "Fig. 14",
        "< 1 µm in ≈ 1.5 s",
        format!("reading on target from {}", secs(mn.settling_time_s)),
        "on target at 0.8-2.0 s",
        mn.settling_time_s.is_some_and(|t| (0.8..=2.0).contains(&t)),
    ));
    // eight successive 1 µm steps, 0.5 s apart
    let steps: Vec<String> = (0..8)
        .map(|k| format!("{{ time_s = {}, size = 1e-6 }}", 0.5 + 0.5 * k as f64))
        .collect();
    let seq = format!("reference.steps=[{}]", steps.join(", "));
    let (_, s15) = r.run("micro-step.toml", &[&seq, "duration_s=4.5"])?;
    let on_target = (0..8)
        .filter(|k| {
            let t_end = 0.5 + 0.5 * (*k as f64 + 1.0) - 0.001;
            s15.iter()
                .rev()
                .find(|s| s.t_s <= t_end + 1e-9)
                .is_some_and(|s| s.error_counts == 0)
        })
        .count();
    rows.push(row(
        "1 µm steps",
        "Fig. 15",
        "repeatable, within ±0.5 µm",
        format!("{on_target} of 8 steps end on target"),
        "8 of 8",
        on_target == 8,
    ));
    let (mh, sh) = r.run("hammer.toml", &[])?;
    let rec: Vec<String> = mh.recovery_times_s.iter().map(|t| secs(*t)).collect();
    let all_back = mh.recovery_times_s.iter().all(|t| t.is_some());
    rows.push(row(
        "three ≈ 40 N hammer impulses at x_d = 0",
        "Fig. 16",
        "back within 1 µm in ≈ 1 s",
        format!("back within 1 µm after {}", rec.join(", ")),
        "each 0.5-1.5 s",
        all_back
            && mh
                .recovery_times_s
                .iter()
                .flatten()
                .all(|t| (0.5..=1.5).contains(t)),
    ));

    headline.insert(
        "p585_rise_time_s".to_owned(),
        mp.rise_time_s.unwrap_or(c.duration_s),
    );
    headline.insert("p585_tail_error_m".to_owned(), mp.max_abs_error_tail_m);
    headline.insert(
        "nl_i_500_on_target_s".to_owned(),
        t500.unwrap_or(nli[1].1 .0.settling_time_s.unwrap_or(20.0)),
    );
    headline.insert(
        "nl_p_on_target_s".to_owned(),
        mn.settling_time_s.unwrap_or(3.0),
    );
    let rec_mean = mh
        .recovery_times_s
        .iter()
        .map(|t| t.unwrap_or(2.0))
        .sum::<f64>()
        / mh.recovery_times_s.len().max(1) as f64;
    headline.insert("hammer_recovery_mean_s".to_owned(), rec_mean);
    let Some(out) = out else {
        return Ok(PaperResult {
            rows,
            robustness: vec![],
            headline,
        });
    };
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;

    // figures
    let fig7: Vec<(f64, f64)> = y
        .iter()
        .enumerate()
        .map(|(i, v)| (i as f64 * 1e-4, v * 1e3))
        .collect();
    plots::lines(
        &out.join("fig7.svg"),
        "Fig. 7: linear response to a 10 mm step (Eq. 17, K_p = 585)",
        "time (s)",
        "position (mm)",
        &[Line {
            label: "linear model".into(),
            points: fig7,
            color: 1,
            steps: false,
            dashed: false,
        }],
        None,
        &vec![(10.0, "10 mm".into())],
        false,
    )?;
    plots::lines(
        &out.join("fig9.svg"),
        "Fig. 9: P 585 near steady state (10 mm step)",
        "time (s)",
        "position − target (µm)",
        &zoom("P 585", &sp, 1, 3.0),
        Some((-10.0, 10.0)),
        &vec![(1.0, "+1 µm".into()), (-1.0, "−1 µm".into())],
        false,
    )?;
    let mut l11 = vec![];
    for (i, (ki, (_, s))) in nli.iter().enumerate() {
        let w: Vec<&Sample> = s.iter().collect();
        l11.push(Line {
            label: format!("K_i = {ki} (encoder)"),
            points: w
                .iter()
                .map(|x| (x.t_s, (x.x_meas_m - x.x_ref_m) * 1e6))
                .collect(),
            color: i,
            steps: true,
            dashed: false,
        });
    }
    plots::lines(
        &out.join("fig11.svg"),
        "Fig. 11: nonlinear integral controller, K_i = 0, 500, 1000, 1500",
        "time (s)",
        "reading − target (µm)",
        &l11,
        Some((-10.0, 10.0)),
        &vec![(0.0, String::new())],
        false,
    )?;
    plots::lines(
        &out.join("fig12.svg"),
        "Fig. 12: stick-slip limit cycle, nonlinear integral K_i = 1500",
        "time (s)",
        "position − target (µm)",
        &zoom("K_i = 1500", &nli[3].1 .1, 0, 20.0),
        Some((-5.0, 5.0)),
        &vec![],
        false,
    )?;
    plots::lines(
        &out.join("fig14.svg"),
        "Fig. 14: nonlinear proportional 585 + 3000 V/m inside ±5 µm",
        "time (s)",
        "position − target (µm)",
        &zoom("NL-P", &sn, 2, 3.0),
        Some((-10.0, 10.0)),
        &vec![(0.5, "+0.5 µm".into()), (-0.5, "−0.5 µm".into())],
        false,
    )?;
    let l15 = vec![
        Line {
            label: "target".into(),
            points: s15.iter().map(|x| (x.t_s, x.x_ref_m * 1e6)).collect(),
            color: 3,
            steps: true,
            dashed: true,
        },
        Line {
            label: "true position".into(),
            points: s15.iter().map(|x| (x.t_s, x.x_m * 1e6)).collect(),
            color: 2,
            steps: false,
            dashed: false,
        },
        Line {
            label: "encoder".into(),
            points: s15.iter().map(|x| (x.t_s, x.x_meas_m * 1e6)).collect(),
            color: 0,
            steps: true,
            dashed: false,
        },
    ];
    plots::lines(
        &out.join("fig15.svg"),
        "Fig. 15: successive 1 µm steps, nonlinear proportional",
        "time (s)",
        "position (µm)",
        &l15,
        Some((-0.5, 9.0)),
        &vec![],
        false,
    )?;
    plots::lines(
        &out.join("fig16.svg"),
        "Fig. 16: three 40 N hammer blows at x_d = 0, nonlinear proportional",
        "time (s)",
        "position (µm)",
        &zoom("NL-P", &sh, 2, 6.0),
        Some((-20.0, 20.0)),
        &vec![(1.0, "+1 µm".into()), (-1.0, "−1 µm".into())],
        false,
    )?;

    // section 6 what-ifs: P, PI, NL-P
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

    // robustness of NL-P
    let mut robustness = vec![];
    for (case, vary) in [
        (
            "friction ±20 % (Coulomb, static)",
            vec![
                r#"scenarios.vary."friction.coulomb"={ dist = "uniform", low = 9.2, high = 13.8 }"#,
                r#"scenarios.vary."friction.static"={ dist = "uniform", low = 23.2, high = 34.8 }"#,
            ],
        ),
        (
            "bulk modulus ±30 %",
            vec![
                r#"scenarios.vary."plant.bulk_modulus"={ dist = "uniform", low = 1.47e8, high = 2.73e8 }"#,
            ],
        ),
        (
            "40 kg load (friction ±20 %)",
            vec![
                "plant.mass=40",
                r#"scenarios.vary."friction.coulomb"={ dist = "uniform", low = 9.2, high = 13.8 }"#,
            ],
        ),
    ] {
        let mut sets = vec!["scenarios.count=32", "metrics.band_m=1e-6"];
        sets.extend(vary);
        let e = r.load("nl-p.toml", &sets)?;
        let sc = draw_set(&e, 1, 32)?;
        let ms = evaluate(&sc, &e.config.controller, &e.config.metrics);
        let mut t: Vec<f64> = ms.iter().filter_map(|m| m.settling_time_s).collect();
        t.sort_by(f64::total_cmp);
        let frac = t.len() as f64 / ms.len() as f64;
        robustness.push((case.to_owned(), frac, t.get(t.len() / 2).copied()));
    }

    // report
    let pass = rows.iter().filter(|r| r.pass).count();
    let mut md = String::new();
    let _ = writeln!(md, "# ehatune against the paper\n");
    let _ = writeln!(md, "Every row of design.md's table \"The paper's numbers\", from the experiment files in `{}` with the default friction (`dwell-slip`: F_c 11.5 N, F_s∞ 29 N, γ 6 ms, D_c 150 µm, capture 7.5 µm/s, B 760 N·s/m){}. **{pass} of {} rows pass.**\n", experiments.display(), if sets.is_empty() { String::new() } else { format!(" and the overrides `{}`", sets.join("`, `")) }, rows.len());
    let _ = writeln!(
        md,
        "| what | where | paper | ehatune | tolerance | |\n|---|---|---|---|---|---|"
    );
    for x in &rows {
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
            "Fig. 16: three 40 N hammer blows while holding x_d = 0.",
        ),
    ] {
        let _ = writeln!(md, "![{cap}]({f})\n\n*{cap}*\n");
    }
    let _ = writeln!(md, "## Section 6 what-ifs\n\n| experiment | P 585 | PI (K_i = 500) | NL-P |\n|---|---|---|---|");
    for (_, cells) in &whatif {
        let _ = writeln!(md, "| {} |", cells.join(" | "));
    }
    for (svg, _) in &whatif {
        let _ = writeln!(md, "\n![{svg}]({svg})\n");
    }
    let _ = writeln!(md, "## Robustness of NL-P beyond the paper\n\n32 scenarios each, 10 mm step; settled means the reading stays within ±1 µm to the end.\n\n| case | settled within ±1 µm | median settling |\n|---|---|---|");
    for (case, frac, med) in &robustness {
        let _ = writeln!(md, "| {case} | {:.0} % | {} |", frac * 100.0, secs(*med));
    }
    std::fs::write(out.join("report.md"), md)
        .with_context(|| format!("cannot write {}", out.join("report.md").display()))?;
    let res = PaperResult {
        rows,
        robustness,
        headline,
    };
    std::fs::write(
        out.join("paper.json"),
        serde_json::to_string_pretty(&res)? + "\n",
    )?;
    Ok(res)
}
