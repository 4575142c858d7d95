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
use crate::experiment::search::FrontQuantity;
use crate::experiment::Experiment;
use crate::plots::{self, Line};
use crate::runfolder::{self, evaluations, history};
use crate::search::front::Relaxed;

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

/// The front of the objective against a margin (`[search] pareto`, from pareto.json): the
/// sweep's rows, the front on the search's episodes and on soaked ones, its knee, the run's
/// result and the baselines, and what the constraint costs.
pub fn margin_front(run: &Run<'_>, doc: &mut Vec<Block>) -> anyhow::Result<()> {
    let Some(front) = runfolder::read_front(run.dir)? else {
        return Ok(());
    };
    let q = front.quantities[1];
    let unit = q.unit();
    let axis = q.axis();
    let cloud: Vec<(f64, f64)> = front.cloud.iter().map(|c| (c.2, c.1)).collect();
    let xy =
        |c: &[(usize, f64, f64)]| -> Vec<(f64, f64)> { c.iter().map(|c| (c.2, c.1)).collect() };
    let mut fronts = vec![(
        "front on the search's episodes".to_owned(),
        xy(&front.curve),
    )];
    let soaked = front.soaked.as_ref();
    if let Some(s) = soaked {
        fronts.push((
            format!("front on {} soaked scenarios", s.scenarios),
            xy(&s.curve),
        ));
    }
    // the baselines, the knee and the run's result where the honest front puts them
    let (baselines, curve, knee) = match soaked {
        Some(s) => (&s.baselines, &s.curve, s.knee),
        None => (&front.baselines, &front.curve, front.knee),
    };
    let mut marks: Vec<(String, (f64, f64), usize)> = baselines
        .iter()
        .enumerate()
        .filter(|(_, b)| b.quantities[1].abs() < 1e299)
        .map(|(i, b)| (b.name.clone(), (b.quantities[1], b.quantities[0]), i + 1))
        .collect();
    let result = soaked.and_then(|s| {
        let row = s.result?;
        s.scored.iter().find(|p| p.row == row)
    });
    let knee = knee.and_then(|k| curve.iter().find(|c| c.0 == k));
    match knee {
        Some(k) if result.is_some_and(|r| r.row == k.0) => {
            marks.push((
                format!("knee: the run's result (row {})", k.0),
                (k.2, k.1),
                4,
            ));
        }
        _ => {
            if let Some(k) = knee {
                marks.push((format!("knee (row {})", k.0), (k.2, k.1), 0));
            }
            if let Some(r) = result {
                marks.push((
                    format!("the run's result (row {})", r.row),
                    (r.margin, r.objective),
                    4,
                ));
            }
        }
    }
    // a baseline far above the fronts (the paper's P 585) is drawn on the top edge, its
    // objective in its label, rather than flattening them
    let top = (cloud.iter())
        .chain(fronts.iter().flat_map(|f| &f.1))
        .map(|p| p.1)
        .fold(f64::NEG_INFINITY, f64::max);
    let cap = 1.25 * top;
    for m in &mut marks {
        if top.is_finite() && top > 0.0 && m.1 .1 > cap {
            m.0 = format!("{} (objective {:.1}, above)", m.0, m.1 .1);
            m.1 .1 = cap;
        }
    }
    crate::plots::scatter(
        &run.dir.join("front.svg"),
        &format!(
            "objective against {axis}: {} rows of the sweep",
            front.evaluated
        ),
        &axis,
        "objective (weighted terms, no penalty)",
        &cloud,
        &[],
        &fronts,
        &marks,
    )?;
    doc.push(Block::H(
        2,
        match q {
            FrontQuantity::Effort => "The price of less control effort".into(),
            FrontQuantity::PeakDp => "The price of a lower peak pressure".into(),
            _ => "The price of the margin".into(),
        },
    ));
    let levels: Vec<String> = front.levels.iter().map(|l| format!("{l}")).collect();
    doc.push(Block::P(format!(
        "The front of the objective against {axis}: after the search, Nelder-Mead minimised the objective with {} {} {} {unit} in turn (each level from the previous one's optimum), on the search's scenarios. Dots: every row of that sweep that meets the other constraints; the black line: their front on the search's episodes (pareto.csv holds the rows non-dominated over all of the front's quantities).{} `export` and `verify` take any of these rows by its number (their candidate option), and `compare` as the run folder followed by `#ROW`.",
        if q.maximised() { "the margin" } else { q.name() },
        if q.maximised() { "at least" } else { "at most" },
        levels.join(", "),
        match soaked {
            Some(s) => format!(" The red line: the front again on {} fresh scenarios (the re-ranking's), every episode held on for a {} s soak, of the best distinct rows at each level and the run's result; marked on it: the knee, the run's result and the baselines on the same scenarios.", s.scenarios, s.soak_s),
            None => " Marked: the knee and the baselines on the same scenarios.".into(),
        }
    )));
    if let Some(own) = front.constraint {
        let short = price_sentence(q, own, &front.relaxed, front.binding, &front.curve);
        match soaked {
            Some(s) => {
                let long = price_sentence(q, own, &s.relaxed, s.binding, &s.curve);
                doc.push(Block::P(format!(
                    "**Held on for the soak:** {long} On the search's short episodes the same reads: {short} Where the two differ, the soaked figures are the ones to trust: slow hunting and creep only show after the search's episodes end."
                )));
            }
            None => doc.push(Block::P(crate::words::capitalised(&short))),
        }
    }
    doc.push(Block::Img(
        "front.svg".into(),
        format!("The objective against {axis}: the sweep's rows and their fronts."),
    ));
    if let Some(s) = soaked {
        let search: std::collections::BTreeMap<usize, f64> =
            front.cloud.iter().map(|c| (c.0, c.1)).collect();
        let on: Vec<usize> = s.curve.iter().map(|c| c.0).collect();
        let pct = |x: f64| format!("{:.1} %", 100.0 * x);
        let rows: Vec<Vec<String>> = s
            .scored
            .iter()
            .map(|p| {
                vec![
                    format!(
                        "{}{}",
                        p.row,
                        if Some(p.row) == s.result {
                            " (result)"
                        } else {
                            ""
                        }
                    ),
                    format!("{:.2}", p.margin),
                    (search.get(&p.row).copied())
                        .or((p.row == run.best.index).then_some(run.best.objective))
                        .map_or("–".into(), |o| format!("{o:.4}")),
                    format!("{:.4}", p.objective),
                    pct(p.limit_cycle_rate),
                    pct(p.unsettled_rate),
                    if !p.feasible {
                        "infeasible".into()
                    } else if on.contains(&p.row) {
                        "yes".into()
                    } else {
                        "dominated".into()
                    },
                ]
            })
            .collect();
        doc.push(Block::Table(
            vec![
                "row".into(),
                format!("{} ({unit})", q.name()),
                "objective (search)".into(),
                format!("objective (soaked, {} s)", s.soak_s),
                "limit cycles".into(),
                "unsettled".into(),
                "on the soaked front".into(),
            ],
            rows,
        ));
    }
    Ok(())
}

