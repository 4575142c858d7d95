//! `ehatune report RUN_DIR`: `report.md`, `report.html` (SVGs inlined) and the SVG plots of a
//! run, rebuilt from the run folder alone (manifest, best.json, evaluations.csv, history.csv)
//! and deterministic re-simulation.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use ehatune_objectives::EpisodeMetrics;
use ehatune_sim::episode::{run, Recorder, Sample};
use ehatune_sim::prelude::{ControllerConfig, Threshold};
use nalgebra::Complex;

use crate::analysis::regions;
use crate::eval::evaluate;
use crate::experiment::Experiment;
use crate::plots::{self, Line};
use crate::eval::baselines;
use crate::scenarios::draw_set;

/// One block of the report.
enum Block {
    H(u8, String),
    P(String),
    Table(Vec<String>, Vec<Vec<String>>),
    Img(String, String),
}

/// The run as read back from its folder.
pub struct RunData {
    /// The experiment, rebuilt from the manifest.
    pub exp: Experiment,
    /// The manifest.
    pub manifest: serde_json::Value,
    /// best.json.
    pub best: serde_json::Value,
    /// The best controller.
    pub controller: ControllerConfig,
}

fn read_json(path: &Path) -> anyhow::Result<serde_json::Value> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{} is not valid JSON", path.display()))
}

/// Reads a run folder's manifest and rebuilds its experiment (no best.json needed).
pub fn load_run_manifest(dir: &Path) -> anyhow::Result<(Experiment, serde_json::Value)> {
    let p = dir.join("manifest.json");
    let manifest = read_json(&p)?;
    let toml_text = manifest["experiment_toml"]
        .as_str()
        .ok_or_else(|| anyhow::anyhow!("{}: no experiment_toml", p.display()))?;
    let file = manifest["experiment_file"]
        .as_str()
        .unwrap_or("experiment.toml");
    Ok((
        Experiment::from_str(toml_text, Path::new(file), &[])?,
        manifest,
    ))
}

/// Reads a run folder back: the experiment from the manifest's resolved TOML, and best.json.
pub fn load_run(dir: &Path) -> anyhow::Result<RunData> {
    let (exp, manifest) = load_run_manifest(dir)?;
    let best = read_json(&dir.join("best.json"))?;
    let controller: ControllerConfig = serde_json::from_value(best["controller"].clone())
        .with_context(|| format!("{}: bad controller", dir.join("best.json").display()))?;
    Ok(RunData {
        exp,
        manifest,
        best,
        controller,
    })
}

fn f(v: f64, d: usize) -> String {
    format!("{v:.d$}")
}

fn opt(v: Option<f64>, d: usize, unit: &str) -> String {
    v.map(|x| format!("{x:.d$}{unit}"))
        .unwrap_or_else(|| "∞".into())
}

fn read_csv(path: &Path) -> anyhow::Result<(Vec<String>, Vec<Vec<String>>)> {
    let mut r =
        csv::Reader::from_path(path).with_context(|| format!("cannot read {}", path.display()))?;
    let header = r.headers()?.iter().map(String::from).collect();
    let rows = r
        .records()
        .map(|x| x.map(|x| x.iter().map(String::from).collect()))
        .collect::<Result<_, _>>()?;
    Ok((header, rows))
}

fn col(header: &[String], rows: &[Vec<String>], name: &str) -> Vec<Option<f64>> {
    let Some(i) = header.iter().position(|h| h == name) else {
        return vec![None; rows.len()];
    };
    rows.iter()
        .map(|r| r.get(i).and_then(|s| s.parse().ok()))
        .collect()
}

