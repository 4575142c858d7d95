//! Racing over scenarios (`[search.racing]`) and the bootstrap statistics it and the final
//! re-ranking use.
//!
//! A batch is raced stage by stage: every candidate on the first `stages[0]` tuning
//! scenarios, then those still in on the first `stages[1]`, and so on (common random
//! numbers: the same scenarios in the same order for all). After each stage but the last, a
//! candidate is compared with the incumbent, the best row of the batches before its own,
//! re-scored scenario by scenario on the same prefix: a paired bootstrap resamples the
//! prefix's scenarios with replacement (the same indices for both) and counts how often the
//! candidate ranks no worse (feasible first, then the objective). Below `1 − confidence` of
//! the resamplings it is raced out, and its row holds the incumbent's objective plus the
//! candidate's difference to it on the prefix (at least the incumbent's, so a raced-out row
//! never becomes the best). The incumbent changes only between batches and every random
//! draw is seeded by the experiment's seed, the row and the stage, so a raced search gives
//! the same rows on any thread count and when resumed.

use std::cmp::Ordering;

use ehatune_objectives::EpisodeMetrics;
use ehatune_sim::prelude::ControllerConfig;
use rayon::prelude::*;

use crate::distribute::Dist;
use crate::eval::{self, rank, score_episodes, score_picked, CandidateResult, RegionMargins};
use crate::experiment::search::Racing;
use crate::experiment::Experiment;
use crate::scenarios::Scenario;
use crate::seeds::{self, Stream};
use crate::stats;

/// The best row of the batches so far, scored scenario by scenario on the last stage's
/// scenarios.
#[derive(Debug, Clone)]
pub struct Incumbent {
    /// Its row.
    pub index: usize,
    /// The objective its row holds.
    pub row_objective: f64,
    /// Its episodes on the last stage's scenarios, in scenario order.
    pub episodes: Vec<EpisodeMetrics>,
    /// Its margins per region.
    pub margins: Vec<RegionMargins>,
}

impl Incumbent {
    /// Scores row `index` (controller `ctrl`, objective `row_objective`) on `scenarios`.
    pub fn of(
        dist: Dist<'_>,
        exp: &Experiment,
        index: usize,
        row_objective: f64,
        ctrl: &ControllerConfig,
        scenarios: &[Scenario],
    ) -> Self {
        let episodes = eval::evaluate(dist, scenarios, ctrl, &exp.config.metrics);
        let margins = eval::constraint_margins(dist, exp, ctrl).per_region();
        Self {
            index,
            row_objective,
            episodes,
            margins,
        }
    }

    /// (feasible, objective) on the first `n` scenarios.
    fn score_on(&self, exp: &Experiment, n: usize) -> (bool, f64) {
        let (s, _) = score_episodes(exp, &self.episodes[..n], &self.margins);
        (s.feasible, s.objective)
    }
}

/// The fraction of paired resamplings of the scenarios in which `a` ranks no worse than `b`.
fn no_worse_fraction(
    exp: &Experiment,
    a: (&[EpisodeMetrics], &[RegionMargins]),
    b: (&[EpisodeMetrics], &[RegionMargins]),
    resamples: usize,
    seed: u64,
) -> f64 {
    let n = a.0.len().min(b.0.len());
    let needed = exp.config.objective.metrics_read();
    let no_worse = stats::draws(n, resamples, seed)
        .filter(|idx| {
            let sa = score_picked(exp, a.0, idx, &needed, a.1);
            let sb = score_picked(exp, b.0, idx, &needed, b.1);
            rank((sa.feasible, sa.objective), (sb.feasible, sb.objective)) != Ordering::Greater
        })
        .count();
    no_worse as f64 / resamples as f64
}

/// A 95 % percentile-bootstrap interval of the objective of `episodes` (with `margins`).
pub fn objective_ci(
    exp: &Experiment,
    episodes: &[EpisodeMetrics],
    margins: &[RegionMargins],
    resamples: usize,
    seed: u64,
) -> (f64, f64) {
    let needed = exp.config.objective.metrics_read();
    let v = stats::draws(episodes.len(), resamples, seed)
        .map(|idx| score_picked(exp, episodes, &idx, &needed, margins).objective)
        .collect();
    stats::percentile_interval(v, 0.95)
}

/// 95 % percentile-bootstrap intervals of objective(a) − objective(b) and of the same for
/// the objectives before constraint penalties, on the same scenarios (paired: each
/// resampling takes the same scenarios for both).
pub fn difference_ci(
    exp: &Experiment,
    a: (&[EpisodeMetrics], &[RegionMargins]),
    b: (&[EpisodeMetrics], &[RegionMargins]),
    resamples: usize,
    seed: u64,
) -> ((f64, f64), (f64, f64)) {
    let needed = exp.config.objective.metrics_read();
    let (d, raw): (Vec<f64>, Vec<f64>) = stats::draws(a.0.len().min(b.0.len()), resamples, seed)
        .map(|idx| {
            let sa = score_picked(exp, a.0, &idx, &needed, a.1);
            let sb = score_picked(exp, b.0, &idx, &needed, b.1);
            (sa.objective - sb.objective, sa.raw - sb.raw)
        })
        .unzip();
    (
        stats::percentile_interval(d, 0.95),
        stats::percentile_interval(raw, 0.95),
    )
}

