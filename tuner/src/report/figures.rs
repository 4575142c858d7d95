//! The report's plots: step response and its zoom, settling distribution, convergence, the
//! landscape of every candidate, and the Bode plots of the tuned schedule.

use ehatune_objectives::{Metric, Stat};
use ehatune_sim::episode::{run as simulate_episode, Recorder, Sample};
use nalgebra::Complex;

use super::render::Block;
use super::Run;
use crate::distribute::Dist;
use crate::words::length;
use std::collections::BTreeMap;

use crate::analysis::robust::{linear_model_at, robust_margins};
use crate::analysis::MarginModel;
use crate::experiment::Experiment;
use crate::plots::{self, Line};
use crate::runfolder::{self, evaluations, history};

fn opt(v: Option<f64>, d: usize, unit: &str) -> String {
    v.map(|x| format!("{x:.d$}{unit}"))
        .unwrap_or_else(|| "∞".into())
}

/// The largest step the experiment makes: of its nominal reference, else of the step sets its
/// scenarios draw (`reference.steps` as a choice), else 10 mm.
pub fn representative_step_m(exp: &Experiment) -> Option<f64> {
    let biggest = |sizes: &mut dyn Iterator<Item = f64>| {
        sizes.filter(|s| *s != 0.0).max_by(|a, b| {
            (a.abs(), *a)
                .partial_cmp(&(b.abs(), *b))
                .unwrap_or(std::cmp::Ordering::Equal)
        })
    };
    if let Some(s) = biggest(&mut exp.config.reference.steps.iter().map(|s| s.size)) {
        return Some(s);
    }
    let choice = exp.config.scenarios.vary.get("reference.steps")?;
    let crate::experiment::scenarios::Distribution::Choice { values } = choice else {
        return None;
    };
    let mut sizes = values
        .iter()
        .filter_map(toml::Value::as_array)
        .flatten()
        .filter_map(|step| step.get("size").and_then(toml::Value::as_float));
    biggest(&mut sizes)
}

/// The step response of every controller on the nominal plant, and a zoom of ±10 encoder
/// counts (at least ±3 bands) around the target.
pub fn step_response(run: &Run<'_>, doc: &mut Vec<Block>) -> anyhow::Result<()> {
    let nominal_step = run.exp.config.reference.steps.iter().any(|s| s.size != 0.0);
    let step_m = representative_step_m(run.exp).unwrap_or(0.01);
    let step_exp = if nominal_step {
        run.exp.clone()
    } else {
        let mut cfg = run.exp.config.clone();
        cfg.reference.steps = vec![ehatune_sim::prelude::Step {
            time_s: 0.0,
            size: step_m,
        }];
        cfg.disturbance = Default::default();
        cfg.duration_s = cfg.duration_s.max(2.0);
        Experiment::from_config(cfg, &run.exp.path)?
    };
    let setup = step_exp.nominal_setup();
    let traces: Vec<Vec<Sample>> = run
        .ctrls
        .iter()
        .map(|(_, k)| {
            let mut r = Recorder::default();
            simulate_episode(&setup, k, &mut r);
            r.samples
        })
        .collect();
    let target = traces[0].last().map(|s| s.x_ref_m).unwrap_or(0.0);
    let mut full = vec![];
    let mut zoom = vec![];
    for (i, (name, _)) in run.ctrls.iter().enumerate() {
        let window = traces[i].iter().filter(|s| s.t_s <= 2.0);
        full.push(Line {
            label: name.clone(),
            points: window.map(|s| (s.t_s, s.x_m * 1e3)).collect(),
            color: i,
            steps: false,
            dashed: false,
        });
        zoom.push(Line {
            label: format!("{name} (true)"),
            points: traces[i]
                .iter()
                .map(|s| (s.t_s, (s.x_m - target) * 1e6))
                .collect(),
            color: i,
            steps: false,
            dashed: false,
        });
        zoom.push(Line {
            label: format!("{name} (encoder)"),
            points: traces[i]
                .iter()
                .map(|s| (s.t_s, (s.x_meas_m - target) * 1e6))
                .collect(),
            color: i,
            steps: true,
            dashed: true,
        });
    }
    full.insert(
        0,
        Line {
            label: "reference".into(),
            points: traces[0]
                .iter()
                .filter(|s| s.t_s <= 2.0)
                .map(|s| (s.t_s, s.x_ref_m * 1e3))
                .collect(),
            color: 3,
            steps: true,
            dashed: true,
        },
    );
    draw_step(run, doc, &full, &zoom, target, nominal_step)
}

