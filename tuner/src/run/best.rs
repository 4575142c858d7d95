//! The end of a run: the best row and its summaries on the tuning and held-out scenarios,
//! beside the paper's controllers (or, for a calibration, its overrides).

use ehatune_objectives::Metric;

use crate::eval::{baselines, evaluate_many, CandidateResult};
use crate::runfolder::{Best, Summary};
use crate::scenarios::Scenario;
use crate::search::{Problem, Row};

fn summary(t: &CandidateResult, h: &CandidateResult) -> Summary {
    let s = t.aggregate.stats_of(Metric::SettlingTime).copied();
    let worst = t.margins.as_ref().map(|m| m.summary()).unwrap_or_default();
    Summary {
        objective: t.score.objective,
        holdout_objective: h.score.objective,
        feasible: t.score.feasible,
        raw_objective: t.score.raw,
        holdout_raw_objective: h.score.raw,
        settling_time_s_median: s.map(|s| s.median).unwrap_or(0.0),
        settling_time_s_p90: s.map(|s| s.p).unwrap_or(0.0),
        limit_cycle_rate: t.aggregate.limit_cycle_rate,
        unsettled_rate: t.aggregate.unsettled_rate,
        min_gain_margin_db: t.min_gain_margin_db,
        min_phase_margin_deg: t.min_phase_margin_deg,
        min_gain_margin_at: worst.gain_margin_at,
        min_phase_margin_at: worst.phase_margin_at,
    }
}

/// `best.json` for `best_row`, and the episodes it took to score it.
pub fn summarise(problem: &Problem<'_>, best_row: &Row, holdout: &[Scenario]) -> (Best, usize) {
    let exp = problem.experiment();
    let space = &problem.space;
    let best_ctrl = space.controller(&best_row.values);
    let parameters = space
        .names
        .iter()
        .cloned()
        .zip(best_row.values.iter().copied())
        .collect();
    let mut best = Best {
        experiment: exp.name.clone(),
        index: best_row.index,
        stage: best_row.stage.to_owned(),
        parameters,
        controller: best_ctrl.clone(),
        objective: best_row.objective,
        holdout_objective: best_row.objective,
        feasible: best_row.feasible,
        summary: Summary::default(),
        baselines: Default::default(),
        calibration_sets: vec![],
    };
    if problem.fit().is_some() || problem.calibration().is_some() {
        // no controller to compare: the objective is the traces' loss or the paper table's
        let r = CandidateResult::score_only(best_ctrl, best_row.objective, best_row.feasible);
        best.summary = summary(&r, &r);
        if let Some(cal) = problem.calibration() {
            best.calibration_sets = cal.fixed_sets.clone();
            best.calibration_sets
                .extend(space.overrides(&best_row.values));
        }
        return (best, 0);
    }
    let mut ctrls = vec![best_ctrl];
    let bl = baselines(exp);
    ctrls.extend(bl.iter().map(|b| b.1.clone()));
    let on_tuning = evaluate_many(exp, &ctrls, &problem.scenarios);
    let on_holdout = evaluate_many(exp, &ctrls, holdout);
    best.holdout_objective = on_holdout[0].score.objective;
    best.summary = summary(&on_tuning[0], &on_holdout[0]);
    best.baselines = bl
        .iter()
        .enumerate()
        .map(|(i, b)| {
            (
                b.0.to_owned(),
                summary(&on_tuning[i + 1], &on_holdout[i + 1]),
            )
        })
        .collect();
    let episodes = 2 * ctrls.len() * problem.scenarios.len();
    (best, episodes)
}
