//! The one evaluator: controllers × scenarios → episode metrics → scored candidates.
//!
//! Episodes are independent, so a batch of candidates × scenarios is one rayon job split per
//! episode (a few slow candidates do not leave a core idle) and gathered in index order;
//! aggregation runs sequentially over that order, so the thread count never changes a number.
//! `sweep`, `tune`, `export`, reports, `bench` and the criterion bench all evaluate through
//! [`episodes`].
//!
//! - [`episodes`]: the candidates × scenarios loop;
//! - [`evaluate_many`]: scored [`CandidateResult`]s under the experiment's objective and
//!   constraints;
//! - [`baselines`]: the paper's controllers, the yardstick of every report.

mod baselines;

use std::cmp::Ordering;

use ehatune_objectives::aggregate::{score, Violations};
use ehatune_objectives::{
    Aggregate, EpisodeMetrics, Metric, MetricsAccumulator, MetricsConfig, Score,
};
use ehatune_sim::episode::run;
use ehatune_sim::prelude::ControllerConfig;

use crate::distribute::Dist;
use rayon::prelude::*;

pub use baselines::{baselines, OWN as OWN_BASELINE};

use crate::analysis::robust::{robust_margins, RobustMargins};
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
    )
    .with_encoder_noise(sc.setup.encoder.noise, sc.setup.encoder.resolution)
    .with_step(sc.step_m);
    let out = run(&sc.setup, ctrl, &mut acc);
    acc.finish(out.diverged)
}

/// Every controller on every scenario, candidate-major (`ctrls.len() × scenarios.len()`
/// metrics, episode `k` = controller `k / n_s` on scenario `k % n_s`), in parallel over
/// episodes (and, in an MPI run, across the ranks: [`Dist`]) and gathered in index
/// order.
pub fn episodes(
    dist: Dist<'_>,
    ctrls: &[ControllerConfig],
    scenarios: &[Scenario],
    cfg: &MetricsConfig,
) -> Vec<EpisodeMetrics> {
    let ns = scenarios.len();
    dist.map(ctrls.len() * ns, |k| {
        episode_metrics(&scenarios[k % ns], &ctrls[k / ns], cfg)
    })
}

/// Metrics of `ctrl` on every scenario, in scenario order.
pub fn evaluate(
    dist: Dist<'_>,
    scenarios: &[Scenario],
    ctrl: &ControllerConfig,
    cfg: &MetricsConfig,
) -> Vec<EpisodeMetrics> {
    episodes(dist, std::slice::from_ref(ctrl), scenarios, cfg)
}

pub use ehatune_objectives::RegionMargins;

/// Aggregates and scores episodes of one controller given its margins per region.
pub fn score_episodes(
    exp: &Experiment,
    episodes: &[EpisodeMetrics],
    margins: &[RegionMargins],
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
    let v = exp.constraints().violations(margins, &agg);
    (score(o, &agg, v), agg)
}

/// [`score_episodes`]'s score of the episodes `idx` picks from `episodes` (a bootstrap
/// resampling), bit for bit, computing only the statistics the score reads (`needed`:
/// [`ehatune_objectives::ObjectiveConfig::metrics_read`]) and copying no episode.
pub fn score_picked(
    exp: &Experiment,
    episodes: &[EpisodeMetrics],
    idx: &[usize],
    needed: &[Metric],
    margins: &[RegionMargins],
) -> Score {
    let c = &exp.config;
    let o = &c.objective;
    let agg = Aggregate::of_picked(
        episodes,
        idx,
        needed,
        c.duration_s,
        c.numerics.travel_limit,
        o.percentile,
        o.cvar_alpha,
    );
    let v = exp.constraints().violations(margins, &agg);
    score(o, &agg, v)
}

/// The margins of `ctrl` the constraints check: under the experiment's margin model, the
/// worst over its uncertain plant ([`robust_margins`]).
pub fn constraint_margins(
    dist: Dist<'_>,
    exp: &Experiment,
    ctrl: &ControllerConfig,
) -> RobustMargins {
    robust_margins(dist, exp, ctrl, exp.config.analysis.margin_model)
}