/// The step plot, its zoom and their captions.
fn draw_step(
    run: &Run<'_>,
    doc: &mut Vec<Block>,
    full: &[Line],
    zoom: &[Line],
    target: f64,
    nominal_step: bool,
) -> anyhow::Result<()> {
    let c = &run.exp.config;
    let names: Vec<&str> = run.ctrls.iter().map(|(n, _)| n.as_str()).collect();
    let coincide = names.contains(&"p585") && names.contains(&"nl_p");
    let res = c.encoder.resolution;
    let band_m = c.metrics.band_m;
    let half_m = if res > 0.0 { 10.0 * res } else { 10e-6 }.max(3.0 * band_m);
    let half = half_m * 1e6;
    plots::lines(
        &run.dir.join("step.svg"),
        &format!(
            "{} step, nominal plant (first 2 s{})",
            length(target),
            if coincide {
                "; p585 and nl_p coincide until ±5 µm".to_owned()
            } else {
                String::new()
            }
        ),
        "time (s)",
        "position (mm)",
        full,
        None,
        &vec![],
        false,
    )?;
    let band = band_m * 1e6;
    plots::lines(
        &run.dir.join("step_zoom.svg"),
        &format!(
            "the same, ±{} around the target (band ±{})",
            length(half_m),
            length(band_m)
        ),
        "time (s)",
        "position − target (µm)",
        zoom,
        Some((-half, half)),
        &vec![
            (band, format!("+{}", length(band_m))),
            (-band, format!("−{}", length(band_m))),
        ],
        false,
    )?;
    let others: Vec<String> = names.iter().skip(1).map(|n| format!("`{n}`")).collect();
    doc.push(Block::Img(
        "step.svg".into(),
        format!(
            "The {} step of the tuned controller{} on the nominal plant{}.",
            length(target),
            if others.is_empty() {
                String::new()
            } else {
                format!(" and of {}", others.join(", "))
            },
            if nominal_step {
                ""
            } else {
                " (the largest step the scenarios draw)"
            }
        ),
    ));
    let reading = if res > 0.0 {
        format!("the {} encoder reading (dashed staircase)", length(res))
    } else {
        "the reading of the ideal encoder (dashed)".into()
    };
    doc.push(Block::Img(
        "step_zoom.svg".into(),
        format!(
            "Zoom to ±{} of the target: true position (solid) and {reading}.",
            length(half_m)
        ),
    ));

    Ok(())
}

/// The distribution of the settling time over the tuning scenarios.
pub fn settling(run: &Run<'_>, doc: &mut Vec<Block>) -> anyhow::Result<()> {
    let c = &run.exp.config;
    let band = c.metrics.band_m * 1e6;
    let settle: Vec<(String, Vec<f64>)> = run
        .ctrls
        .iter()
        .enumerate()
        .map(|(i, (n, _))| {
            (
                n.clone(),
                run.per[i]
                    .iter()
                    .map(|m| m.settling_time_s.unwrap_or(c.duration_s))
                    .collect(),
            )
        })
        .collect();
    plots::histograms(
        &run.dir.join("settling.svg"),
        &format!(
            "settling time into ±{band} µm over {} scenarios (unsettled = {} s)",
            c.scenarios.count, c.duration_s
        ),
        "settling time (s)",
        &settle,
        20,
    )?;
    doc.push(Block::Img(
        "settling.svg".into(),
        "Distribution of the settling time over the tuning scenarios.".into(),
    ));

    Ok(())
}

