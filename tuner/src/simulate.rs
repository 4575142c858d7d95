//! `ehatune simulate`: one nominal episode, its metrics and an optional trace.

use std::io::Write;
use std::path::Path;

use anyhow::Context as _;
use ehatune_objectives::{EpisodeMetrics, MetricsAccumulator};
use ehatune_sim::episode::{run, run_open_loop, EpisodeSetup, Recorder, Sample};
use serde::Serialize;

use crate::distribute::Dist;
use crate::experiment::Experiment;
use crate::scenarios::Scenario;

/// What `simulate` reports for the nominal episode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimulateReport {
    /// Experiment name.
    pub experiment: String,
    /// Settling band used, m.
    pub band_m: f64,
    /// Final true position, m.
    pub final_position_m: f64,
    /// The metrics.
    #[serde(flatten)]
    pub metrics: EpisodeMetrics,
}

/// Runs the experiment's nominal episode; with `trace` true also returns every sample.
pub fn simulate(exp: &Experiment, trace: bool) -> (SimulateReport, Vec<Sample>) {
    nominal(exp, trace, Drive::Loop)
}

/// The nominal episode, driven by `drive`.
fn nominal(exp: &Experiment, trace: bool, drive: Drive<'_>) -> (SimulateReport, Vec<Sample>) {
    let at = (exp.step_time_s(), exp.reference_move_m());
    episode(
        exp,
        &exp.nominal_setup(),
        at,
        &exp.event_times(),
        trace,
        drive,
    )
}

/// Runs scenario `sc` of `exp` with the experiment's controller as one traced episode: the
/// same metrics as in the scenario set, and every sample.
pub fn simulate_scenario(exp: &Experiment, sc: &Scenario) -> (SimulateReport, Vec<Sample>) {
    episode(
        exp,
        &sc.setup,
        (sc.step_time_s, sc.step_m),
        &sc.events,
        true,
        Drive::Loop,
    )
}

/// Plays the open-loop command `u_v` (V, one per controller sample, the last held past its
/// end) into the experiment's nominal plant for its `duration_s`: no controller closes the
/// loop, as when a rig plays a planned open-loop recording. The metrics read the samples
/// against the experiment's reference, as a fit's open-loop replay does.
pub fn simulate_command(
    exp: &Experiment,
    u_v: &[f64],
    trace: bool,
) -> (SimulateReport, Vec<Sample>) {
    nominal(exp, trace, Drive::Command(u_v))
}

/// What moves the plant in an episode.
#[derive(Clone, Copy)]
enum Drive<'a> {
    /// The experiment's controller, closing the loop.
    Loop,
    /// A command played open loop, V per sample.
    Command(&'a [f64]),
}

impl Drive<'_> {
    fn run<O: ehatune_sim::episode::Observer>(
        self,
        exp: &Experiment,
        setup: &EpisodeSetup,
        obs: &mut O,
    ) -> ehatune_sim::episode::Outcome {
        let c = &exp.config.controller;
        match self {
            Drive::Loop => run(setup, c, obs),
            Drive::Command(u_v) => run_open_loop(setup, c.sample_time, u_v, obs),
        }
    }
}

fn episode(
    exp: &Experiment,
    setup: &EpisodeSetup,
    (step_time_s, step_m): (f64, f64),
    events: &[f64],
    trace: bool,
    drive: Drive<'_>,
) -> (SimulateReport, Vec<Sample>) {
    let c = &exp.config;
    let enc = &setup.encoder;
    let mut acc = MetricsAccumulator::new(
        &c.metrics,
        c.controller.sample_time,
        setup.duration_s,
        step_time_s,
        events,
        enc.resolution,
    )
    .with_encoder_noise(enc.noise, enc.resolution)
    .with_step(step_m);
    let (out, samples) = if trace {
        let mut obs = (Recorder::default(), acc.clone());
        let out = drive.run(exp, setup, &mut obs);
        acc = obs.1;
        (out, obs.0.samples)
    } else {
        (drive.run(exp, setup, &mut acc), vec![])
    };
    let report = SimulateReport {
        experiment: exp.name.clone(),
        band_m: c.metrics.band_m,
        final_position_m: out.state.s[4],
        metrics: acc.finish(out.diverged),
    };
    (report, samples)
}