/// [`constraint_margins`] of each of `ctrls`, computed together: one split map for the grid
/// and one per refinement step, however many candidates (the same numbers).
pub fn constraint_margins_many(
    dist: Dist<'_>,
    exp: &Experiment,
    ctrls: &[ControllerConfig],
) -> Vec<RobustMargins> {
    crate::analysis::robust_margins_many(dist, exp, ctrls, exp.config.analysis.margin_model)
}

/// One candidate's result: its objective, and what its scenarios measured.
#[derive(Debug, Clone, PartialEq)]
pub struct CandidateResult {
    /// The controller.
    pub controller: ControllerConfig,
    /// The objective the optimizers minimise (penalties included).
    pub objective: f64,
    /// The objective before constraint penalties.
    pub raw_objective: f64,
    /// Whether the constraints hold.
    pub feasible: bool,
    /// What the scenarios measured; `None` for a candidate that no scenario scored (the paper
    /// table of a calibration, the traces of a fit): it has an objective and nothing else.
    pub measured: Option<Measured>,
}

/// What the scenarios measured of a candidate.
#[derive(Debug, Clone, PartialEq)]
pub struct Measured {
    /// The constraint shortfalls.
    pub violations: Violations,
    /// Metrics over the scenarios.
    pub aggregate: Aggregate,
    /// Smallest gain margin over the regions and the uncertain plant, dB (None = infinite).
    pub min_gain_margin_db: Option<f64>,
    /// Smallest phase margin over the regions and the uncertain plant, degrees.
    pub min_phase_margin_deg: Option<f64>,
    /// The margins per region over the uncertain plant, with where the worst occur.
    pub margins: RobustMargins,
}

impl CandidateResult {
    /// A candidate scored without scenarios (a calibration or a fit).
    pub fn unmeasured(controller: ControllerConfig, objective: f64, feasible: bool) -> Self {
        Self {
            controller,
            objective,
            raw_objective: objective,
            feasible,
            measured: None,
        }
    }

    /// The metrics over the scenarios, if scenarios scored it.
    pub fn aggregate(&self) -> Option<&Aggregate> {
        self.measured.as_ref().map(|m| &m.aggregate)
    }
}

/// Evaluates many candidates on the same scenarios (common random numbers); results come back
/// in candidate order.
pub fn evaluate_many(
    dist: Dist<'_>,
    exp: &Experiment,
    ctrls: &[ControllerConfig],
    scenarios: &[Scenario],
) -> Vec<CandidateResult> {
    let ns = scenarios.len();
    let episodes = episodes(dist, ctrls, scenarios, &exp.config.metrics);
    // every candidate's regions × plants in one map (in an MPI run across the ranks)
    let robust = constraint_margins_many(dist, exp, ctrls);
    ctrls
        .par_iter()
        .zip(robust)
        .enumerate()
        .map(|(i, (ctrl, robust))| {
            candidate_result(exp, ctrl, &episodes[i * ns..(i + 1) * ns], robust)
        })
        .collect()
}

/// The result of `ctrl` from its episodes and robust margins.
pub fn candidate_result(
    exp: &Experiment,
    ctrl: &ControllerConfig,
    episodes: &[EpisodeMetrics],
    robust: RobustMargins,
) -> CandidateResult {
    let margins = robust.per_region();
    let (score, aggregate) = score_episodes(exp, episodes, &margins);
    let gm = margins
        .iter()
        .filter_map(|m| m.gain_margin_db)
        .reduce(f64::min);
    let pm = margins
        .iter()
        .map(|m| m.phase_margin_deg.unwrap_or(-180.0))
        .reduce(f64::min);
    CandidateResult {
        controller: ctrl.clone(),
        objective: score.objective,
        raw_objective: score.raw,
        feasible: score.feasible,
        measured: Some(Measured {
            violations: score.violations,
            aggregate,
            min_gain_margin_db: gm,
            min_phase_margin_deg: pm,
            margins: robust,
        }),
    }
}

/// The order every selection of a best candidate uses: feasible before infeasible, then the
/// lower objective (total order, so ties and signed zeros are resolved the same everywhere).
pub fn rank(a: (bool, f64), b: (bool, f64)) -> Ordering {
    (!a.0).cmp(&!b.0).then(a.1.total_cmp(&b.1))
}
