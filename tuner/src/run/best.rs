//! The end of a run: the best row and its summaries on the tuning and held-out scenarios,
//! beside the paper's controllers (or, for a calibration, its overrides).

use ehatune_objectives::Metric;
use ehatune_sim::prelude::ControllerConfig;

use super::polish::Requirements;
use crate::eval::{self, baselines, evaluate_many, CandidateResult, RegionMargins};
use crate::experiment::checks::{flat_share, Warning, WarningKind};
use crate::runfolder::best::{Confirmation, Difference, Rerank, Reranked};
use crate::runfolder::{Best, Summary};
use crate::scenarios::draw_set;
use crate::search::{race, Problem, Row, Scorer, Stage};
use crate::seeds::{self, Stream};

fn summary(t: &CandidateResult, h: &CandidateResult) -> Summary {
    let a = t.aggregate();
    let s = a.map(|a| *a.stats_of(Metric::SettlingTime));
    let m = t.measured.as_ref();
    let worst = m.map(|m| m.margins.summary());
    Summary {
        objective: t.objective,
        holdout_objective: h.objective,
        feasible: t.feasible,
        raw_objective: t.raw_objective,
        holdout_raw_objective: h.raw_objective,
        settling_time_s_median: s.map(|s| s.median),
        settling_time_s_percentile: s.map(|s| s.p),
        limit_cycle_rate: a.map(|a| a.limit_cycle_rate),
        unsettled_rate: a.map(|a| a.unsettled_rate),
        min_gain_margin_db: m.and_then(|m| m.min_gain_margin_db),
        min_phase_margin_deg: m.and_then(|m| m.min_phase_margin_deg),
        min_disk_gain_margin_db: worst.as_ref().and_then(|w| w.disk_gain_margin_db),
        min_disk_phase_margin_deg: worst.as_ref().and_then(|w| w.disk_phase_margin_deg),
        stable: worst.as_ref().map(|w| w.stable),
        min_gain_margin_at: worst
            .as_ref()
            .map(|w| w.gain_margin_at.clone())
            .unwrap_or_default(),
        min_phase_margin_at: worst.map(|w| w.phase_margin_at).unwrap_or_default(),
        holdout_objective_ci95: None,
    }
}

/// The summary best.json would give `ctrl` (a row of the run other than its best): scored on
/// the run's tuning and held-out sets of `count` scenarios, every episode held on for the
/// soak of it and the baselines, as [`summarise`] scores the best (no intervals).
pub fn summary_of(
    dist: crate::distribute::Dist<'_>,
    exp: &crate::experiment::Experiment,
    ctrl: &ControllerConfig,
    count: usize,
) -> anyhow::Result<Summary> {
    let mut ctrls = vec![ctrl.clone()];
    ctrls.extend(baselines(exp).into_iter().map(|b| b.1));
    let soak = exp.soak_for(&ctrls);
    let exp = &exp.soaked(soak)?;
    let seed = exp.config.seed;
    let tuning = draw_set(exp, seeds::seed(seed, Stream::Tuning), count)?;
    let holdout = draw_set(exp, seeds::seed(seed, Stream::Holdout), count)?;
    let one = std::slice::from_ref(ctrl);
    let t = evaluate_many(dist, exp, one, &tuning);
    let h = evaluate_many(dist, exp, one, &holdout);
    match (t.first(), h.first()) {
        (Some(t), Some(h)) => Ok(summary(t, h)),
        _ => Err(anyhow::anyhow!("no candidate to summarise")),
    }
}

/// The set-up check for a flat objective, judged on the design's feasible rows (a penalty
/// makes every infeasible one differ) where it has at least three, else on all of them: most
/// of them tied with the best.
fn flat_warning(rows: &[Row]) -> Option<Warning> {
    let of = |feasible_only: bool| -> Vec<f64> {
        (rows.iter())
            .filter(|r| r.stage == Stage::Design && (r.feasible || !feasible_only))
            .map(|r| r.objective)
            .collect()
    };
    let design = match of(true) {
        f if f.len() >= 3 => f,
        _ => of(false),
    };
    let share = flat_share(&design)?;
    Some(Warning {
        kind: WarningKind::FlatObjective,
        message: format!(
            "{:.0} % of the {} (feasible) design points score the same objective as the best: the episodes cannot tell the candidates apart (too short for the rig, or steps it never settles); lengthen duration_s or change the steps",
            share * 100.0,
            design.len()
        ),
    })
}

/// Bootstrap resamplings of the intervals in best.json.
const RESAMPLES: usize = 1000;