/// A raced batch: the results in candidate order (a raced-out candidate's objective is its
/// estimate, see the module documentation) and the episodes run.
pub fn evaluate(
    dist: Dist<'_>,
    exp: &Experiment,
    racing: &Racing,
    ctrls: &[ControllerConfig],
    scenarios: &[Scenario],
    incumbent: Option<&Incumbent>,
    first_row: usize,
) -> (Vec<CandidateResult>, usize) {
    let n = ctrls.len();
    let cfg = &exp.config.metrics;
    // every candidate's margins together, as `evaluate_many` computes them
    let robust = eval::constraint_margins_many(dist, exp, ctrls);
    let regions: Vec<Vec<RegionMargins>> = robust.iter().map(|r| r.per_region()).collect();
    let mut episodes: Vec<Vec<EpisodeMetrics>> = vec![vec![]; n];
    let mut estimate: Vec<Option<f64>> = vec![None; n];
    let mut alive: Vec<usize> = (0..n).collect();
    let (mut before, mut run) = (0, 0);
    let last = racing.stages.len() - 1;
    for (stage, &upto) in racing.stages.iter().enumerate() {
        if alive.is_empty() {
            break;
        }
        let some: Vec<ControllerConfig> = alive.iter().map(|&i| ctrls[i].clone()).collect();
        let got = eval::episodes(dist, &some, &scenarios[before..upto], cfg);
        let w = upto - before;
        for (k, &i) in alive.iter().enumerate() {
            episodes[i].extend_from_slice(&got[k * w..(k + 1) * w]);
        }
        run += got.len();
        before = upto;
        let Some(inc) = incumbent else {
            continue;
        };
        if stage == last {
            break;
        }
        let (inc_feasible, inc_objective) = inc.score_on(exp, upto);
        let full = inc.score_on(exp, inc.episodes.len()).1;
        let out: Vec<Option<f64>> = alive
            .par_iter()
            .map(|&i| {
                let (s, _) = score_episodes(exp, &episodes[i], &regions[i]);
                let raced_out = match (s.feasible, inc_feasible) {
                    (false, true) => true,
                    (true, false) => false,
                    _ => {
                        let row = first_row + i;
                        let seed = seeds::seed(exp.config.seed, Stream::Race { row, stage });
                        let f = no_worse_fraction(
                            exp,
                            (&episodes[i], &regions[i]),
                            (&inc.episodes[..upto], &inc.margins),
                            racing.resamples,
                            seed,
                        );
                        f < 1.0 - racing.confidence
                    }
                };
                raced_out.then(|| {
                    let d = (s.objective - inc_objective).max(0.0);
                    (full + d).max(inc.row_objective)
                })
            })
            .collect();
        let mut still = vec![];
        for (&i, o) in alive.iter().zip(out) {
            match o {
                Some(e) => estimate[i] = Some(e),
                None => still.push(i),
            }
        }
        alive = still;
    }
    let results = ctrls
        .iter()
        .zip(robust)
        .enumerate()
        .map(|(i, (ctrl, robust))| {
            let mut r = eval::candidate_result(exp, ctrl, &episodes[i], robust);
            if let Some(e) = estimate[i] {
                r.objective = e;
            }
            r
        })
        .collect();
    (results, run)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenarios::draw_set;
    use std::path::Path;

    /// The bootstrap's scores from the statistics the objective reads equal the scores of the
    /// picked episodes copied and aggregated whole, bit for bit, for objectives that read
    /// means, percentiles, worst cases, CVaR and rates.
    #[test]
    fn scores_of_a_resampling_are_those_of_the_copied_episodes() {
        let objectives = [
            "objective.terms=[{ metric = \"settling_time_s\", stat = \"p\", weight = 1.0 }, { metric = \"unsettled_rate\", weight = 10.0 }]",
            "objective.terms=[{ metric = \"iae_m_s\", stat = \"cvar\", weight = 1e3 }, { metric = \"overshoot_pct\", stat = \"worst\", weight = 0.1 }, { metric = \"control_effort_v2_s\", stat = \"median\", weight = 1.0 }]",
        ];
        // the constraints on saturation and pressure bind in the last set
        let tight = "objective.max_peak_dp_pa=1e6";
        for (k, set) in [None, Some(objectives[0]), Some(objectives[1]), Some(tight)]
            .into_iter()
            .enumerate()
        {
            let mut sets: Vec<String> = set.into_iter().map(String::from).collect();
            sets.push("duration_s=2".into());
            if k == 3 {
                sets.push("objective.max_saturation_fraction=0.01".into());
            }
            let exp = Experiment::load(Path::new("../experiments/default.toml"), &sets)
                .expect("default.toml");
            let sc = draw_set(&exp, 11, 24).expect("scenarios");
            let mut ctrl = exp.config.controller.clone();
            ctrl.kp = 1500.0;
            let episodes = eval::evaluate(Dist::LOCAL, &sc, &ctrl, &exp.config.metrics);
            let margins = eval::constraint_margins(Dist::LOCAL, &exp, &ctrl).per_region();
            let needed = exp.config.objective.metrics_read();
            for idx in stats::draws(episodes.len(), 40, 7 + k as u64) {
                let copied: Vec<EpisodeMetrics> =
                    idx.iter().map(|&j| episodes[j].clone()).collect();
                let (whole, _) = score_episodes(&exp, &copied, &margins);
                let lean = score_picked(&exp, &episodes, &idx, &needed, &margins);
                assert_eq!(
                    whole.objective.to_bits(),
                    lean.objective.to_bits(),
                    "{set:?}"
                );
                assert_eq!(whole.raw.to_bits(), lean.raw.to_bits(), "{set:?}");
                assert_eq!(whole.feasible, lean.feasible);
                if k == 3 {
                    assert!(whole.violations.peak_dp > 0.0, "the pressure limit binds");
                    assert!(
                        whole.violations.saturation_fraction > 0.0,
                        "saturation binds"
                    );
                }
            }
        }
    }
}