/// The best objective after each batch.
pub fn convergence(run: &Run<'_>, doc: &mut Vec<Block>) -> anyhow::Result<()> {
    let conv: Vec<(f64, f64)> = history::read(&run.dir.join(runfolder::HISTORY))?
        .into_iter()
        .filter(|p| p.1 < 1e5)
        .collect();
    if !conv.is_empty() {
        plots::lines(
            &run.dir.join("convergence.svg"),
            "best objective so far",
            "candidates evaluated",
            "objective",
            &[Line {
                label: "best feasible objective".into(),
                points: conv,
                color: 0,
                steps: true,
                dashed: false,
            }],
            None,
            &vec![],
            false,
        )?;
        doc.push(Block::Img("convergence.svg".into(), "Convergence: the best objective after each evaluation batch (design, then the optimizer).".into()));
    }

    Ok(())
}

/// Every candidate: median settling against the worst limit-cycle amplitude, with the Pareto front.
pub fn pareto(run: &Run<'_>, doc: &mut Vec<Block>) -> anyhow::Result<()> {
    let c = &run.exp.config;
    let (mut fe, mut inf) = (vec![], vec![]);
    let columns = [
        "settling_time_s_median",
        "limit_cycle_amplitude_m_worst",
        "feasible",
    ];
    let n_rows = evaluations::for_each_row(&run.dir.join(runfolder::EVALUATIONS), &columns, |f| {
        let num = |x: Option<&str>| x.and_then(|v| v.parse::<f64>().ok());
        if let (Some(x), Some(y)) = (num(f[0]), num(f[1])) {
            if f[2] == Some("true") {
                fe.push((x, y * 1e6));
            } else {
                inf.push((x, y * 1e6));
            }
        }
    })?;
    let mut sorted = fe.clone();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut front: Vec<(f64, f64)> = vec![];
    for p in sorted {
        if front.last().is_none_or(|q| p.1 < q.1) {
            front.push(p);
        }
    }
    let marks: Vec<(String, (f64, f64), usize)> = run
        .ctrls
        .iter()
        .enumerate()
        .map(|(i, (n, _))| {
            let st = ehatune_objectives::Aggregate::new(
                &run.per[i],
                c.duration_s,
                c.numerics.travel_limit,
                c.objective.percentile,
                c.objective.cvar_alpha,
            );
            let x = st.stat(Metric::SettlingTime, Stat::Median);
            let y = st.stat(Metric::LimitCycleAmplitude, Stat::Worst) * 1e6;
            (n.clone(), (x, y), i)
        })
        .collect();
    // the y axis follows the feasible candidates and the baselines; infeasible ones far above
    // (large cycles of unstable gains) are drawn at the top edge instead of flattening the rest
    let y_cap = fe
        .iter()
        .chain(marks.iter().map(|m| &m.1))
        .map(|p| p.1)
        .fold(0.0_f64, f64::max)
        .max(10.0 / 3.0)
        * 1.5;
    let clipped = inf.iter().filter(|p| p.1 > y_cap).count();
    let inf: Vec<(f64, f64)> = inf.iter().map(|p| (p.0, p.1.min(y_cap))).collect();
    plots::scatter(
        &run.dir.join("pareto.svg"),
        &format!("{n_rows} candidates: settling vs limit cycles"),
        "median settling time (s)",
        "worst limit-cycle amplitude (µm peak-to-peak)",
        &fe,
        &inf,
        &[("Pareto front (feasible)".to_owned(), front)],
        &marks,
    )?;
    let clip_note = if clipped > 0 {
        format!(" {clipped} infeasible candidates with cycles above {y_cap:.1} µm are drawn on the top edge.")
    } else {
        String::new()
    };
    doc.push(Block::Img("pareto.svg".into(), format!("Every evaluated candidate: median settling time against the worst limit-cycle amplitude over the scenarios; the line is the Pareto front of the feasible ones.{clip_note}")));

    Ok(())
}