/// `best.json`: `best_row` (or, with `[search.rerank]`, the winner of the re-ranking of
/// `rows`), and the episodes it took to score it.
pub fn summarise(
    problem: &Problem<'_>,
    rows: &[Row],
    best_row: &Row,
) -> anyhow::Result<(Best, usize)> {
    let exp = problem.experiment();
    let space = &problem.space;
    let scenarios = match &problem.scorer {
        Scorer::Scenarios(s) => Some(&s.set),
        Scorer::PaperTable(_) | Scorer::Traces(_) => None,
    };
    let (mut best_row, rerank, mut episodes) = match &exp.config.search.rerank {
        Some(cfg) if scenarios.is_some() => {
            let (row, report, n) = rerank(problem, rows, cfg)?;
            (row, Some(report), n)
        }
        _ => (best_row.clone(), None, 0),
    };
    let mut stage = best_row.stage.name().to_owned();
    let polish = rerank.as_ref().and_then(|r| r.polish.as_ref());
    if let (Some(p), Some(set)) = (polish.filter(|p| p.taken), scenarios) {
        best_row = polished_row(problem, p, set, best_row);
        episodes += set.len();
        stage = format!("{stage}, polished on the soak");
    }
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
        stage,
        parameters,
        controller: best_ctrl.clone(),
        objective: best_row.objective,
        holdout_objective: best_row.objective,
        feasible: best_row.feasible,
        summary: Summary::default(),
        baselines: Default::default(),
        calibration_sets: vec![],
        holdout_differences: Default::default(),
        rerank,
        soak_s: None,
        warnings: exp.setup_warnings(),
    };
    best.warnings.extend(flat_warning(rows));
    let Some(scenarios) = scenarios else {
        // no controller to compare: the objective is the traces' loss or the paper table's
        let r = CandidateResult::unmeasured(best_ctrl, best_row.objective, best_row.feasible);
        best.summary = summary(&r, &r);
        if let Scorer::PaperTable(cal) = &problem.scorer {
            best.calibration_sets = cal.fixed_sets.clone();
            best.calibration_sets
                .extend(space.overrides(&best_row.values));
        }
        return Ok((best, 0));
    };
    let mut ctrls = vec![best_ctrl];
    let bl = baselines(exp);
    ctrls.extend(bl.iter().map(|b| b.1.clone()));
    // the tuning and held-out sets again, every episode held on for the soak
    let soak = exp.soak_for(&ctrls);
    let exp = &exp.soaked(soak)?;
    best.soak_s = Some(soak);
    let seed = exp.config.seed;
    let scenarios = &draw_set(exp, seeds::seed(seed, Stream::Tuning), scenarios.len())?;
    let holdout = &draw_set(exp, seeds::seed(seed, Stream::Holdout), scenarios.len())?;
    let on_tuning = evaluate_many(problem.dist(), exp, &ctrls, scenarios);
    // on the held-out set with the episodes kept, for the intervals
    let n = holdout.len();
    let held = eval::episodes(problem.dist(), &ctrls, holdout, &exp.config.metrics);
    let robust = eval::constraint_margins_many(problem.dist(), exp, &ctrls);
    let regions: Vec<Vec<RegionMargins>> = robust.iter().map(|r| r.per_region()).collect();
    let on_holdout: Vec<CandidateResult> = ctrls
        .iter()
        .zip(robust)
        .enumerate()
        .map(|(i, (c, r))| eval::candidate_result(exp, c, &held[i * n..(i + 1) * n], r))
        .collect();
    let eps = |i: usize| (&held[i * n..(i + 1) * n], regions[i].as_slice());
    let ci = |i: usize| {
        let (e, m) = eps(i);
        race::objective_ci(
            exp,
            e,
            m,
            RESAMPLES,
            seeds::seed(seed, Stream::HoldoutInterval(i)),
        )
    };
    best.holdout_objective = on_holdout[0].objective;
    best.summary = summary(&on_tuning[0], &on_holdout[0]);
    best.summary.holdout_objective_ci95 = Some(ci(0));
    for (i, (name, _)) in bl.iter().enumerate() {
        let mut s = summary(&on_tuning[i + 1], &on_holdout[i + 1]);
        s.holdout_objective_ci95 = Some(ci(i + 1));
        best.baselines.insert((*name).to_owned(), s);
        let seed = seeds::seed(seed, Stream::HoldoutDifference(i + 1));
        let (ci95, raw_ci95) = race::difference_ci(exp, eps(0), eps(i + 1), RESAMPLES, seed);
        let (a, b) = (&on_holdout[0], &on_holdout[i + 1]);
        best.holdout_differences.insert(
            bl[i].0.to_owned(),
            Difference {
                difference: a.objective - b.objective,
                ci95,
                raw_difference: a.raw_objective - b.raw_objective,
                raw_ci95,
            },
        );
    }
    if let Some(w) = not_better_than_own(&best, exp) {
        best.warnings.push(w);
    }
    episodes += 2 * ctrls.len() * scenarios.len();
    Ok((best, episodes))
}

