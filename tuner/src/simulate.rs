//! `ehatune simulate`: one nominal episode, its metrics and an optional trace.

use std::io::Write;
use std::path::Path;

use anyhow::Context;
use ehatune_objectives::{EpisodeMetrics, MetricsAccumulator};
use ehatune_sim::episode::{run, Recorder, Sample};
use serde::Serialize;

use crate::experiment::Experiment;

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
    let setup = exp.nominal_setup();
    let c = &exp.config;
    let mut acc = MetricsAccumulator::new(
        &c.metrics,
        c.controller.sample_time,
        c.duration_s,
        exp.step_time_s(),
        &exp.event_times(),
        c.encoder.resolution,
    )
    .with_encoder_noise(c.encoder.noise, c.encoder.resolution);
    let (out, samples) = if trace {
        let mut obs = (Recorder::default(), acc.clone());
        let out = run(&setup, &c.controller, &mut obs);
        acc = obs.1;
        (out, obs.0.samples)
    } else {
        (run(&setup, &c.controller, &mut acc), vec![])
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
    let f = std::fs::File::create(path)
        .with_context(|| format!("cannot create trace file {}", path.display()))?;
    let mut w = std::io::BufWriter::new(f);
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
    w.flush()
        .with_context(|| format!("cannot write trace file {}", path.display()))?;
    Ok(())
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
}

/// Scores the experiment's own controller on `scenarios` (drawn with `seed`).
pub fn simulate_scenarios(
    exp: &Experiment,
    scenarios: &[crate::scenarios::Scenario],
    seed: u64,
) -> ScenariosReport {
    let ctrl = &exp.config.controller;
    let r = crate::eval::evaluate_many(exp, std::slice::from_ref(ctrl), scenarios)
        .pop()
        .expect("one controller gives one result");
    ScenariosReport {
        experiment: exp.name.clone(),
        seed,
        objective: r.score.objective,
        score: r.score,
        regions: crate::analysis::regions(&exp.config, ctrl),
        aggregate: r.aggregate,
    }
}
