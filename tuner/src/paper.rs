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
    /// The blows of `hammer.toml` as measured.
    pub hammer_blows: Vec<Blow>,
    /// The hammer row over blow shapes and friction (report runs only; empty otherwise).
    pub hammer_study: Vec<HammerCase>,
}

/// One hammer blow, measured as the paper measured it: the peak change of the hydraulic force
/// A·ΔP from its value just before the blow, and the largest |position − target|, both within
/// 100 ms of the blow (or up to the next one); and the time back within the band.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Blow {
    /// When the blow starts, s.
    pub time_s: f64,
    /// Peak |A·ΔP − A·ΔP before the blow|, N.
    pub peak_hydraulic_force_n: f64,
    /// Peak |x − x_d| (true position), m.
    pub peak_displacement_m: f64,
    /// Time from the blow until the reading is back within the band for good (to the next
    /// blow or the end), s; `None` if it is not.
    pub recovery_s: Option<f64>,
}

/// Measures each disturbance event of an episode as a hammer blow (see [`Blow`]).
/// `recovery` is the metrics' per-event recovery time, in the same order as `events`.
pub fn measure_blows(
    samples: &[Sample],
    events: &[f64],
    recovery: &[Option<f64>],
    area_m2: f64,
) -> Vec<Blow> {
    events
        .iter()
        .enumerate()
        .map(|(j, &t0)| {
            let t1 = events
                .get(j + 1)
                .copied()
                .unwrap_or(f64::INFINITY)
                .min(t0 + 0.1);
            let base = samples
                .iter()
                .take_while(|x| x.t_s <= t0 + 1e-12)
                .last()
                .map_or(0.0, |x| x.dp_pa);
            let window = samples.iter().filter(|x| x.t_s > t0 && x.t_s <= t1);
            let (mut f, mut d) = (0.0_f64, 0.0_f64);
            for x in window {
                f = f.max(((x.dp_pa - base) * area_m2).abs());
                d = d.max((x.x_m - x.x_ref_m).abs());
            }
            Blow {
                time_s: t0,
                peak_hydraulic_force_n: f,
                peak_displacement_m: d,
                recovery_s: recovery.get(j).copied().flatten(),
            }
        })
        .collect()
}

/// One blow shape and friction level of the hammer study.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HammerCase {
    /// Half-sine input force peak, N.
    pub input_peak_n: f64,
    /// Half-sine duration, s.
    pub input_duration_s: f64,
    /// Factor on the static and Coulomb friction levels.
    pub friction_scale: f64,
    /// The three blows.
    pub blows: Vec<Blow>,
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
    /// Loads a paper experiment with the global overrides, then `sets`. The two linear-plant
    /// experiments (their file says `friction.model = "none"`: the paper's Eqs. 11 and 15) do
    /// not take `friction.*` overrides, so a friction calibration leaves them frictionless.
    fn load(&self, file: &str, sets: &[&str]) -> anyhow::Result<Experiment> {
        let path = self.dir.join(file);
        let frictionless = std::fs::read_to_string(&path)
            .ok()
            .and_then(|t| t.parse::<toml::Table>().ok())
            .and_then(|t| {
                t.get("friction")?
                    .get("model")?
                    .as_str()
                    .map(|m| m == "none")
            })
            .unwrap_or(false);
        let mut all: Vec<String> = self
            .global
            .iter()
            .filter(|s| !(frictionless && s.trim_start().starts_with("friction.")))
            .cloned()
            .collect();
        all.extend(sets.iter().map(|s| s.to_string()));
        Ok(Experiment::load(&path, &all)?)
    }

    fn run(&self, file: &str, sets: &[&str]) -> anyhow::Result<(EpisodeMetrics, Vec<Sample>)> {
        let (r, s) = simulate(&self.load(file, sets)?, true);
        Ok((r.metrics, s))
    }

    /// `hammer.toml` with `sets`, its blows measured.
    fn hammer(&self, sets: &[&str]) -> anyhow::Result<(Vec<Blow>, Vec<Sample>)> {
        let e = self.load("hammer.toml", sets)?;
        let (r, s) = simulate(&e, true);
        let blows = measure_blows(
            &s,
            &e.event_times(),
            &r.metrics.recovery_times_s,
            e.config.plant.area,
        );
        Ok((blows, s))
    }
}