/// The row of the polish's best (`row`, the start, with its values), with its objective on
/// the search's own scenarios `set`.
fn polished_row(
    problem: &Problem<'_>,
    p: &crate::runfolder::best::Polish,
    set: &[crate::scenarios::Scenario],
    row: Row,
) -> Row {
    let space = &problem.space;
    let values: Vec<f64> = space.names.iter().map(|n| p.parameters[n]).collect();
    let ctrl = space.controller(&values);
    let exp = problem.experiment();
    let r = evaluate_many(problem.dist(), exp, std::slice::from_ref(&ctrl), set);
    Row {
        values,
        objective: r[0].objective,
        feasible: r[0].feasible,
        ..row
    }
}

/// The warning that the result is no better than the experiment's own controller (on the
/// soaked held-out set, feasibility first), if it is not.
fn not_better_than_own(best: &Best, exp: &crate::experiment::Experiment) -> Option<Warning> {
    let own = &exp.config.controller;
    let name = baselines(exp)
        .into_iter()
        .find(|(_, c)| c == own)
        .map(|(n, _)| n)?;
    let o = best.baselines.get(name)?;
    let t = &best.summary;
    let key = |s: &Summary| (s.feasible, s.holdout_objective);
    let tol = 1e-9 * o.holdout_objective.abs().max(1.0);
    let better = match (t.feasible, o.feasible) {
        (true, false) => true,
        (false, true) => false,
        _ => key(t).1 < key(o).1 - tol,
    };
    (!better).then(|| Warning {
        kind: WarningKind::NotBetterThanOwn,
        message: format!(
            "the tuned controller ({:.4} on the held-out set) is no better than the rig's own `{name}` ({:.4}): the search found nothing to flash",
            t.holdout_objective, o.holdout_objective
        ),
    })
}

/// The re-ranking: the `top` best distinct rows scored on a fresh scenario set; the best
/// there wins. While the best so far hunts or fails to settle beyond what `[verify]` allows,
/// the next `top` distinct rows are scored too, up to `rounds` groups, every group on the
/// soak of them all (the first group scored again when that is longer than its own).
fn rerank(
    problem: &Problem<'_>,
    rows: &[Row],
    cfg: &crate::experiment::search::Rerank,
) -> anyhow::Result<(Row, Rerank, usize)> {
    let base = problem.experiment();
    let order = distinct_best(problem, rows, cfg, cfg.top * cfg.rounds);
    let groups: Vec<&[&Row]> = order.chunks(cfg.top).collect();
    let allowed = (
        base.config.verify.limit_cycle_rate.unwrap_or(0.0),
        base.config.verify.unsettled_rate.unwrap_or(0.0),
    );
    let req = Requirements::new(allowed, base.config.verify.confidence);
    let passes = |c: &Reranked| c.limit_cycle_rate <= allowed.0 && c.unsettled_rate <= allowed.1;
    // every episode held on for the soak: hunting that the search's episodes were too short
    // to show decides here
    let mut soak = base.soak_for(&controllers(
        problem,
        groups.first().copied().unwrap_or(&[]),
    ));
    let seed = seeds::seed(base.config.seed, Stream::Rerank);
    let mut scored: Vec<(Reranked, (bool, f64))> = vec![];
    let (mut rounds, mut episodes, mut n) = (0, 0, 0);
    let mut longer: Option<f64> = None;
    let mut last = None;
    while rounds < groups.len() {
        if let Some(w) = best_of(&scored) {
            if passes(&scored[w].0) {
                break;
            }
            // (the soak of every candidate, looked up once)
            let longer =
                *longer.get_or_insert_with(|| base.soak_for(&controllers(problem, &order)));
            if longer > soak {
                // a longer soak for the rest: what was scored is scored again on it
                soak = longer;
                scored.clear();
                rounds = 0;
            }
        }
        let exp = base.soaked(soak)?;
        let scenarios = draw_set(&exp, seed, cfg.scenarios)?;
        n = scenarios.len();
        scored.extend(score_group(problem, &exp, groups[rounds], &scenarios));
        episodes += groups[rounds].len() * n;
        rounds += 1;
        last = Some((exp, scenarios));
    }
    let w = best_of(&scored).ok_or_else(|| anyhow::anyhow!("no candidate to re-rank"))?;
    let row = order[w].clone();
    // none met the requirements: a compass search around the winner, on the same soak
    // (on the last group's soaked experiment and scenarios: the soak of them all); one that
    // did, confirmed on more, and polished on them all where it misses there
    let (mut polish, mut confirmation) = (None, None);
    if let (Some((exp, scenarios)), true) = (&last, cfg.polish > 0) {
        let ctrl = problem.space.controller(&row.values);
        let (set, budget, confirm) = if passes(&scored[w].0) {
            let (all, r) = super::polish::confirmation(problem, exp, seed, scenarios, &ctrl)?;
            episodes += all.len();
            let (lc, un) = Requirements::rates(&r);
            // (within the polish's aim, half of what `[verify]` allows, and with every
            // rate's interval within what it allows: 4·n more scenarios still leave a
            // rate with a wide interval)
            let met = req.bounded().within_aim(&r);
            confirmation = Some(Confirmation {
                scenarios: all.len(),
                limit_cycle_rate: lc,
                unsettled_rate: un,
                met,
            });
            (all, cfg.polish / 2, false)
        } else {
            (scenarios.clone(), cfg.polish, true)
        };
        if !confirmation.as_ref().is_some_and(|c| c.met) {
            let on = (seed, set.as_slice(), confirm);
            let start = if confirm { req } else { req.bounded() };
            let p = super::polish::polish(problem, exp, on, &row, start, budget)?;
            episodes += p.episodes;
            polish = Some(p.report);
        }
    }
    let report = Rerank {
        scenarios: n,
        soak_s: soak,
        seed,
        candidates: scored.into_iter().map(|(c, _)| c).collect(),
        rounds,
        confirmation,
        polish,
    };
    Ok((row, report, episodes))
}