/// Writes the report of a run folder; returns the path of report.md.
pub fn write_report(dir: &Path) -> anyhow::Result<PathBuf> {
    let run_data = load_run(dir)?;
    if let Some(paper_dir) = run_data.exp.calibration_dir() {
        // a calibration run: its report is the paper table of the best friction set
        let sets: Vec<String> = run_data.best["calibration_sets"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(|v| v.as_str().map(String::from))
            .collect();
        let out = dir.join("paper");
        crate::paper::reproduce_paper(&paper_dir, &out, &sets)?;
        return Ok(out.join("report.md"));
    }
    let RunData {
        exp,
        manifest,
        best,
        controller,
    } = &run_data;
    let c = &exp.config;
    let seed = manifest["seed"].as_u64().unwrap_or(c.seed);
    let res = c.encoder.resolution;
    let mut doc: Vec<Block> = vec![];
    doc.push(Block::H(1, format!("ehatune report: `{}`", exp.name)));
    if !c.description.is_empty() {
        doc.push(Block::P(c.description.clone()));
    }

    // the experiment in a paragraph
    let vary: Vec<String> = c.scenarios.vary.keys().map(|k| format!("`{k}`")).collect();
    let terms: Vec<String> = c
        .objective
        .terms
        .iter()
        .map(|t| format!("{} × {} ({:?})", t.weight, t.metric, t.stat).to_lowercase())
        .collect();
    doc.push(Block::H(2, "Experiment".into()));
    doc.push(Block::P(format!(
        "Plant: the paper's EHA (M = {} kg, A = {:.3e} m², V₀ = {:.2e} m³, β = {:.2e} Pa, ±{} V), friction `{:?}` (F_c {} N, F_s {} N, B {} N·s/m), encoder {} µm. \
         {} scenarios (seed {seed}; held-out set: seed {}) of {} s drawing {}. Objective: {}; constraints {:?}: GM ≥ {} dB and PM ≥ {}° ({:?} loop) at every gain of the schedule, \
         saturation ≤ {} of the time. Search: {:?} design of {} points over {}, then {:?} ({} start(s) × {} iterations). \
         The run made {} evaluations ({} episodes) in {:.1} s on {} threads.",
        c.plant.mass, c.plant.area, c.plant.volume, c.plant.bulk_modulus, c.plant.u_max,
        c.friction.model, c.friction.coulomb, c.friction.static_level, c.friction.viscous, res * 1e6,
        c.scenarios.count, manifest["holdout_seed"], c.duration_s,
        if vary.is_empty() { "nothing (every scenario nominal)".to_owned() } else { vary.join(", ") },
        terms.join(" + "), c.objective.constraints, c.analysis.min_gain_margin_db, c.analysis.min_phase_margin_deg, c.analysis.margin_model,
        c.objective.max_saturation_fraction, c.search.design, c.search.candidates,
        c.search.free.keys().map(|k| format!("`{k}`")).collect::<Vec<_>>().join(", "),
        c.search.optimizer, c.search.starts, c.search.iterations,
        manifest["evaluations"], manifest["episodes"], manifest["wall_s"].as_f64().unwrap_or(0.0), manifest["threads"],
    )));

    // best gains
    doc.push(Block::H(2, "Best controller".into()));
    if best["feasible"] != true {
        doc.push(Block::P(
            "**No candidate met the constraints.** The least violating one is shown.".into(),
        ));
    }
    let counts = |m: f64| match Threshold::new(m, res).max_counts {
        Some(n) => format!("|e| ≤ {n} counts"),
        None => "ideal encoder".into(),
    };
    let rows = vec![
        vec![
            "coarse gain `kp`".into(),
            f(controller.kp, 1),
            "V/m".into(),
            format!("{:.6} V/count", controller.kp * res),
        ],
        vec![
            "switched gain `switched_gain`".into(),
            f(controller.switched_gain, 1),
            "V/m".into(),
            format!("{:.6} V/count", controller.switched_gain * res),
        ],
        vec![
            "switch threshold".into(),
            format!("{:.3}", controller.switch_threshold * 1e6),
            "µm".into(),
            counts(controller.switch_threshold),
        ],
        vec![
            "integral gain `ki`".into(),
            f(controller.ki, 1),
            "V/(m·s)".into(),
            format!("{:.6} V/(count·s)", controller.ki * res),
        ],
        vec![
            "integral threshold".into(),
            format!("{:.3}", controller.integral_threshold * 1e6),
            "µm".into(),
            counts(controller.integral_threshold),
        ],
        vec![
            "hysteresis / blend".into(),
            format!(
                "{:.3} / {:.3}",
                controller.hysteresis * 1e6,
                controller.blend * 1e6
            ),
            "µm".into(),
            String::new(),
        ],
        vec![
            "anti-windup".into(),
            controller
                .anti_windup
                .map(|a| f(a, 3))
                .unwrap_or_else(|| "none".into()),
            "V".into(),
            String::new(),
        ],
        vec![
            "sample time".into(),
            f(controller.sample_time * 1e3, 3),
            "ms".into(),
            String::new(),
        ],
    ];
    doc.push(Block::Table(
        vec![
            "parameter".into(),
            "value".into(),
            "unit".into(),
            "firmware".into(),
        ],
        rows,
    ));

    // against the paper's controllers on the same scenarios
    let scenarios = draw_set(exp, seed, c.scenarios.count)?;
    let mut ctrls = vec![("tuned".to_owned(), controller.clone())];
    ctrls.extend(baselines(exp).into_iter().map(|(n, c)| (n.to_owned(), c)));
    let per: Vec<Vec<EpisodeMetrics>> = ctrls
        .iter()
        .map(|(_, k)| evaluate(&scenarios, k, &c.metrics))
        .collect();
    let sum_key = |name: &str, key: &str| -> String {
        let v = if name == "tuned" {
            &best["summary"][key]
        } else {
            &best["baselines"][name][key]
        };
        v.as_f64().map(|x| f(x, 4)).unwrap_or_else(|| "∞".into())
    };
    let mut rows = vec![];
    for (i, (name, k)) in ctrls.iter().enumerate() {
        let worst = per[i]
            .iter()
            .map(|m| {
                if m.diverged {
                    f64::INFINITY
                } else {
                    m.max_abs_error_tail_m
                }
            })
            .fold(0.0, f64::max);
        let regs = regions(c, k);
        let gm = regs
            .iter()
            .filter_map(|r| r.continuous.gain_margin_db)
            .fold(f64::INFINITY, f64::min);
        let pm = regs
            .iter()
            .filter_map(|r| r.continuous.phase_margin_deg)
            .fold(f64::INFINITY, f64::min);
        rows.push(vec![
            name.clone(),
            sum_key(name, "objective"),
            sum_key(name, "holdout_objective"),
            sum_key(name, "settling_time_s_median"),
            sum_key(name, "settling_time_s_p90"),
            format!("{:.1} %", best_rate(best, name, "limit_cycle_rate") * 100.0),
            format!("{:.1}", worst * 1e6),
            f(gm, 1),
            f(pm, 1),
        ]);
    }
    doc.push(Block::H(2, "Against the paper's controllers".into()));
    doc.push(Block::P(format!("Each controller on the same {} tuning scenarios (and the objective on the held-out set). Settling is into ±{} µm and staying; unsettled scenarios count as the episode length.", c.scenarios.count, c.metrics.band_m * 1e6)));
    doc.push(Block::Table(
        [
            "controller",
            "objective",
            "held-out",
            "settling p50 (s)",
            "settling p90 (s)",
            "limit cycles",
            "worst tail error (µm)",
            "min GM (dB)",
            "min PM (°)",
        ]
        .map(String::from)
        .to_vec(),
        rows,
    ));

    // step response plots on the nominal plant
    let step_exp = if exp.config.reference.steps.iter().any(|s| s.size != 0.0) {
        exp.clone()
    } else {
        let mut cfg = exp.config.clone();
        cfg.reference.steps = vec![ehatune_sim::prelude::Step {
            time_s: 0.0,
            size: 0.01,
        }];
        cfg.disturbance = Default::default();
        cfg.duration_s = cfg.duration_s.max(2.0);
        Experiment::from_config(cfg, &exp.path)?
    };
    let setup = step_exp.nominal_setup();
    let traces: Vec<Vec<Sample>> = ctrls
        .iter()
        .map(|(_, k)| {
            let mut r = Recorder::default();
            run(&setup, k, &mut r);
            r.samples
        })
        .collect();
    let target = traces[0].last().map(|s| s.x_ref_m).unwrap_or(0.0);
    let mut full = vec![];
    let mut zoom = vec![];
    for (i, (name, _)) in ctrls.iter().enumerate() {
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
    let step_mm = target * 1e3;
    plots::lines(
        &dir.join("step.svg"),
        &format!(
            "{step_mm} mm step, nominal plant (first 2 s; P 585 and NL-P coincide until ±5 µm)"
        ),
        "time (s)",
        "position (mm)",
        &full,
        None,
        &vec![],
        false,
    )?;
    let band = c.metrics.band_m * 1e6;
    plots::lines(
        &dir.join("step_zoom.svg"),
        &format!("the same, ±10 µm around the target (band ±{band} µm)"),
        "time (s)",
        "position − target (µm)",
        &zoom,
        Some((-10.0, 10.0)),
        &vec![
            (band, format!("+{band} µm")),
            (-band, format!("−{band} µm")),
        ],
        false,
    )?;
    doc.push(Block::H(2, "Plots".into()));
    doc.push(Block::Img(
        "step.svg".into(),
        "Step response of the tuned controller and the paper's on the nominal plant.".into(),
    ));
    doc.push(Block::Img("step_zoom.svg".into(), "Zoom to ±10 µm of the target: true position (solid) and the 1 µm encoder reading (dashed staircase).".into()));

    // settling distribution
    let settle: Vec<(String, Vec<f64>)> = ctrls
        .iter()
        .enumerate()
        .map(|(i, (n, _))| {
            (
                n.clone(),
                per[i]
                    .iter()
                    .map(|m| m.settling_time_s.unwrap_or(c.duration_s))
                    .collect(),
            )
        })
        .collect();
    plots::histograms(
        &dir.join("settling.svg"),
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

    // convergence
    let (hh, hr) = read_csv(&dir.join("history.csv"))?;
    let ev = col(&hh, &hr, "evaluations");
    let bo = col(&hh, &hr, "best_objective");
    let conv: Vec<(f64, f64)> = ev
        .iter()
        .zip(&bo)
        .filter_map(|(a, b)| Some(((*a)?, (*b)?)))
        .filter(|p| p.1 < 1e5)
        .collect();
    if !conv.is_empty() {
        plots::lines(
            &dir.join("convergence.svg"),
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

    // landscape: settling vs limit-cycle amplitude, Pareto front
    // streamed: only three columns are kept, so a 100,000-row sweep stays small in memory
    let ev_path = dir.join("evaluations.csv");
    let mut reader = csv::Reader::from_path(&ev_path)
        .with_context(|| format!("cannot read {}", ev_path.display()))?;
    let eh: Vec<String> = reader.headers()?.iter().map(String::from).collect();
    let pos = |n: &str| eh.iter().position(|h| h == n);
    let (ix, iy, ifz) = (
        pos("settling_time_s_median"),
        pos("limit_cycle_amplitude_m_worst"),
        pos("feasible"),
    );
    let (mut fe, mut inf) = (vec![], vec![]);
    let mut n_rows = 0usize;
    let mut rec = csv::StringRecord::new();
    while reader.read_record(&mut rec)? {
        n_rows += 1;
        let get = |i: Option<usize>| {
            i.and_then(|i| rec.get(i))
                .and_then(|v| v.parse::<f64>().ok())
        };
        if let (Some(x), Some(y)) = (get(ix), get(iy)) {
            if ifz.and_then(|i| rec.get(i)) == Some("true") {
                fe.push((x, y * 1e6));
            } else {
                inf.push((x, y * 1e6));
            }
        }
    }
    let mut sorted = fe.clone();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut front: Vec<(f64, f64)> = vec![];
    for p in sorted {
        if front.last().is_none_or(|q| p.1 < q.1) {
            front.push(p);
        }
    }
    let marks: Vec<(String, (f64, f64), usize)> = ctrls
        .iter()
        .enumerate()
        .map(|(i, (n, _))| {
            let st = ehatune_objectives::Aggregate::new(
                &per[i],
                c.duration_s,
                c.numerics.travel_limit,
                c.objective.percentile,
                c.objective.cvar_alpha,
            );
            let x = st.stats("settling_time_s").map(|s| s.median).unwrap_or(0.0);
            let y = st
                .stats("limit_cycle_amplitude_m")
                .map(|s| s.worst)
                .unwrap_or(0.0)
                * 1e6;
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
        &dir.join("pareto.svg"),
        &format!("{n_rows} candidates: settling vs limit cycles"),
        "median settling time (s)",
        "worst limit-cycle amplitude (µm peak-to-peak)",
        &fe,
        &inf,
        &front,
        &marks,
    )?;
    let clip_note = if clipped > 0 {
        format!(" {clipped} infeasible candidates with cycles above {y_cap:.1} µm are drawn on the top edge.")
    } else {
        String::new()
    };
    doc.push(Block::Img("pareto.svg".into(), format!("Every evaluated candidate: median settling time against the worst limit-cycle amplitude over the scenarios; the line is the Pareto front of the feasible ones.{clip_note}")));

    // Bode of each region of the tuned schedule
    let lin = crate::analysis::linear_model(c, controller);
    let regs = regions(c, controller);
    let ws: Vec<f64> = (0..400)
        .map(|i| 0.5 * (2e4f64 / 0.5).powf(i as f64 / 399.0))
        .collect();
    let (mut mag, mut ph) = (vec![], vec![]);
    for (i, r) in regs.iter().enumerate() {
        let label = format!(
            "K_p {:.0}, K_i {:.0}: GM {} PM {}",
            r.gain_v_per_m,
            r.integral_gain_v_per_m_s,
            opt(r.continuous.gain_margin_db, 1, " dB"),
            opt(r.continuous.phase_margin_deg, 1, "°")
        );
        let l: Vec<Complex<f64>> = ws
            .iter()
            .map(|&w| {
                lin.loop_continuous(
                    Complex::new(0.0, w),
                    r.gain_v_per_m,
                    r.integral_gain_v_per_m_s,
                )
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
            dashed: false,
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
            dashed: false,
        });
    }
    plots::lines(
        &dir.join("bode_mag.svg"),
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
        &dir.join("bode_phase.svg"),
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
    doc.push(Block::Img("bode_mag.svg".into(), "Bode magnitude of the linearised loop in each region of the tuned schedule; the gain margin is the distance below 0 dB at the −180° crossing.".into()));
    doc.push(Block::Img(
        "bode_phase.svg".into(),
        "Bode phase; the phase margin is the distance above −180° at the 0 dB crossing.".into(),
    ));
    let mrows: Vec<Vec<String>> = regs
        .iter()
        .map(|r| {
            vec![
                f(r.gain_v_per_m, 1),
                f(r.integral_gain_v_per_m_s, 1),
                opt(r.continuous.gain_margin_db, 2, ""),
                opt(r.continuous.phase_margin_deg, 2, ""),
                opt(r.sampled.gain_margin_db, 2, ""),
                opt(r.sampled.phase_margin_deg, 2, ""),
            ]
        })
        .collect();
    doc.push(Block::Table(
        [
            "K_p (V/m)",
            "K_i (V/(m·s))",
            "GM (dB)",
            "PM (°)",
            "GM ZOH (dB)",
            "PM ZOH (°)",
        ]
        .map(String::from)
        .to_vec(),
        mrows,
    ));

    if let Ok(text) = std::fs::read_to_string(dir.join("export_check.json")) {
        if let Ok(check) = serde_json::from_str::<serde_json::Value>(&text) {
            doc.push(Block::H(2, "Firmware export".into()));
            doc.push(Block::P(format!(
                "`firmware/` holds the exported controller (candidate {}). Before writing, its values were rounded to what the firmware holds and the {} tuning scenarios re-simulated:",
                check["candidate"], c.scenarios.count
            )));
            let mut rows = vec![];
            for ch in check["checks"].as_array().into_iter().flatten() {
                let changes = ch["changes"].as_array().map(|a| a.len()).unwrap_or(0);
                let detail: Vec<String> = ch["changes"]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .take(4)
                    .map(|x| {
                        format!(
                            "{}: {} → {}",
                            x["metric"].as_str().unwrap_or("?"),
                            x["tuned"],
                            x["exported"]
                        )
                    })
                    .collect();
                rows.push(vec![
                    ch["representation"].as_str().unwrap_or("?").to_owned(),
                    if changes == 0 {
                        "none".to_owned()
                    } else {
                        format!("{changes}: {}", detail.join("; "))
                    },
                    ch["negligible"].to_string(),
                ]);
            }
            doc.push(Block::Table(
                [
                    "representation",
                    "metrics, constraints or threshold counts that change",
                    "rounding-noise differences (≤ 1e-6 rel.)",
                ]
                .map(String::from)
                .to_vec(),
                rows,
            ));
        }
    }
    doc.push(Block::H(2, "Reproduce".into()));
    doc.push(Block::P(format!(
        "Experiment SHA-256 `{}`, ehatune {} (commit {}). `ehatune reproduce {}` re-runs this manifest and checks that evaluations.csv and best.json come out byte for byte.",
        manifest["experiment_sha256"].as_str().unwrap_or("?"),
        manifest["version"].as_str().unwrap_or("?"),
        manifest["git_commit"].as_str().unwrap_or("unknown"),
        dir.display()
    )));

    let md = render_md(&doc);
    let md_path = dir.join("report.md");
    std::fs::write(&md_path, md).with_context(|| format!("cannot write {}", md_path.display()))?;
    let html = render_html(&doc, dir, &exp.name)?;
    std::fs::write(dir.join("report.html"), html)
        .with_context(|| format!("cannot write {}", dir.join("report.html").display()))?;
    Ok(md_path)
}

fn best_rate(best: &serde_json::Value, name: &str, key: &str) -> f64 {
    let v = if name == "tuned" {
        &best["summary"][key]
    } else {
        &best["baselines"][name][key]
    };
    v.as_f64().unwrap_or(0.0)
}

fn render_md(doc: &[Block]) -> String {
    let mut s = String::new();
    for b in doc {
        match b {
            Block::H(l, t) => {
                let _ = writeln!(s, "{} {t}\n", "#".repeat(*l as usize));
            }
            Block::P(t) => {
                let _ = writeln!(s, "{t}\n");
            }
            Block::Table(h, rows) => {
                let _ = writeln!(s, "| {} |", h.join(" | "));
                let _ = writeln!(s, "|{}|", vec!["---"; h.len()].join("|"));
                for r in rows {
                    let _ = writeln!(s, "| {} |", r.join(" | "));
                }
                s.push('\n');
            }
            Block::Img(file, cap) => {
                let _ = writeln!(s, "![{cap}]({file})\n\n*{cap}*\n");
            }
        }
    }
    s
}

fn esc(t: &str) -> String {
    t.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn inline_md(t: &str) -> String {
    // `code` and **bold** only
    let mut out = String::new();
    let mut code = false;
    for (i, part) in esc(t).split('`').enumerate() {
        if i > 0 {
            out.push_str(if code { "</code>" } else { "<code>" });
            code = !code;
        }
        out.push_str(part);
    }
    let mut res = String::new();
    for (i, part) in out.split("**").enumerate() {
        if i > 0 {
            res.push_str(if i % 2 == 1 { "<b>" } else { "</b>" });
        }
        res.push_str(part);
    }
    res
}

fn render_html(doc: &[Block], dir: &Path, name: &str) -> anyhow::Result<String> {
    let mut s = format!(
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>ehatune report: {}</title>\n<style>body{{font-family:sans-serif;max-width:960px;margin:2em auto;color:#222}}table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #bbb;padding:4px 8px;text-align:right}}th{{background:#f2f2f2}}figure{{margin:1.5em 0}}figcaption{{color:#555;font-style:italic}}code{{background:#f4f4f4;padding:0 3px}}</style></head><body>\n",
        esc(name)
    );
    for b in doc {
        match b {
            Block::H(l, t) => {
                let _ = writeln!(s, "<h{l}>{}</h{l}>", inline_md(t));
            }
            Block::P(t) => {
                let _ = writeln!(s, "<p>{}</p>", inline_md(t));
            }
            Block::Table(h, rows) => {
                s.push_str("<table><tr>");
                for x in h {
                    let _ = write!(s, "<th>{}</th>", inline_md(x));
                }
                s.push_str("</tr>\n");
                for r in rows {
                    s.push_str("<tr>");
                    for x in r {
                        let _ = write!(s, "<td>{}</td>", inline_md(x));
                    }
                    s.push_str("</tr>\n");
                }
                s.push_str("</table>\n");
            }
            Block::Img(file, cap) => {
                let svg = std::fs::read_to_string(dir.join(file))
                    .with_context(|| format!("cannot read {}", dir.join(file).display()))?;
                let svg = svg.trim_start_matches(|c| c != '<');
                let svg = if svg.starts_with("<?xml") {
                    svg.split_once("?>").map(|x| x.1).unwrap_or(svg)
                } else {
                    svg
                };
                let _ = writeln!(
                    s,
                    "<figure>{svg}<figcaption>{}</figcaption></figure>",
                    inline_md(cap)
                );
            }
        }
    }
    s.push_str("</body></html>\n");
    Ok(s)
}
