//! `ehatune simulate`: one nominal episode, its metrics and an optional trace.

use std::io::Write;
use std::path::Path;

use anyhow::Context;
use ehatune_objectives::{EpisodeMetrics, MetricsAccumulator};
use ehatune_sim::episode::{run, EpisodeSetup, Recorder, Sample};
use serde::Serialize;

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
    episode(
        exp,
        &exp.nominal_setup(),
        exp.step_time_s(),
        &exp.event_times(),
        trace,
    )
}

/// Runs scenario `sc` of `exp` with the experiment's controller as one traced episode: the
/// same metrics as in the scenario set, and every sample.
pub fn simulate_scenario(exp: &Experiment, sc: &Scenario) -> (SimulateReport, Vec<Sample>) {
    episode(exp, &sc.setup, sc.step_time_s, &sc.events, true)
}

fn episode(
    exp: &Experiment,
    setup: &EpisodeSetup,
    step_time_s: f64,
    events: &[f64],
    trace: bool,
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
    .with_encoder_noise(enc.noise, enc.resolution);
    let (out, samples) = if trace {
        let mut obs = (Recorder::default(), acc.clone());
        let out = run(setup, &c.controller, &mut obs);
        acc = obs.1;
        (out, obs.0.samples)
    } else {
        (run(setup, &c.controller, &mut acc), vec![])
    };
    let report = SimulateReport {
        experiment: exp.name.clone(),
        band_m: c.metrics.band_m,
        final_position_m: out.state.s[4],
        metrics: acc.finish(out.diverged),
    };
    (report, samples)
}

/// Column names of a trace file.
pub const TRACE_HEADER: &str =
    "t_s,x_ref_m,x_m,x_meas_m,v_m_s,dp_pa,u_v,w_p_rad_s,f_friction_n,f_dis_n,q_dis_m3_s";

/// Writes samples as a trace CSV (one row per controller sample).
pub fn write_trace(path: &Path, samples: &[Sample]) -> anyhow::Result<()> {
    let mut w: Vec<u8> = Vec::with_capacity(160 * (samples.len() + 1));
    writeln!(w, "{TRACE_HEADER}")?;
    for s in samples {
        writeln!(
            w,
            "{},{},{},{},{},{},{},{},{},{},{}",
            s.t_s,
            s.x_ref_m,
            s.x_m,
            s.x_meas_m,
            s.v_m_s,
            s.dp_pa,
            s.u_v,
            s.w_p_rad_s,
            s.f_friction_n,
            s.f_dis_n,
            s.q_dis_m3_s
        )?;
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
    let ctrl = &exp.config.controller;
    let episodes = crate::eval::evaluate(scenarios, ctrl, &exp.config.metrics);
    let margins = crate::eval::constraint_margins(exp, ctrl).per_region();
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
