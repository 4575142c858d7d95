//! The rows of the paper table, one function per experiment, in the paper's order.

use std::collections::BTreeMap;
use std::path::Path;

use ehatune_objectives::EpisodeMetrics;
use ehatune_sim::episode::Sample;
use ehatune_sim::linear::{step_metrics, LinearModel};

use super::{row, secs, us, Blow, Row, Runner, PROBE_FILE};
use crate::analysis::analyze;

/// The traces of the table's runs, which the paper's figures draw.
#[derive(Debug, Clone)]
pub struct Traces {
    /// Linear 10 mm step (Eq. 17), m, every 0.1 ms.
    pub linear_step_m: Vec<f64>,
    /// P 585, 10 mm step.
    pub p585: Vec<Sample>,
    /// Nonlinear integral at K_i = 0, 500, 1000, 1500: (K_i, metrics, samples).
    pub nl_i: Vec<(f64, EpisodeMetrics, Vec<Sample>)>,
    /// Nonlinear proportional, 10 mm step.
    pub nl_p: Vec<Sample>,
    /// Eight successive 1 µm steps.
    pub micro_steps: Vec<Sample>,
    /// Three hammer blows.
    pub hammer: Vec<Sample>,
}

/// The table and what it was computed from.
#[derive(Debug, Clone)]
pub struct Table {
    /// The rows, in the paper's order.
    pub rows: Vec<Row>,
    /// The headline numbers as values: P 585 rise and tail error, NL-I K_i = 500 and NL-P
    /// on-target times, mean hammer recovery (unrecovered = 2 s).
    pub headline: BTreeMap<String, f64>,
    /// The blows of `hammer.toml` as measured.
    pub hammer_blows: Vec<Blow>,
    /// The runs' traces.
    pub traces: Traces,
}

/// Runs every experiment of the table with the overrides `sets` on every file.
pub fn table(experiments: &Path, sets: &[String]) -> anyhow::Result<Table> {
    let r = Runner {
        dir: experiments.to_owned(),
        global: sets.to_vec(),
    };
    // validate the overrides on one file before running anything
    r.load(PROBE_FILE, &[])?;
    let mut rows = static_errors(&r)?;
    rows.extend(margins(&r)?);
    let (linear_row, linear_step_m) = linear_step(&r)?;
    rows.push(linear_row);
    let (p585_row, mp, p585) = p585_step(&r)?;
    rows.push(p585_row);
    let (nl_i_rows, nl_i) = nonlinear_integral(&r)?;
    rows.extend(nl_i_rows);
    let (nl_p_row, mn, nl_p) = nonlinear_proportional(&r)?;
    rows.push(nl_p_row);
    let (micro_row, micro_steps) = micro_step_sequence(&r)?;
    rows.push(micro_row);
    let (hammer_row, hammer_blows, hammer) = hammer_blows_row(&r)?;
    rows.push(hammer_row);
    let duration_s = r.load(PROBE_FILE, &[])?.config.duration_s;
    let headline = headline(duration_s, &mp, &nl_i[1].1, &mn, &hammer_blows);
    Ok(Table {
        rows,
        headline,
        hammer_blows,
        traces: Traces {
            linear_step_m,
            p585,
            nl_i,
            nl_p,
            micro_steps,
            hammer,
        },
    })
}

/// Static errors under flow and force steps: analytic (Eqs. 11, 15), simulated on the linear
/// plant, and with PI (Eqs. 12, 16).
fn static_errors(r: &Runner) -> anyhow::Result<Vec<Row>> {
    let mut rows = vec![];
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
    Ok(rows)
}

/// Gain and phase margins at K_p = 585 and 3585 (§7.3).
fn margins(r: &Runner) -> anyhow::Result<Vec<Row>> {
    let mut rows = vec![];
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
    Ok(rows)
}

/// The linear loop's 10 mm step (Eq. 17, Fig. 7); returns the row and the response, m.
fn linear_step(r: &Runner) -> anyhow::Result<(Row, Vec<f64>)> {
    let p585 = r.load("p585.toml", &[])?;
    let c = &p585.config;
    let lin = LinearModel::new(&c.plant, c.friction.viscous, c.controller.sample_time, 0);
    let y = lin.step_response(585.0, 0.0, 0.01, 1.5, 1e-4);
    let ls = step_metrics(&y, 1e-4, 0.01);
    let out = row(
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
    );
    Ok((out, y))
}

