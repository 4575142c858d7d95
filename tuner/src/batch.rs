//! Parallel evaluation of a controller over a scenario set, and its score.
//!
//! Episodes are independent, so the set is a rayon `par_iter` gathered in index order, and
//! aggregation runs sequentially over that order: the thread count never changes a number.

use ehatune_objectives::aggregate::{score, violations};
use ehatune_objectives::{Aggregate, EpisodeMetrics, MetricsAccumulator, MetricsConfig, Score};
use ehatune_sim::episode::run;
use ehatune_sim::prelude::ControllerConfig;
use rayon::prelude::*;
use serde::Serialize;

use crate::analysis::{regions, MarginModel, Region};
use crate::experiment::Experiment;
use crate::scenarios::Scenario;

/// Metrics of one episode of `ctrl` on scenario `sc`.
pub fn episode_metrics(
    sc: &Scenario,
    ctrl: &ControllerConfig,
    cfg: &MetricsConfig,
) -> EpisodeMetrics {
    let mut acc = MetricsAccumulator::new(
        cfg,
        ctrl.sample_time,
        sc.setup.duration_s,
        sc.step_time_s,
        &sc.events,
        sc.setup.encoder.resolution,
    );
    let out = run(&sc.setup, ctrl, &mut acc);
    acc.finish(out.diverged)
}

/// Metrics of `ctrl` on every scenario, in scenario order (parallel over scenarios).
pub fn evaluate(
    scenarios: &[Scenario],
    ctrl: &ControllerConfig,
    cfg: &MetricsConfig,
) -> Vec<EpisodeMetrics> {
    scenarios
        .par_iter()
        .map(|sc| episode_metrics(sc, ctrl, cfg))
        .collect()
}

/// Runs `f` on a pool of `threads` threads, or on rayon's global pool (which honours
/// `RAYON_NUM_THREADS`, else uses all cores) when `threads` is `None`.
pub fn with_threads<R: Send>(
    threads: Option<usize>,
    f: impl FnOnce() -> R + Send,
) -> anyhow::Result<R> {
    match threads {
        Some(n) => Ok(rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()?
            .install(f)),
        None => Ok(f()),
    }
}

/// A controller scored on a scenario set.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Evaluation {
    /// Experiment name.
    pub experiment: String,
    /// Scenario seed.
    pub seed: u64,
    /// The objective value the optimizers minimise.
    pub objective: f64,
    /// Score details: raw weighted sum, feasibility, violations.
    pub score: Score,
    /// Linear margins at every gain the controller can apply (nominal plant).
    pub regions: Vec<Region>,
    /// Metrics over the scenarios.
    pub aggregate: Aggregate,
}

/// Scores `ctrl` on `scenarios` under the experiment's objective and constraints.
pub fn score_controller(
    exp: &Experiment,
    ctrl: &ControllerConfig,
    scenarios: &[Scenario],
    seed: u64,
) -> Evaluation {
    let episodes = evaluate(scenarios, ctrl, &exp.config.metrics);
    let c = &exp.config;
    let regs = regions(c, ctrl);
    let margins: Vec<(Option<f64>, Option<f64>)> = regs
        .iter()
        .map(|r| {
            let m = match c.analysis.margin_model {
                MarginModel::Continuous => &r.continuous,
                MarginModel::Sampled => &r.sampled,
            };
            (m.gain_margin_db, m.phase_margin_deg)
        })
        .collect();
    let (s, agg) = score_episodes(exp, &episodes, &margins);
    Evaluation {
        experiment: exp.name.clone(),
        seed,
        objective: s.objective,
        score: s,
        regions: regs,
        aggregate: agg,
    }
}

/// Aggregates and scores episodes of one controller given its (GM dB, PM deg) per region.
pub fn score_episodes(
    exp: &Experiment,
    episodes: &[EpisodeMetrics],
    margins: &[(Option<f64>, Option<f64>)],
) -> (Score, Aggregate) {
    let c = &exp.config;
    let o = &c.objective;
    let agg = Aggregate::new(
        episodes,
        c.duration_s,
        c.numerics.travel_limit,
        o.percentile,
        o.cvar_alpha,
    );
    let v = violations(
        o,
        margins,
        c.analysis.min_gain_margin_db,
        c.analysis.min_phase_margin_deg,
        &agg,
    );
    (score(o, &agg, v), agg)
}

/// (GM dB, PM deg) per region of `ctrl` under the experiment's margin model only.
pub fn constraint_margins(
    exp: &Experiment,
    ctrl: &ControllerConfig,
) -> Vec<(Option<f64>, Option<f64>)> {
    let c = &exp.config;
    let lin = crate::analysis::linear_model(c, ctrl);
    ctrl.regions()
        .into_iter()
        .map(|(kp, ki)| {
            let m = match c.analysis.margin_model {
                MarginModel::Continuous => lin.margins_continuous(kp, ki),
                MarginModel::Sampled => lin.margins_sampled(kp, ki),
            };
            (m.gain_margin_db, m.phase_margin_deg)
        })
        .collect()
}

/// One candidate's result on a scenario set.
#[derive(Debug, Clone, PartialEq)]
pub struct CandidateResult {
    /// The controller.
    pub controller: ControllerConfig,
    /// Score (objective, feasibility, violations).
    pub score: Score,
    /// Metrics over the scenarios.
    pub aggregate: Aggregate,
    /// Smallest gain margin over the regions, dB (None = infinite).
    pub min_gain_margin_db: Option<f64>,
    /// Smallest phase margin over the regions, degrees.
    pub min_phase_margin_deg: Option<f64>,
}

/// Evaluates many candidates on the same scenarios (common random numbers): the
/// candidates × scenarios episodes are one parallel job split per episode, so a few slow
/// candidates do not leave a core idle; results come back in candidate order.
pub fn evaluate_many(
    exp: &Experiment,
    ctrls: &[ControllerConfig],
    scenarios: &[Scenario],
) -> Vec<CandidateResult> {
    let ns = scenarios.len();
    let cfg = &exp.config.metrics;
    let episodes: Vec<EpisodeMetrics> = (0..ctrls.len() * ns)
        .into_par_iter()
        .map(|k| episode_metrics(&scenarios[k % ns], &ctrls[k / ns], cfg))
        .collect();
    ctrls
        .par_iter()
        .enumerate()
        .map(|(i, ctrl)| {
            let margins = constraint_margins(exp, ctrl);
            let (score, aggregate) = score_episodes(exp, &episodes[i * ns..(i + 1) * ns], &margins);
            let gm = margins.iter().filter_map(|m| m.0).reduce(f64::min);
            let pm = margins
                .iter()
                .map(|m| m.1.unwrap_or(-180.0))
                .reduce(f64::min);
            CandidateResult {
                controller: ctrl.clone(),
                score,
                aggregate,
                min_gain_margin_db: gm,
                min_phase_margin_deg: pm,
            }
        })
        .collect()
}