/// A level as prose gives it: to 6 decimals at most, trailing zeros dropped (2.2, not
/// 2.2000000000000002).
fn number(x: f64) -> String {
    let s = format!("{x:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_owned()
}

/// What the front says the constraint `own` on margin `q` costs: the best point meeting it,
/// whether it binds, and what relaxing it buys.
fn price_sentence(
    q: FrontQuantity,
    own: f64,
    relaxed: &[Relaxed],
    binding: bool,
    curve: &[(usize, f64, f64)],
) -> String {
    let unit = q.unit();
    let rel = q.relation();
    let Some(at) = (curve.iter())
        .filter(|c| {
            if q.maximised() {
                c.2 >= own
            } else {
                c.2 <= own
            }
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
    else {
        return format!(
            "the experiment asks {} {rel} {own} {unit}: no front point meets it.",
            q.name()
        );
    };
    let buys: Vec<String> = relaxed
        .iter()
        .map(|r| match (r.objective, r.row) {
            (Some(o), Some(row)) => format!(
                "to {} {unit}: {o:.4} (row {row}, {:+.1} %)",
                number(r.level),
                (o / at.1 - 1.0) * 100.0
            ),
            _ => format!("to {} {unit}: no front point", number(r.level)),
        })
        .collect();
    format!(
        "the experiment asks {} {rel} {} {unit}: the best front point meeting it scores {:.4} (row {}). {} Relaxing it {}.",
        q.name(),
        number(own),
        at.1,
        at.0,
        match (binding, q.maximised()) {
            (true, true) => "The constraint binds: front points below it score lower.",
            (true, false) => "The constraint binds: front points above it score lower.",
            (false, true) => "The constraint does not bind: no front point below it scores lower.",
            (false, false) => "The constraint does not bind: no front point above it scores lower.",
        },
        buys.join("; ")
    )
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