/// P 585 on a 10 mm step (Figs. 8-9).
fn p585_step(r: &Runner) -> anyhow::Result<(Row, EpisodeMetrics, Vec<Sample>)> {
    let (mp, sp) = r.run("p585.toml", &[])?;
    let (m2, _) = r.run("p585.toml", &["metrics.band_m=2e-4"])?;
    let ok = mp.rise_time_s.is_some_and(|t| (0.25..=0.35).contains(&t))
        && m2
            .settling_time_s
            .is_some_and(|t| (0.45..=0.75).contains(&t))
        && (1e-6..=3e-6).contains(&mp.max_abs_error_tail_m);
    let out = row(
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
    );
    Ok((out, mp, sp))
}

/// The nonlinear integral controller at K_i = 0, 500, 1000, 1500 (Figs. 10-12).
#[allow(clippy::type_complexity)]
fn nonlinear_integral(
    r: &Runner,
) -> anyhow::Result<(Vec<Row>, Vec<(f64, EpisodeMetrics, Vec<Sample>)>)> {
    let mut rows = vec![];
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
    let nli = nli.into_iter().map(|(ki, (m, s))| (ki, m, s)).collect();
    Ok((rows, nli))
}

/// The nonlinear proportional controller (Figs. 13-14).
fn nonlinear_proportional(r: &Runner) -> anyhow::Result<(Row, EpisodeMetrics, Vec<Sample>)> {
    let (mn, sn) = r.run("nl-p.toml", &[])?;
    let out = row(
        "nonlinear proportional 585 + 3000 @ ±5 µm",
        "Fig. 14",
        "< 1 µm in ≈ 1.5 s",
        format!("reading on target from {}", secs(mn.settling_time_s)),
        "on target at 0.8-2.0 s",
        mn.settling_time_s.is_some_and(|t| (0.8..=2.0).contains(&t)),
    );
    Ok((out, mn, sn))
}

/// Eight successive 1 µm steps, 0.5 s apart (Fig. 15).
fn micro_step_sequence(r: &Runner) -> anyhow::Result<(Row, Vec<Sample>)> {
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
    let out = row(
        "1 µm steps",
        "Fig. 15",
        "repeatable, within ±0.5 µm",
        format!("{on_target} of 8 steps end on target"),
        "8 of 8",
        on_target == 8,
    );
    Ok((out, s15))
}

/// Three hammer blows while holding x_d = 0 (Fig. 16).
fn hammer_blows_row(r: &Runner) -> anyhow::Result<(Row, Vec<Blow>, Vec<Sample>)> {
    let (hammer_blows, sh) = r.hammer(&[])?;
    let list =
        |f: &dyn Fn(&Blow) -> String| hammer_blows.iter().map(f).collect::<Vec<_>>().join(", ");
    let out = row(
        "three ≈ 40 N hammer impulses at x_d = 0",
        "Fig. 16",
        "back within 1 µm in ≈ 1 s",
        format!(
            "A·ΔP peaks {} N, load moved {} µm; back within 1 µm after {}",
            list(&|b| format!("{:.0}", b.peak_hydraulic_force_n)),
            list(&|b| format!("{:.0}", b.peak_displacement_m * 1e6)),
            list(&|b| secs(b.recovery_s))
        ),
        "A·ΔP 30-50 N; each back in 0.5-1.5 s",
        !hammer_blows.is_empty()
            && hammer_blows.iter().all(|b| {
                (30.0..=50.0).contains(&b.peak_hydraulic_force_n)
                    && b.recovery_s.is_some_and(|t| (0.5..=1.5).contains(&t))
            }),
    );
    Ok((out, hammer_blows, sh))
}

/// The headline numbers the calibration objective measures distances on.
fn headline(
    duration_s: f64,
    mp: &EpisodeMetrics,
    nl_i_500: &EpisodeMetrics,
    mn: &EpisodeMetrics,
    hammer_blows: &[Blow],
) -> BTreeMap<String, f64> {
    let mut headline = BTreeMap::new();
    headline.insert(
        "p585_rise_time_s".to_owned(),
        mp.rise_time_s.unwrap_or(duration_s),
    );
    headline.insert("p585_tail_error_m".to_owned(), mp.max_abs_error_tail_m);
    headline.insert(
        "nl_i_500_on_target_s".to_owned(),
        nl_i_500.settling_time_s.unwrap_or(20.0),
    );
    headline.insert(
        "nl_p_on_target_s".to_owned(),
        mn.settling_time_s.unwrap_or(3.0),
    );
    let rec_mean = hammer_blows
        .iter()
        .map(|b| b.recovery_s.unwrap_or(2.0))
        .sum::<f64>()
        / hammer_blows.len().max(1) as f64;
    headline.insert("hammer_recovery_mean_s".to_owned(), rec_mean);
    headline
}