/// A trace column: its name and how a sample gives its value.
pub type TraceColumn = (&'static str, fn(&Sample) -> f64);

/// The columns of a trace, in file order: each column's name and how a sample gives it.
pub const TRACE_COLUMNS: [TraceColumn; 11] = [
    ("t_s", |s| s.t_s),
    ("x_ref_m", |s| s.x_ref_m),
    ("x_m", |s| s.x_m),
    ("x_meas_m", |s| s.x_meas_m),
    ("v_m_s", |s| s.v_m_s),
    ("dp_pa", |s| s.dp_pa),
    ("u_v", |s| s.u_v),
    ("w_p_rad_s", |s| s.w_p_rad_s),
    ("f_friction_n", |s| s.f_friction_n),
    ("f_dis_n", |s| s.f_dis_n),
    ("q_dis_m3_s", |s| s.q_dis_m3_s),
];

/// Column names of a trace file.
pub const TRACE_HEADER: &str =
    "t_s,x_ref_m,x_m,x_meas_m,v_m_s,dp_pa,u_v,w_p_rad_s,f_friction_n,f_dis_n,q_dis_m3_s";

/// The samples as the trace file's columns (name, one value per sample), for a binding that
/// hands them over as arrays instead of writing a file.
pub fn trace_columns(samples: &[Sample]) -> Vec<(&'static str, Vec<f64>)> {
    (TRACE_COLUMNS.iter())
        .map(|(name, f)| (*name, samples.iter().map(f).collect()))
        .collect()
}

/// Writes samples as a trace CSV (one row per controller sample).
pub fn write_trace(path: &Path, samples: &[Sample]) -> anyhow::Result<()> {
    let mut w: Vec<u8> = Vec::with_capacity(160 * (samples.len() + 1));
    writeln!(w, "{TRACE_HEADER}")?;
    for s in samples {
        for (i, (_, f)) in TRACE_COLUMNS.iter().enumerate() {
            let sep = if i + 1 == TRACE_COLUMNS.len() {
                "\n"
            } else {
                ","
            };
            write!(w, "{}{sep}", f(s))?;
        }
    }
    crate::files::write_atomic(path, &w)
}

/// What `simulate --scenarios N` reports: the controller scored on a scenario set.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScenariosReport {
    /// Experiment name.
    pub experiment: String,
    /// Scenario seed.
    pub seed: u64,
    /// The objective value the optimizers minimise.
    pub objective: f64,
    /// Score details: raw weighted sum, feasibility, violations.
    pub score: ehatune_objectives::Score,
    /// Linear margins at every gain the controller can apply (nominal plant).
    pub regions: Vec<crate::analysis::Region>,
    /// Metrics over the scenarios.
    pub aggregate: ehatune_objectives::Aggregate,
    /// Each scenario's metrics, in scenario order (in `--per-scenario` files, not the JSON).
    #[serde(skip)]
    pub episodes: Vec<EpisodeMetrics>,
}

/// Scores the experiment's own controller on `scenarios` (drawn with `seed`).
pub fn simulate_scenarios(
    exp: &Experiment,
    scenarios: &[crate::scenarios::Scenario],
    seed: u64,
) -> ScenariosReport {
    let episodes = crate::eval::evaluate(
        Dist::LOCAL,
        scenarios,
        &exp.config.controller,
        &exp.config.metrics,
    );
    scenarios_report(exp, seed, episodes)
}

/// The report of the experiment's own controller from its `episodes` on the scenarios drawn
/// with `seed` (in scenario order): what [`simulate_scenarios`] returns, and `ehatune merge`
/// writes from the episodes of `simulate --scenarios N --shard K/N`.
pub fn scenarios_report(
    exp: &Experiment,
    seed: u64,
    episodes: Vec<EpisodeMetrics>,
) -> ScenariosReport {
    let ctrl = &exp.config.controller;
    let margins = crate::eval::constraint_margins(Dist::LOCAL, exp, ctrl).per_region();
    let (score, aggregate) = crate::eval::score_episodes(exp, &episodes, &margins);
    ScenariosReport {
        experiment: exp.name.clone(),
        seed,
        objective: score.objective,
        score,
        regions: crate::analysis::regions(&exp.config, ctrl),
        aggregate,
        episodes,
    }
}

/// Writes one row per scenario: its index, every drawn value (numbers as numbers, lists and
/// tables as inline TOML) and every metric of its episode.
pub fn write_per_scenario(
    path: &Path,
    scenarios: &[Scenario],
    episodes: &[EpisodeMetrics],
) -> anyhow::Result<()> {
    let cannot = || format!("cannot write {}", path.display());
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(cannot)?;
    }
    let mut w = csv::Writer::from_writer(Vec::new());
    let keys: Vec<&str> = scenarios
        .first()
        .map(|s| s.draws.iter().map(|d| d.0.as_str()).collect())
        .unwrap_or_default();
    let fields = |m: &EpisodeMetrics| -> Vec<(String, String)> {
        let v = serde_json::to_value(m).unwrap_or_default();
        let obj = v.as_object().cloned().unwrap_or_default();
        obj.into_iter()
            .map(|(k, x)| {
                let text = match &x {
                    serde_json::Value::Null => String::new(),
                    serde_json::Value::Array(a) => a
                        .iter()
                        .map(|y| {
                            if y.is_null() {
                                "".into()
                            } else {
                                y.to_string()
                            }
                        })
                        .collect::<Vec<_>>()
                        .join(";"),
                    other => other.to_string(),
                };
                (k, text)
            })
            .collect()
    };
    let metric_names: Vec<String> = episodes
        .first()
        .map(|m| fields(m).into_iter().map(|f| f.0).collect())
        .unwrap_or_default();
    let mut header = vec!["scenario".to_owned()];
    header.extend(keys.iter().map(|k| k.to_string()));
    header.extend(metric_names);
    w.write_record(&header).with_context(cannot)?;
    for (sc, m) in scenarios.iter().zip(episodes) {
        let mut row = vec![sc.index.to_string()];
        row.extend(sc.draws.iter().map(|(_, v)| match v {
            toml::Value::Float(x) => x.to_string(),
            toml::Value::Integer(i) => i.to_string(),
            other => other.to_string(),
        }));
        row.extend(fields(m).into_iter().map(|f| f.1));
        w.write_record(&row).with_context(cannot)?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    crate::files::write_atomic(path, &bytes)
}