/// One value per blow, joined with "/".
fn joined(blows: &[Blow], f: impl Fn(&Blow) -> String) -> String {
    blows.iter().map(f).collect::<Vec<_>>().join("/")
}

/// Blow input shapes of the hammer study: (peak N, duration s).
const HAMMER_SHAPES: [(f64, f64); 9] = [
    (40.0, 0.010),
    (100.0, 0.003),
    (150.0, 0.003),
    (150.0, 0.002),
    (200.0, 0.002),
    (300.0, 0.002),
    (300.0, 0.001),
    (400.0, 0.001),
    (600.0, 0.001),
];

/// Runs the hammer experiment for every blow shape of [`HAMMER_SHAPES`] at 0.8, 1 and 1.2
/// times the static and Coulomb friction levels (blow times as in the file).
fn hammer_study(r: &Runner) -> anyhow::Result<Vec<HammerCase>> {
    let e = r.load("hammer.toml", &[])?;
    let times = e.event_times();
    let (fs, fc) = (e.config.friction.static_level, e.config.friction.coulomb);
    let mut out = vec![];
    for scale in [0.8, 1.0, 1.2] {
        for (peak, dur) in HAMMER_SHAPES {
            let imp: Vec<String> = times
                .iter()
                .map(|t| format!("{{ time_s = {t}, peak = {peak}, duration_s = {dur} }}"))
                .collect();
            let sets = [
                format!("disturbance.force.impulses=[{}]", imp.join(", ")),
                format!("friction.static={}", fs * scale),
                format!("friction.coulomb={}", fc * scale),
            ];
            let sets: Vec<&str> = sets.iter().map(String::as_str).collect();
            let (blows, _) = r.hammer(&sets)?;
            out.push(HammerCase {
                input_peak_n: peak,
                input_duration_s: dur,
                friction_scale: scale,
                blows,
            });
        }
    }
    Ok(out)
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
    let (hammer_blows, sh) = r.hammer(&[])?;
    let list =
        |f: &dyn Fn(&Blow) -> String| hammer_blows.iter().map(f).collect::<Vec<_>>().join(", ");
    rows.push(row(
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
    let rec_mean = hammer_blows
        .iter()
        .map(|b| b.recovery_s.unwrap_or(2.0))
        .sum::<f64>()
        / hammer_blows.len().max(1) as f64;
    headline.insert("hammer_recovery_mean_s".to_owned(), rec_mean);
    let Some(out) = out else {
        return Ok(PaperResult {
            rows,
            robustness: vec![],
            headline,
            hammer_blows,
            hammer_study: vec![],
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
        "Fig. 16: three hammer blows (A·ΔP ≈ 40 N) at x_d = 0, nonlinear proportional",
        "time (s)",
        "position (µm)",
        &zoom("NL-P", &sh, 2, 6.0),
        Some((-10.0, 30.0)),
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

    // robustness of NL-P: ±20 % around the friction and bulk modulus in use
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
        let ms = evaluate(&sc, &e.config.controller, &e.config.metrics);
        let mut t: Vec<f64> = ms.iter().filter_map(|m| m.settling_time_s).collect();
        t.sort_by(f64::total_cmp);
        let frac = t.len() as f64 / ms.len() as f64;
        robustness.push((case.to_owned(), frac, t.get(t.len() / 2).copied()));
    }

    // the hammer row over blow shapes and friction
    let hammer_study = hammer_study(&r)?;
    let series: Vec<plots::PointSeries> = [0.8, 1.0, 1.2]
        .iter()
        .enumerate()
        .map(|(i, scale)| {
            let pts = hammer_study
                .iter()
                .filter(|c| c.friction_scale == *scale)
                .flat_map(|c| c.blows.iter())
                .map(|b| (b.peak_hydraulic_force_n, b.recovery_s.unwrap_or(2.0)))
                .collect();
            (format!("friction × {scale}"), pts, i + 1)
        })
        .collect();
    plots::points(
        &out.join("hammer-study.svg"),
        "Hammer blows: recovery against the measured hydraulic force",
        "peak A·ΔP during the blow (N)",
        "back within 1 µm after (s)",
        &series,
        &[("paper, Fig. 16 (≈ 40 N, ≈ 1 s)".into(), (40.0, 1.0), 0)],
        Some((0.5, 1.5, "tolerance 0.5-1.5 s".into())),
        true,
    )?;
    let near: Vec<&Blow> = hammer_study
        .iter()
        .flat_map(|c| c.blows.iter())
        .filter(|b| (30.0..=50.0).contains(&b.peak_hydraulic_force_n))
        .collect();
    let all_blows: Vec<&Blow> = hammer_study.iter().flat_map(|c| c.blows.iter()).collect();
    let longest = |v: &[&Blow]| {
        let never = v.iter().filter(|b| b.recovery_s.is_none()).count();
        let t = v.iter().filter_map(|b| b.recovery_s).fold(0.0, f64::max);
        if never == 0 {
            format!("{t:.3} s")
        } else {
            format!("{t:.3} s among the recovered, {never} never back")
        }
    };

    // report
    let pass = rows.iter().filter(|r| r.pass).count();
    let mut md = String::new();
    let _ = writeln!(md, "# ehatune against the paper\n");
    let fr = &nominal.friction;
    let _ = writeln!(md, "Every row of design.md's table \"The paper's numbers\", from the experiment files in `{}` with the friction `{}`: F_c {} N, F_s∞ {} N, γ {} ms, D_c {} µm, capture {} µm/s, B {} N·s/m ({}). **{pass} of {} rows pass.**\n", experiments.display(), serde_json::to_value(fr.model).ok().and_then(|v| v.as_str().map(str::to_owned)).unwrap_or_default(), fr.coulomb, fr.static_level, fr.dwell_time * 1e3, fr.slip_distance * 1e6, fr.capture_velocity * 1e6, fr.viscous, if sets.is_empty() { "the defaults".to_owned() } else { format!("the defaults with `{}`", sets.join("`, `")) }, rows.len());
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
            "Fig. 16: three hammer blows (A·ΔP peaks ≈ 40 N) while holding x_d = 0.",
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
    let _ = writeln!(md, "\n## The hammer row (Fig. 16)\n");
    let literal = hammer_study
        .iter()
        .find(|c| c.input_peak_n == 40.0 && c.friction_scale == 1.0)
        .map_or_else(String::new, |c| {
            format!(
                "A·ΔP peaks of {} N and moves the load {} µm",
                joined(&c.blows, |b| format!("{:.0}", b.peak_hydraulic_force_n)),
                joined(&c.blows, |b| format!("{:.0}", b.peak_displacement_m * 1e6))
            )
        });
    let in_band = all_blows
        .iter()
        .filter(|b| b.recovery_s.is_some_and(|t| (0.5..=1.5).contains(&t)))
        .count();
    let _ = writeln!(md, "The paper calculated its \"≈ 40 N\" from the actuator area and the differential pressure during the impulse, i.e. the peak of A·ΔP; `hammer.toml` sizes its blows (200 N half-sines over 2 ms) so that A·ΔP peaks near 40 N (a 40 N, 10 ms input pulse gives {literal}). To show that the miss does not hang on that choice, the same experiment ran with {} blow shapes (input peak 40-600 N, 1-10 ms) at 0.8, 1 and 1.2 × the static and Coulomb friction: {} blows, of which {} had A·ΔP peaks of 30-50 N. Longest recovery within 1 µm: {} over those, {} over all; {} of {} blows took 0.5-1.5 s (paper ≈ 1 s).\n\nWhy: recovery depends on where the rebound leaves the load. The oil column (2βA²/V0 ≈ 1.76 N/µm) throws the load back within ≈ 10 ms and friction stops it within roughly ± (sliding friction)/1.76 N/µm ≈ ± 6-13 µm of the target. Inside ±5 µm the 3585 V/m gain breaks it free in well under 0.1 s; at 5 µm or more the 585 V/m gain builds force slowly (≈ 50 N/s at 5 µm), so the few slow recoveries are blows that leave the load stuck just outside the switched zone. The paper's ≈ 1 s after each of three blows would need that every time.\n", HAMMER_SHAPES.len(), all_blows.len(), near.len(), longest(&near), longest(&all_blows), in_band, all_blows.len());
    let _ = writeln!(md, "![hammer-study.svg](hammer-study.svg)\n\n*Every blow of the study: recovery against the measured A·ΔP peak (unrecovered drawn at 2 s).*\n");
    let _ = writeln!(
        md,
        "| input blow | friction × 0.8 | friction × 1 | friction × 1.2 |\n|---|---|---|---|"
    );
    for (peak, dur) in HAMMER_SHAPES {
        let mut cells = vec![format!("{peak:.0} N, {:.0} ms", dur * 1e3)];
        for scale in [0.8, 1.0, 1.2] {
            let case = hammer_study.iter().find(|c| {
                c.input_peak_n == peak && c.input_duration_s == dur && c.friction_scale == scale
            });
            cells.push(case.map_or_else(String::new, |c| {
                format!(
                    "A·ΔP {} N; back after {} s",
                    joined(&c.blows, |b| format!("{:.0}", b.peak_hydraulic_force_n)),
                    joined(&c.blows, |b| b
                        .recovery_s
                        .map_or("never".into(), |t| format!("{t:.2}")))
                )
            }));
        }
        let _ = writeln!(md, "| {} |", cells.join(" | "));
    }
    std::fs::write(out.join("report.md"), md)
        .with_context(|| format!("cannot write {}", out.join("report.md").display()))?;
    let res = PaperResult {
        rows,
        robustness,
        headline,
        hammer_blows,
        hammer_study,
    };
    std::fs::write(
        out.join("paper.json"),
        serde_json::to_string_pretty(&res)? + "\n",
    )?;
    Ok(res)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(t_s: f64, x_m: f64, dp_pa: f64) -> Sample {
        Sample {
            k: (t_s * 1e3).round() as usize,
            t_s,
            x_m,
            x_meas_m: x_m,
            error_m: -x_m,
            dp_pa,
            ..Sample::default()
        }
    }

    #[test]
    fn blows_are_measured_from_the_pressure_before_each_and_within_its_window() {
        // 1 ms samples, ΔP 1e4 Pa at rest; blow 1 at 0.1 s adds a 6e4 Pa spike and moves the
        // load 20 µm; blow 2 at 0.15 s takes ΔP 2e4 Pa down and the load 3 µm back
        let area = 5e-4;
        let mut s = vec![];
        for k in 0..400 {
            let t = k as f64 * 1e-3;
            let (x, dp) = match k {
                101..=104 => (20e-6, 7e4),
                151..=152 => (-3e-6, -1e4),
                300 => (50e-6, 9e5), // after blow 2's 100 ms window: not counted
                _ => (0.0, 1e4),
            };
            s.push(sample(t, x, dp));
        }
        let b = measure_blows(&s, &[0.1, 0.15], &[Some(0.2), None], area);
        assert_eq!(b.len(), 2);
        // window of blow 1 ends at blow 2
        assert!(
            (b[0].peak_hydraulic_force_n - 6e4 * area).abs() < 1e-9,
            "{b:?}"
        );
        assert!((b[0].peak_displacement_m - 20e-6).abs() < 1e-15);
        assert_eq!(b[0].recovery_s, Some(0.2));
        assert!(
            (b[1].peak_hydraulic_force_n - 2e4 * area).abs() < 1e-9,
            "{b:?}"
        );
        assert!((b[1].peak_displacement_m - 3e-6).abs() < 1e-15);
        assert_eq!(b[1].recovery_s, None);
    }
}