/// The first of the best-ranked (feasibility first, then objective).
fn best_of(scored: &[(Reranked, (bool, f64))]) -> Option<usize> {
    let mut winner: Option<(usize, (bool, f64))> = None;
    for (i, (_, key)) in scored.iter().enumerate() {
        if winner.is_none_or(|(_, w)| eval::rank(*key, w) == std::cmp::Ordering::Less) {
            winner = Some((i, *key));
        }
    }
    winner.map(|(i, _)| i)
}

/// One group of the re-ranking scored on the (soaked) scenarios, with its ranking keys.
fn score_group(
    problem: &Problem<'_>,
    exp: &crate::experiment::Experiment,
    group: &[&Row],
    scenarios: &[crate::scenarios::Scenario],
) -> Vec<(Reranked, (bool, f64))> {
    let n = scenarios.len();
    let ctrls = controllers(problem, group);
    let eps = eval::episodes(problem.dist(), &ctrls, scenarios, &exp.config.metrics);
    group
        .iter()
        .zip(&ctrls)
        .enumerate()
        .map(|(i, (row, ctrl))| {
            let robust = eval::constraint_margins(problem.dist(), exp, ctrl);
            let regions = robust.per_region();
            let e = &eps[i * n..(i + 1) * n];
            let r = eval::candidate_result(exp, ctrl, e, robust);
            let ci_seed = seeds::seed(exp.config.seed, Stream::RerankInterval(row.index));
            let (limit_cycle_rate, unsettled_rate) = r.measured.as_ref().map_or((0.0, 0.0), |m| {
                (m.aggregate.limit_cycle_rate, m.aggregate.unsettled_rate)
            });
            let c = Reranked {
                index: row.index,
                objective: row.objective,
                rerank_objective: r.objective,
                rerank_ci95: race::objective_ci(exp, e, &regions, RESAMPLES, ci_seed),
                feasible: r.feasible,
                limit_cycle_rate,
                unsettled_rate,
            };
            (c, (r.feasible, r.objective))
        })
        .collect()
}

/// The best `max` rows (feasibility first, then objective, then row) at least
/// `separation` apart on the search cube: an optimizer's last steps are one candidate.
fn distinct_best<'r>(
    problem: &Problem<'_>,
    rows: &'r [Row],
    cfg: &crate::experiment::search::Rerank,
    max: usize,
) -> Vec<&'r Row> {
    let mut order: Vec<&Row> = rows.iter().collect();
    order.sort_by(|a, b| {
        eval::rank((a.feasible, a.objective), (b.feasible, b.objective)).then(a.index.cmp(&b.index))
    });
    let space = &problem.space;
    let mut top: Vec<(&Row, Vec<f64>)> = vec![];
    for r in order {
        let u = space.unit(&r.values);
        let apart = |v: &Vec<f64>| {
            let d = u
                .iter()
                .zip(v)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            d > cfg.separation || (cfg.separation == 0.0 && r.values != space.values(v))
        };
        if top.iter().all(|(_, v)| apart(v)) {
            top.push((r, u));
            if top.len() == max {
                break;
            }
        }
    }
    top.into_iter().map(|(r, _)| r).collect()
}

/// The controllers of rows.
fn controllers(problem: &Problem<'_>, rows: &[&Row]) -> Vec<ControllerConfig> {
    rows.iter()
        .map(|r| problem.space.controller(&r.values))
        .collect()
}