/// One episode as a picture: position (reference, true, encoder), the error zoomed to ±10
/// encoder counts around the final target (the staircase of the reading, the band), the motor
/// voltage against its limit, the pressure difference, and the friction (and disturbance)
/// force.
pub fn plot_episode(
    path: &Path,
    exp: &Experiment,
    samples: &[Sample],
    what: &str,
) -> anyhow::Result<()> {
    use crate::plots::{panels, Line, Panel};
    use crate::words::length;
    let c = &exp.config;
    let line =
        |label: &str, color: usize, steps: bool, dashed: bool, f: &dyn Fn(&Sample) -> f64| Line {
            label: label.to_owned(),
            points: samples.iter().map(|s| (s.t_s, f(s))).collect(),
            color,
            steps,
            dashed,
        };
    let target = samples.last().map_or(0.0, |s| s.x_ref_m);
    let res = c.encoder.resolution;
    let half_m = if res > 0.0 { 10.0 * res } else { 10e-6 };
    let band = c.metrics.band_m;
    let reading = if res > 0.0 {
        format!("encoder ({})", length(res))
    } else {
        "reading (ideal encoder)".to_owned()
    };
    let u_max = c.plant.u_max;
    // an FMU plant gives no friction force (NaN): its panel shows the disturbance alone
    let fmu = c.plant.fmu.is_some();
    let mut force = match fmu {
        true => vec![],
        false => vec![line("friction", 0, false, false, &|s| s.f_friction_n)],
    };
    if fmu || samples.iter().any(|s| s.f_dis_n != 0.0) {
        force.push(line("disturbance", 1, false, false, &|s| s.f_dis_n));
    }
    let p = [
        Panel {
            title: "position".into(),
            y_label: "position (mm)".into(),
            lines: vec![
                line("reference", 3, true, true, &|s| s.x_ref_m * 1e3),
                line("true", 0, false, false, &|s| s.x_m * 1e3),
                line(&reading, 1, true, true, &|s| s.x_meas_m * 1e3),
            ],
            y_range: None,
            guides: vec![],
        },
        Panel {
            title: format!(
                "zoom: ±{} (±10 counts) around the final target, band ±{}",
                length(half_m),
                length(band)
            ),
            y_label: "position − target (µm)".into(),
            lines: vec![
                line("true", 0, false, false, &|s| (s.x_m - target) * 1e6),
                line(&reading, 1, true, true, &|s| (s.x_meas_m - target) * 1e6),
            ],
            y_range: Some((-half_m * 1e6, half_m * 1e6)),
            guides: vec![
                (band * 1e6, format!("+{}", length(band))),
                (-band * 1e6, format!("−{}", length(band))),
            ],
        },
        Panel {
            title: "motor voltage".into(),
            y_label: "U (V)".into(),
            lines: vec![line("U", 2, false, false, &|s| s.u_v)],
            y_range: Some((-1.05 * u_max, 1.05 * u_max)),
            guides: vec![
                (u_max, format!("+{u_max} V")),
                (-u_max, format!("−{u_max} V")),
            ],
        },
        Panel {
            title: "pressure difference".into(),
            y_label: "ΔP (MPa)".into(),
            lines: vec![line("ΔP", 4, false, false, &|s| s.dp_pa * 1e-6)],
            y_range: None,
            guides: vec![],
        },
        Panel {
            title: match fmu {
                true => "force disturbance (the FMU plant gives no friction force)".into(),
                false => "forces on the load".into(),
            },
            y_label: "force (N)".into(),
            lines: force,
            y_range: None,
            guides: vec![],
        },
    ];
    panels(path, &format!("{}: {what}", exp.name), "time (s)", &p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_trace_header_names_the_trace_columns_in_order() {
        let names: Vec<&str> = TRACE_COLUMNS.iter().map(|(n, _)| *n).collect();
        assert_eq!(names.join(","), TRACE_HEADER);
    }
}