/// Bode magnitude and phase of the loop in each region of the tuned schedule, under the margin
/// model in use, at the nominal plant (solid) and at the plant of its worst gain margin
/// (dashed).
pub fn bode(run: &Run<'_>, doc: &mut Vec<Block>) -> anyhow::Result<()> {
    let c = &run.exp.config;
    let model = c.analysis.margin_model;
    let controller = &run.best.controller;
    let robust = robust_margins(Dist::LOCAL, run.exp, controller, model);
    let w_max = match model {
        MarginModel::Continuous => 2e4,
        MarginModel::Sampled => std::f64::consts::PI / controller.sample_time * (1.0 - 1e-9),
    };
    let ws: Vec<f64> = (0..400)
        .map(|i| 0.5 * (w_max / 0.5).powf(i as f64 / 399.0))
        .collect();
    let (mut mag, mut ph) = (vec![], vec![]);
    for (i, r) in robust.regions.iter().enumerate() {
        let (kp, ki) = (r.gain_v_per_m, r.integral_gain_v_per_m_s);
        let plants = [
            (BTreeMap::new(), false),
            (r.worst_gain_margin.at.clone(), true),
        ];
        for (at, dashed) in plants {
            if dashed && !run.exp.plant_box().is_uncertain() {
                continue;
            }
            let Some(lin) = linear_model_at(run.exp, controller, &at) else {
                continue;
            };
            let m = model.margins(&lin, kp, ki);
            let label = format!(
                "K_p {kp:.0}, K_i {ki:.0}{}: GM {} PM {}",
                if dashed { ", worst plant" } else { "" },
                opt(m.gain_margin_db, 1, " dB"),
                opt(m.phase_margin_deg, 1, "°")
            );
            let l: Vec<Complex<f64>> = ws
                .iter()
                .map(|&w| match model {
                    MarginModel::Continuous => lin.loop_continuous(Complex::new(0.0, w), kp, ki),
                    MarginModel::Sampled => lin.loop_sampled(w, kp, ki),
                })
                .collect();
            mag.push(Line {
                label: label.clone(),
                points: ws
                    .iter()
                    .zip(&l)
                    .map(|(w, v)| (*w, 20.0 * v.norm().log10()))
                    .collect(),
                color: i,
                steps: false,
                dashed,
            });
            let mut prev = 0.0;
            let phase: Vec<(f64, f64)> = ws
                .iter()
                .zip(&l)
                .map(|(w, v)| {
                    let mut a = v.arg().to_degrees();
                    while a - prev > 180.0 {
                        a -= 360.0;
                    }
                    while prev - a > 180.0 {
                        a += 360.0;
                    }
                    prev = a;
                    (*w, a)
                })
                .collect();
            ph.push(Line {
                label,
                points: phase,
                color: i,
                steps: false,
                dashed,
            });
        }
    }
    plots::lines(
        &run.dir.join("bode_mag.svg"),
        "open loop L(jω) at each gain of the schedule: magnitude",
        "ω (rad/s)",
        "|L| (dB)",
        &mag,
        None,
        &vec![
            (0.0, "0 dB".into()),
            (
                -c.analysis.min_gain_margin_db,
                format!("−{} dB", c.analysis.min_gain_margin_db),
            ),
        ],
        true,
    )?;
    plots::lines(
        &run.dir.join("bode_phase.svg"),
        "open loop L(jω) at each gain of the schedule: phase",
        "ω (rad/s)",
        "phase (°)",
        &ph,
        None,
        &vec![
            (-180.0, "−180°".into()),
            (
                -180.0 + c.analysis.min_phase_margin_deg,
                format!("−180° + {}°", c.analysis.min_phase_margin_deg),
            ),
        ],
        true,
    )?;
    let worst = if run.exp.plant_box().is_uncertain() {
        " Solid: the nominal plant; dashed: the plant of the uncertain-plant box where that region's gain margin is smallest."
    } else {
        ""
    };
    doc.push(Block::Img("bode_mag.svg".into(), format!("Bode magnitude of the linearised {} loop in each region of the tuned schedule; the gain margin is the distance below 0 dB at the −180° crossing.{worst}", model.label())));
    doc.push(Block::Img(
        "bode_phase.svg".into(),
        "Bode phase; the phase margin is the distance above −180° at the 0 dB crossing.".into(),
    ));
    Ok(())
}
